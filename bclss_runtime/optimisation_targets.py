"""Targets of the local optimisation: where a hybrid vertex's normal components should go.

For a hybrid vertex with oriented normal components ``h = (h3, h4, h5)`` a target ``h'``
in the non-hybrid region is chosen (docs/corrections.md):

* :func:`min_norm_targets` (default, beyond the paper): the ``h'`` of least
  ``|P (h' - h)|``, ``P = W_n^+[:, 3:6]``, over the region bounded by
  ``r_lo(theta) - margin`` (elliptic) and ``r_hi(theta) + margin`` (hyperbolic);
* :func:`paper_targets`: the paper's ``h' = (alpha_T h3, h4, h5)`` with its scaling
  improvement (paper 4.2, as corrected in docs/corrections.md).

:func:`normal_metric` gives ``G = P^T P = diag(g3, g4, g4)``.
"""

import numpy as np

from .classification import ELLIPTIC, HYPERBOLIC
from .parameters import DEFAULT_MARGIN
from .symmetric_correction import total_scale_factor

__all__ = ["normal_metric", "min_norm_targets", "paper_targets"]

_COARSE = 360


def normal_metric(W_pinv):
    """``(g3, g4)`` of ``G = P^T P``, ``P = W_pinv[:, 3:6]`` (G = diag(g3, g4, g4)).

    Parameters
    ----------
    W_pinv : (n+1, 6) float64 array

    Returns
    -------
    g3, g4 : float
    """
    P = np.asarray(W_pinv)[:, 3:6]
    G = P.T @ P
    return float(G[0, 0]), float(0.5 * (G[1, 1] + G[2, 2]))


def _wedge_best(u3, ru, th, cand, bounds, sq, margin, which):
    """Best target over candidate half-planes; returns (dist2, x3, xr, theta', sign, code).

    ``cand`` is (M,) (one grid shared by all k vertices: the wedges are computed once)
    or (k, M). In the half-plane of theta' the vertex is the point
    ``y = sign (u3, ru cos(theta - theta'))`` at squared distance
    ``ru^2 sin^2(theta - theta')`` from it; the distance from y to a wedge between the
    rays ``e_a, e_b`` (polar angles in [0, pi/2]) is 0 inside, else
    ``|y|^2 - max(y.e_a, y.e_b, 0)^2``. Since ``|y|^2 + ru^2 sin^2 = |u|^2`` the total
    is ``|u|^2 - t^2`` outside. Only the minimiser's projection is formed.
    """
    k = u3.size
    shared = cand.ndim == 1
    flat_c = cand.ravel()
    r_e = (bounds.r_lo_at(flat_c) - margin).reshape(cand.shape)
    r_h = (bounds.r_hi_at(flat_c) + margin).reshape(cand.shape)
    cb = cand[None, :] if shared else cand
    delta = th[:, None] - cb
    c = np.cos(delta)
    const = (ru[:, None] * np.sin(delta)) ** 2
    U2 = (u3 * u3 + ru * ru)[:, None]
    rows = np.arange(k)
    best = np.full(k, np.inf)
    bj = np.zeros(k, dtype=np.int64)
    bsign = np.ones(k)
    bcode = np.full(k, -1, dtype=np.int8)
    bwedge = np.zeros(k, dtype=np.int64)
    wedges = []
    with np.errstate(invalid="ignore", divide="ignore"):
        if which in ("nearest", "elliptic"):
            phi = np.arctan(sq * r_e / (1.0 - r_e))
            wedges.append((ELLIPTIC, np.zeros_like(phi), phi, r_e > 0))
        if which in ("nearest", "hyperbolic"):
            phi = np.arctan(sq * r_h / (1.0 - r_h))
            wedges.append((HYPERBOLIC, phi, np.full_like(phi, 0.5 * np.pi), r_h < 1))
    wedges = [(code, pa, pb, valid, np.cos(pa), np.sin(pa), np.cos(pb), np.sin(pb))
              for code, pa, pb, valid in wedges]
    if shared:
        wedges = [(w[0],) + tuple(a[None, :] for a in w[1:]) for w in wedges]
    for sign in (1.0, -1.0):
        y3 = sign * u3[:, None]
        yr = sign * ru[:, None] * c
        for w_i, (code, pa, pb, valid, ea3, ear, eb3, ebr) in enumerate(wedges):
            inside = (ea3 * yr - ear * y3 >= 0) & (y3 * ebr - yr * eb3 >= 0)
            t = np.maximum(np.maximum(y3 * ea3 + yr * ear, y3 * eb3 + yr * ebr), 0.0)
            dist = np.where(inside, const, U2 - t * t)
            ok = valid & np.where(inside, U2 - const > 1e-300, t > 1e-300)
            dist = np.where(ok, dist, np.inf)
            j = np.argmin(dist, axis=1)
            dj = dist[rows, j]
            better = dj < best
            best = np.where(better, dj, best)
            bj = np.where(better, j, bj)
            bsign = np.where(better, sign, bsign)
            bcode = np.where(better, code, bcode)
            bwedge = np.where(better, w_i, bwedge)
    # the projection at the minimiser
    def pick(a):
        return a[0, bj] if shared else a[rows, bj]

    bth = cand[bj] if shared else cand[rows, bj]
    cj = c[rows, bj]
    y3 = bsign * u3
    yr = bsign * ru * cj
    x3 = np.zeros(k)
    xr = np.zeros(k)
    for w_i, (code, pa, pb, valid, ea3, ear, eb3, ebr) in enumerate(wedges):
        m = bwedge == w_i
        if not m.any():
            continue
        a3, ar, b3, br = (pick(a)[m] for a in (ea3, ear, eb3, ebr))
        Y3, YR = y3[m], yr[m]
        inside = (a3 * YR - ar * Y3 >= 0) & (Y3 * br - YR * b3 >= 0)
        ta = np.maximum(0.0, Y3 * a3 + YR * ar)
        tb = np.maximum(0.0, Y3 * b3 + YR * br)
        use_a = ta >= tb
        x3[m] = np.where(inside, Y3, np.where(use_a, ta * a3, tb * b3))
        xr[m] = np.where(inside, YR, np.where(use_a, ta * ar, tb * br))
    none = ~np.isfinite(best)
    bth = np.where(none, th, bth)
    return best, x3, xr, bth, bsign, bcode


def min_norm_targets(h, theta, bounds, g3, g4, margin=DEFAULT_MARGIN, which="nearest"):
    """Targets ``h'`` of least ``|P (h' - h)|`` in the non-hybrid region (module docstring).

    Parameters
    ----------
    h : (k,3) float64 array
        Oriented normal components (h3 >= 0).
    theta : (k,) float64 array
    bounds : ChartBounds
    g3, g4 : float
        :func:`normal_metric`.
    margin : float
        Safety margin in r.
    which : {"nearest", "elliptic", "hyperbolic"}
        Region searched.

    Returns
    -------
    h_target : (k,3) float64 array
        NaN where no target exists.
    code : (k,) int8 array
        ELLIPTIC, HYPERBOLIC, or -1 (none).

    Notes
    -----
    docs/corrections.md (default target).
    """
    h = np.asarray(h, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    s3, s4 = np.sqrt(g3), np.sqrt(g4)
    u3 = s3 * h[:, 0]
    ru = s4 * np.hypot(h[:, 1], h[:, 2])
    sq = np.sqrt(g4 / g3)
    # search in the chart's fundamental domain: theta_r = s theta + k period. The chart is
    # even and periodic, so the problem there is the same one; relabelling the ring
    # (theta + 4 pi j / n) or mirroring it (-theta) gives the same theta_r, hence the same
    # solution, mapped back by theta' = theta + s (theta'_r - theta_r): the target does not
    # depend on the ring's labelling or orientation
    theta_r, s_map = bounds.reduce_theta_signed(theta)
    grid = np.arange(_COARSE) * (2 * np.pi / _COARSE)
    res = _wedge_best(u3, ru, theta_r, grid, bounds, sq, margin, which)
    own = _wedge_best(u3, ru, theta_r, theta_r[:, None], bounds, sq, margin, which)
    better = own[0] < res[0]
    res = tuple(np.where(better, a, b) for a, b in zip(own, res))
    step = 2 * np.pi / _COARSE
    for _ in range(2):
        local = res[3][:, None] + np.linspace(-step, step, 17)[None, :]
        new = _wedge_best(u3, ru, theta_r, local, bounds, sq, margin, which)
        better = new[0] < res[0]
        res = tuple(np.where(better, a, b) for a, b in zip(new, res))
        step /= 8
    res = res[:3] + (theta + s_map * (res[3] - theta_r),) + res[4:]
    dist, x3, xr, th, sign, code = res
    out = np.stack([sign * x3 / s3, sign * xr / s4 * np.cos(th), sign * xr / s4 * np.sin(th)], axis=1)
    bad = ~np.isfinite(dist)
    out[bad] = np.nan
    code = np.asarray(code, dtype=np.int8)
    code[bad] = -1
    return out, code


def paper_targets(h, theta, bounds, g3, g4, margin=DEFAULT_MARGIN, which="nearest",
                  improve=True, use_chart=True):
    """The paper's targets ``h' = t* (alpha_T h3, h4, h5)`` (docs/corrections.md).

    Parameters
    ----------
    h : (k,3) float64 array
    theta : (k,) float64 array
    bounds : ChartBounds
    g3, g4 : float
    margin : float
    which : {"nearest", "elliptic", "hyperbolic"}
    improve : bool
        Apply the scaling improvement (paper 4.2, the corrected formula of docs/corrections.md); False gives
        the un-improved ``(alpha_T h3, h4, h5)``.
    use_chart : bool
        ``alpha_T`` from ``r_lo``/``r_hi`` (True) or from ``r_min``/``r_max``.

    Returns
    -------
    h_target : (k,3) float64 array
    code : (k,) int8 array
    """
    h = np.asarray(h, dtype=np.float64)
    alpha_T, code = total_scale_factor(h, theta, bounds, which, margin, use_chart)
    ht = h.copy()
    ht[:, 0] *= alpha_T
    if improve:
        g = np.array([g3, g4, g4])
        t = np.einsum("ki,i,ki->k", h, g, ht) / np.einsum("ki,i,ki->k", ht, g, ht)
        ht *= t[:, None]
    ht[code < 0] = np.nan
    return ht, code
