"""Exact derivation of the 12 basis polynomials of Loop's regular triangle patch.

The regular Loop patch is the quartic three-direction box spline (directions
(1,0), (0,1), (-1,1) of the lattice, each twice). On one "up" triangle
``T = {(u, v) : u, v >= 0, u + v <= 1}`` of the regular triangular lattice it is a
polynomial of total degree 4 in the lattice coordinates (u, v) and depends on 12
control points, the vertices of the 1-neighbourhoods of the corners of T:

    patch(u, v) = sum_k P[OFFSETS[k]] * b_k(u, v),
    b_k(u, v)   = sum_m C[k, m] * u**MONOMIALS[m, 0] * v**MONOMIALS[m, 1].

The coefficient matrix ``C`` (12, 15) is derived here exactly in rationals from the
regular Loop rules alone (no polynomial is copied from the literature); the runtime
(``bclss_runtime.box_spline``) evaluates it without sympy.

Lattice conventions (SPEC section 4; shared with the runtime)
-------------------------------------------------------------
Point (a, b) of the lattice is ``a e1 + b e2`` with ``e1 = (1, 0)``,
``e2 = (1/2, sqrt(3)/2)``; all formulas use lattice coordinates. The six neighbours
of (a, b), counter-clockwise, are (a+1,b), (a,b+1), (a-1,b+1), (a-1,b), (a,b-1),
(a+1,b-1).

OFFSETS order: the three corners of T, then the nine outer points counter-clockwise
around T starting below the corner (0,0)::

    0:(0,0)  1:(1,0)  2:(0,1)
    3:(0,-1) 4:(1,-1) 5:(2,-1) 6:(2,0) 7:(1,1) 8:(0,2) 9:(-1,2) 10:(-1,1) 11:(-1,0)

MONOMIALS order: u**i v**j with i + j <= 4, by total degree, then descending i::

    1, u, v, u^2, uv, v^2, u^3, u^2v, uv^2, v^3, u^4, u^3v, u^2v^2, uv^3, v^4

Down triangles. The down triangle D with corners (1,0), (1,1), (0,1) is the point
reflection ``(a, b) -> (1 - a, 1 - b)`` of T; the lattice, the Loop rules and the box
spline are invariant under it. For a point x = (x1, x2) of D::

    patch(x) = sum_k P[(1, 1) - OFFSETS[k]] * b_k(1 - x1, 1 - x2)

so with ``u = 1 - x1, v = 1 - x2`` first derivatives change sign
(d/dx1 = -d/du, d/dx2 = -d/dv) and second derivatives do not. See
:func:`down_triangle_offsets`. Any other triangle is a lattice translate of T or D.

Derivation
----------
One Loop step (vertex 5/8 + 1/16 per neighbour, edge 3/8, 3/8, 1/8, 1/8) maps the
12-point net of T to the level-1 points forming the 12-point nets of its four
sub-triangles (three up triangles and the central down one, which the reflection above
maps to an up triangle). The limit function is invariant under refinement, so with
``B(x) = C m(x)`` the vector of basis functions and ``phi_s`` the affine map from T
onto sub-triangle s::

    C D_s = S_s^T C,        s = 0..3,

where ``m(phi_s(x)) = D_s m(x)`` and ``S_s`` (12, 12) gives the level-1 net of s from
the level-0 net. Together with the regular limit stencil at the three corners (1/2 for
the vertex, 1/12 per neighbour) this determines C uniquely: the values at all dyadic
points of T follow from the corner values by refinement. The linear system is solved
exactly and checked to have a unique solution.
"""

from functools import lru_cache

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix
from sympy.polys.matrices.sdm import SDM

# The net layout is part of the serialised contract: one definition, in the runtime.
from bclss_runtime.box_spline import MONOMIALS, OFFSETS, down_triangle_offsets

__all__ = [
    "OFFSETS",
    "MONOMIALS",
    "NEIGHBOURS",
    "down_triangle_offsets",
    "box_spline_coefficients",
    "box_spline_coefficients_float",
    "basis_polynomials",
]

#: (6, 2) int64: neighbour directions of a lattice point, counter-clockwise.
NEIGHBOURS = np.array([(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)], dtype=np.int64)

_U, _V = sp.symbols("u v")


def _loop_rule(point):
    """Level-0 weights of the level-1 point ``point`` (level-1 lattice coordinates).

    Returns a dict {level-0 lattice point: Rational weight}.
    """
    A, B = int(point[0]), int(point[1])
    if A % 2 == 0 and B % 2 == 0:  # vertex point: 5/8 p + 1/16 per neighbour
        p = (A // 2, B // 2)
        rule = {p: sp.Rational(5, 8)}
        for d in NEIGHBOURS:
            rule[(p[0] + int(d[0]), p[1] + int(d[1]))] = sp.Rational(1, 16)
        return rule
    # edge point: midpoint of (p, p + d); 3/8 each end, 1/8 each opposite vertex
    for i, d in enumerate(NEIGHBOURS):
        pa, pb = A - int(d[0]), B - int(d[1])
        if pa % 2 == 0 and pb % 2 == 0:
            p = (pa // 2, pb // 2)
            dn, dp = NEIGHBOURS[(i + 1) % 6], NEIGHBOURS[(i - 1) % 6]
            return {
                p: sp.Rational(3, 8),
                (p[0] + int(d[0]), p[1] + int(d[1])): sp.Rational(3, 8),
                (p[0] + int(dn[0]), p[1] + int(dn[1])): sp.Rational(1, 8),
                (p[0] + int(dp[0]), p[1] + int(dp[1])): sp.Rational(1, 8),
            }
    raise AssertionError("unreachable: every odd lattice point is an edge midpoint")


def _subdivision_block(net1):
    """(12, 12) Rational matrix: level-1 points ``net1`` from the level-0 net of T."""
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(OFFSETS)}
    S = sp.zeros(len(net1), len(OFFSETS))
    for r, pt in enumerate(net1):
        for q, w in _loop_rule(pt).items():
            if q not in index:
                raise AssertionError(f"Loop rule for {pt} leaves the 12-point net: {q}")
            S[r, index[q]] += w
    return S


def _monomial_vector(u, v):
    return sp.Matrix([u ** int(i) * v ** int(j) for i, j in MONOMIALS])


def _composition_matrix(map_u, map_v):
    """(15, 15) D with m(map(u, v)) = D m(u, v) for an affine map of degree <= 1."""
    mono = _monomial_vector(_U, _V)
    composed = _monomial_vector(map_u, map_v)
    D = sp.zeros(15, 15)
    gens = [_U ** int(i) * _V ** int(j) for i, j in MONOMIALS]
    for r in range(15):
        poly = sp.Poly(sp.expand(composed[r]), _U, _V)
        for c, g in enumerate(gens):
            D[r, c] = poly.coeff_monomial(g)
    if sp.expand(D * mono - composed) != sp.zeros(15, 1):
        raise AssertionError("composition matrix is wrong")
    return D


def _sub_triangles():
    """The four sub-triangles of T as (level-1 net (12,2), map u, map v).

    The map sends local parameters (u, v) in T to level-0 parameters of T.
    """
    subs = []
    for o in [(0, 0), (1, 0), (0, 1)]:  # up sub-triangles, level-1 origin o
        net1 = np.asarray(o, dtype=np.int64) + OFFSETS
        subs.append((net1, (o[0] + _U) / 2, (o[1] + _V) / 2))
    # central down sub-triangle (1,0),(1,1),(0,1) in level-1 coordinates
    net1 = down_triangle_offsets()
    subs.append((net1, (1 - _U) / 2, (1 - _V) / 2))
    return subs


@lru_cache(maxsize=1)
def _solve():
    """The unique exact C, from the refinement equations and the corner stencils.

    The equations are linear in the 180 entries of C (row-major unknowns c[i, m]) and are
    assembled directly as rows of a rational matrix:
    ``(C D_s - S_s^T C)[i, j] = sum_m c[i, m] D_s[m, j] - sum_l S_s[l, i] c[l, j] = 0``
    and ``(C m(corner))[i] = target[i]``.
    """
    nb, nm = len(OFFSETS), len(MONOMIALS)
    n = nb * nm
    rows = []  # sparse rows {column: QQ value}, column n is the right-hand side

    def add(row, col, value):
        if value != 0:
            row[col] = row.get(col, QQ(0)) + QQ.from_sympy(sp.Rational(value))
            if row[col] == 0:
                del row[col]

    for net1, mu, mv in _sub_triangles():
        S = _subdivision_block(net1)
        D = _composition_matrix(mu, mv)
        for i in range(nb):
            for j in range(nm):
                row = {}
                for m in range(nm):
                    add(row, i * nm + m, D[m, j])
                for l in range(nb):
                    add(row, l * nm + j, -S[l, i])
                rows.append(row)
    # regular limit stencil at the corners: 1/2 vertex + 1/12 per neighbour
    index = {(int(a), int(b)): k for k, (a, b) in enumerate(OFFSETS)}
    for corner in [(0, 0), (1, 0), (0, 1)]:
        target = [sp.Integer(0)] * nb
        target[index[corner]] = sp.Rational(1, 2)
        for d in NEIGHBOURS:
            target[index[(corner[0] + int(d[0]), corner[1] + int(d[1]))]] = sp.Rational(1, 12)
        mono = _monomial_vector(sp.Integer(corner[0]), sp.Integer(corner[1]))
        for i in range(nb):
            row = {}
            for m in range(nm):
                add(row, i * nm + m, mono[m])
            add(row, n, target[i])
            rows.append(row)
    # Exact sparse rational row reduction of [A | rhs] (DomainMatrix over QQ): the
    # solution exists and is unique iff the pivots are exactly the 180 unknown columns.
    augmented = DomainMatrix.from_rep(SDM({r: row for r, row in enumerate(rows) if row}, (len(rows), n + 1), QQ))
    reduced, pivots = augmented.rref()
    if tuple(pivots) != tuple(range(n)):
        raise AssertionError(
            "refinement system is inconsistent" if n in pivots
            else "refinement system does not determine the basis uniquely"
        )
    x = reduced.to_Matrix()[:n, n]
    return sp.ImmutableMatrix(nb, nm, list(x))


def box_spline_coefficients():
    """Exact coefficients of the 12 regular Loop basis polynomials on T.

    Returns
    -------
    C : (12, 15) sympy Matrix of Rationals
        ``b_k(u, v) = sum_m C[k, m] u**MONOMIALS[m,0] v**MONOMIALS[m,1]``; row k belongs
        to the control point ``OFFSETS[k]``.

    Notes
    -----
    SPEC section 4; the polynomials are those tabulated by Stam (1998), derived here
    independently from the regular Loop rules and the regular limit stencil (see the
    module docstring). A fresh mutable copy is returned on every call.

    Examples
    --------
    >>> C = box_spline_coefficients()
    >>> C.shape
    (12, 15)
    >>> sum(C[:, 0])  # partition of unity: constant terms sum to 1
    1
    """
    return sp.Matrix(_solve())


def box_spline_coefficients_float():
    """Coefficients of :func:`box_spline_coefficients` rounded to float64.

    Returns
    -------
    C : (12, 15) float64 numpy array
        Each entry is the correctly rounded value of the exact rational.
    """
    C = _solve()
    return np.array(
        [[float(sp.Rational(C[i, j])) for j in range(15)] for i in range(12)],
        dtype=np.float64,
    )


def basis_polynomials(u=_U, v=_V):
    """The 12 basis polynomials as sympy expressions.

    Parameters
    ----------
    u, v : sympy expressions, optional
        Arguments (default: the symbols ``u``, ``v``).

    Returns
    -------
    b : (12, 1) sympy Matrix
        ``b[k] = b_k(u, v)``.
    """
    return sp.Matrix(_solve()) * _monomial_vector(sp.sympify(u), sp.sympify(v))
