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
into ``(G, n+1, 3)`` arrays and transformed with one batched product per group; the
ring-major variants at the end of this module take ``(n+1, G, 3)`` arrays and give the
same bits with one product per block of rings. The mathematics:
docs/classification.md.

Scale. The normal and the flatness test are computed on rings rescaled by a power of two
per vertex (exact in floating point), so a mesh gives the same classes at every finite
scale (1e-300 .. 1e300): the cross product ``d1 x d2`` and the squared ring radius would
otherwise overflow above about 1e77 or underflow below 1e-77.
"""

from functools import lru_cache

import numpy as np

from .row_copy import put_rows
from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta

__all__ = [
    "first_step_rings",
    "ring_coefficients",
    "oriented_normal_components",
    "polar_coordinates",
    "DEGENERATE_RTOL",
    "FLAT_RTOL",
    "ROUNDING",
]

DEGENERATE_RTOL = 1e-10
"""Tangent plane degenerate if ``|d1 x d2| <= DEGENERATE_RTOL (|d1|^2 + |d2|^2)`` (or
within the rounding floor, :data:`ROUNDING`)."""

FLAT_RTOL = 1e-10
"""Flat if ``|h| <= FLAT_RTOL * s * |W[3:6]|_2``, s the ring radius ``max |p_i - p0|`` (or
within the rounding floor, :data:`ROUNDING`)."""

ROUNDING = 2.0**-50
"""Rounding floor per term: ``d_i = W_i p`` is taken to err by up to
``nu_i = ROUNDING (n+1) |W_i|_1 R``, R the ring's size ``|p0|_inf + max |p_i - p0|_inf``
(8 unit roundoffs per term: the stored W's own rounding, the product's, and for level-1
rings that of ``B p``). A cross product or an h not above the error these bounds allow is
zero: a 1-ring collapsed onto one point is degenerate wherever it lies."""


@lru_cache(maxsize=None)
def _first_step_matrices(n):
    """(B_bclss, B_loop): (n+1) x (n+1) one-step maps of a closed 1-ring (read-only, cached)."""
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
    Bb.setflags(write=False)
    Bl.setflags(write=False)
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
        ``|d1 x d2| <= DEGENERATE_RTOL (|d1|^2 + |d2|^2) + c_nu`` (tangents parallel or
        vanishing), ``c_nu = 2 (nu_1 |d2| + nu_2 |d1| + nu_1 nu_2)`` the rounding error
        the cross product may carry (:data:`ROUNDING`).
    flat : (G,) bool array
        ``|h| <= FLAT_RTOL s |W[3:6]|_2 + 2 (|nu_3..5| + |d3..5| c_nu / |d1 x d2|)`` with s
        the ring radius (no class): beyond the ring's size, h must exceed the rounding
        error of d3..5 and of the normal.

    Notes
    -----
    docs/classification.md. Replacing nrm by -nrm negates h; the Gauss curvature sign is
    invariant, and sections 7-8 use this oriented normal.
    """
    # rescale each vertex's data by a power of two (exact) to ring radius in [0.5, 1)
    diff = P[:, 1:] - P[:, :1]
    with np.errstate(invalid="ignore"):
        big = np.abs(diff).max(axis=(1, 2))
    e = _exponent(big)
    diff = np.ldexp(diff, -e[:, None, None])
    s = np.sqrt(np.einsum("gic,gic->gi", diff, diff).max(axis=1))
    return _oriented(d, e, s, W, size=np.abs(P[:, 0]).max(axis=1) + big)


def _exponent(big):
    """Per vertex the power of two e with ``big / 2**e`` in [0.5, 1) (1 for 0, inf, NaN)."""
    _, e = np.frexp(np.where(np.isfinite(big) & (big > 0), big, 1.0))
    return e


def _powers(e):
    """``(2**-e, 2**e)`` as float64 arrays, or None if one is not a double (``|e| > 1022``).

    ``x * 2.0**k`` is ``np.ldexp(x, k)`` bit for bit whenever ``2.0**k`` is a double (both
    are one correctly rounded operation), and several times faster.
    """
    if e.size and (int(e.min()) < -1022 or int(e.max()) > 1022):
        return None
    return np.ldexp(1.0, -e), np.ldexp(1.0, e)


def _norm3(x):
    """``np.linalg.norm(x, axis=1)`` of a (G, 3) array, bit for bit, without its generic reduction."""
    return np.sqrt((x[:, 0] * x[:, 0] + x[:, 1] * x[:, 1]) + x[:, 2] * x[:, 2])


def _max3(x):
    """``x.max(axis=1)`` of a (G, 3) array without NaN."""
    return np.maximum(np.maximum(x[:, 0], x[:, 1]), x[:, 2])


def _oriented(d, e, s, W, wscale=None, size=None):
    """:func:`oriented_normal_components` given the scale exponents e and scaled radii s.

    ``wscale`` is ``|W[3:6]|_2`` (computed if not given); ``size`` (G,) the rings' sizes R
    unscaled (:data:`ROUNDING`).
    """
    pw = _powers(e)
    d = np.ldexp(d, -e[:, None, None]) if pw is None else d * pw[0][:, None, None]
    c = np.cross(d[:, 1], d[:, 2])
    cn = np.sqrt(np.einsum("gc,gc->g", c, c))
    dn = np.sqrt(np.einsum("gic,gic->gi", d[:, 1:6], d[:, 1:6]))  # |d1| .. |d5|
    Wa = np.asarray(W)
    nu = (ROUNDING * Wa.shape[1] * np.abs(Wa[1:6]).sum(axis=1)) * (
        np.ldexp(size, -e) if pw is None else size * pw[0])[:, None]
    c_nu = 2.0 * (nu[:, 0] * dn[:, 1] + nu[:, 1] * dn[:, 0] + nu[:, 0] * nu[:, 1])
    scale = np.einsum("gic,gic->g", d[:, 1:3], d[:, 1:3])
    degenerate = ~(cn > DEGENERATE_RTOL * scale + c_nu)
    with np.errstate(invalid="ignore", divide="ignore"):
        nrm = c / cn[:, None]
    if degenerate.any():
        nrm[degenerate] = np.nan
    h = np.einsum("gic,gc->gi", d[:, 3:6], nrm)
    sign = np.where(h[:, 0] < 0, -1.0, 1.0)[:, None]
    nrm *= sign
    h *= sign
    if wscale is None:
        wscale = np.linalg.norm(np.asarray(W)[3:6], 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        h_nu = 2.0 * (_norm3(nu[:, 2:]) + _norm3(dn[:, 2:]) * c_nu / cn)
    flat = ~degenerate & ~(np.sqrt(np.einsum("gi,gi->g", h, h)) > FLAT_RTOL * s * wscale + h_nu)
    if pw is None:
        h = np.ldexp(h, e[:, None])
    else:
        h *= pw[1][:, None]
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


# -- ring-major layout ------------------------------------------------------------------
# The same computations on rings stored ring-major, X[i, g] = p_i of vertex g, (n+1, G, 3):
# a group's rings are gathered in this layout directly, and one matrix product then
# serves a whole block of vertices. Every result is bit-identical to the functions
# above on P = X.transpose(1, 0, 2) (tests/runtime/test_eigencoefficients.py).

_PRODUCT_SIZE = 1 << 19  # multiply-adds per merged product: BLAS stays single-threaded
_PLANS = {}  # matrix -> (the matrix multiplied, rings per product), or None: ring by ring


def block_size(A):
    """Rings per merged product of ``A`` (:func:`ring_major_matmul`).

    A matrix of an odd number of rows counts one row more: it may be multiplied with a
    zero row appended (:func:`_merge_plan`).
    """
    r, K = A.shape
    return max(64, min(4096, _PRODUCT_SIZE // (3 * (r + r % 2) * K)))


def _merged_agrees(Am, A, B):
    """Does one product of ``Am`` over B rings give np.matmul's per-ring bits of ``A``?

    np.matmul(A, P) multiplies ring by ring (one small BLAS call each); ``Am @ X`` over a
    block of B rings is one larger call, whose kernel may sum in another order. Compared
    on random rings of mixed magnitudes, at the size that will be used (BLAS picks its
    kernels by size). ``Am`` is ``A``, or ``A`` with a zero row appended (its first rows
    are then compared).
    """
    r, K = A.shape
    rng = np.random.default_rng(1)
    P = rng.standard_normal((2 * B, K, 3)) * np.exp2(rng.integers(-30, 31, (2 * B, 1, 1)))
    X = np.ascontiguousarray(P.transpose(1, 0, 2)).reshape(K, -1)
    Y = np.empty((Am.shape[0], 6 * B))
    np.matmul(Am, X[:, :3 * B], out=Y[:, :3 * B])  # strided, as ring_major_matmul calls it
    merged = Y[:r, :3 * B].reshape(r, B, 3).transpose(1, 0, 2)
    return bool(np.array_equal(np.matmul(A, P[:B]), merged))


def _merge_plan(A, probe=True):
    """How :func:`ring_major_matmul` multiplies blocks of rings by ``A``: ``(Am, B)`` or None.

    ``Am`` is ``A`` itself if a product over B = :func:`block_size` rings gives the per-ring
    bits (:func:`_merged_agrees`), else, for an odd number of rows, ``A`` with a zero row
    appended if that one does (on OpenBLAS an odd row count often takes another kernel
    for its last row, an even one the per-ring order); None: ring by ring. Decided once
    per matrix; ``probe=False`` only looks the decision up (None if not yet made).
    """
    key = (A.shape, A.tobytes())
    if key in _PLANS or not probe:
        return _PLANS.get(key)
    B = block_size(A)
    plan = None
    if _merged_agrees(A, A, B):
        plan = (A, B)
    elif A.shape[0] % 2:
        Am = np.concatenate([A, np.zeros((1, A.shape[1]))])
        if _merged_agrees(Am, A, B):
            plan = (Am, B)
    _PLANS[key] = plan
    return plan


def ring_major_matmul(A, X):
    """``A`` applied to every ring of a ring-major batch.

    Parameters
    ----------
    A : (r, K) float64 array
    X : (K, G, 3) float64 array

    Returns
    -------
    Y : (r, G, 3) float64 array
        Bit-identical to ``np.matmul(A, X.transpose(1, 0, 2)).transpose(1, 0, 2)``: whole
        blocks of :func:`block_size` rings in one product where :func:`_merge_plan` found
        that this gives the per-ring bits; a rest of at least a sixth of a block also in
        one product of that size (zero-padded), a smaller rest ring by ring.
    """
    A = np.ascontiguousarray(A, dtype=np.float64)
    r = A.shape[0]
    K, G, _ = X.shape
    B = block_size(A)
    rest_min = max(64, B // 6)  # below this a padded product costs more than ring by ring
    plan = _merge_plan(A, probe=G >= B) if G >= rest_min else None
    Am = A if plan is None else plan[0]
    Y = np.empty((Am.shape[0], G, 3))
    if plan is None:
        Y[...] = np.matmul(A, np.ascontiguousarray(X.transpose(1, 0, 2))).transpose(1, 0, 2)
        return Y
    X2 = np.ascontiguousarray(X).reshape(K, 3 * G)
    Y2 = Y.reshape(Am.shape[0], 3 * G)
    full = G - G % B
    for s in range(0, 3 * full, 3 * B):
        np.matmul(Am, X2[:, s:s + 3 * B], out=Y2[:, s:s + 3 * B])
    rest = G - full
    if rest >= rest_min:
        pad = np.zeros((K, 3 * B))
        pad[:, :3 * rest] = X2[:, 3 * full:]
        Y2[:, 3 * full:] = np.matmul(Am, pad)[:, :3 * rest]
    elif rest:
        P = np.ascontiguousarray(X[:, full:].transpose(1, 0, 2))
        Y[:r, full:] = np.matmul(A, P).transpose(1, 0, 2)
    return Y[:r]


def ring_major_first_step(X, loop_spokes, scheme="bclss"):
    """:func:`first_step_rings` of ring-major rings: X (n+1, G, 3) -> (n+1, G, 3).

    ``loop_spokes`` is ring-major too, (n, G): ``loop_spokes[j, g]`` for spoke j of
    vertex g.
    """
    n = X.shape[0] - 1
    Bb, Bl = _first_step_matrices(n)
    if scheme == "loop":
        Bb = Bl
    out = ring_major_matmul(Bb, X)
    ls = np.asarray(loop_spokes, dtype=bool)
    if scheme != "loop" and ls.any():
        rows = np.flatnonzero(ls.any(axis=0))
        if 2 * rows.size > ls.shape[1]:
            alt = ring_major_matmul(Bl[1:], X)
            put_rows(out[1:], np.flatnonzero(ls), alt, 3, gather=True)  # spoke j of vertex g: row j G + g
        else:
            alt = ring_major_matmul(Bl[1:], X[:, rows])
            sel = ls[:, rows][:, :, None]
            out[1:, rows] = np.where(sel, alt, out[1:, rows])
    return out


def ring_major_coefficients(X, W):
    """:func:`ring_coefficients` of ring-major rings: (G, m, 3) float64, as there."""
    return np.ascontiguousarray(ring_major_matmul(W, X).transpose(1, 0, 2))


def ring_major_normal_components(d, X, W, wscale=None):
    """:func:`oriented_normal_components` with the rings X ring-major (n+1, G, 3).

    ``wscale``: ``np.linalg.norm(W[3:6], 2)``, if the caller has it (one SVD per valence).
    """
    diff = X[1:] - X[0]
    with np.errstate(invalid="ignore"):
        m = np.maximum(diff.max(axis=0), -diff.min(axis=0))  # max |diff| over the ring
        big = np.maximum(np.maximum(m[:, 0], m[:, 1]), m[:, 2])
    e = _exponent(big)
    pw = _powers(e)
    if pw is None:
        np.ldexp(diff, -e[None, :, None], out=diff)
    else:
        diff *= pw[0][None, :, None]
    s = np.sqrt(np.einsum("igc,igc->ig", diff, diff).max(axis=0))
    return _oriented(d, e, s, W, wscale, size=_max3(np.abs(X[0])) + big)
