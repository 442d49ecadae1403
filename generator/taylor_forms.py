"""Second-order Taylor forms of the curvature sign D over boxes (the certify search's main test).

Each form is h(centre) minus the centre gradient times the half-widths minus half the
box's Hessian enclosure times their products, in the box's own coordinates (s, tau,
theta) of the collapsed square (:func:`taylor2_square`); :func:`taylor_lower_t` adds t,
:func:`definite_lower` proves D(beta) < 0 for every theta at once. The boxes' forms come from
:func:`generator.curvature_enclosure.box_forms` / ``flag_forms``.
"""

import numpy as np

from .duals import _HK, Dual, Dual2, _add, _mul, _sub
from .interval_arrays import Intervals, point

__all__ = ["taylor_lower", "taylor2_square", "taylor_lower_t", "definite_lower"]


def _up(x):
    return np.nextafter(x, np.inf)


def _mag(x, n):
    return np.zeros(n) if x is None else x.magnitude()


def taylor_lower(f, t, sign=1.0, swap=False):
    """Lower bound of sign * D(alpha + t beta) over each box (second-order Taylor form at fixed t).

    h(x) >= h(c) - sum_k |g_k(c)| w_k - 1/2 sum_jk |H_jk(box)| w_j w_k, with the exact
    gradient g at the centre c and the Hessian H enclosed over the box, in the box's own
    coordinates (s, tau, theta) (:func:`taylor2_square`), w its half-widths.

    Parameters
    ----------
    f : BoxForms
    t : (N,) float64
        The fixed t of each box (exact floats).
    sign : float
        +1 (prove D > 0) or -1 (prove D < 0).
    swap : bool
        Use D(beta + t alpha) instead (the r_max side: t plays s = (1 - r)/r).

    Returns
    -------
    lower : (N,) float64
    terms : (N, 3) float64
        Each dimension's share of the error (s, tau, theta), to choose the split.
    """
    a, b = (f.beta, f.alpha) if swap else (f.alpha, f.beta)
    ac, bc = (f.beta_c, f.alpha_c) if swap else (f.alpha_c, f.beta_c)
    tp = point(t)
    z = [x + y * tp for x, y in zip(a, b)]
    h = (z[0] * z[2] - z[1] * z[1]) * sign
    zc = [x + y * tp for x, y in zip(ac, bc)]
    hc = (zc[0] * zc[2] - zc[1] * zc[1]) * sign
    return taylor2_square(h, hc, f)


def taylor2_square(h, hc, f):
    """:func:`_taylor2` in the box's own coordinates (s, tau, theta) of the collapsed square.

    h(s, tau) = h(u = s, v = (1 - s) tau): h_s = h_u - tau h_v, h_tau = (1 - s) h_v,
    h_ss = h_uu - 2 tau h_uv + tau^2 h_vv, h_stau = (1 - s)(h_uv - tau h_vv) - h_v,
    h_tautau = (1 - s)^2 h_vv, h_stheta = h_utheta - tau h_vtheta, h_tautheta = (1 - s) h_vtheta.
    The gradient at the centre (sc, tc), the Hessian over the box (u, v derivatives over the
    rectangle that holds its image; s, tau over the box). Unlike a Taylor form in (u, v) over
    that rectangle, it never reaches beyond the patch: a box on the edge u + v = 1 where
    D is largest (Loop's r_max) sees no continuation of the patch polynomial beyond it.

    Returns
    -------
    lower : (N,) float64
    terms : (N, 3) float64
        The error shares of s, tau and theta.
    """
    S, Tau, sc, tc, hs, ht = f.sq
    one_s = Intervals(1.0 - S.hi, 1.0 - S.lo)  # exact: dyadic in [0, 1]
    gu, gv, gth = hc.d
    tcp, one_sc = point(tc), point(1.0 - sc)
    gc = (_sub(gu, _mul(gv, tcp)), _mul(gv, one_sc), gth)
    H = h.H
    Huu, Huv, Hvv = H.get((0, 0)), H.get((0, 1)), H.get((1, 1))
    Hut, Hvt = H.get((0, 2)), H.get((1, 2))
    tau2 = Tau.square()
    H2 = {(0, 0): _add(_sub(Huu, _mul(_mul(Huv, Tau), 2.0)), _mul(Hvv, tau2)),
          (0, 1): _sub(_mul(_sub(Huv, _mul(Hvv, Tau)), one_s), h.g[1]),
          (1, 1): _mul(Hvv, one_s.square()),
          (0, 2): _sub(Hut, _mul(Hvt, Tau)),
          (1, 2): _mul(Hvt, one_s),
          (2, 2): H.get((2, 2))}
    return _taylor2(Dual2(h.v, (None, None, None), H2), Dual(hc.v, gc), (hs, ht, f.hth))


def _taylor2(h, hc, w):
    """Second-order Taylor lower bound of a Dual2 ``h`` over boxes of half-widths ``w`` about
    centres where it is the Dual ``hc``; also each dimension's share of the error."""
    n = len(w[0])
    terms = np.zeros((n, 3))
    for k in range(3):
        terms[:, k] = _up(_mag(hc.d[k], n) * w[k])
    for j, k in _HK:
        e = _up(_up(0.5 * _mag(h.H.get((j, k)), n)) * _up(w[j] * w[k]))
        if j == k:
            terms[:, k] = _up(terms[:, k] + e)
        else:  # H_jk and H_kj: half to each dimension
            terms[:, j] = _up(terms[:, j] + e)
            terms[:, k] = _up(terms[:, k] + e)
    err = _up(_up(terms[:, 0] + terms[:, 1]) + terms[:, 2])
    return np.nextafter(hc.v.lo - err, -np.inf), terms


def taylor_lower_t(f, tc, ht, sign=1.0, swap=False):
    """Lower bound of sign * D(alpha + t beta) over each box and t in [tc - ht, tc + ht].

    The second-order Taylor form in (s, tau, theta, t) about (centre, tc): h is exactly
    quadratic in t, h(x, t) = h(x, tc) + 2 d g(x) + C(x) d^2 with d = t - tc, g = h_t / 2.
    So h >= [Taylor lower bound of h(., tc) over the box] - 2 ht G - ht^2 max(-C, 0),
    G >= |g| over the box: the smaller of g's natural enclosure and its mean value form
    |g(centre)| + sum_k |grad_k g(box)| w_k (in s, tau, theta).

    Parameters
    ----------
    f : BoxForms
    tc, ht : (N,) float64
        Centre of each box's t-range (exact floats) and an upper bound of its half-width.
    sign, swap : as :func:`taylor_lower`

    Returns
    -------
    lower : (N,) float64
    terms : (N, 4) float64
        Each dimension's share of the error (s, tau, theta, t), to choose the split.
    """
    lower, terms3 = taylor_lower(f, tc, sign, swap)
    a, b = (f.beta, f.alpha) if swap else (f.alpha, f.beta)
    ac, bc = (f.beta_c, f.alpha_c) if swap else (f.alpha_c, f.beta_c)
    tp = point(tc)
    z = [Dual(x.v, x.g) + Dual(y.v, y.g) * tp for x, y in zip(a, b)]
    bd = [Dual(y.v, y.g) for y in b]
    g = ((bd[0] * z[2] + z[0] * bd[2]) * 0.5 - bd[1] * z[1]) * sign
    zc = [x.v + y.v * tp for x, y in zip(ac, bc)]
    gc = ((bc[0].v * zc[2] + zc[0] * bc[2].v) * 0.5 - bc[1].v * zc[1]) * sign
    cb = (b[0].v * b[2].v - b[1].v.square()) * sign  # C over the box
    n = len(tc)
    S, Tau, _, _, hs, hts = f.sq
    gs = _sub(g.d[0], _mul(g.d[1], Tau))  # g_s = g_u - tau g_v, g_tau = (1 - s) g_v over the box
    gt = _mul(g.d[1], Intervals(1.0 - S.hi, 1.0 - S.lo))
    w = (hs, hts, f.hth)
    gterms = np.stack([_up(_mag(x, n) * wk) for x, wk in zip((gs, gt, g.d[2]), w)], axis=1)
    G = np.minimum(g.v.magnitude(), _up(gc.magnitude() + _up(_up(gterms[:, 0] + gterms[:, 1]) + gterms[:, 2])))
    tterm = _up(_up(2.0 * ht) * gc.magnitude())
    tterm = _up(tterm + _up(_up(ht * ht) * np.maximum(-cb.lo, 0.0)))
    extra = _up(_up(2.0 * ht) * np.maximum(G - gc.magnitude(), 0.0))  # the spatial variation of g
    terms = np.concatenate([terms3, tterm[:, None]], axis=1)
    err = _up(tterm + extra)
    share = _up(_up(2.0 * ht)[:, None] * gterms)
    terms[:, :3] = _up(terms[:, :3] + share)
    return np.nextafter(lower - err, -np.inf), terms


def definite_lower(f):
    """Lower bounds of -M11 and det M over each box: -M > 0 means D(beta) < 0 for every theta.

    M is the 2x2 matrix of D's bilinear form on (E4, E5), C(theta) = (cos, sin) M (cos, sin)^T
    (:func:`theta_free_parts`); -M is positive definite iff -M11 > 0 and det M > 0
    (Sylvester). Both by the second-order Taylor form in (s, tau) (:func:`taylor2_square`),
    so no split in theta is needed.

    Returns
    -------
    m11, det : (N,) float64
        Lower bounds of -M11 and of det M.
    terms11, terms_det : (N, 3) float64
        Their error shares (u, v, theta; the last is 0).
    m11_centre, det_centre : (N,) float64
        Upper bounds of -M11 and det M at the box centres: one below 0 disproves the claim
        there (some theta has D(beta) > 0).
    """
    (E4, E5), (E4c, E5c) = f.E45, f.E45c
    out = []
    for P, Q in ((E4, E5), (E4c, E5c)):
        m11 = P[0] * P[2] - P[1] * P[1]
        m22 = Q[0] * Q[2] - Q[1] * Q[1]
        m12 = (P[0] * Q[2] + Q[0] * P[2]) * 0.5 - P[1] * Q[1]
        out.append((m11 * -1.0, m11 * m22 - m12 * m12))
    lo11, t11 = taylor2_square(out[0][0], out[1][0], f)
    lod, td = taylor2_square(out[0][1], out[1][1], f)
    return lo11, lod, t11, td, out[1][0].v.hi, out[1][1].v.hi
