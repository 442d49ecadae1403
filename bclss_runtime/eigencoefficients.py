"""Eigencoefficients ``d = W_n p`` of the 1-rings of extraordinary vertices.

For an interior vertex of valence n with counter-clockwise 1-ring ``p = [p0, p_1..p_n]``
((n+1) x 3) the coefficients of the leading eigenvectors are ``d = W_n p`` (6 x 3,
SPEC section 6): d0 the limit point, d1, d2 the tangents, d3..d5 the quadratic part.
The oriented normal ``nrm = +-(d1 x d2)/|d1 x d2|`` is chosen so that
``h3 = <d3, nrm> >= 0``; ``h = (h3, h4, h5)``, ``rho = |(h4, h5)|``,
``r = rho/(rho + h3)``, ``theta = atan2(h5, h4) mod 2 pi``.

Exactness (SPEC section 6). The new centre and spoke points of a vertex depend only on
its old centre and 1-ring, so ``W p`` evolves as ``lambda_i^m d_i`` whatever lies further
out, *provided the vertex's own spoke rule is used on all its spokes*. With the BCLSS
that fails exactly on spokes to another BCLSS-modified vertex (interior, valence >= 5,
!= 6): that edge takes Loop's plain rule. Its Loop edge point ``3/8 (p0 + p_j) + 1/8
(p_{j-1} + p_{j+1})`` is still a function of the 1-ring, so the level-1 1-ring is
``B p`` with a per-vertex (n+1) x (n+1) operator ``B`` (:func:`first_step_rings`), and
after that step every such vertex has only regular spokes: ``W (B p)`` classifies
exactly without subdividing the mesh.

Everything is vectorised per valence: rings are gathered into ``(G, n+1, 3)`` arrays and
transformed with one einsum per group.
"""

from dataclasses import dataclass

import numpy as np

from .mesh import RingTopology
from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta

__all__ = [
    "RingGroup",
    "RingTopology",
    "ring_groups",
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


@dataclass(frozen=True, eq=False)
class RingGroup:
    """Interior vertices of one valence with their counter-clockwise 1-rings.

    Attributes
    ----------
    n : int
        Valence.
    vertex : (G,) int64 array
    ring : (G,n) int64 array
        Counter-clockwise neighbours (arbitrary start).
    loop_spokes : (G,n) bool array
        Spoke j joins two BCLSS-modified vertices, so it takes Loop's edge rule at the
        first step (always False for ``scheme="loop"`` and for unmodified valences).
    """

    n: int
    vertex: np.ndarray
    ring: np.ndarray
    loop_spokes: np.ndarray

    @property
    def exact_at_level0(self):
        """(G,) bool: no spoke takes Loop's rule, so ``W p`` is exact at level 0."""
        return ~self.loop_spokes.any(axis=1)

    def closed_rings(self):
        """(G, n+1) int64: ``[vertex, ring]``, the column order of ``W``."""
        return np.concatenate([self.vertex[:, None], self.ring], axis=1)


def ring_groups(conn, scheme="bclss", valences=None):
    """Group the interior vertices of a mesh by valence.

    Parameters
    ----------
    conn : MeshConnectivity or RingTopology
        From :func:`~bclss_runtime.mesh.mesh_connectivity` (or any object with
        ``valence``, ``is_boundary_vertex``, ``ring_offsets`` and ``ring`` holding at
        least the rings of the valences asked for).
    scheme : {"bclss", "loop"}
    valences : iterable of int, optional
        Only these valences (default: all).

    Returns
    -------
    groups : dict of int -> RingGroup
        Every interior valence present (6 included unless ``valences`` excludes it),
        ascending.
    """
    interior = ~np.asarray(conn.is_boundary_vertex)
    val = np.asarray(conn.valence)
    modified = interior & np.asarray(is_bclss_modified(val)) if scheme == "bclss" else np.zeros_like(interior)
    off = np.asarray(conn.ring_offsets)
    ring_all = np.asarray(conn.ring)
    present = np.flatnonzero(np.bincount(val[interior]))
    if valences is not None:
        present = np.intersect1d(present, np.asarray(list(valences), dtype=np.int64))
    out = {}
    for n in present:
        n = int(n)
        verts = np.flatnonzero(interior & (val == n))
        ring = np.take(ring_all, off[verts][:, None] + np.arange(n)[None, :])
        loop_spokes = modified[verts][:, None] & modified[ring]
        out[n] = RingGroup(n, verts, ring, loop_spokes)
    return out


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
    SPEC sections 2 and 6. Loop's vertex rule for the centre; for spoke j the BCLSS rule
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
    SPEC section 6: ``d = W_n p``. One einsum for the whole group.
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
    SPEC section 6. Replacing nrm by -nrm negates h; the Gauss curvature sign is
    invariant, and sections 7-8 use this oriented normal.
    """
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
    diff = P[:, 1:] - P[:, :1]
    s = np.sqrt(np.einsum("gic,gic->gi", diff, diff).max(axis=1))
    wscale = np.linalg.norm(np.asarray(W)[3:6], 2)
    flat = ~degenerate & ~(np.sqrt(np.einsum("gi,gi->g", h, h)) > FLAT_RTOL * s * wscale)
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
    SPEC section 5-6: ``c = (1 - r, r cos theta, r sin theta)`` is h scaled by
    ``1/(rho + h3)``.
    """
    h = np.asarray(h, dtype=np.float64)
    rho = np.hypot(h[:, 1], h[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        r = rho / (rho + h[:, 0])
    theta = np.mod(np.arctan2(h[:, 2], h[:, 1]), 2.0 * np.pi)
    return r, theta
