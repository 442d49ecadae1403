"""Eigencoefficients ``d = W_n p`` of the 1-rings of extraordinary vertices.

For an interior vertex of valence n with counter-clockwise 1-ring ``p = [p0, p_1..p_n]``
((n+1) x 3) the coefficients of the leading eigenvectors are ``d = W_n p`` (6 x 3,
docs/classification.md): d0 the limit point, d1, d2 the tangents, d3..d5 the quadratic part.
The oriented normal ``nrm = +-(d1 x d2)/|d1 x d2|`` is chosen so that
``h3 = <d3, nrm> >= 0``; ``h = (h3, h4, h5)``, ``rho = |(h4, h5)|``,
``r = rho/(rho + h3)``, ``theta = atan2(h5, h4) mod 2 pi``.

Exactness (docs/classification.md). The new centre and spoke points of a vertex depend only on
its old centre and 1-ring, so ``W p`` evolves as ``lambda_i^m d_i`` whatever lies further
out, *provided the vertex's own spoke rule is used on all its spokes*. With the BCLSS
that fails exactly on spokes to another BCLSS-modified vertex (interior, valence >= 5,
!= 6): that edge takes Loop's plain rule. Its Loop edge point ``3/8 (p0 + p_j) + 1/8
(p_{j-1} + p_{j+1})`` is still a function of the 1-ring, so the level-1 1-ring is
``B p`` with a per-vertex (n+1) x (n+1) operator ``B`` (:func:`first_step_rings`), and
after that step every such vertex has only regular spokes: ``W (B p)`` classifies
exactly without subdividing the mesh.

Everything is vectorised per valence: rings (:mod:`bclss_runtime.rings`) are gathered
into ``(G, n+1, 3)`` arrays and transformed with one einsum per group. The mathematics:
docs/classification.md.

Scale. The normal and the flatness test are computed on rings rescaled by a power of two
per vertex (exact in floating point), so a mesh gives the same classes at every finite
scale (1e-300 .. 1e300): the cross product ``d1 x d2`` and the squared ring radius would
otherwise overflow above about 1e77 or underflow below 1e-77.
"""

import numpy as np

from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta

__all__ = [
    "first_step_rings",
    "ring_coefficients",
    "oriented_normal_components",
    "polar_coordinates",
    "DEGENERATE_RTOL",
    "FLAT_RTOL",
]

DEGENERATE_RTOL = 1e-10
"""Tangent plane degenerate if ``|d1 x d2| <= DEGENERATE_RTOL (|d1|^2 + |d2|^2)``."""

FLAT_RTOL = 1e-10
"""Flat if ``|h| <= FLAT_RTOL * s * |W[3:6]|_2``, s the ring radius ``max |p_i - p0|``."""


def _first_step_matrices(n):
    """(B_bclss, B_loop): (n+1) x (n+1) one-step maps of a closed 1-ring."""
    beta = float(loop_beta(n))
    Bb = np.zeros((n + 1, n + 1))
    Bb[0, 0] = 1.0 - n * beta
    Bb[0, 1:] = beta
    Bl = Bb.copy()
    j = np.arange(n)
    Bb[1:, 0] = 0.375
    Bl[1:, 0] = 0.375
    if is_bclss_modified(n):
        c = bclss_spoke_weights(n)
        Bb[1:, 1:] = c[(j[None, :] - j[:, None]) % n]
    Bl[1 + j, 1 + j] += 0.375
    Bl[1 + j, 1 + (j - 1) % n] += 0.125
    Bl[1 + j, 1 + (j + 1) % n] += 0.125
    if not is_bclss_modified(n):
        Bb[1:] = Bl[1:]
    return Bb, Bl


def first_step_rings(P, loop_spokes, scheme="bclss"):
    """Closed 1-rings after one subdivision step, from the closed 1-rings before it.

    Valid for BCLSS-modified vertices (and for every vertex with ``scheme="loop"``): a
    vertex of valence 3, 4 or 6 next to a modified one gets that neighbour's spoke rule
    on their common edge, which this function does not see.

    Parameters
    ----------
    P : (G, n+1, 3) float64 array
        ``[p0, p_1..p_n]`` per vertex, ring counter-clockwise.
    loop_spokes : (G, n) bool array
        Spokes that take Loop's edge rule (:attr:`RingGroup.loop_spokes`).
    scheme : {"bclss", "loop"}

    Returns
    -------
    P1 : (G, n+1, 3) float64 array
        The vertex point and the n spoke edge points, in the same order.

    Notes
    -----
    docs/classification.md and docs/stencils.md. Loop's vertex rule for the centre; for spoke j the BCLSS rule
    ``3/8 p0 + sum_i c_{i-j} p_i`` or, where ``loop_spokes``, Loop's
    ``3/8 (p0 + p_j) + 1/8 (p_{j-1} + p_{j+1})`` (the two opposite vertices of a spoke
    lie in the ring).
    """
    P = np.asarray(P, dtype=np.float64)
    n = P.shape[1] - 1
    Bb, Bl = _first_step_matrices(n)
    if scheme == "loop":
        Bb = Bl
    out = np.matmul(Bb, P)
    ls = np.asarray(loop_spokes, dtype=bool)
    if scheme != "loop" and ls.any():
        rows = np.flatnonzero(ls.any(axis=1))
        if 2 * rows.size > ls.shape[0]:  # most rows: no gather/scatter round trip
            alt = np.matmul(Bl[1:], P)
            np.copyto(out[:, 1:], alt, where=ls[:, :, None])
        else:
            alt = np.matmul(Bl[1:], P[rows])
            sel = ls[rows][:, :, None]
            out[rows, 1:] = np.where(sel, alt, out[rows, 1:])
    return out


def ring_coefficients(P, W):
    """Eigencoefficients of a batch of closed 1-rings.

    Parameters
    ----------
    P : (G, n+1, 3) float64 array
        ``[p0, p_1..p_n]``, counter-clockwise.
    W : (m, n+1) float64 array
        Left eigenvectors on the 1-ring (tables dataset ``W``).

    Returns
    -------
    d : (G, m, 3) float64 array
        ``d[g] = W @ P[g]``.

    Notes
    -----
    docs/classification.md: ``d = W_n p``. One einsum for the whole group.
    """
    return np.matmul(np.asarray(W, dtype=np.float64), np.asarray(P, dtype=np.float64))


def oriented_normal_components(d, P, W):
    """Oriented normal and normal components ``h = (h3, h4, h5)`` of eigencoefficients.

    Parameters
    ----------
    d : (G, 6, 3) float64 array
        Eigencoefficients (:func:`ring_coefficients`).
    P : (G, n+1, 3) float64 array
        The rings they came from (for the size used by the flatness test).
    W : (6, n+1) float64 array

    Returns
    -------
    nrm : (G,3) float64 array
        Unit normal ``+-(d1 x d2)/|d1 x d2|`` with the sign making ``h3 >= 0``; NaN where
        degenerate.
    h : (G,3) float64 array
        ``<d_i, nrm>``, i = 3, 4, 5 (NaN where degenerate).
    degenerate : (G,) bool array
        ``|d1 x d2| <= DEGENERATE_RTOL (|d1|^2 + |d2|^2)`` (tangents parallel or
        vanishing).
    flat : (G,) bool array
        ``|h| <= FLAT_RTOL s |W[3:6]|_2`` with s the ring radius (no class).

    Notes
    -----
    docs/classification.md. Replacing nrm by -nrm negates h; the Gauss curvature sign is
    invariant, and sections 7-8 use this oriented normal.
    """
    # rescale each vertex's data by a power of two (exact) to ring radius in [0.5, 1)
    diff = P[:, 1:] - P[:, :1]
    with np.errstate(invalid="ignore"):
        big = np.abs(diff).max(axis=(1, 2))
    _, e = np.frexp(np.where(np.isfinite(big) & (big > 0), big, 1.0))
    d = np.ldexp(d, -e[:, None, None])
    diff = np.ldexp(diff, -e[:, None, None])
    c = np.cross(d[:, 1], d[:, 2])
    cn = np.sqrt(np.einsum("gc,gc->g", c, c))
    scale = np.einsum("gic,gic->g", d[:, 1:3], d[:, 1:3])
    degenerate = ~(cn > DEGENERATE_RTOL * scale)
    with np.errstate(invalid="ignore", divide="ignore"):
        nrm = c / cn[:, None]
    if degenerate.any():
        nrm[degenerate] = np.nan
    h = np.einsum("gic,gc->gi", d[:, 3:6], nrm)
    sign = np.where(h[:, 0] < 0, -1.0, 1.0)[:, None]
    nrm *= sign
    h *= sign
    s = np.sqrt(np.einsum("gic,gic->gi", diff, diff).max(axis=1))
    wscale = np.linalg.norm(np.asarray(W)[3:6], 2)
    flat = ~degenerate & ~(np.sqrt(np.einsum("gi,gi->g", h, h)) > FLAT_RTOL * s * wscale)
    h = np.ldexp(h, e[:, None])
    return nrm, h, degenerate, flat


def polar_coordinates(h):
    """Polar chart coordinates of normal components.

    Parameters
    ----------
    h : (G,3) float64 array
        ``(h3, h4, h5)`` with ``h3 >= 0`` (oriented).

    Returns
    -------
    r : (G,) float64 array
        ``rho/(rho + h3)`` in [0, 1], ``rho = sqrt(h4^2 + h5^2)``; NaN where h = 0.
    theta : (G,) float64 array
        ``atan2(h5, h4) mod 2 pi`` in [0, 2 pi).

    Notes
    -----
    docs/classification.md and docs/eigenfunctions_and_charts.md: ``c = (1 - r, r cos theta, r sin theta)`` is h scaled by
    ``1/(rho + h3)``.
    """
    h = np.asarray(h, dtype=np.float64)
    rho = np.hypot(h[:, 1], h[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        r = rho / (rho + h[:, 0])
    theta = np.mod(np.arctan2(h[:, 2], h[:, 1]), 2.0 * np.pi)
    return r, theta
