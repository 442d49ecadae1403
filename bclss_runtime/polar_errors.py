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

1. d: per component |d_i - d*_i| <= kappa_i R, R = max |p_jc| over the closed 1-ring
   (level 0: kappa_i = (gamma_K + u (1 + u)) |W_i|_1, K = n + 1; level 1:
   kappa_i = |W_i|_1 ((gamma_K + u (1 + u)) (1 + gamma_K) M + (1 + u) (gamma_K M + K b)),
   M the largest row sum of |B|, b = B_ENTRY_ERROR); E_i = sqrt(3) kappa_i R bounds the
   Euclidean error of the vector d_i;
2. the cross product c = d1 x d2: |c - c*| <= E1 |d2| + E2 |d1| + E1 E2 + 3 u |d1| |d2|
   (rounding of the two products and the difference per component, sqrt(2) gamma_2 < 3u);
3. the unit normal: |c/|c| - c*/|c*|| <= 2 |c - c*| / |c|, and the normalisation adds
   4 u (a relative 3.5 u per component): eta = 2 |c - c*| / |c| + 4 u;
4. h_i = <d_i, nu>: |h_i - h*_i| <= E_i + (|d_i| + E_i) eta + 3.01 u |d_i|;
5. rho = |(h4, h5)| within hypot(dh4, dh5) + 2 u rho; r = rho / (rho + h3) is increasing in
   rho and decreasing in h3, so r* lies between its values at the corners of the h box;
   theta* lies within arcsin(drho / rho) of theta (plus the rounding of atan2 and of the
   reduction mod 2 pi, 10 u pi). Where drho >= rho any angle is possible (error pi).
6. Orientation: the runtime turns nu so that h3 >= 0. If h3 <= dh3 the exact h*3 may have
   the other sign; the exact point is then (r*, theta* + pi) in the runtime's convention,
   with r* up to 1 (``flipped``): D is even in c, so both are the same central surface.

Every bound is multiplied by 1 + 2^-20 for the rounding of its own computation (relative
errors of a few u) and all second-order terms are kept, so the bounds are rigorous, not
estimates; they are typically 1e-15 .. 1e-13 on real meshes and are tested against
mpmath recomputations (tests/runtime/test_polar_errors.py).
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


def _gamma(k):
    return k * U / (1.0 - k * U)


@lru_cache(maxsize=None)
def _first_step_norm(n):
    from .eigencoefficients import _first_step_matrices

    Bb, Bl = _first_step_matrices(n)
    return float(max(np.abs(Bb).sum(axis=1).max(), np.abs(Bl).sum(axis=1).max()))


def coefficient_error_factors(W, n):
    """kappa (2, 6): per level (0, 1) and row of W, the bound |d_i - d*_i| <= kappa_i R per component.

    Parameters
    ----------
    W : (6, n+1) float64 array
        The stored left eigenvectors on the 1-ring.
    n : int
        Valence.

    Returns
    -------
    kappa : (2, 6) float64 array
    """
    K = n + 1
    g = _gamma(K)
    w1 = np.abs(np.asarray(W, np.float64)).sum(axis=1)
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
    size : (G,) float64 array
        R = max |p_jc| over each input closed 1-ring (level 0, before any step).
    level : (G,) bool or int array
        1 where the level-1 ring was used.
    kappa : (2, 6) float64 array
        :func:`coefficient_error_factors`.

    Returns
    -------
    r_err, theta_err : (G,) float64 arrays
        inf / pi where nothing is known (degenerate data).
    flipped : (G,) bool array
        The orientation is undecided (h3 within its error bound of 0).
    """
    size = np.asarray(size, np.float64)
    _, e = np.frexp(np.where(np.isfinite(size) & (size > 0), size, 1.0))
    ds = np.ldexp(np.asarray(d, np.float64)[:, 1:6], -e[:, None, None])  # exact: R in [0.5, 1)
    hs = np.ldexp(np.asarray(h, np.float64), -e[:, None])
    E = np.sqrt(3.0) * kappa[np.asarray(level, np.int64)][:, 1:6] * np.ldexp(size, -e)[:, None]  # (G, 5)
    dn = np.sqrt(np.einsum("gic,gic->gi", ds, ds))
    c = np.cross(ds[:, 0], ds[:, 1])
    cn = np.sqrt(np.einsum("gc,gc->g", c, c))
    dc = E[:, 0] * dn[:, 1] + E[:, 1] * dn[:, 0] + E[:, 0] * E[:, 1] + 3 * U * dn[:, 0] * dn[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(2 * dc < cn, 2 * dc / cn + 4 * U, np.inf)
        dh = (E[:, 2:] + (dn[:, 2:] + E[:, 2:]) * eta[:, None] + 3.01 * U * dn[:, 2:]) * _SAFETY
        h3, rho = hs[:, 0], np.hypot(hs[:, 1], hs[:, 2])
        drho = (np.hypot(dh[:, 1], dh[:, 2]) + 2 * U * rho) * _SAFETY
        flipped = ~(h3 > dh[:, 0])
        rho_lo, rho_hi = np.maximum(rho - drho, 0.0), rho + drho
        h3_lo, h3_hi = np.maximum(h3 - dh[:, 0], 0.0), h3 + dh[:, 0]
        r_lo = rho_lo / (rho_lo + h3_hi)
        r_hi = np.where(flipped, 1.0, rho_hi / (rho_hi + h3_lo))
        r_err = (np.maximum(r - r_lo, r_hi - r) + 4 * U) * _SAFETY
        theta_err = np.where(drho < rho, np.arcsin(np.minimum(drho / rho, 1.0)) * _SAFETY + 10 * U * np.pi, np.pi)
    bad = ~np.isfinite(r_err) | ~np.isfinite(eta)
    r_err[bad] = np.inf
    theta_err[bad | ~np.isfinite(theta_err)] = np.pi
    return r_err, theta_err, flipped
