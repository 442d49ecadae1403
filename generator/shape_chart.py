"""Central-surface curvature, shape charts and the bounds r_min / r_max.

SPEC section 5. For c = (c3, c4, c5) the central surface is
x_c = (psi1, psi2, c3 psi3 + c4 psi4 + c5 psi5); sign K = sign D with
D = (x_ss.N)(x_tt.N) - (x_st.N)^2, N = x_s x x_t, a quadratic form c^T Q c whose 3x3
matrix Q is computed at every sample of the ring. In polar form
c = (1 - r, r cos theta, r sin theta) and D(r) = D0 + D1 r + D2 r^2 per sample and angle.

Segment j of the ring equals segment 0 with Psi turned by 2 pi j/n and (psi4, psi5) by
4 pi j/n, so one segment with theta over the full circle gives r_min and r_max, and the
ring's chart boundaries are r_lo(theta) = min_j r_lo0(theta - 4 pi j/n),
r_hi(theta) = max_j r_hi0(theta - 4 pi j/n). Nothing assumes that rows run
elliptic -> hybrid -> hyperbolic: the sign pattern is tested and reported.
"""

from dataclasses import dataclass, field
from math import gcd

import numpy as np
from scipy.optimize import minimize

from .boundary_search import BlockBounds, column_extremes
from .eigenfunctions import ring_evaluator, sample_points

__all__ = [
    "HYPERBOLIC",
    "HYBRID",
    "ELLIPTIC",
    "curvature_form",
    "polar_coefficients",
    "first_nonpositive",
    "last_nonnegative",
    "theta_grid",
    "ring_samples",
    "ring_boundaries",
    "brute_force_chart",
    "ValenceChart",
    "valence_chart",
]

HYPERBOLIC, HYBRID, ELLIPTIC = 0, 1, 2
"""Chart codes (uint8): the paper's chi = 0, 1/2, 1."""


def curvature_form(d):
    """Q with D = c^T Q c at each point.

    Parameters
    ----------
    d : (6, k, m) float array, m >= 6
        [value, d/ds, d/dt, d2/ds2, d2/dsdt, d2/dt2] of psi_0..psi_{m-1}.

    Returns
    -------
    Q : (k, 3, 3) float64
        Symmetric; rows/columns for c3, c4, c5.
    J : (k,) float64
        Jacobian psi1_s psi2_t - psi2_s psi1_t of the characteristic map.

    Notes
    -----
    e_a = x_a . N = det[x_a; x_s; x_t] for a in {ss, st, tt} is linear in c:
    e_a = sum_i c_i (psi_i,a J + psi_i,s (a2 c1 - a1 c2) + psi_i,t (a1 b2 - a2 b1)) with
    a = Psi_a, b = Psi_s, c = Psi_t. Then Q = sym(alpha gamma^T) - beta beta^T.
    """
    b1, b2 = d[1, :, 1], d[1, :, 2]
    c1, c2 = d[2, :, 1], d[2, :, 2]
    J = b1 * c2 - b2 * c1
    rows = []
    for r in (3, 4, 5):  # ss, st, tt
        a1, a2 = d[r, :, 1], d[r, :, 2]
        z = d[:, :, 3:6]
        rows.append(z[r] * J[:, None] + z[1] * (a2 * c1 - a1 * c2)[:, None] + z[2] * (a1 * b2 - a2 * b1)[:, None])
    alpha, beta, gamma = rows  # (k, 3) each
    Q = 0.5 * (alpha[:, :, None] * gamma[:, None, :] + gamma[:, :, None] * alpha[:, None, :])
    Q -= beta[:, :, None] * beta[:, None, :]
    return Q, J


def polar_coefficients(Q, theta):
    """D0 (k, 1), D1 (k, T), D2 (k, T) of D(r) = D0 + D1 r + D2 r^2 for c = (1-r, r cos, r sin)."""
    ct, st = np.cos(theta), np.sin(theta)
    q00, q01, q02 = Q[:, 0, 0], Q[:, 0, 1], Q[:, 0, 2]
    q11, q12, q22 = Q[:, 1, 1], Q[:, 1, 2], Q[:, 2, 2]
    D0 = q00[:, None]
    D1 = np.stack([-2 * q00, 2 * q01, 2 * q02], axis=1) @ np.stack([np.ones_like(ct), ct, st])
    D2 = np.stack([q00, -2 * q01, -2 * q02, q11, 2 * q12, q22], axis=1) @ np.stack(
        [np.ones_like(ct), ct, st, ct * ct, ct * st, st * st])
    return D0, D1, D2


def _roots(D0, D1, D2):
    """Both real roots (NaN where complex), stable: q = -(D1 + sgn(D1) sqrt(disc))/2."""
    with np.errstate(invalid="ignore", divide="ignore"):
        q = D1 * D1
        q -= 4 * D0 * D2
        np.sqrt(q, out=q)  # NaN where the discriminant is negative
        np.copysign(q, D1, out=q)
        q += D1
        q *= -0.5
        r1 = q / D2
        r2 = np.divide(D0, q)
    return r1, r2


def first_nonpositive(D0, D1, D2):
    """inf of r in [0, 1] with D(r) <= 0; 1 where D > 0 on all of [0, 1]."""
    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    return _first(D0, *_roots(D0, D1, D2))


def last_nonnegative(D0, D1, D2):
    """sup of r in [0, 1] with D(r) >= 0; 0 where D < 0 on all of [0, 1]."""
    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    return _last(D0 + D1 + D2, *_roots(D0, D1, D2))


def theta_grid(n, approx=1440):
    """Uniform grid on [0, 2 pi) whose size is a multiple of 2 n' (n' = n / gcd(n, 2)).

    Shifts by 4 pi j/n are then whole grid steps, so the ring's boundaries are exact
    minima / maxima of sampled segment-0 values (no interpolation).
    """
    step = 2 * (n // gcd(n, 2))
    T = step * max(1, round(approx / step))
    return 2 * np.pi * np.arange(T) / T


def ring_samples(n, scheme, k, sector=0):
    """Sample points of the 12 triangles of one sector and all mode derivatives there.

    Returns
    -------
    tri : (S,) int64; x1, x2 : (S,) float64; d : (6, S, m) float64
    """
    ev = ring_evaluator(n, scheme, sector)
    uv = sample_points(k)
    tri, x1, x2 = [], [], []
    for t, (kind, X, Y) in enumerate(ev.tris):
        a, b = (uv[:, 0], uv[:, 1]) if kind == "up" else (1 - uv[:, 0], 1 - uv[:, 1])
        tri.append(np.full(len(uv), t))
        x1.append(a)
        x2.append(b)
    tri, x1, x2 = np.concatenate(tri), np.concatenate(x1), np.concatenate(x2)
    return tri, x1, x2, ev.evaluate(tri, x1, x2)


@dataclass
class ValenceChart:
    """Chart data of one valence and scheme (see tables/SCHEMA.md for the stored form)."""

    n: int
    scheme: str
    theta: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    chart: np.ndarray
    chart_r: np.ndarray
    chart_theta: np.ndarray
    r_min: float
    r_max: float
    r_min_at: np.ndarray  # (tri, x1, x2, theta, s, t)
    r_max_at: np.ndarray
    flags: dict = field(default_factory=dict)
    grid_r_min: float = np.nan
    grid_r_max: float = np.nan
    Q: np.ndarray = None


def _first(D0, r1, r2):
    cand = np.ones(D0.shape)
    for r in (r1, r2):
        np.copyto(cand, r, where=(r > 0) & (r < cand))
    cand[D0 <= 0] = 0.0
    return cand


def _last(D1sum, r1, r2):
    cand = np.zeros(D1sum.shape)
    for r in (r1, r2):
        np.copyto(cand, r, where=(r >= 0) & (r < 1) & (r > cand))
    cand[D1sum >= 0] = 1.0
    return cand


def ring_boundaries(n, Q, theta):
    """r_lo(theta), r_hi(theta) of the ring from segment-0 forms Q (S, 3, 3).

    ``theta`` must be a uniform grid of size T (a multiple of 2n') possibly offset,
    so that shifts by 4 pi j/n are whole steps.
    """
    lo, _, hi, _ = column_extremes(Q, theta)
    return _shift_extreme(lo, n, np.minimum), _shift_extreme(hi, n, np.maximum)


def brute_force_chart(n, scheme, k, chart_r, theta):
    """Reference chart by direct evaluation of every segment at every cell (slow).

    Evaluates D at the k-grid samples of all n sectors (no rotation shortcut, no
    interval counting) at each (r, theta) cell centre: the way the paper sampled its
    charts. Used to check :func:`valence_chart` and as the benchmark's baseline.

    Returns
    -------
    chart : (r.size, theta.size) uint8
    """
    pos = np.ones((chart_r.size, theta.size), bool)
    neg = np.ones_like(pos)
    R = chart_r[None, :, None]
    for sector in range(n):
        Q, _ = curvature_form(ring_samples(n, scheme, k, sector)[3])
        D0, D1, D2 = polar_coefficients(Q, theta)  # (S, 1), (S, T)
        D = D0[:, None, :] + D1[:, None, :] * R + D2[:, None, :] * R * R  # (S, R, T)
        pos &= (D > 0).all(axis=0)
        neg &= (D < 0).all(axis=0)
    return np.where(pos, ELLIPTIC, np.where(neg, HYPERBOLIC, HYBRID)).astype(np.uint8)


def _refine(ev, theta, lo0, hi0, lo_idx, hi_idx, tri, x1, x2, k, rounds=2, m=7):
    """Tighten segment-0 boundaries around the samples that attain them.

    For every theta the minimum of r_lo (maximum of r_hi) over the samples is attained
    at one sample (``lo_idx`` / ``hi_idx``, per theta); around each such sample a local
    m x m grid of half-width 1/k (then 1/(k (m-1)/2), ...) is evaluated and the
    boundaries updated. This removes most of the sampling error of the grid at small
    cost (the attaining samples are few). The per-theta extremes over the local grids
    come from :func:`generator.boundary_search.column_extremes` (the values and
    attaining points of the full (points, theta) arrays, without forming them).
    """
    centres = [(tri[i], x1[i], x2[i]) for i in np.union1d(lo_idx, hi_idx)]
    width = 1.0 / k
    best_lo, best_hi = (np.inf, None), (-np.inf, None)
    extra_Q = []
    for _ in range(rounds):
        g = np.linspace(-width, width, m)
        da, db = [a.ravel() for a in np.meshgrid(g, g)]
        T_, A_, B_ = [], [], []
        for t, a, b in centres:
            pa, pb = a + da, b + db
            inside = (pa >= 0) & (pb >= 0) & (pa + pb <= 1) if ev.tris[t][0] == "up" else \
                     (pa <= 1) & (pb <= 1) & (pa + pb >= 1)
            T_.append(np.full(inside.sum(), t))
            A_.append(pa[inside])
            B_.append(pb[inside])
        tr, a, b = np.concatenate(T_), np.concatenate(A_), np.concatenate(B_)
        Q, _ = curvature_form(ev.evaluate(tr, a, b))
        lo_min, lo_arg, hi_max, hi_arg = column_extremes(Q, theta)
        lo0 = np.minimum(lo0, lo_min)
        hi0 = np.maximum(hi0, hi_max)
        i, t = _first_extreme(lo_min, lo_arg, np.min)
        if lo_min[t] < best_lo[0]:
            best_lo = (lo_min[t], (tr[i], a[i], b[i], theta[t]))
        i, t = _first_extreme(hi_max, hi_arg, np.max)
        if hi_max[t] > best_hi[0]:
            best_hi = (hi_max[t], (tr[i], a[i], b[i], theta[t]))
        best = np.union1d(np.unique(lo_arg), np.unique(hi_arg))
        extra_Q.append(Q[best])  # the points that attain a boundary somewhere
        centres = [(tr[i], a[i], b[i]) for i in best]
        width *= 2.0 / (m - 1)
    return lo0, hi0, best_lo, best_hi, np.concatenate(extra_Q)


def _first_extreme(vals, arg, reduce):
    """(sample, theta index) of the extreme of a (samples, theta) array in row-major order.

    ``vals`` / ``arg`` are its per-theta extremes and attaining samples; the result is
    what ``np.unravel_index(full.argmin(), full.shape)`` (or argmax) gives.
    """
    cols = np.flatnonzero(vals == reduce(vals))
    t = int(cols[np.argmin(arg[cols])])  # smallest sample first, then smallest theta
    return int(arg[t]), t


def _cell_range(x, n_r, first):
    """Cell indices of an interval end: first cell with centre >= x (``first``) or last <= x.

    ``x`` is clipped to [-1, 2] (infinities included); NaN gives NaN (an empty interval).
    """
    xc = np.clip(x, -1, 2)
    xc *= n_r
    xc -= 0.5
    if first:
        return np.clip(np.ceil(xc, out=xc), 0, n_r, out=xc)
    return np.clip(np.floor(xc, out=xc), -1, n_r - 1, out=xc)


def _sign_set_cover(D0, D1, D2, n_r, chunk=256):
    """Which (theta, r cell) have a sample with D <= 0, and which one with D >= 0.

    The sign sets of each quadratic are intervals bounded by its roots r1, r2 (shared by
    D and -D): with a = min, b = max of the real roots, {D <= 0} is [a, b] where D2 >= 0
    (empty without real roots) and (-inf, a] U [b, inf) where D2 < 0 (everything without
    real roots); {D >= 0} likewise with D2 <= 0 / D2 > 0. A cell is covered when its
    centre lies in one of them. Unions of the half-lines are running extremes, the
    bounded intervals go through a difference array.

    Returns
    -------
    nonpos, nonneg : (T, n_r) bool
    """
    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    S, T = D1.shape
    width = n_r + 1
    col = np.arange(T)
    out = []
    for sign in (1, -1):
        every = np.zeros(T, bool)  # a sample with D <= 0 (or >= 0) for every r
        below = np.full(T, -1.0)  # cells 0..below covered by half-lines (-inf, a]
        above = np.full(T, float(n_r))  # cells above..n_r-1 covered by [b, inf)
        diff = np.zeros(T * width, np.int64)
        out.append((every, below, above, diff))
    for i in range(0, S, chunk):
        d0, d1, d2 = D0[i:i + chunk], D1[i:i + chunk], D2[i:i + chunk]
        r1, r2 = _roots(d0, d1, d2)
        real = np.isfinite(r1) | np.isfinite(r2)
        a = np.where(real, np.fmin(r1, r2), np.nan)
        b = np.where(real, np.fmax(r1, r2), np.nan)
        lo_first, lo_last = _cell_range(a, n_r, True), _cell_range(a, n_r, False)
        hi_first, hi_last = _cell_range(b, n_r, True), _cell_range(b, n_r, False)
        cols = np.broadcast_to(col, d1.shape)
        for (every, below, above, diff), up in zip(out, (d2 >= 0, d2 <= 0)):
            down = ~up
            every |= (down & ~real).any(axis=0)
            half = down & real
            np.maximum(below, np.where(half, lo_last, -1.0).max(axis=0), out=below)
            np.minimum(above, np.where(half, hi_first, n_r).min(axis=0), out=above)
            bump = up & real & (lo_first <= hi_last)
            c = cols[bump] * width
            diff += np.bincount(c + lo_first[bump].astype(np.int64), minlength=T * width)
            diff -= np.bincount(c + hi_last[bump].astype(np.int64) + 1, minlength=T * width)
    cells = np.arange(n_r)
    result = []
    for every, below, above, diff in out:
        inside = np.cumsum(diff.reshape(T, width)[:, :n_r], axis=1) > 0
        inside |= every[:, None] | (cells[None, :] <= below[:, None]) | (cells[None, :] >= above[:, None])
        result.append(inside)
    return result


def _chart(n, chart_r, D0, D1, D2):
    """Ring chart (n_r x T) from segment-0 coefficients at the chart angles.

    A cell is elliptic when no sample of any segment has D <= 0 there, hyperbolic when
    none has D >= 0; segment j at theta is segment 0 at theta - 4 pi j/n. The sign sets
    of each quadratic are intervals, located on the r grid exactly.
    """
    nonpos, nonneg = _sign_set_cover(D0, D1, D2, chart_r.size)  # (T, n_r)
    ring_pos = _shift_extreme(~nonpos.T, n, np.logical_and)
    ring_neg = _shift_extreme(~nonneg.T, n, np.logical_and)
    return np.where(ring_pos, ELLIPTIC, np.where(ring_neg, HYPERBOLIC, HYBRID)).astype(np.uint8)


def _shift_extreme(seg, n, reduce):
    T = seg.shape[-1]
    out = seg.copy()
    for j in range(1, n):
        s = (2 * j * T) // n  # exact: T is a multiple of 2n'
        out = reduce(out, np.roll(seg, s, axis=-1))
    return out


def _root_at(ev, z, kind):
    t, a, b, th = z
    Q, _ = curvature_form(ev.evaluate([int(t)], [a], [b]))
    r = first_nonpositive(*polar_coefficients(Q, np.array([th]))) if kind == "lo" else \
        last_nonnegative(*polar_coefficients(Q, np.array([th])))
    return float(r[0, 0])


def _polish(ev, tri, x1, x2, theta, sign, kind):
    """Local optimisation of the root over (position in the triangle, theta)."""
    down = ev.tris[tri][0] == "down"

    def root(z):
        return sign * _root_at(ev, (tri, *z), kind)

    if down:  # x1, x2 <= 1, x1 + x2 >= 1
        cons = [{"type": "ineq", "fun": lambda z: 1 - z[0]}, {"type": "ineq", "fun": lambda z: 1 - z[1]},
                {"type": "ineq", "fun": lambda z: z[0] + z[1] - 1}]
    else:
        cons = [{"type": "ineq", "fun": lambda z: z[0]}, {"type": "ineq", "fun": lambda z: z[1]},
                {"type": "ineq", "fun": lambda z: 1 - z[0] - z[1]}]
    z0 = np.array([x1, x2, theta])
    f0 = root(z0)
    res = minimize(root, z0, method="SLSQP", constraints=cons,
                   options={"ftol": 1e-15, "maxiter": 200, "eps": 1e-8})
    z = res.x if res.fun <= f0 else z0
    return sign * min(res.fun, f0), z


def valence_chart(n, scheme="bclss", k=16, n_theta=1440, n_r=256, polish=True, candidates=6, chart=True,
                  refine=True, theta_offset=0.0):
    """Shape chart, boundaries and bounds of one valence.

    Parameters
    ----------
    n : int
        Valence, 5 or >= 7 (n = 3, 4 have no index-2 pair; n = 6 is regular).
    scheme : {"bclss", "loop"}
    k : int
        Samples per triangle edge (the grid (i/k, j/k) of each of the 12 triangles).
    n_theta : int
        Approximate size of the theta grid (rounded to a multiple of 2n').
    n_r : int
        Number of r cells of the stored chart.
    chart : bool
        Compute the (n_r x theta) chart (False: bounds and boundaries only).
    refine : bool
        Tighten the sampled boundaries around their attaining samples (:func:`_refine`).
    polish : bool
        Polish r_min / r_max with a local optimiser over (position, theta).
    theta_offset : float
        Shift of the whole theta grid (the grid keeps its spacing, so the ring's shifts by
        4 pi j / n stay whole steps); the generator uses half a step to measure the error
        of interpolating the boundaries between grid angles.

    Returns
    -------
    ValenceChart
    """
    ev = ring_evaluator(n, scheme, 0)  # the same cache entry as ring_samples' sector 0
    tri, x1, x2, d = ring_samples(n, scheme, k)
    Q, J = curvature_form(d)
    theta = theta_grid(n, n_theta) + theta_offset
    bounds = BlockBounds(Q, theta)  # the grid's extremes without the (samples, theta) arrays
    lo0, lo_arg, hi0, hi_arg = bounds.columns()
    best_lo, best_hi = (np.inf, None), (-np.inf, None)
    Q_all = Q
    if refine:
        lo0, hi0, best_lo, best_hi, Q_ref = _refine(ev, theta, lo0, hi0, lo_arg, hi_arg, tri, x1, x2, k)
        Q_all = np.concatenate([Q, Q_ref])  # the chart uses the refined points too
    r_lo = _shift_extreme(lo0, n, np.minimum)
    r_hi = _shift_extreme(hi0, n, np.maximum)
    psi3_elliptic = bool(np.all(Q[:, 0, 0] > 0))  # D0 > 0 at every sample
    psi45_hyperbolic = bounds.all_negative_at_one()  # D0 + D1 + D2 < 0 at every sample and theta

    chart_theta = theta[::2]
    chart_r = (np.arange(n_r) + 0.5) / n_r
    chart = _chart(n, chart_r, *polar_coefficients(Q_all, chart_theta)) if chart else None

    flags = {
        "characteristic_map_regular": int(np.all(J > 0) or np.all(J < 0)),
        "psi3_elliptic": int(psi3_elliptic),
        "psi45_hyperbolic": int(psi45_hyperbolic),
        # one sign change in (0, 1) at every sample and theta (D0 > 0 and D(1) < 0), all segments
        "rows_monotone": int(psi3_elliptic and psi45_hyperbolic),
        "elliptic_everywhere": int(np.all(r_lo > 0)),
        "hyperbolic_everywhere": int(np.all(r_hi < 1)),
    }

    def extreme(kind, refined):
        sign = 1.0 if kind == "lo" else -1.0
        # per triangle: the extreme over its samples and theta, the first sample attaining it
        # and that sample's first theta (what min / argmin over the full arrays give)
        val_t, s_t, th_t = bounds.groups(tri, kind)
        g = sign * val_t
        s0 = int(s_t[g == g.min()].min())  # the first sample attaining the grid extreme
        t0 = int(th_t[tri[s0]])
        grid_val = float(val_t[tri[s0]])
        best_val, best_at = grid_val, (tri[s0], x1[s0], x2[s0], theta[t0])
        trivial = (kind == "lo" and grid_val <= 0) or (kind == "hi" and grid_val >= 1)
        if trivial:
            return _located(best_val, best_at, grid_val)
        if refined[1] is not None and sign * refined[0] < sign * best_val:
            best_val, best_at = float(refined[0]), refined[1]
        if polish:
            starts = [best_at]
            # the best sample of each other triangle, best first: distinct local optima
            for t in np.unique(tri):
                s_ = s_t[t]
                starts.append((tri[s_], x1[s_], x2[s_], theta[th_t[t]]))
            starts = [starts[0]] + sorted(starts[1:], key=lambda z: sign * _root_at(ev, z, kind))[: candidates - 1]
            for t_, a_, b_, th_ in starts:
                val, z = _polish(ev, int(t_), a_, b_, th_, sign, kind)
                if sign * val < sign * best_val:
                    best_val, best_at = val, (t_, z[0], z[1], z[2])
        return _located(best_val, best_at, grid_val)

    def _located(val, at, grid_val):
        t_, a_, b_, th_ = at
        kind_, X, Y = ev.tris[int(t_)]
        return float(val), np.array([t_, a_, b_, th_ % (2 * np.pi), X + a_, Y + b_], dtype=np.float64), float(grid_val)

    r_min, r_min_at, g_min = extreme("lo", best_lo)
    r_max, r_max_at, g_max = extreme("hi", best_hi)
    return ValenceChart(n, scheme, theta, r_lo, r_hi, chart, chart_r, chart_theta, r_min, r_max,
                        r_min_at, r_max_at, flags, g_min, g_max, Q)
