"""The patches of exact limit evaluation: regular box-spline triangles and eigenbasis triangles.

Internal to :mod:`bclss_runtime.evaluation` (docs/exact_evaluation.md). A :class:`LevelData`
holds one subdivision level's topology (faces, valences, boundary flags, counter-clockwise
rings of every vertex, the vertices the BCLSS modifies) and positions. :func:`classify_faces`
decides per face whether it evaluates directly at this level:

* ``REGULAR``: three interior corners of valence 6 and (BCLSS) no modified vertex in the
  12-point net: the quartic box spline of the net (:mod:`bclss_runtime.box_spline`);
* ``EIGEN``: one interior corner p0 of valence n != 6, two interior corners of valence 6 and
  (BCLSS) no modified vertex other than p0 among the n + 6 points of the face net: the
  eigenbasis of the 2-ring matrix (tables ``evaluation/``);
* ``REFINE``: anything else with interior corners (two or three extraordinary corners, or a
  modified vertex whose spoke rule reaches the face): its children at the next level;
* ``BOUNDARY``: a corner on the boundary (refused).

The patches give the monomial coefficients of the polynomial pieces (per face, or per distinct
eigen piece); :mod:`bclss_runtime.evaluation_kernels` evaluates them at the points.
"""

from functools import lru_cache

import numpy as np

from .errors import TableError
from .evaluation_kernels import FACTORS, FRAME, OFFSET, PERM, PIECE_COLUMNS

__all__ = ["REGULAR", "EIGEN", "REFINE", "BOUNDARY", "LevelData", "classify_faces", "eigen_patch",
           "box_spline_coefficients", "MAX_DEPTH"]

REGULAR, EIGEN, REFINE, BOUNDARY = 0, 1, 2, 3
MAX_DEPTH = 900
"""Points nearer an extraordinary vertex than 2^-MAX_DEPTH (in face parameters) are the vertex (larger
depths would overflow the derivative scale 2^(m+2))."""

# the 12-point net of an up triangle (A, B, C) = (0,0), (1,0), (0,1) from the rings of its
# corners, each rotated to start at the named neighbour (bclss_runtime.box_spline.OFFSETS):
# A's ring from B: B, C, (-1,1), (-1,0), (0,-1), (1,-1); B's ring from A: A, (1,-1), (2,-1),
# (2,0), (1,1), C; C's ring from A: A, B, (1,1), (0,2), (-1,2), (-1,1)
_NET12 = ((0, 4, 3), (0, 5, 4), (1, 2, 5), (1, 3, 6), (1, 4, 7), (2, 3, 8), (2, 4, 9), (0, 2, 10),
          (0, 3, 11))  # (corner, ring position, OFFSETS index)
_EV_JACOBIAN = np.array([[[1, 0], [0, 1]], [[0, 1], [-1, -1]], [[-1, -1], [1, 0]]], dtype=np.float64)
_EV_SHIFT = np.array([[0, 0], [0, 1], [1, 0]], dtype=np.float64)  # (a, b) = J (s, t) + shift


class LevelData:
    """One level's topology and positions, with every vertex's counter-clockwise ring.

    Parameters
    ----------
    faces : (m,3) int64
    V : (nv,3) float64
    valence : (nv,) int64
    boundary : (nv,) bool
    ring_offsets : (nv+1,) int64
    ring : (R,) int64
    modified : (nv,) bool
        Vertices whose spoke rule the scheme modifies (none for Loop).
    """

    def __init__(self, faces, V, valence, boundary, ring_offsets, ring, modified):
        self.faces, self.V = faces, V
        self.valence, self.boundary = valence, boundary
        self.ring_offsets, self.ring, self.modified = ring_offsets, ring, modified

    @classmethod
    def from_groups(cls, faces, V, groups, modified):
        """From a :class:`~bclss_runtime.refinement.RefinementLevel`'s vertex groups."""
        nv = V.shape[0]
        valence = np.zeros(nv, dtype=np.int64)
        boundary = np.zeros(nv, dtype=bool)
        for (k, b), (verts, _, _) in groups.items():
            valence[verts] = k
            boundary[verts] = b
        off = np.zeros(nv + 1, dtype=np.int64)
        np.cumsum(valence, out=off[1:])
        ring = np.empty(off[-1], dtype=np.int64)
        for (k, _), (verts, rg, _) in groups.items():
            ring[off[verts][None, :] + np.arange(k)[:, None]] = rg
        return cls(faces, V, valence, boundary, off, ring, modified)

    def rotated_rings(self, verts, start, k):
        """(G, k) rings of ``verts`` (all of valence k) rotated to begin at neighbour ``start``."""
        idx = self.ring_offsets[verts][:, None] + np.arange(k)[None, :]
        rg = self.ring[idx]
        pos = np.argmax(rg == start[:, None], axis=1)
        return np.take_along_axis(rg, (pos[:, None] + np.arange(k)[None, :]) % k, axis=1)


def classify_faces(level, faces, scheme_modifies):
    """Kind of each face (module docstring) and, for EIGEN faces, the corner holding p0.

    Parameters
    ----------
    level : LevelData
    faces : (q,) int64
        Face ids of this level.
    scheme_modifies : bool
        The scheme is the BCLSS (modified spoke rules matter).

    Returns
    -------
    kind : (q,) int64
    corner : (q,) int64
        0..2, the extraordinary corner of EIGEN faces (0 otherwise).
    """
    F = level.faces[faces]
    val, bnd = level.valence[F], level.boundary[F]
    reg = (val == 6) & ~bnd
    nreg = reg.sum(axis=1)
    kind = np.full(faces.size, REFINE, dtype=np.int64)
    kind[bnd.any(axis=1)] = BOUNDARY
    corner = np.argmin(reg, axis=1)
    kind[nreg == 3] = REGULAR
    kind[(nreg == 2) & ~bnd.any(axis=1)] = EIGEN
    if scheme_modifies:
        r = np.flatnonzero(kind == REGULAR)
        if r.size:
            bad = level.modified[regular_nets(level, F[r])].any(axis=1)
            kind[r[bad]] = REFINE
        for n, sel in _by_valence(level, F, corner, kind == EIGEN):
            net = face_nets(level, F[sel], corner[sel], n)
            bad = level.modified[net[:, 1:]].any(axis=1)
            kind[sel[bad]] = REFINE
    corner[kind != EIGEN] = 0
    return kind, corner


def _by_valence(level, F, corner, mask):
    sel = np.flatnonzero(mask)
    n_of = level.valence[F[sel, corner[sel]]]
    for n in np.unique(n_of).tolist():
        yield n, sel[n_of == n]


def regular_nets(level, F):
    """(q, 12) vertex ids of the 12-point nets of regular faces F (q, 3), OFFSETS order."""
    A, B, C = F[:, 0], F[:, 1], F[:, 2]
    rings = (level.rotated_rings(A, B, 6), level.rotated_rings(B, A, 6), level.rotated_rings(C, A, 6))
    net = np.empty((F.shape[0], 12), dtype=np.int64)
    net[:, :3] = F
    for c, pos, k in _NET12:
        net[:, k] = rings[c][:, pos]
    return net


def face_nets(level, F, corner, n):
    """(q, n+6) vertex ids ``[p0, p_1..p_n, r_n, q_1, r_1, q_2, r_2]`` of faces with p0 at ``corner``."""
    q = np.arange(F.shape[0])
    p0, p1, p2 = F[q, corner], F[q, (corner + 1) % 3], F[q, (corner + 2) % 3]
    net = np.empty((F.shape[0], n + 6), dtype=np.int64)
    net[:, 0] = p0
    net[:, 1:n + 1] = level.rotated_rings(p0, p1, n)
    r1 = level.rotated_rings(p1, p0, 6)
    r2 = level.rotated_rings(p2, p0, 6)
    net[:, n + 1:n + 4] = r1[:, 2:5]
    net[:, n + 4:n + 6] = r2[:, 3:5]
    return net


class EigenPatch:
    """The ``evaluation/`` tables of one valence and scheme, ready for evaluation.

    Attributes
    ----------
    lam : (K,) float64
    chains : list of (i, j)
        Jordan chains ``A b_i = lam_i b_i + b_j``.
    coefficients : (K, n+6) float64
    T : (12, 15, K) float64
        Monomial coefficients of each mode on each of sector 0's 12 level-2 triangles.
    T_slots : (12, K, 15) float64
        ``T`` transposed, monomials in the evaluation order (``evaluation_kernels.SLOTS``).
    down : (12,) bool
    lut : (2, 5, 5) int64
        Triangle index of (kind, X, Y), -1 where none.
    nu : float
        The largest eigenvalue of the modes other than 0 (the constant) and 4, 5 (lambda, the
        tangent plane): the scale of the surface's distance from its tangent plane.
    """

    def __init__(self, tables, n, scheme):
        g = "evaluation/"
        try:
            lam = np.asarray(tables.get(n, scheme, g + "eigenvalues"))
        except TableError as exc:
            raise TableError(f"{exc}; this table file predates exact evaluation: regenerate it with "
                             "`bclss-tables generate --valence 3-64`") from None
        self.n, self.lam = n, lam
        jordan = np.asarray(tables.get(n, scheme, g + "jordan"))
        self.chains = [(int(i), int(jordan[i])) for i in np.flatnonzero(jordan >= 0)]
        self.coefficients = np.asarray(tables.get(n, scheme, g + "coefficients"))
        values = np.asarray(tables.get(n, scheme, g + "net_values"))
        net_index = np.asarray(tables.get(n, scheme, g + "net_index"))
        tris = np.asarray(tables.get(n, scheme, g + "triangles"))
        C = box_spline_coefficients(tables)
        self.T = np.einsum("km,tkj->tmj", C, values[net_index])  # (12, 15, K)
        # mode 0 is all ones: its limit function is exactly 1 (it enters the pieces' offsets)
        self.T[:, :, 0] = 0.0
        self.T[:, 0, 0] = 1.0
        self.T_slots = np.ascontiguousarray(self.T[:, PERM, :].transpose(0, 2, 1))  # (12, K, 15), slot order
        self.down = tris[:, 0] == 1
        self.lut = np.full((2, 5, 5), -1, dtype=np.int64)
        self.lut[tris[:, 0], tris[:, 1], tris[:, 2]] = np.arange(12)
        normal = np.ones(lam.size, dtype=bool)
        normal[list(_PLANE)] = False
        if any(i in _PLANE or j in _PLANE for i, j in self.chains):  # internal: the table layout
            raise TableError(f"valence {n} ({scheme}): a Jordan chain through the modes 0, 4, 5")
        self.lam1, self.nu = float(lam[4]), float(lam[normal].max())
        tangential = np.arange(lam.size) != 0
        # per-mode ratios whose m-th powers weigh the tangential and the normal coordinates
        self._ratios = np.stack([np.where(tangential, lam / self.lam1, 0.0), np.where(normal, lam / self.nu, 0.0)])
        self._powers = np.ones((1, 2, lam.size))
        self._factors = np.ones((5, 0))

    def powers(self, m):
        """Weights of the modes at ring levels m (P,): (P, 2, K) ``(lam / lam1)^m`` (tangential;
        0 for mode 0) and ``(lam / nu)^m`` (normal; 0 for modes 0, 4, 5), and for the chains
        (P, 2, len(chains)) ``m lam^(m-1) / lam1^m`` and ``m lam^(m-1) / nu^m``."""
        top = int(m.max()) if m.size else 0
        if top >= self._powers.shape[0]:
            rows = [self._powers]
            last = self._powers[-1]
            for _ in range(self._powers.shape[0], top + 1):
                last = last * self._ratios
                rows.append(last[None])
            self._powers = np.concatenate(rows)
        lp = self._powers[m]
        jp = None
        if self.chains:
            src = [i for i, _ in self.chains]
            prev = self._powers[np.maximum(m - 1, 0)][:, :, src]  # (P, 2, c)
            scale = np.array([self.lam1, self.nu])[None, :, None]
            jp = np.where(m[:, None, None] > 0, m[:, None, None] * prev / scale, 0.0)
        return lp, jp

    def factors(self, m):
        """(5, P) g0 = lam1^m, g1 = 2^(m+2) g0, g2 = 4^(m+2) g0, rho = (nu / lam1)^m and
        kappa = (nu / lam1^2)^m at ring levels m (P,) (evaluation_kernels); each a correctly
        rounded power of its rounded base (relative error about m 1e-16)."""
        top = int(m.max()) + 1 if m.size else 1
        if top > self._factors.shape[1]:
            lam, nu = self.lam1, self.nu
            bases = np.array([lam, 2.0 * lam, 4.0 * lam, nu / lam, nu / lam / lam])[:, None]
            with np.errstate(over="ignore", under="ignore"):  # inf where the true value overflows
                f = np.power(bases, np.arange(max(top, 64), dtype=np.float64)[None, :])
                f[1] *= 4.0
                f[2] *= 16.0
            self._factors = f
        return self._factors[:, m]


def box_spline_coefficients(tables):
    """(12, 15) quartic box-spline coefficients of the table file (``bclss/box_spline/``).

    Raises
    ------
    TableError
        The file lacks them: ``bclss-tables generate --no-charts`` writes the eigen part
        (``evaluation/`` included) but not the box spline, which belongs to the chart part.
    """
    try:
        return np.asarray(tables.dataset("bclss/box_spline/coefficients"))
    except TableError as exc:
        raise TableError(f"{exc}; exact evaluation needs the quartic box spline, which `bclss-tables generate` "
                         "writes with the shape charts (a file written with --no-charts lacks it): generate "
                         "the tables without --no-charts") from None


_PLANE = (0, 4, 5)  # the constant mode and the tangent plane's (lambda) pair


@lru_cache(maxsize=256)
def eigen_patch(tables, n, scheme):
    """Cached :class:`EigenPatch` of valence n (``tables`` compared by identity)."""
    return EigenPatch(tables, n, scheme)


def face_coefficients(patch, level, nets):
    """(K, 3, q) eigen-coefficients of the face nets (q, n+6), and p0 (q, 3)."""
    P = level.V[nets]  # (q, n+6, 3)
    p0 = P[:, 0, :].copy()
    P -= p0[:, None, :]
    return np.einsum("ki,qic->kcq", patch.coefficients, P), p0


def face_frames(coef, p0):
    """Local frames of eigen faces and their coefficients in them.

    Parameters
    ----------
    coef : (K, 3, q) float64
        Eigen-coefficients (world), from :func:`face_coefficients`.
    p0 : (q, 3) float64

    Returns
    -------
    Q : (q, 3, 3) float64
        Columns e1 = c4 / |c4|, e2 (c5 made orthogonal to e1), e3 = e1 x e2: the tangent plane
        and the normal at the extraordinary vertex; world_i = sum_j Q[i, j] local_j.
    local : (K, 3, q) float64
        ``Q^T c``, with mode 0 set to 0 (it is the offset) and the normal coordinate of modes
        4, 5 set to exactly 0 (they span the plane e1, e2; their computed e3 components are
        rounding, which the scale (lambda / nu)^m would amplify).
    offset : (q, 3) float64
        The limit point p0 + c0.
    planar : (q,) bool
        False where c4, c5 span no plane (a degenerate net): there Q = I and nothing is zeroed.
    """
    c4, c5 = coef[4].T, coef[5].T
    with np.errstate(invalid="ignore", divide="ignore"):
        e1 = c4 / np.linalg.norm(c4, axis=1, keepdims=True)
        w = c5 - np.einsum("qc,qc->q", c5, e1)[:, None] * e1
        e2 = w / np.linalg.norm(w, axis=1, keepdims=True)
    Q = np.stack([e1, e2, np.cross(e1, e2)], axis=2)
    planar = np.isfinite(Q).all(axis=(1, 2))
    Q[~planar] = np.eye(3)
    local = np.matmul(coef.transpose(2, 0, 1), Q)  # (q, K, 3): local_j = sum_i c_i Q[i, j]
    local[:, 0] = 0.0
    local[planar, 4:6, 2] = 0.0
    return Q, local.transpose(1, 2, 0), p0 + coef[0].T, planar


def spline_ring_pieces(a, b):
    """Power m of A, triangle and parameters of sector points (a, b), 0 < a + b <= 1.

    Returns
    -------
    m : (P,) int64
        2^-(m+1) < a + b <= 2^-m: the point lies on the level-(m+1) spline ring.
    up : (P,) bool
    i, j : (P,) int64
        Level-(m+2) lattice corner (X, Y) of the triangle (tables ``evaluation/triangles``).
    st : (2, P) float64
        Parameters on the triangle's box-spline patch (up: (x1, x2); down: (1 - x1, 1 - x2)).
    sign : (P,) float64
        d(st)/d(a, b) = 2^(m+2) sign I: sign -1 on down triangles (the factor 2^(m+2) is in
        the pieces' factors g1, g2).
    """
    f, e = np.frexp(a + b)
    m = (-e + (f == 0.5)).astype(np.int64)
    X, Y = np.ldexp(a, m + 2), np.ldexp(b, m + 2)
    i, j = np.floor(X), np.floor(Y)
    over = i + j >= 4
    i = np.where(over & (i > 0), i - 1, i)
    j = np.where(over & ~(i + j <= 3), j - 1, j)
    x1, x2 = X - i, Y - j
    # rounding of a + b can put X + Y a few ulps outside [2, 4]: the nearest triangle then
    # extrapolates by those ulps (i + j = 3 is always up, i + j = 1 always down)
    up = ((x1 + x2 <= 1) | (i + j >= 3)) & (i + j >= 2)
    st = np.stack([np.where(up, x1, 1 - x1), np.where(up, x2, 1 - x2)])
    return m, up, i.astype(np.int64), j.astype(np.int64), st, np.where(up, 1.0, -1.0)


def eigen_mono(patch, local, offset, Q, planar, fidx, m, up, i, j):
    """Eigen pieces (:data:`~bclss_runtime.evaluation_kernels.PIECE_COLUMNS`): one matrix product
    per triangle.

    Points of one face on the same triangle and ring level share their piece, so the pieces
    are formed once per distinct (face, triangle, m) and then gathered.

    Parameters
    ----------
    patch : EigenPatch
    local, offset, Q, planar : from :func:`face_frames` (q faces)
    fidx : (P,) int64
        Face (column of ``local``) of each point.
    m, up, i, j : from :func:`spline_ring_pieces`

    Returns
    -------
    pieces : (U, 64) float64
        The U distinct pieces: monomial coefficients of the local coordinates, tangential ones
        over lambda^m and the normal one over nu^m (in the evaluation order
        :data:`~bclss_runtime.evaluation_kernels.SLOTS`), the offset, Q and the factors.
    inv : (P,) int64
        Piece of each point.
    """
    t = patch.lut[np.where(up, 0, 1), i, j]
    if (t < 0).any():  # internal: the lookup covers 2 <= X + Y <= 4
        raise RuntimeError("exact evaluation: a point fell outside the spline ring")
    span = int(m.max()) + 1
    q = local.shape[2]
    key = (t * q + fidx) * span + m  # pieces sorted by triangle: one contiguous block each
    uk, inv = distinct_values(key, 12 * q * span)
    um = uk % span
    uf = (uk // span) % q
    bounds = np.searchsorted(uk // (span * q), np.arange(13))
    lp, jp = patch.powers(um)
    flat = ~planar[uf]
    if flat.any():  # no frame: the normal coordinate weighs like the tangential ones (nu = lambda)
        lp[flat, 1] = lp[flat, 0]
        if jp is not None:
            jp[flat, 1] = jp[flat, 0]
    cT = np.ascontiguousarray(local.transpose(2, 1, 0))  # (q, 3, K)
    pieces = np.zeros((uk.size, PIECE_COLUMNS))
    pieces[:, OFFSET] = offset[uf]
    pieces[:, FRAME] = Q[uf].reshape(-1, 9)
    fac = patch.factors(um)
    if flat.any():
        fac[3, flat] = 1.0
        fac[4, flat] = 1.0 / fac[0, flat]
    pieces[:, FACTORS] = fac.T
    rows = np.array([0, 0, 1])  # coordinate -> weight row (tangential, tangential, normal)
    for tri in range(12):
        a, b = int(bounds[tri]), int(bounds[tri + 1])
        if a == b:
            continue
        E = cT[uf[a:b]] * lp[a:b][:, rows, :]  # (p, 3, K)
        for c, (src, dst) in enumerate(patch.chains):
            E[:, :, dst] += cT[uf[a:b], :, src] * jp[a:b][:, rows, c]
        # one (3, K) x (K, 15) product per piece (stacked: the same BLAS call for every piece, so
        # a piece does not depend on the batch, unlike one large product; and none is large
        # enough for OpenBLAS to start threads, which on a shared machine cost more than they save)
        R = np.matmul(E, patch.T_slots[tri])  # (p, 3, 15)
        pieces[a:b, :45] = R.transpose(0, 2, 1).reshape(b - a, 45)
    return pieces, inv


def distinct_values(key, size):
    """Sorted distinct values of ``key`` (in 0..size-1) and each key's position among them:
    ``np.unique(key, return_inverse=True)``, by a table of the key space where that is small
    (no sort)."""
    if size > 4 * key.size + 4096:
        return np.unique(key, return_inverse=True)
    seen = np.zeros(size, dtype=bool)
    seen[key] = True
    uk = np.flatnonzero(seen)
    rank = np.empty(size, dtype=np.int64)
    rank[uk] = np.arange(uk.size)
    return uk, rank[key]


def ev_frame(corner, s, t):
    """Sector parameters (a, b) of the points (s, t) of faces whose p0 is at ``corner`` (all (P,)),
    and d(a, b)/d(s, t) as (4, P) entries (J00, J01, J10, J11).

    ``(a, b) = _EV_JACOBIAN[corner] (s, t) + _EV_SHIFT[corner]``, clipped to [0, 1], with the
    same roundings: the rows give s, t or 1 - (s + t)."""
    c1, c2 = corner == 1, corner == 2
    rest = 1.0 - (s + t)
    a = np.where(c2, rest, np.where(c1, t, s))
    b = np.where(c2, s, np.where(c1, rest, t))
    np.clip(a, 0.0, 1.0, out=a)
    np.clip(b, 0.0, 1.0, out=b)
    return a, b, np.take(_EV_JACOBIAN.reshape(3, 4).T, corner, axis=1)
