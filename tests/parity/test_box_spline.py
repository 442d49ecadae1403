"""The runtime's numeric box-spline evaluator against the generator's exact basis (sympy)."""

import numpy as np
import pytest
import sympy as sp

from bclss_runtime import box_spline as rt
from generator import box_spline as gen

u, v = sp.symbols("u v")


@pytest.fixture(scope="module")
def coeffs():
    return gen.box_spline_coefficients_float()


@pytest.fixture(scope="module")
def exact_derivatives():
    """(6, 12) sympy polynomials: [val, du, dv, duu, duv, dvv] of each b_k."""
    b = gen.basis_polynomials(u, v)
    return [[sp.diff(bk, u, i, v, j) for bk in b] for i, j in rt.DERIVATIVES]


def test_shipped_coefficients_are_the_generators(tables):
    np.testing.assert_array_equal(tables.dataset("bclss/box_spline/coefficients"), gen.box_spline_coefficients_float())


def test_constants_match_generator():
    assert np.array_equal(rt.OFFSETS, gen.OFFSETS) and rt.OFFSETS.dtype == np.int64
    assert np.array_equal(rt.MONOMIALS, gen.MONOMIALS) and rt.MONOMIALS.dtype == np.int64
    assert np.array_equal(rt.down_triangle_offsets(), gen.down_triangle_offsets())
    assert rt.DERIVATIVES == ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def test_agrees_with_sympy_at_random_points(coeffs, exact_derivatives):
    rng = np.random.default_rng(20261213)
    pts = rng.random((40, 2))
    pts = pts[pts.sum(axis=1) <= 1]
    B = rt.evaluate_basis(coeffs, pts[:, 0], pts[:, 1])
    assert B.shape == (6, len(pts), 12) and B.dtype == np.float64
    for p, (pu, pv) in enumerate(pts):
        sub = {u: sp.Float(pu, 30), v: sp.Float(pv, 30)}
        for r in range(6):
            exact = np.array([float(e.evalf(30, subs=sub)) for e in exact_derivatives[r]])
            np.testing.assert_allclose(B[r, p], exact, rtol=0, atol=1e-14)


