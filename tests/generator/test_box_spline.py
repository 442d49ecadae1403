"""Exact tests of the derived regular Loop (quartic box-spline) basis, SPEC section 4.

Independent truth: the box spline itself, evaluated exactly at rational points by the
de Boor-Hoellig recurrence (no subdivision involved), plus identities that hold for
the box spline (partition of unity, linear precision, f + h^2/8 Laplacian(f) for cubic
data, C2 across edges, the limit stencil, symmetry).
"""

from fractions import Fraction
from functools import lru_cache
import random

import numpy as np
import pytest
import sympy as sp

from generator.box_spline import (
    MONOMIALS,
    NEIGHBOURS,
    OFFSETS,
    basis_polynomials,
    box_spline_coefficients,
    box_spline_coefficients_float,
    down_triangle_offsets,
)

u, v = sp.symbols("u v")
x1, x2 = sp.symbols("x1 x2")
R = sp.Rational


@pytest.fixture(scope="module")
def C():
    return box_spline_coefficients()


@pytest.fixture(scope="module")
def b(C):
    return basis_polynomials(u, v)


def _offset_index():
    return {(int(a), int(c)): k for k, (a, c) in enumerate(OFFSETS)}


# ---------------------------------------------------------------- tables and layout


def test_layout():
    assert OFFSETS.shape == (12, 2) and OFFSETS.dtype == np.int64
    assert MONOMIALS.shape == (15, 2) and MONOMIALS.dtype == np.int64
    # the 12 points are the vertices of the 1-neighbourhoods of the corners of T
    expected = set()
    for c in [(0, 0), (1, 0), (0, 1)]:
        expected.add(c)
        expected.update((c[0] + int(d[0]), c[1] + int(d[1])) for d in NEIGHBOURS)
    assert set(map(tuple, OFFSETS.tolist())) == expected and len(expected) == 12
    assert MONOMIALS.tolist()[:6] == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert sorted(map(tuple, MONOMIALS.tolist())) == sorted(
        (i, j) for i in range(5) for j in range(5) if i + j <= 4
    )
    assert down_triangle_offsets().tolist() == [[1 - a, 1 - c] for a, c in OFFSETS.tolist()]


def test_exact_rational_coefficients(C):
    assert C.shape == (12, 15)
    assert all(isinstance(c, sp.Rational) for c in C)
    # all denominators divide 24
    assert all((24 * c).is_integer for c in C)


def test_float_table_is_correctly_rounded(C):
    Cf = box_spline_coefficients_float()
    assert Cf.shape == (12, 15) and Cf.dtype == np.float64
    for i in range(12):
        for j in range(15):
            exact = Fraction(int(C[i, j].p), int(C[i, j].q))
            assert Cf[i, j] == float(exact)  # correctly rounded
            assert abs(Fraction(Cf[i, j]) - exact) <= Fraction(1, 10**16)


# ---------------------------------------------------------------- independent truth


@lru_cache(maxsize=None)
def _box(dirs, x):
    """Box spline M_dirs(x) at a generic point by the de Boor-Hoellig recurrence.

    (n - 2) M_X(x) = sum_xi t_xi M_{X\\xi}(x) + (1 - t_xi) M_{X\\xi}(x - xi), x = X t.
    Valid off the knot lines, where degenerate (non-spanning) terms vanish.
    """
    n = len(dirs)
    pair = next(
        ((i, j) for i in range(n) for j in range(i + 1, n)
         if dirs[i][0] * dirs[j][1] - dirs[i][1] * dirs[j][0] != 0),
        None,
    )
    if pair is None:
        return Fraction(0)  # a measure on a line; zero off the knot lines
    i, j = pair
    (a, c), (bb, d) = dirs[i], dirs[j]
    det = a * d - c * bb
    s = (x[0] * d - x[1] * bb) / det
    t = (a * x[1] - c * x[0]) / det
    if n == 2:
        return Fraction(1, abs(det)) if (0 <= s < 1 and 0 <= t < 1) else Fraction(0)
    coef = [Fraction(0)] * n
    coef[i], coef[j] = s, t
    total = Fraction(0)
    for k in range(n):
        rest = tuple(sorted(dirs[:k] + dirs[k + 1:]))
        shifted = (x[0] - dirs[k][0], x[1] - dirs[k][1])
        total += coef[k] * _box(rest, x) + (1 - coef[k]) * _box(rest, shifted)
    return total / (n - 2)


#: Loop's regular basis function at lattice point c is M(x - c + (0, 2)), with
#: directions e1, e2 and (-1, 1) each twice (zonotope centre (0, 2)).
_DIRS = tuple(sorted([(1, 0), (1, 0), (0, 1), (0, 1), (-1, 1), (-1, 1)]))


def _random_interior_points(count, seed):
    rng = random.Random(seed)
    pts = []
    while len(pts) < count:
        p = Fraction(rng.randint(1, 96), 97)
        q = Fraction(rng.randint(1, 96), 97)
        if p + q < 1:
            pts.append((p, q))
    return pts


def test_recurrence_is_a_partition_of_unity():
    # sanity check of the reference itself: sum over all translates is 1
    for p, q in _random_interior_points(2, seed=1):
        total = sum(
            _box(_DIRS, (p - a, q - c + 2)) for a in range(-3, 4) for c in range(-3, 4)
        )
        assert total == 1


def test_agrees_with_box_spline_definition(b):
    for p, q in _random_interior_points(6, seed=2):
        for k, (a, c) in enumerate(OFFSETS.tolist()):
            ref = _box(_DIRS, (p - a, q - c + 2))
            val = b[k].subs({u: R(p.numerator, p.denominator), v: R(q.numerator, q.denominator)})
            assert val == R(ref.numerator, ref.denominator), (k, p, q)


# ---------------------------------------------------------------- identities


def test_partition_of_unity(b):
    assert sp.expand(sum(b)) == 1


def test_linear_precision(b):
    alpha, beta, gamma = sp.symbols("alpha beta gamma")
    patch = sum((alpha + beta * a + gamma * c) * b[k] for k, (a, c) in enumerate(OFFSETS.tolist()))
    assert sp.expand(patch - (alpha + beta * u + gamma * v)) == 0


def _cartesian(a, c, h):
    """Cartesian position of lattice point (a, c) on the lattice of edge length h."""
    return h * (a + c / sp.Integer(2)), h * sp.sqrt(3) / 2 * c


def _check_laplacian_rule(b, degree):
    """Data sampled from the general polynomial f of this degree: patch = f + h^2/8 Lap f."""
    X, Y, h = sp.symbols("X Y h", real=True)
    monos = [X**i * Y**j for i in range(degree + 1) for j in range(degree + 1 - i)]
    coeffs = sp.symbols(f"c0:{len(monos)}")
    f = sum(cf * m for cf, m in zip(coeffs, monos))
    target = f + h**2 / 8 * (sp.diff(f, X, 2) + sp.diff(f, Y, 2))
    patch = 0
    for k, (a, c) in enumerate(OFFSETS.tolist()):
        px, py = _cartesian(sp.Integer(a), sp.Integer(c), h)
        patch += f.subs({X: px, Y: py}, simultaneous=True) * b[k]
    qx, qy = _cartesian(u, v, h)
    assert sp.expand(patch - target.subs({X: qx, Y: qy}, simultaneous=True)) == 0


def test_quadratic_data_gives_f_plus_h2_over_8_laplacian(b):
    _check_laplacian_rule(b, 2)


def test_cubic_data_gives_f_plus_h2_over_8_laplacian(b):
    _check_laplacian_rule(b, 3)


def test_quartic_data_breaks_the_laplacian_rule(b):
    # the rule is exact up to cubics only: check that the test above can fail
    with pytest.raises(AssertionError):
        _check_laplacian_rule(b, 4)


def test_limit_stencil_at_corners(b):
    index = _offset_index()
    for corner in [(0, 0), (1, 0), (0, 1)]:
        expected = [0] * 12
        expected[index[corner]] = R(1, 2)
        for d in NEIGHBOURS:
            expected[index[(corner[0] + int(d[0]), corner[1] + int(d[1]))]] = R(1, 12)
        assert list(b.subs({u: corner[0], v: corner[1]})) == expected


def test_non_negative_on_T(C):
    Cq = [[Fraction(int(c.p), int(c.q)) for c in C.row(k)] for k in range(12)]
    N = 24
    for i in range(N + 1):
        for j in range(N + 1 - i):
            p, q = Fraction(i, N), Fraction(j, N)
            mono = [p**int(a) * q**int(c) for a, c in MONOMIALS]
            vals = [sum(ck * m for ck, m in zip(row, mono)) for row in Cq]
            assert min(vals) >= 0, (p, q)
            assert sum(vals) == 1


def _relabel_check(b, mapping):
    """b_k(mapping(u, v)) == b_j(u, v) where mapping(OFFSETS[j]) == OFFSETS[k]."""
    index = _offset_index()
    mu, mv = mapping(u, v)
    for j, (a, c) in enumerate(OFFSETS.tolist()):
        k = index[tuple(int(t) for t in mapping(a, c))]
        assert sp.expand(b[k].subs({u: mu, v: mv}, simultaneous=True) - b[j]) == 0


def test_rotation_symmetry(b):
    # rotation by 120 degrees about the centroid of T: (a, b) -> (1 - a - b, a)
    _relabel_check(b, lambda a, c: (1 - a - c, a))


def test_mirror_symmetry(b):
    # reflection in the line u = v: (a, b) -> (b, a)
    _relabel_check(b, lambda a, c: (c, a))


# ---------------------------------------------------------------- C2 across edges


def _patch_up(b, P, origin):
    """Up triangle at origin, in global lattice coordinates (x1, x2)."""
    o = np.asarray(origin)
    return sum(
        P[tuple(int(t) for t in o + off)] * b[k].subs({u: x1 - o[0], v: x2 - o[1]}, simultaneous=True)
        for k, off in enumerate(OFFSETS)
    )


def _patch_down(b, P, origin):
    """Down triangle origin + {(1,0),(1,1),(0,1)}, via the point reflection."""
    o = np.asarray(origin)
    return sum(
        P[tuple(int(t) for t in o + off)]
        * b[k].subs({u: 1 - (x1 - o[0]), v: 1 - (x2 - o[1])}, simultaneous=True)
        for k, off in enumerate(down_triangle_offsets())
    )


class _Symbols(dict):
    def __missing__(self, key):
        self[key] = sp.Symbol(f"P_{key[0]}_{key[1]}")
        return self[key]


#: (down-triangle origin, a point on the shared edge, edge direction)
_EDGES = [((0, 0), (1, 0), (-1, 1)), ((0, -1), (0, 0), (1, 0)), ((-1, 0), (0, 0), (0, 1))]


@pytest.mark.parametrize("down_origin, start, direction", _EDGES)
def test_c2_across_edges_of_T(b, down_origin, start, direction):
    P = _Symbols()
    g = sp.expand(_patch_up(b, P, (0, 0)) - _patch_down(b, P, down_origin))
    t = sp.Symbol("t")
    on_edge = {x1: start[0] + t * direction[0], x2: start[1] + t * direction[1]}
    for i in range(3):
        for j in range(3 - i):
            d = sp.diff(g, x1, i, x2, j)
            assert sp.expand(d.subs(on_edge, simultaneous=True)) == 0, (i, j)
    # and not C3: some third derivative jumps (the test is not vacuous)
    jumps = [sp.expand(sp.diff(g, x1, i, x2, 3 - i).subs(on_edge, simultaneous=True)) for i in range(4)]
    assert any(jv != 0 for jv in jumps)


def test_basis_polynomials_are_a_partition_of_unity_and_match_the_coefficients():
    """sum of the 12 basis polynomials = 1 identically; their monomial coefficients are the
    exact table and its float copy."""
    polys = basis_polynomials()
    assert len(polys) == 12 and sp.expand(sum(polys) - 1) == 0
    C = box_spline_coefficients()
    Cf = box_spline_coefficients_float()
    assert np.array_equal(np.array(C, dtype=float), Cf)
    for i, p in enumerate(polys):
        poly = sp.Poly(sp.expand(p), u, v)
        for j, (a, b) in enumerate(MONOMIALS):
            assert poly.coeff_monomial(u**int(a) * v**int(b)) == C[i, j]
