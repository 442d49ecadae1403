"""Enclosures of the curvature sign D and of the characteristic map's Jacobian over boxes.

Boxes live in the *collapsed square* of a patch: (s, tau) in [0, 1]^2 maps onto the
patch's triangle u, v >= 0, u + v <= 1 by u = s, v = (1 - s) tau, so a box never leaves
its patch (a box straddling a patch edge would see the neighbouring polynomial's
continuation, which differs at third order and spoils the margins near an extreme on an
edge). The chain rule gives d/ds = d/du - tau d/dv, d/dtau = (1 - s) d/dv.

For the central surface (psi1, psi2, z), z = c3 psi3 + c4 psi4 + c5 psi5, the sign of the
Gauss curvature is that of D = e_uu e_vv - e_uv^2 with
e_a = z_a J + z_u (a2 c1 - a1 c2) + z_v (a1 b2 - a2 b1), (a1, a2) = Psi_a,
(b1, b2) = Psi_u, (c1, c2) = Psi_v, J = b1 c2 - b2 c1 (generator.shape_chart.curvature_form,
whose Q satisfies D = c^T Q c). e_a is linear in z: with E_a,i = e_a(psi_i),
alpha_a = E_a,3 and beta_a = cos(theta) E_a,4 + sin(theta) E_a,5,
D(c) = (1 - r)^2 D(alpha + t beta), t = r / (1 - r), and also r^2 D(beta + s alpha),
s = (1 - r) / r. So for a fixed point and angle h(t) = A + 2 B t + C t^2 with
A = D(alpha), C = D(beta), B the mixed term.

Enclosures per box (all in :class:`generator.interval_arrays.Intervals` or, for the
same code on single points, arb balls):

- natural: A, B, C over the box by plain interval evaluation (first-order tight);
- second-order Taylor forms in the box's own (s, tau, theta) (:func:`taylor_lower`), also
  with t (:func:`taylor_lower_t`): h at the centre, its exact gradient there times the
  half-widths, and the box's Hessian enclosure times their products (what makes boxes of
  width 1e-4 enough for margins of 1e-8 near an extreme); working in (s, tau) rather than
  over a (u, v) rectangle keeps them inside the patch;
- at r = 1 for every theta at once: -M positive definite (:func:`definite_lower`).
"""

import numpy as np
from flint import arb, fmpq

from .duals import _HK, Dual, Dual2, _add, _mul, _sub, _square  # noqa: F401 (Dual, Dual2 re-exported)
from .enclosures import DERIV_INDEX, MONOMIALS
from .interval_arrays import Intervals, point
from .taylor_forms import _mag, _taylor2, _up, definite_lower, taylor2_square, taylor_lower, taylor_lower_t  # noqa: F401

__all__ = [
    "Dual",
    "mode_derivatives",
    "e_forms",
    "quadratic_parts",
    "trig_box",
    "trig_point",
    "box_geometry",
    "BoxForms",
    "box_forms",
    "flag_forms",
    "taylor_lower",
    "taylor_lower_t",
    "taylor2_square",
    "square_frame",
    "definite_lower",
    "split_dimension",
    "Dual2",
    "jacobian_lower",
]

_MONO = [tuple(int(e) for e in m) for m in MONOMIALS]


def _split_coeffs(coeffs, nd):
    """Per patch: midpoints (12, 15, 5 nd) and radii of the coefficient intervals."""
    key = (id(coeffs), nd)
    if key not in _SPLIT:
        lo = np.moveaxis(coeffs.lo[:, :, :nd, :], -1, 1).reshape(coeffs.lo.shape[0], 15, -1)
        hi = np.moveaxis(coeffs.hi[:, :, :nd, :], -1, 1).reshape(coeffs.hi.shape[0], 15, -1)
        mid = 0.5 * lo + 0.5 * hi
        rad = np.nextafter(np.maximum(hi - mid, mid - lo), np.inf)
        rad = np.nextafter(rad * (1 + 2.0 ** -50), np.inf)
        _SPLIT[key] = (coeffs, mid, rad, np.maximum(mid, 0.0), np.minimum(mid, 0.0), np.abs(mid))
    return _SPLIT[key][1:]


_SPLIT = {}
_GAMMA = 2.0 * 40 * 2.0 ** -53  # matrix products of 15 + 15 terms, their sum, doubled
_UNDER = 64 * np.nextafter(0.0, 1.0)


def mode_derivatives(coeffs, tri, u, v, orders=3):
    """Derivatives of psi1..psi5 over (u, v) intervals: Intervals (N, 5, nd).

    Parameters
    ----------
    coeffs : Intervals (12, 5, 15, 15)
        :attr:`generator.enclosures.PatchPolynomials.coeffs`.
    tri : (N,) int
    u, v : Intervals (N,)
        Non-negative (the patch triangle); lower bounds below 0 are raised to 0.
    orders : int
        Highest derivative order (2, 3 or 4: the first 6, 10 or 15 entries of DERIVS).

    Notes
    -----
    With the monomials m >= 0 over the box and a coefficient c = mid +- rad,
    sum c m lies in [m_lo.pos + m_hi.neg, m_hi.pos + m_lo.neg] +- m_hi.rad (pos, neg: the
    positive and negative parts of mid): matrix products per patch. Their rounding error
    is at most gamma_k sum |mid| m_hi (k = 31 terms, any order of summation, fused or
    not), added with a factor 2 and an underflow allowance, then rounded outwards.
    """
    u = Intervals(np.maximum(u.lo, 0.0), u.hi)
    v = Intervals(np.maximum(v.lo, 0.0), v.hi)
    pu, pv = [point(np.ones(u.shape))], [point(np.ones(v.shape))]
    for _ in range(4):
        pu.append(pu[-1] * u)
        pv.append(pv[-1] * v)
    monos = [pu[i] * pv[j] for i, j in _MONO]
    ml = np.maximum(np.stack([m.lo for m in monos], axis=-1), 0.0)
    mh = np.stack([m.hi for m in monos], axis=-1)
    nd = {2: 6, 3: 10, 4: 15}[orders]
    mid, rad, pos, neg, absm = _split_coeffs(coeffs, nd)
    tri = np.asarray(tri)
    N = len(tri)
    lo = np.empty((N, 5 * nd))
    hi = np.empty((N, 5 * nd))
    for t in np.unique(tri):
        sel = np.flatnonzero(tri == t)
        a, b = ml[sel], mh[sel]
        l_ = a @ pos[t] + b @ neg[t]
        h_ = b @ pos[t] + a @ neg[t]
        err = np.nextafter(_GAMMA * (b @ absm[t]) + (1 + _GAMMA) * (b @ rad[t]) + _UNDER, np.inf)
        lo[sel] = np.nextafter(l_ - err, -np.inf)
        hi[sel] = np.nextafter(h_ + err, np.inf)
    return Intervals(lo.reshape(N, 5, nd), hi.reshape(N, 5, nd))


def e_forms(P1, P2, Z):
    """(e_uu, e_uv, e_vv) of the surface (P1, P2, Z), each a dict of derivatives.

    Returns also J. Works on Intervals, arb and :class:`Dual` entries.
    """
    b1, b2, c1, c2 = P1[(1, 0)], P2[(1, 0)], P1[(0, 1)], P2[(0, 1)]
    J = b1 * c2 - b2 * c1
    out = []
    for a in ((2, 0), (1, 1), (0, 2)):
        a1, a2 = P1[a], P2[a]
        out.append(Z[a] * J + Z[(1, 0)] * (a2 * c1 - a1 * c2) + Z[(0, 1)] * (a1 * b2 - a2 * b1))
    return out, J


def quadratic_parts(alpha, beta):
    """A = D(alpha), B (mixed), C = D(beta) of h(t) = D(alpha + t beta)."""
    A = alpha[0] * alpha[2] - _square(alpha[1])
    C = beta[0] * beta[2] - _square(beta[1])
    B = (alpha[0] * beta[2] + beta[0] * alpha[2]) * 0.5 - alpha[1] * beta[1]
    return A, B, C


def _sqrt_up(x):
    """Upper bound of sqrt(x) for float x >= 0 (IEEE sqrt is correctly rounded)."""
    return np.nextafter(np.sqrt(np.maximum(x, 0.0)), np.inf)


def theta_free_parts(alpha, E4, E5):
    """Bounds valid for every theta: A, the bound Bm >= |B(theta)|, lam_lo <= C(theta) <= lam_hi.

    B(theta) = cos B4 + sin B5 and C(theta) = (cos, sin) M (cos, sin)^T, M the 2x2 matrix of
    D's bilinear form on (E4, E5): |B| <= sqrt(B4^2 + B5^2) and C lies between M's
    eigenvalues (M + -) sqrt(((M11 - M22)/2)^2 + M12^2), M + = (M11 + M22)/2.

    Returns
    -------
    A : Intervals; Bm, lam_lo, lam_hi : (N,) float64
    """
    A, B4, M11 = quadratic_parts(alpha, E4)
    _, B5, M22 = quadratic_parts(alpha, E5)
    _, M12, _ = quadratic_parts(E4, E5)
    Bm = _sqrt_up(np.nextafter(B4.square().hi + B5.square().hi, np.inf))
    half = (M11 - M22) * 0.5
    rad = _sqrt_up(np.nextafter(half.square().hi + M12.square().hi, np.inf))
    mean = (M11 + M22) * 0.5
    return A, Bm, np.nextafter(mean.lo - rad, -np.inf), np.nextafter(mean.hi + rad, np.inf)


_TRIG = {}


def _cos_sin(num, den):
    """Outward float bounds of cos(pi num/den), sin(pi num/den) (arb, cached)."""
    key = (num, den)
    if key not in _TRIG:
        x = arb(fmpq(num, den))
        c, s = x.cos_pi(), x.sin_pi()
        _TRIG[key] = tuple(np.nextafter(float(f(b)), d) for b in (c, s)
                           for f, d in ((arb.lower, -np.inf), (arb.upper, np.inf)))
    return _TRIG[key]


def _trig_arrays(nums, dens):
    out = np.empty((len(nums), 4))
    for k, (a, b) in enumerate(zip(nums.tolist(), dens.tolist())):
        out[k] = _cos_sin(a, b)
    return out


def trig_point(k2, L):
    """cos, sin at theta = pi k2 / 2^L (Intervals), for integer arrays k2, L."""
    t = _trig_arrays(np.asarray(k2, dtype=np.int64), 2 ** np.asarray(L, dtype=np.int64))
    return Intervals(t[:, 0], t[:, 1]), Intervals(t[:, 2], t[:, 3])


def trig_box(i, L):
    """cos, sin over theta in 2 pi [i, i + 1] / 2^L.

    For L >= 2 the box lies in one quarter of the circle, where both are monotone: the
    hull of the end values. For L < 2: [-1, 1].
    """
    i, L = np.asarray(i), np.asarray(L)
    c0, s0 = trig_point(2 * i, L)
    c1, s1 = trig_point(2 * (i + 1), L)
    coarse = L < 2
    return (Intervals(np.where(coarse, -1.0, np.minimum(c0.lo, c1.lo)), np.where(coarse, 1.0, np.maximum(c0.hi, c1.hi))),
            Intervals(np.where(coarse, -1.0, np.minimum(s0.lo, s1.lo)), np.where(coarse, 1.0, np.maximum(s0.hi, s1.hi))))


def box_geometry(Ls, i_s, Lt, i_t):
    """The (u, v) Taylor boxes of collapsed-square boxes and their centres.

    The image of [s1, s2] x [t1, t2] under u = s, v = (1 - s) tau lies in the rectangle
    u in [s1, s2], |v - vc| <= (1 - sc) ht + hs t2 around the centre's image (uc, vc)
    (v - vc = (1 - sc)(tau - tc) - (s - sc) tau); the rectangle is convex, so Taylor
    remainders along segments from the centre stay in it. Its points outside the patch
    only enter through the patch's own polynomial (bounds of derivatives).

    Returns
    -------
    u, v : Intervals (N,)   the rectangle
    uc, vc : Intervals (N,) the centre's image
    hu, hv : (N,) float64   half-widths of the rectangle about the centre (upper bounds)
    v_by_s : (N,) bool      hv is mostly due to the width in s (split s, not tau, to shrink it)
    """
    ws, wt = 2.0 ** -np.asarray(Ls, np.float64), 2.0 ** -np.asarray(Lt, np.float64)
    s1, t1 = i_s * ws, i_t * wt
    sc, tc = s1 + ws / 2, t1 + wt / 2
    hs, ht = ws / 2, wt / 2
    vc = (point(1.0 - sc)) * point(tc)  # 1 - sc is exact (dyadic, in [0, 1])
    hv = _up(_up((1.0 - sc) * ht) + _up(hs * (t1 + wt)))
    v = Intervals(np.nextafter(vc.lo - hv, -np.inf), np.nextafter(vc.hi + hv, np.inf))
    return Intervals(s1, s1 + ws), v, point(sc), vc, hs, hv, hs * (t1 + wt) >= (1.0 - sc) * ht


def square_frame(Ls, i_s, Lt, i_t):
    """The boxes in the collapsed square itself: (S, Tau, sc, tc, hs, ht).

    S, Tau : Intervals (N,) the box's s- and tau-ranges; sc, tc : (N,) float64 its centre;
    hs, ht : (N,) float64 its half-widths (all exact: dyadic).
    """
    ws, wt = 2.0 ** -np.asarray(Ls, np.float64), 2.0 ** -np.asarray(Lt, np.float64)
    s1, t1 = i_s * ws, i_t * wt
    return Intervals(s1, s1 + ws), Intervals(t1, t1 + wt), s1 + ws / 2, t1 + wt / 2, ws / 2, wt / 2


class BoxForms:
    """alpha_a, beta_a over the Taylor boxes (Dual2 in u, v, theta) and at the centres (Dual)."""

    __slots__ = ("alpha", "beta", "alpha_c", "beta_c", "hu", "hv", "hth", "J", "Jc", "E4", "E5", "alpha_v", "v_by_s",
                 "E45", "E45c", "sq")

    def __init__(self, **kw):
        for k, v in kw.items():
            setattr(self, k, v)


_KEYS2 = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def _dual2_mode(vals, i):
    """Dict (du, dv) -> Dual2 of mode i's derivatives of order 1, 2 (gradient, Hessian in u, v)."""
    D = lambda p, q: vals[:, i, DERIV_INDEX[(p, q)]]  # noqa: E731
    return {(p, q): Dual2(D(p, q), (D(p + 1, q), D(p, q + 1), None),
                          {(0, 0): D(p + 2, q), (0, 1): D(p + 1, q + 1), (1, 1): D(p, q + 2)})
            for p, q in _KEYS2}


def _dual_mode(vals, i):
    """Dict (du, dv) -> Dual (gradient in u, v, theta) of mode i's derivatives of order 1, 2."""
    return {(p, q): Dual(vals[:, i, DERIV_INDEX[(p, q)]],
                         (vals[:, i, DERIV_INDEX[(p + 1, q)]], vals[:, i, DERIV_INDEX[(p, q + 1)]], None))
            for p, q in _KEYS2}


def box_forms(poly, tri, Ls, i_s, Lt, i_t, Lth, i_th):
    """:class:`BoxForms` of a batch of boxes (patch, s, tau, theta)."""
    u, v, uc, vc, hu, hv, v_by_s = box_geometry(Ls, i_s, Lt, i_t)
    vals = mode_derivatives(poly.coeffs, tri, u, v, 4)
    valc = mode_derivatives(poly.coeffs, tri, uc, vc, 3)
    C, S = trig_box(i_th, Lth)
    Cc, Sc = trig_point(2 * np.asarray(i_th) + 1, np.asarray(Lth))
    C2 = Dual2(C, (None, None, -S), {(2, 2): -C})
    S2 = Dual2(S, (None, None, C), {(2, 2): -S})
    P = [_dual2_mode(vals, i) for i in range(5)]
    E3, _ = e_forms(P[0], P[1], P[2])
    E4, _ = e_forms(P[0], P[1], P[3])
    E5, _ = e_forms(P[0], P[1], P[4])
    beta = [C2 * a + S2 * b for a, b in zip(E4, E5)]
    Pj = [_dual_mode(vals, i) for i in range(2)]
    J = Pj[0][(1, 0)] * Pj[1][(0, 1)] - Pj[1][(1, 0)] * Pj[0][(0, 1)]
    Pc = [_dual_mode(valc, i) for i in range(5)]
    E3c, Jc = e_forms(Pc[0], Pc[1], Pc[2])
    E4c, _ = e_forms(Pc[0], Pc[1], Pc[3])
    E5c, _ = e_forms(Pc[0], Pc[1], Pc[4])
    Cd, Sd = Dual(Cc, (None, None, -Sc)), Dual(Sc, (None, None, Cc))
    beta_c = [Cd * a + Sd * b for a, b in zip(E4c, E5c)]
    hth = np.nextafter(np.pi, np.inf) * 2.0 ** -np.asarray(Lth, np.float64)
    return BoxForms(alpha=E3, beta=beta, alpha_c=E3c, beta_c=beta_c, hu=hu, hv=hv, hth=hth, J=J, Jc=Jc,
                    E4=[x.v for x in E4], E5=[x.v for x in E5], alpha_v=[x.v for x in E3], v_by_s=v_by_s,
                    E45=(E4, E5), E45c=(E4c, E5c), sq=square_frame(Ls, i_s, Lt, i_t))


def flag_forms(poly, tri, Ls, i_s, Lt, i_t, modes):
    """The e-forms of some modes only, over boxes in (s, tau) (the claims at r = 0 or r = 1).

    Parameters
    ----------
    modes : tuple of int
        (2,) for psi3 (``alpha``, ``alpha_c``) or (3, 4) for psi4, psi5 (``E45``, ``E45c``).

    Returns
    -------
    BoxForms
        With those fields, the half-widths ``hu``, ``hv`` (``hth`` = 0) and ``v_by_s``.
    """
    u, v, uc, vc, hu, hv, v_by_s = box_geometry(Ls, i_s, Lt, i_t)
    vals = mode_derivatives(poly.coeffs, tri, u, v, 4)
    valc = mode_derivatives(poly.coeffs, tri, uc, vc, 3)
    P = {i: _dual2_mode(vals, i) for i in (0, 1) + tuple(modes)}
    Pc = {i: _dual_mode(valc, i) for i in (0, 1) + tuple(modes)}
    E = [e_forms(P[0], P[1], P[i])[0] for i in modes]
    Ec = [e_forms(Pc[0], Pc[1], Pc[i])[0] for i in modes]
    f = BoxForms(hu=hu, hv=hv, hth=np.zeros(len(hu)), v_by_s=v_by_s, sq=square_frame(Ls, i_s, Lt, i_t))
    if tuple(modes) == (2,):
        f.alpha, f.alpha_c = E[0], Ec[0]
    else:
        f.E45, f.E45c = tuple(E), tuple(Ec)
    return f


def split_dimension(f, terms):
    """Box dimension (0 s, 1 tau, 2 theta) to bisect, from error terms in (u, v[, theta]).

    (The Taylor forms of :func:`taylor_lower` give their terms in (s, tau, theta) already:
    their largest is the dimension to split.)
    """
    k = np.argmax(terms, axis=1)
    return np.where((k == 1) & f.v_by_s, 0, k)



def jacobian_lower(f, sign):
    """Lower bound of sign * J over each box (mean value form in (u, v) over the Taylor box).

    Returns
    -------
    lower : (N,) float64
    terms : (N, 2) float64
        The error terms in u and v.
    """
    terms = np.stack([_up(f.hu * f.J.d[0].magnitude()), _up(f.hv * f.J.d[1].magnitude())], axis=1)
    jc = f.Jc.v * float(sign) if isinstance(f.Jc, Dual) else f.Jc * float(sign)
    return np.nextafter(jc.lo - _up(terms[:, 0] + terms[:, 1]), -np.inf), terms
