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


def _both(D0, D1, D2):
    """(first_nonpositive, last_nonnegative) sharing one root computation."""
    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    r1, r2 = _roots(D0, D1, D2)
    return _first(D0, r1, r2), _last(D0 + D1 + D2, r1, r2)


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
    lo_s, hi_s = _both(*polar_coefficients(Q, theta))
    return _shift_extreme(lo_s.min(axis=0), n, np.minimum), _shift_extreme(hi_s.max(axis=0), n, np.maximum)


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


def _refine(ev, tri, x1, x2, theta, lo0, hi0, lo_s, hi_s, k, rounds=2, m=7):
    """Tighten segment-0 boundaries around the samples that attain them.

    For every theta the minimum of r_lo (maximum of r_hi) over the samples is attained
    at one sample; around each such sample a local m x m grid of half-width 1/k (then
    1/(k (m-1)/2), ...) is evaluated and the boundaries updated. This removes most of
    the sampling error of the grid at small cost (the attaining samples are few).
    """
    lo_idx = np.unique(lo_s.argmin(axis=0))
    hi_idx = np.unique(hi_s.argmax(axis=0))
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
        D0, D1, D2 = polar_coefficients(Q, theta)
        lo_r, hi_r = _both(D0, D1, D2)
        lo0 = np.minimum(lo0, lo_r.min(axis=0))
        hi0 = np.maximum(hi0, hi_r.max(axis=0))
        i, t = np.unravel_index(lo_r.argmin(), lo_r.shape)
        if lo_r[i, t] < best_lo[0]:
            best_lo = (lo_r[i, t], (tr[i], a[i], b[i], theta[t]))
        i, t = np.unravel_index(hi_r.argmax(), hi_r.shape)
        if hi_r[i, t] > best_hi[0]:
            best_hi = (hi_r[i, t], (tr[i], a[i], b[i], theta[t]))
        best = np.union1d(np.unique(lo_r.argmin(axis=0)), np.unique(hi_r.argmax(axis=0)))
        extra_Q.append(Q[best])  # the points that attain a boundary somewhere
        centres = [(tr[i], a[i], b[i]) for i in best]
        width *= 2.0 / (m - 1)
    return lo0, hi0, best_lo, best_hi, np.concatenate(extra_Q)


def _interval_counts(lo, hi, n_r):
    """Per column, how many of the closed intervals [lo, hi] (S, T) cover each r cell centre.

    Returns (T, n_r) int counts, by a difference array (O(S T + T n_r)).
    """
    S, T = lo.shape
    lo_c, hi_c = np.clip(lo, -1, 2), np.clip(hi, -1, 2)  # infinities clipped, NaN (empty) kept
    valid = ~(np.isnan(lo_c) | np.isnan(hi_c))
    i0 = np.clip(np.where(valid, np.ceil(lo_c * n_r - 0.5), 0), 0, n_r).astype(np.int64)
    i1 = np.clip(np.where(valid, np.floor(hi_c * n_r - 0.5), -1), -1, n_r - 1).astype(np.int64)
    ok = valid & (i0 <= i1)
    col = np.broadcast_to(np.arange(T), (S, T))
    diff = np.zeros((T, n_r + 1), dtype=np.int64)
    np.add.at(diff, (col[ok], i0[ok]), 1)
    np.add.at(diff, (col[ok], i1[ok] + 1), -1)
    return np.cumsum(diff[:, :n_r], axis=1)


def _sign_set_counts(D0, D1, D2, n_r, positive_leading):
    """Counts of samples with D <= 0 (positive_leading=True) or -D <= 0, per (theta, r cell)."""
    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    if not positive_leading:
        D0, D1, D2 = -D0, -D1, -D2
    r1, r2 = _roots(D0, D1, D2)
    real = np.isfinite(r1) | np.isfinite(r2)
    a = np.where(real, np.fmin(r1, r2), np.nan)
    b = np.where(real, np.fmax(r1, r2), np.nan)
    up = D2 >= 0  # D <= 0 between the roots
    inf = np.inf
    # up: [a, b] (empty without real roots); down: (-inf, a] U [b, inf) (everything without)
    c = _interval_counts(np.where(up, a, -inf), np.where(up, b, np.where(real, a, inf)), n_r)
    c += _interval_counts(np.where(up, np.nan, np.where(real, b, np.nan)), np.where(up, np.nan, inf), n_r)
    return c


def _chart(n, chart_r, D0, D1, D2):
    """Ring chart (n_r x T) from segment-0 coefficients at the chart angles.

    A cell is elliptic when no sample of any segment has D <= 0 there, hyperbolic when
    none has D >= 0; segment j at theta is segment 0 at theta - 4 pi j/n. The sign sets
    of each quadratic are intervals, counted on the r grid exactly.
    """
    n_r = chart_r.size
    nonpos = _sign_set_counts(D0, D1, D2, n_r, True)   # (T, n_r)
    nonneg = _sign_set_counts(D0, D1, D2, n_r, False)
    ring_pos = _shift_extreme((nonpos == 0).T, n, np.logical_and)
    ring_neg = _shift_extreme((nonneg == 0).T, n, np.logical_and)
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
                  refine=True):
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

    Returns
    -------
    ValenceChart
    """
    ev = ring_evaluator(n, scheme, 0)  # the same cache entry as ring_samples' sector 0
    tri, x1, x2, d = ring_samples(n, scheme, k)
    Q, J = curvature_form(d)
    theta = theta_grid(n, n_theta)
    D0, D1, D2 = polar_coefficients(Q, theta)
    lo_s, hi_s = _both(D0, D1, D2)  # (S, T)
    lo0, hi0, best_lo, best_hi = lo_s.min(axis=0), hi_s.max(axis=0), (np.inf, None), (-np.inf, None)
    Q_all = Q
    if refine:
        lo0, hi0, best_lo, best_hi, Q_ref = _refine(ev, tri, x1, x2, theta, lo0, hi0, lo_s, hi_s, k)
        Q_all = np.concatenate([Q, Q_ref])  # the chart uses the refined points too
    r_lo = _shift_extreme(lo0, n, np.minimum)
    r_hi = _shift_extreme(hi0, n, np.maximum)
    simple = (D0 > 0) & (D0 + D1 + D2 < 0)  # exactly one sign change in (0, 1)
    simple_theta = _shift_extreme(simple.all(axis=0), n, np.logical_and)

    chart_theta = theta[::2]
    chart_r = (np.arange(n_r) + 0.5) / n_r
    chart = _chart(n, chart_r, *polar_coefficients(Q_all, chart_theta)) if chart else None

    flags = {
        "characteristic_map_regular": int(np.all(J > 0) or np.all(J < 0)),
        "psi3_elliptic": int(np.all(D0 > 0)),
        "psi45_hyperbolic": int(np.all(D0 + D1 + D2 < 0)),
        "rows_monotone": int(simple_theta.all()),
        "elliptic_everywhere": int(np.all(r_lo > 0)),
        "hyperbolic_everywhere": int(np.all(r_hi < 1)),
    }

    def extreme(vals, kind, refined):
        sign = 1.0 if kind == "lo" else -1.0
        flat = sign * vals  # (S, T): minimise
        per_sample = flat.min(axis=1)
        s0 = int(per_sample.argmin())
        t0 = int(flat[s0].argmin())
        grid_val = sign * flat[s0, t0]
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
                idx = np.flatnonzero(tri == t)
                s = idx[per_sample[idx].argmin()]
                starts.append((tri[s], x1[s], x2[s], theta[int(flat[s].argmin())]))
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

    r_min, r_min_at, g_min = extreme(lo_s, "lo", best_lo)
    r_max, r_max_at, g_max = extreme(hi_s, "hi", best_hi)
    return ValenceChart(n, scheme, theta, r_lo, r_hi, chart, chart_r, chart_theta, r_min, r_max,
                        r_min_at, r_max_at, flags, g_min, g_max, Q)
