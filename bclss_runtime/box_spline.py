"""Evaluation of Loop's regular triangle patch (quartic three-direction box spline).

The 12 basis polynomials are stored as a coefficient table ``coeffs`` (12, 15), derived
exactly by ``generator.box_spline`` and shipped as ``/bclss/box_spline/coefficients``
together with ``OFFSETS`` and ``MONOMIALS``. This module only evaluates that table
(numpy only; it never imports sympy or the generator):

    patch(u, v) = sum_k P[OFFSETS[k]] * b_k(u, v),
    b_k(u, v)   = sum_m coeffs[k, m] * u**MONOMIALS[m, 0] * v**MONOMIALS[m, 1],

on the up triangle T with corners (0,0), (1,0), (0,1), (u, v) in lattice coordinates
(point = u e1 + v e2, e1 = (1, 0), e2 = (1/2, sqrt(3)/2)).

OFFSETS order (lattice points)::

    0:(0,0)  1:(1,0)  2:(0,1)
    3:(0,-1) 4:(1,-1) 5:(2,-1) 6:(2,0) 7:(1,1) 8:(0,2) 9:(-1,2) 10:(-1,1) 11:(-1,0)

MONOMIALS order: 1, u, v, u^2, uv, v^2, u^3, u^2v, uv^2, v^3, u^4, u^3v, u^2v^2, uv^3, v^4.

Down triangles: the down triangle with corners (1,0), (1,1), (0,1) is the point
reflection (a, b) -> (1 - a, 1 - b) of T. At its point (x1, x2) use
``u = 1 - x1, v = 1 - x2`` and the net :func:`down_triangle_offsets`; then
d/dx1 = -d/du, d/dx2 = -d/dv, and second derivatives are unchanged.
"""

import numpy as np

from .errors import TableError

__all__ = [
    "OFFSETS",
    "MONOMIALS",
    "DERIVATIVES",
    "down_triangle_offsets",
    "evaluate_basis",
]

#: (12, 2) int64: lattice points of the 12-point net of T (same as the generator's).
OFFSETS = np.array(
    [(0, 0), (1, 0), (0, 1),
     (0, -1), (1, -1), (2, -1), (2, 0), (1, 1), (0, 2), (-1, 2), (-1, 1), (-1, 0)],
    dtype=np.int64,
)

#: (15, 2) int64: exponents (i, j) of the monomials u**i v**j.
MONOMIALS = np.array([(d - j, j) for d in range(5) for j in range(d + 1)], dtype=np.int64)

#: Names of the rows of :func:`evaluate_basis`, in order: (order in u, order in v).
DERIVATIVES = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def down_triangle_offsets():
    """Net of the down triangle with corners (1,0), (1,1), (0,1).

    Returns
    -------
    offsets : (12, 2) int64 numpy array
        ``(1, 1) - OFFSETS``: row k is the lattice point whose control value multiplies
        ``b_k(1 - x1, 1 - x2)`` at the point (x1, x2) of the down triangle.

    Notes
    -----
    Point reflection ``(a, b) -> (1 - a, 1 - b)`` maps the down triangle onto T; the
    box spline is invariant under it. With ``u = 1 - x1``, ``v = 1 - x2``:
    ``d/dx1 = -d/du``, ``d/dx2 = -d/dv``; second derivatives keep their sign.
    docs/eigenfunctions_and_charts.md.

    Examples
    --------
    >>> down_triangle_offsets()[:3].tolist()
    [[1, 1], [0, 1], [1, 0]]
    """
    return np.array([1, 1], dtype=np.int64) - OFFSETS


def _powers(t):
    """(3, 5, k): d^r/dt^r t**i for r = 0..2, i = 0..4."""
    k = t.shape[0]
    out = np.zeros((3, 5, k), dtype=np.float64)
    p = np.ones((5, k), dtype=np.float64)
    for i in range(1, 5):
        p[i] = p[i - 1] * t
    for i in range(5):
        out[0, i] = p[i]
        if i >= 1:
            out[1, i] = i * p[i - 1]
        if i >= 2:
            out[2, i] = i * (i - 1) * p[i - 2]
    return out


def evaluate_basis(coeffs, u, v):
    """Values and derivatives up to order 2 of the 12 basis functions.

    Parameters
    ----------
    coeffs : (12, 15) array_like of float
        Coefficient table, row k for control point ``OFFSETS[k]``, columns in
        ``MONOMIALS`` order (``/bclss/box_spline/coefficients``).
    u, v : (k,) array_like of float
        Lattice parameters of the k evaluation points; scalars count as k = 1. Points
        outside T give the polynomial continuation, not the box spline.

    Returns
    -------
    B : (6, k, 12) float64 numpy array
        ``B[r, i, j]`` is the derivative ``DERIVATIVES[r]`` of ``b_j`` at point i, rows
        ordered [value, d/du, d/dv, d2/du2, d2/dudv, d2/dv2]; derivatives with respect
        to the lattice coordinates u, v. The patch and its derivatives are
        ``B @ P[OFFSETS]`` for control values P.

    Raises
    ------
    TableError
        If ``coeffs`` does not have shape (12, 15) or is not finite.
    ValueError
        If u and v are not 1-D arrays of equal length.

    Notes
    -----
    docs/eigenfunctions_and_charts.md; Stam (1998) tabulates the same 12 polynomials.

    Examples
    --------
    >>> C = np.zeros((12, 15)); C[:, 0] = 1 / 12
    >>> evaluate_basis(C, [0.25], [0.5]).shape
    (6, 1, 12)
    """
    coeffs = np.asarray(coeffs, dtype=np.float64)
    if coeffs.shape != (12, 15):
        raise TableError(f"box-spline coefficient table has shape {coeffs.shape}, expected (12, 15)")
    if not np.all(np.isfinite(coeffs)):
        raise TableError("box-spline coefficient table contains non-finite values")
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if u.ndim != 1 or u.shape != v.shape:
        raise ValueError(f"u and v must be 1-D of equal length, got shapes {u.shape} and {v.shape}")
    pu, pv = _powers(u), _powers(v)
    i, j = MONOMIALS[:, 0], MONOMIALS[:, 1]
    # M[r, m, point]: derivative DERIVATIVES[r] of monomial m
    M = np.stack([pu[a][i] * pv[b][j] for a, b in DERIVATIVES])
    return np.einsum("rmp,km->rpk", M, coeffs)
