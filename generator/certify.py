"""Certified bounds: branch and bound over (patch box x theta x r).

What is proven (docs/certified_bounds.md). One sector's 12 patches with theta over the
whole circle stand for the whole spline ring (segment j is segment 0 with Psi turned by
2 pi j/n and (psi4, psi5) by 4 pi j/n, an exact identity of the Fourier eigenvectors),
and one ring for the whole neighbourhood (mu = lambda^2, BCLSS). Then

- r_min >= lower: D > 0 for every theta, every point of the ring and every
  r in [0, lower], i.e. h(t) = D(alpha + t beta) > 0 for t = r/(1 - r) in [0, T]
  (:func:`prove`, kind "min");
- r_min <= upper: a witness (patch, u, v, theta) where D < 0 at r = upper, evaluated in
  arb balls (:func:`generator.bound_certificates.witness`), so r = upper is not elliptic at
  that theta;
- r_max <= upper: D < 0 for every theta, point and r in [upper, 1], i.e.
  -D(beta + s alpha) > 0 for s = (1 - r)/r in [0, S] (kind "max");
- r_max >= lower: a witness with D > 0 at r = lower.

The search: boxes are dyadic in (s, tau) of the collapsed square of each patch
(:mod:`generator.curvature_enclosure`), in theta (2 pi i / 2^L) and in t (T i / 2^L); the
roots are the 12 patches times the four quarters of the circle. A box is proven by one of

- natural: the lower bounds of A, B, C over the box give a quadratic positive on the
  box's t-interval;
- monotone or concave in t (from the natural enclosures of B + t C and C) and the mean
  value form of h at the deciding t-end(s) positive.

Otherwise it is bisected (the dimension with the largest mean-value error term, or t
when h is not monotone on the box). A box whose centre violates the claim refutes it.
The certificate is the bisection tree in preorder (one byte per node: 0 leaf, 1 + dim
split), replayed by :mod:`generator.certificates` without any search.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from .curvature_enclosure import (box_forms, definite_lower, flag_forms, jacobian_lower, quadratic_parts,
                                  split_dimension, taylor2_square, taylor_lower, taylor_lower_t, theta_free_parts)
from .interval_arrays import point

__all__ = ["ROOTS", "Boxes", "root_boxes", "test_boxes", "theta_cells", "cell_ranges", "test_jacobian", "prove", "ProofResult"]

ROOTS = 12
"""Root boxes: patch t (0..11) x the whole square x the whole circle x the whole t range."""

DIMS = 4  # s, tau, theta, t


@dataclass
class Boxes:
    """A batch of boxes: patch index and (level, index) per dimension (int64 arrays)."""

    tri: np.ndarray
    L: np.ndarray  # (N, 4) levels of s, tau, theta, t
    i: np.ndarray  # (N, 4) indices

    def __len__(self):
        return len(self.tri)

    def take(self, sel):
        return Boxes(self.tri[sel], self.L[sel], self.i[sel])

    def split(self, dim):
        """The two halves of every box along its ``dim`` (lower halves first)."""
        L, i = self.L.copy(), self.i.copy()
        rows = np.arange(len(self))
        L[rows, dim] += 1
        i[rows, dim] *= 2
        i2 = i.copy()
        i2[rows, dim] += 1
        return Boxes(self.tri, L, i), Boxes(self.tri.copy(), L.copy(), i2)


def root_boxes():
    """The 12 root boxes (one per patch)."""
    return Boxes(np.arange(12), np.zeros((12, DIMS), np.int64), np.zeros((12, DIMS), np.int64))


def _t_ends(T, L, i):
    w = 2.0 ** -L.astype(np.float64)
    return T * (i * w), T * ((i + 1) * w)  # the same float for the same dyadic point


def test_boxes(poly, boxes, kind, T, t_scale=None):
    """Try to prove the claim of ``kind`` on each box.

    Parameters
    ----------
    poly : generator.enclosures.PatchPolynomials
    boxes : Boxes
    kind : {"min", "max"}
        "min": D(alpha + t beta) > 0 on the box, t in T [i, i+1]/2^L; "max":
        -D(beta + s alpha) > 0, s likewise.
    T : float, or (G,) array
        The t-range. An array gives each theta cell 2 pi [m, m + 1] / G its own range
        (negative: no claim there). The t-boxes are then dyadic parts of [0, t_scale]
        (default: max T), and a box claims the part up to the largest range of the cells
        its theta range meets (vacuous above it), which implies each cell's claim.
    t_scale : float, optional
        See ``T``.

    Returns
    -------
    proven, refuted : (N,) bool
        Refuted: the box's centre violates the claim at its t-end (rigorously; with an
        array T, only boxes within one cell are refuted, the others are split in theta).
    split : (N,) int64
        Suggested bisection dimension for unproven boxes.
    """
    if np.ndim(T) == 0 and T == 0:
        return _test_flag_boxes(poly, boxes, kind)
    f = box_forms(poly, boxes.tri, boxes.L[:, 0], boxes.i[:, 0], boxes.L[:, 1], boxes.i[:, 1],
                  boxes.L[:, 2], boxes.i[:, 2])
    f.alpha_v = [x.v for x in f.alpha]
    A, B, C = quadratic_parts(f.alpha_v, [x.v for x in f.beta])
    swap = kind == "max"
    sign = -1.0 if swap else 1.0
    if swap:
        A, B, C = -C, -B, -A
    if np.ndim(T):
        Tb, single = cell_ranges(T, boxes.L[:, 2], boxes.i[:, 2])
        scale = max(float(np.max(T)), 0.0) if t_scale is None else float(t_scale)
        t1, t2 = _t_ends(scale, boxes.L[:, 3], boxes.i[:, 3])
        vacuous = t1 >= Tb
        t2 = np.where(vacuous, t1, np.minimum(t2, Tb))
    else:
        Tb, single, vacuous = T, np.ones(len(boxes), bool), np.zeros(len(boxes), bool)
        t1, t2 = _t_ends(T, boxes.L[:, 3], boxes.i[:, 3])
    p1, p2 = point(t1), point(t2)
    # natural: q(t) = A_lo + 2 B_lo t + C_lo t^2 <= h(t) for t >= 0
    natural = _quadratic_positive(point(A.lo), point(B.lo), point(C.lo), p1, p2)
    d1, d2 = B + C * p1, B + C * p2  # h'(t)/2 at the ends, over the box
    dec = (d1.hi <= 0) & (d2.hi <= 0)
    inc = (d1.lo >= 0) & (d2.lo >= 0)
    cav = C.hi <= 0
    # theta-free: valid for the whole circle (proves coarse boxes before any theta split)
    A0, Bm, lam_lo, lam_hi = theta_free_parts(f.alpha_v, f.E4, f.E5)
    if swap:
        fa, fb, fc = point(-lam_hi), point(-Bm), point(-A0.hi)
    else:
        fa, fb, fc = point(A0.lo), point(-Bm), point(lam_lo)
    free = _quadratic_positive(fa, fb, fc, p1, p2)
    m1, terms1 = taylor_lower(f, t1, sign, swap)
    m2, terms2 = taylor_lower(f, t2, sign, swap)
    # any box: h(t) = h(t_k) + 2 (t - t_k) h'(t_k)/2 + C (t - t_k)^2 from either t-end
    wt = _t_width(t1, t2)
    e1 = _t_remainder(wt, -d1.lo, C.lo)
    e2 = _t_remainder(wt, d2.hi, C.lo)
    tend = (np.nextafter(m1 - e1, -np.inf) > 0) | (np.nextafter(m2 - e2, -np.inf) > 0)
    # second-order Taylor form in (s, tau, theta, t) about the box centre
    tc = 0.5 * t1 + 0.5 * t2
    ht = np.nextafter(np.maximum(tc - t1, t2 - tc), np.inf)
    mc, termsc = taylor_lower_t(f, tc, ht, sign, swap)
    mono = (dec & (m2 > 0)) | (inc & (m1 > 0)) | (cav & (m1 > 0) & (m2 > 0))
    proven = free | natural | tend | mono | (mc > 0) | vacuous
    centre_bad = _centre_negative(f, t2, sign, swap) & ~vacuous
    refuted = centre_bad & single
    # split by the largest error term: of the deciding end where h is monotone, else of the centre form
    end_terms = np.where(inc[:, None], terms1, terms2)
    monotone = dec | inc
    split = np.argmax(np.where(monotone[:, None], end_terms, termsc[:, :3]), axis=1)
    split = np.where(~monotone & (np.argmax(termsc, axis=1) == 3), 3, split)
    split = np.where(boxes.L[:, 2] < 2, 2, split)  # theta into quarters first
    split = np.where(centre_bad & ~single, 2, split)  # several cells, the centre fails the largest range
    return proven, refuted, split


def theta_cells(L, i, G):
    """First and last of the cells 2 pi [m, m+1] / G that the theta boxes 2 pi [i, i+1] / 2^L meet.

    Returns
    -------
    first, last : (N,) int64 arrays
        floor(i G / 2^L) and ceil((i + 1) G / 2^L) - 1, exact (in Python integers where
        (i + 1) G could overflow int64).
    """
    L, i = np.atleast_1d(np.asarray(L, np.int64)), np.atleast_1d(np.asarray(i, np.int64))
    if L.size and int(L.max()) + int(G).bit_length() > 62:
        first = np.array([(int(x) * G) >> int(y) for x, y in zip(i, L)], np.int64)
        last = np.array([((int(x) + 1) * G - 1) >> int(y) for x, y in zip(i, L)], np.int64)
        return first, last
    return (i * G) >> L, ((i + 1) * G - 1) >> L


def cell_ranges(T, L, i):
    """Per theta box 2 pi [i, i+1] / 2^L: the largest T of the cells 2 pi [m, m+1] / G it meets.

    Returns
    -------
    ranges : (N,) float64
    single : (N,) bool
        The box lies in one cell.
    """
    T = np.asarray(T, dtype=np.float64)
    G = T.size
    a, b = theta_cells(L, i, G)
    table = [T]  # table[k][m] = max T[m .. m + 2^k - 1]
    while (1 << len(table)) <= G:
        prev, h = table[-1], 1 << (len(table) - 1)
        table.append(np.maximum(prev[:-h], prev[h:]))
    k = np.floor(np.log2(b - a + 1)).astype(np.int64)
    out = np.empty(len(a))
    for kk in np.unique(k).tolist():
        sel = k == kk
        out[sel] = np.maximum(table[kk][a[sel]], table[kk][b[sel] - (1 << kk) + 1])
    return out, a == b


def _test_flag_boxes(poly, boxes, kind):
    """:func:`test_boxes` at t = 0: D(psi3) > 0 ("min") or D(beta) < 0 for every theta ("max").

    Neither depends on the box's theta: "min" has no theta, and "max" holds for every theta
    iff -M is positive definite (:func:`generator.curvature_enclosure.definite_lower`), so
    boxes are split in (s, tau) only.
    """
    modes = (2,) if kind == "min" else (3, 4)
    f = flag_forms(poly, boxes.tri, boxes.L[:, 0], boxes.i[:, 0], boxes.L[:, 1], boxes.i[:, 1], modes)
    if kind == "min":
        a, ac = f.alpha, f.alpha_c
        lower, terms = taylor2_square(a[0] * a[2] - a[1] * a[1], ac[0] * ac[2] - ac[1] * ac[1], f)
        natural = quadratic_parts([x.v for x in a], [x.v for x in a])[0].lo > 0
        proven = natural | (lower > 0)
        refuted = (ac[0].v * ac[2].v - ac[1].v.square()).hi < 0
    else:
        m11, mdet, t11, terms, c11, cdet = definite_lower(f)
        proven = (m11 > 0) & (mdet > 0)
        refuted = (c11 < 0) | (cdet < 0)
        terms = np.where((m11 > 0)[:, None], terms, t11)
    split = np.argmax(terms[:, :2], axis=1)
    return proven, refuted, split


def _t_width(t1, t2):
    """An upper bound of t2 - t1 (floats)."""
    return np.nextafter(t2 - t1, np.inf)


def _t_remainder(w, slope_down, curv_lo):
    """Upper bound of 2 w max(slope_down, 0) + w^2 max(-curv_lo, 0): how far h can fall over a t-step w.

    From h(t) = h(t_k) + 2 (t - t_k) (B + C t_k) + C (t - t_k)^2 with |t - t_k| <= w.
    """
    up = lambda x: np.nextafter(x, np.inf)  # noqa: E731
    lin = up(up(2.0 * w) * np.maximum(slope_down, 0.0))
    quad = up(up(w * w) * np.maximum(-curv_lo, 0.0))
    return up(lin + quad)


def _quadratic_positive(qa, qb, qc, p1, p2):
    """q(t) = qa + 2 qb t + qc t^2 > 0 on [t1, t2] (point Intervals in, bool out)."""
    q1 = qa + (qb * p1) * 2.0 + qc * p1 * p1
    q2 = qa + (qb * p2) * 2.0 + qc * p2 * p2
    g1, g2 = qb + qc * p1, qb + qc * p2
    vertex_ok = (qc.hi <= 0) | (g1.lo >= 0) | (g2.hi <= 0) | ((qa * qc - qb.square()).lo > 0)
    return (q1.lo > 0) & (q2.lo > 0) & vertex_ok


def _centre_negative(f, t, sign, swap):
    a, b = (f.beta_c, f.alpha_c) if swap else (f.alpha_c, f.beta_c)
    tp = point(t)
    z = [x.v + y.v * tp for x, y in zip(a, b)]
    h = (z[0] * z[2] - z[1].square()) * sign
    return h.hi < 0


def test_jacobian(poly, boxes, sign):
    """Prove sign * J > 0 on each box (s, tau only; theta and t ignored).

    Returns proven, refuted (the centre has sign * J < 0), split (0 or 1).
    """
    f = box_forms(poly, boxes.tri, boxes.L[:, 0], boxes.i[:, 0], boxes.L[:, 1], boxes.i[:, 1],
                  boxes.L[:, 2], boxes.i[:, 2])
    lower, terms = jacobian_lower(f, sign)
    refuted = (f.Jc.v * float(sign)).hi < 0
    return lower > 0, refuted, split_dimension(f, terms)


@dataclass
class ProofResult:
    """Outcome of :func:`prove`.

    Attributes
    ----------
    ok : bool
        Every box proven.
    tree : (nodes,) uint8
        Preorder codes per root (0 leaf, 1 + dim split), roots in :func:`root_boxes` order
        (for the Jacobian: one root per patch).
    leaves, depth : int
        Number of proven boxes; largest sum of levels.
    failure : str
        Why the proof stopped (empty when ok).
    cpu : float
        CPU seconds.
    """

    ok: bool
    tree: np.ndarray
    leaves: int
    depth: int
    failure: str = ""
    cpu: float = 0.0
    failed_box: tuple = field(default=None)


def one_blas_thread():
    """Context: BLAS on one thread.

    The box tests multiply matrices of a few hundred rows by 15 columns (one per patch);
    OpenBLAS's threads cost more than they save there (a box test took 2.5x the CPU time
    with them on the shared 2-core machine: 246 ms against 100 ms per 4096 boxes).
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


def prove(poly, kind, T=0.0, max_depth=90, batch=4096, max_boxes=2_000_000, sign=1, log=None, t_scale=None):
    """Branch and bound for one claim (kind "min", "max" or "jacobian").

    ``T`` and ``t_scale``: :func:`test_boxes` (a float, or a t-range per theta cell).

    Returns
    -------
    ProofResult
    """
    with one_blas_thread():
        return _prove(poly, kind, T, max_depth, batch, max_boxes, sign, log, t_scale)


def _prove(poly, kind, T, max_depth, batch, max_boxes, sign, log, t_scale=None):
    t0 = time.process_time()
    if kind == "jacobian":
        roots = Boxes(np.arange(12), np.zeros((12, DIMS), np.int64), np.zeros((12, DIMS), np.int64))
        roots.L[:, 2] = 2  # theta is unused; a valid level for the trigonometric tables
    else:
        roots = root_boxes()
    n_roots = len(roots)
    # node table: code per node, children of split nodes
    left = {}
    queue_boxes = [roots]
    queue_ids = [np.arange(n_roots)]
    next_id = n_roots
    leaves, depth, processed = 0, 0, 0
    while queue_boxes:
        if len(queue_boxes) > 1:  # breadth first, in full batches
            bx = Boxes(np.concatenate([b.tri for b in queue_boxes]), np.concatenate([b.L for b in queue_boxes]),
                       np.concatenate([b.i for b in queue_boxes]))
            ids = np.concatenate(queue_ids)
            queue_boxes, queue_ids = [bx], [ids]
        bx = queue_boxes.pop()
        ids = queue_ids.pop()
        if len(bx) > batch:
            queue_boxes.append(bx.take(slice(batch, None)))
            queue_ids.append(ids[batch:])
            bx, ids = bx.take(slice(0, batch)), ids[:batch]
        processed += len(bx)
        if kind == "jacobian":
            proven, refuted, split = test_jacobian(poly, bx, sign)
        else:
            proven, refuted, split = test_boxes(poly, bx, kind, T, t_scale)
        depth = max(depth, int(bx.L.sum(axis=1).max()))
        if refuted.any():
            k = int(np.flatnonzero(refuted)[0])
            return _fail(f"refuted: the centre of box {_box_str(bx, k)} violates the claim", t0, bx, k)
        leaves += int(proven.sum())
        if log is not None:
            log(f"{processed} boxes, {leaves} proven, batch {len(bx)} proven {proven.mean():.2f}, depth {depth}, "
                f"levels {bx.L.max(axis=0).tolist()}, {time.process_time() - t0:.1f} s")
        todo = np.flatnonzero(~proven)
        if todo.size == 0:
            continue
        sub = bx.take(todo)
        if int(sub.L.sum(axis=1).max()) >= max_depth or processed > max_boxes:
            k = int(np.argmax(sub.L.sum(axis=1)))
            return _fail(f"undecided at depth {max_depth} or {max_boxes} boxes: box {_box_str(sub, k)}", t0, sub, k)
        dims = split[todo]
        all_ids = ids[todo]
        for dim in np.unique(dims):
            sel = dims == dim
            part = sub.take(sel)
            lo, hi = part.split(int(dim))
            m = len(part)
            lid = np.arange(next_id, next_id + m)
            rid = np.arange(next_id + m, next_id + 2 * m)
            next_id += 2 * m
            for a, b, c in zip(all_ids[sel].tolist(), lid.tolist(), rid.tolist()):
                left[a] = (b, c, int(dim))
            queue_boxes.insert(0, hi)
            queue_ids.insert(0, rid)
            queue_boxes.insert(0, lo)
            queue_ids.insert(0, lid)
    tree = _preorder(n_roots, left)
    return ProofResult(True, tree, leaves, depth, "", time.process_time() - t0)


def _preorder(n_roots, children):
    out = []
    for r in range(n_roots):
        stack = [r]
        while stack:
            node = stack.pop()
            ch = children.get(node)
            if ch is None:
                out.append(0)
            else:
                out.append(1 + ch[2])
                stack.append(ch[1])
                stack.append(ch[0])
    return np.array(out, np.uint8)


def _box_str(bx, k):
    return f"patch {int(bx.tri[k])} levels {bx.L[k].tolist()} indices {bx.i[k].tolist()}"


def _fail(msg, t0, bx, k):
    return ProofResult(False, np.zeros(0, np.uint8), 0, int(bx.L[k].sum()), msg, time.process_time() - t0,
                       (int(bx.tri[k]), bx.L[k].tolist(), bx.i[k].tolist()))
