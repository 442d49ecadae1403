"""Bounds on the floating-point error of a vertex's chart coordinates (r, theta).

The exact coordinates are those of the exact eigencoefficients of the input ring,
d* = W* p (level 0) or d* = W* (B* p) (level 1), with W* the exact left eigenvectors, B*
the exact first-step operator and p the input positions as given (floats, exact). The
runtime computes d = fl(W fl(B p)) with the stored W (each entry the rounding of the exact
value: |W - W*| <= u |W*|, u = 2^-53) and the float B of
:func:`bclss_runtime.eigencoefficients.first_step_rings` (entries within
:data:`B_ENTRY_ERROR` of the exact weights; tested against mpmath), then the normal, h, r
and theta (docs/classification.md). :func:`polar_error_bounds` bounds |r - r*| and the
angle between theta and theta* by a forward analysis with the standard model
|fl(x op y) - x op y| <= u |x op y| and, for a sum of k products in any order (BLAS,
with or without fused multiply-add), |fl(sum) - sum| <= gamma_k sum |terms|,
gamma_k = k u / (1 - k u):

1. d: per component |d_i - d*_i| <= kappa_i R, R >= max |p_jc| over the closed 1-ring
   (level 0: kappa_i = (gamma_K + u (1 + u)) |W_i|_1, K = n + 1; level 1:
   kappa_i = |W_i|_1 ((gamma_K + u (1 + u)) (1 + gamma_K) M + (1 + u) (gamma_K M + K b)),
   M the largest row sum of |B|, b = B_ENTRY_ERROR); E_i = sqrt(3) kappa_i R bounds the
   Euclidean error of the vector d_i;
2. the cross product c = d1 x d2: |c - c*| <= E1 |d2| + E2 |d1| + E1 E2 + 3 u |d1| |d2|
   (rounding of the two products and the difference per component, sqrt(2) gamma_2 < 3u);
3. the unit normal: |c/|c| - c*/|c*|| <= 2 |c - c*| / |c|, and the normalisation adds
   4 u (a relative 3.5 u per component): eta = 2 |c - c*| / |c| + 4 u;
4. h_i = <d_i, nu>: |h_i - h*_i| <= E_i + (|d_i| + E_i) eta + 3.01 u |d_i|;
5. rho = |(h4, h5)| within hypot(dh4, dh5) + 3 u rho; r = rho / (rho + h3) is increasing in
   rho and decreasing in h3, so r* lies between its values at the corners of the h box;
   theta* lies within arcsin(drho / rho) of theta (plus the rounding of atan2 and of the
   reduction mod 2 pi, 10 u pi). Where drho >= rho any angle is possible (error pi).
6. Orientation: the runtime turns nu so that h3 >= 0. If h3 <= dh3 the exact h*3 may have
   the other sign; the exact point is then (r*, theta* + pi) in the runtime's convention,
   with r* up to 1 (``flipped``): D is even in c, so both are the same central surface.

Every bound is multiplied by 1 + 2^-20 for the rounding of its own computation (relative
errors of a few u) and all second-order terms are kept, so the bounds are rigorous, not
estimates. On the bunny (coordinates up to 1.02) r_err is 3e-12 .. 2.5e-10 (median
1.3e-11) with each ring's own R, and 6e-12 .. 3e-10 (median 1.7e-11) with the one R per
mesh (its largest coordinate) that the classification uses; the actual errors are three
orders smaller. They are tested against 40-digit mpmath recomputations
(tests/generator/test_polar_errors.py).
"""

from functools import lru_cache

import numpy as np

__all__ = ["U", "B_ENTRY_ERROR", "coefficient_error_factors", "polar_error_bounds"]

U = 2.0**-53
"""Unit roundoff of float64."""
B_ENTRY_ERROR = 2.0**-48
"""Bound on |B - B*| per entry of the float first-step operator (the weights come from
cos in float64; measured at most 1.6e-16 over n = 5..64 against 40-digit weights, tested)."""
_SAFETY = 1.0 + 2.0**-20
_TINY = 2.0**-960
"""Below this R the products W_ij p_j may be subnormal, whose rounding error (up to 2^-1075)
the relative model does not cover: nothing is claimed (r_err = inf). From 2^-960 on,
(K + 1) 2^-1075 (1 + M) is far below the 2^-20 share of kappa R that the safety factor adds."""
_SAFE = (2.0**-200, 2.0**200)
"""Ring sizes R for which the bounds are computed unscaled: |d| is at most a few hundred R
(|W|_1 R), so no product of two coefficients or errors leaves the normal range."""


def _gamma(k):
    return k * U / (1.0 - k * U)


@lru_cache(maxsize=None)
def _first_step_norm(n):
    from .eigencoefficients import _first_step_matrices

    Bb, Bl = _first_step_matrices(n)
    return float(max(np.abs(Bb).sum(axis=1).max(), np.abs(Bl).sum(axis=1).max()))


def _inverse_power_of_two(x):
    """2^-e with x 2^-e in [0.5, 1) (1 for 0, inf, NaN), exactly, from the exponent bits."""
    _, e = np.frexp(np.where(np.isfinite(x) & (x > 0), x, 1.0))
    bits = (1023 - e.astype(np.int64)) << 52
    out = np.clip(bits, 1 << 52, 2046 << 52).view(np.float64)
    far = (e > 1022) | (e < -1021)  # outside the normal range of the result
    if far.any():
        out[far] = np.ldexp(1.0, -e[far])
    return out


def coefficient_error_factors(W, n):
    """kappa (2, 2): per level (0, 1) the bounds |d_i - d*_i| <= kappa R per component, for
    i = 1, 2 (column 0) and i = 3, 4, 5 (column 1): the largest of those rows.

    Parameters
    ----------
    W : (6, n+1) float64 array
        The stored left eigenvectors on the 1-ring.
    n : int
        Valence.

    Returns
    -------
    kappa : (2, 2) float64 array
    """
    K = n + 1
    g = _gamma(K)
    w1 = np.abs(np.asarray(W, np.float64)).sum(axis=1)
    w1 = np.array([w1[1:3].max(), w1[3:6].max()])
    M = _first_step_norm(n)
    level0 = (g + U * (1 + U)) * w1
    level1 = w1 * ((g + U * (1 + U)) * (1 + g) * M + (1 + U) * (g * M + K * B_ENTRY_ERROR))
    return np.stack([level0, level1]) * _SAFETY


def polar_error_bounds(d, h, r, size, level, kappa):
    """Bounds on |r - r*| and |theta - theta*| of a batch of vertices (module docstring).

    Parameters
    ----------
    d : (G, 6, 3) float64 array
        Eigencoefficients as computed (unscaled).
    h : (G, 3) float64 array
        Oriented normal components as computed (h3 >= 0).
    r : (G,) float64 array
        r as computed.
    size : (G,) float64 array, or a float
        R, a bound on every |p_jc| of each input closed 1-ring (level 0, before any step).
    level : (G,) bool array
        True where the level-1 ring was used.
    kappa : (2, 2) or (G, 2, 2) float64 array
        :func:`coefficient_error_factors` (of one valence, or per vertex).

    Returns
    -------
    r_err, theta_err : (G,) float64 arrays
        inf / pi where nothing is known (degenerate data).
    flipped : (G,) bool array
        The orientation is undecided (h3 within its error bound of 0).

    Notes
    -----
    Vectorised per vertex with the error of d1, d2 (and of d3, d4, d5) taken as the largest
    of their rows, and one bound for h3, h4, h5: a few times looser than per-row bounds,
    and cheaper. Where some R lies outside [2^-200, 2^200] everything is computed on the
    data scaled by the power of two that brings R into [0.5, 1) (exact), so no product
    overflows or underflows.
    """
    with np.errstate(all="ignore"):  # a non-finite intermediate ends as r_err = inf
        return _bounds(np.asarray(d, np.float64), np.asarray(h, np.float64), np.asarray(r, np.float64),
                       np.asarray(size, np.float64), np.asarray(level, bool), kappa)


def _bounds(d, h, r, size, lev, kappa):
    """polar_error_bounds on float64 arrays (numpy warnings off)."""
    if size.size and (size >= _SAFE[0]).all() and (size <= _SAFE[1]).all():
        a, b, q, hs, Rs = d[:, 1], d[:, 2], d[:, 3:6], h, size  # no product below can overflow or underflow
    else:  # scale by the power of two that brings R into [0.5, 1) (exact)
        size = np.broadcast_to(size, (d.shape[0],))
        s = _inverse_power_of_two(size)
        a, b, q, hs, Rs = d[:, 1] * s[:, None], d[:, 2] * s[:, None], d[:, 3:6] * s[:, None, None], h * s[:, None], size * s
    n1 = np.sqrt(np.einsum("gc,gc->g", a, a))
    n2 = np.sqrt(np.einsum("gc,gc->g", b, b))
    n345 = np.sqrt(np.einsum("gic,gic->gi", q, q).max(axis=1))
    a0, a1, a2, b0, b1, b2 = a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2]
    cn = np.sqrt((a1 * b2 - a2 * b1) ** 2 + (a2 * b0 - a0 * b2) ** 2 + (a0 * b1 - a1 * b0) ** 2)  # |d1 x d2|
    E12 = np.where(lev, kappa[..., 1, 0], kappa[..., 0, 0]) * (np.sqrt(3.0) * Rs)
    E345 = np.where(lev, kappa[..., 1, 1], kappa[..., 0, 1]) * (np.sqrt(3.0) * Rs)
    dc = E12 * (n1 + n2) + E12 * E12 + 3 * U * n1 * n2
    eta = np.where(2 * dc < cn, 2 * dc / cn + 4 * U, np.inf)
    dh = (E345 + (n345 + E345) * eta + 3.01 * U * n345) * _SAFETY  # h3, h4, h5 alike
    h3, h4, h5 = hs[:, 0], hs[:, 1], hs[:, 2]
    rho = np.sqrt(h4 * h4 + h5 * h5)  # within 3u of |(h4, h5)|
    drho = (np.sqrt(2.0) * dh + 3 * U * rho) * _SAFETY
    flipped = ~(h3 > dh)
    rho_lo, rho_hi = np.maximum(rho - drho, 0.0), rho + drho
    h3_lo, h3_hi = np.maximum(h3 - dh, 0.0), h3 + dh
    r_lo = rho_lo / (rho_lo + h3_hi)
    r_hi = np.where(flipped, 1.0, rho_hi / (rho_hi + h3_lo))
    r_err = (np.maximum(r - r_lo, r_hi - r) + 4 * U) * _SAFETY
    theta_err = np.where(drho < rho, np.arcsin(np.minimum(drho / rho, 1.0)) * _SAFETY + 10 * U * np.pi, np.pi)
    bad = ~np.isfinite(r_err) | ~np.isfinite(eta) | (size < _TINY)
    r_err[bad] = np.inf
    theta_err[bad | ~np.isfinite(theta_err)] = np.pi
    return r_err, theta_err, flipped
