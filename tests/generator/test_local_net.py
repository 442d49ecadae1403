"""The local net and its subdivision matrices (SPEC sections 1-2)."""

import numpy as np
import pytest
import sympy as sp

from generator.local_net import (
    net_size,
    neighbours,
    point_index,
    spline_ring_matrix,
    subdivision_matrix_float,
    subdivision_matrix_sympy,
    two_ring_matrix,
)


@pytest.mark.parametrize("n", [5, 7])
def test_ring1_neighbours_follow_spec_order(n):
    # neighbours of p_j ccw: p0, p_{j-1}, r_{j-1}, q_j, r_j, p_{j+1} (cyclic shift allowed)
    for s in range(n):
        got = [point_index(n, *p) for p in neighbours(n, (1, 0, s))]
        p = lambda t: 1 + (t % n)
        q = lambda t: 1 + n + (t % n)
        r = lambda t: 1 + 2 * n + (t % n)
        want = [0, p(s - 1), r(s - 1), q(s), r(s), p(s + 1)]
        k = got.index(0)
        assert got[k:] + got[:k] == want


@pytest.mark.parametrize("n", [3, 5, 6, 7])
@pytest.mark.parametrize("scheme", ["loop", "bclss"])
def test_rows_sum_to_one_exactly(n, scheme):
    for rings_out in (2, 3):
        M = subdivision_matrix_sympy(n, scheme, rings_out)
        for i in range(M.rows):
            total = sum(M.row(i))
            if total.is_Rational:  # dyadic Loop rows: exactly 1
                assert total == 1
            else:  # rows with cos(2 pi m/n): an algebraic number, zero to 60 digits
                assert abs(sp.N(total - 1, 60)) < sp.Float("1e-55")


@pytest.mark.parametrize("n", [5, 7, 12])
def test_loop_rules_exactly_on_two_ring(n):
    A = subdivision_matrix_sympy(n, "loop", 2)
    lam = sp.Rational(3, 8) + sp.cos(2 * sp.pi / n) / 4
    beta = (sp.Rational(5, 8) - lam**2) / n
    assert sp.simplify(A[0, 0] - (1 - n * beta)) == 0
    # spoke point: 3/8 p0 + 3/8 p_j + 1/8 (p_{j-1} + p_{j+1})
    row = {c: A[1, c] for c in range(A.cols) if A[1, c] != 0}
    assert row == {0: sp.Rational(3, 8), 1: sp.Rational(3, 8), 2: sp.Rational(1, 8), n: sp.Rational(1, 8)}
    # q'_j: 5/8 p_j + 1/16 (p0, p_{j-1}, p_{j+1}, r_{j-1}, q_j, r_j)
    j = 2
    row = {c: A[n + j, c] for c in range(A.cols) if A[n + j, c] != 0}
    sixteenth = sp.Rational(1, 16)
    assert row == {0: sixteenth, j: sp.Rational(5, 8), j - 1: sixteenth, j + 1: sixteenth,
                   n + j: sixteenth, 2 * n + j - 1: sixteenth, 2 * n + j: sixteenth}
    # r'_j: 3/8 (p_j + p_{j+1}) + 1/8 (p0 + r_j)
    row = {c: A[2 * n + j, c] for c in range(A.cols) if A[2 * n + j, c] != 0}
    assert row == {j: sp.Rational(3, 8), j + 1: sp.Rational(3, 8), 0: sp.Rational(1, 8), 2 * n + j: sp.Rational(1, 8)}


@pytest.mark.parametrize("n", [5, 7, 9])
def test_bclss_spoke_rule(n):
    A = subdivision_matrix_sympy(n, "bclss", 2)
    lam = sp.Rational(3, 8) + sp.cos(2 * sp.pi / n) / 4
    for j in range(n):
        assert A[1 + j, 0] == sp.Rational(3, 8)
        for i in range(n):
            m = (i - j) % n
            want = (sp.Rational(5, 8) + 2 * lam * sp.cos(2 * sp.pi * m / n)
                    + 2 * lam**2 * sp.cos(4 * sp.pi * m / n)) / n
            assert abs(float(A[1 + j, 1 + i] - want)) < 1e-15
        assert all(A[1 + j, c] == 0 for c in range(n + 1, A.cols))
    # every other row is Loop's
    L = subdivision_matrix_sympy(n, "loop", 2)
    assert A[n + 1:, :] == L[n + 1:, :] and A[0, :] == L[0, :]


@pytest.mark.parametrize("n", [5, 8])
@pytest.mark.parametrize("scheme", ["loop", "bclss"])
def test_extended_matrix_commutes(n, scheme):
    # M Abar = Abar A with M = (6n+1)^2 spline-ring matrix (zero ring-3 columns)
    A = two_ring_matrix(n, scheme)
    Ab = spline_ring_matrix(n, scheme)
    M = np.zeros((net_size(n, 3), net_size(n, 3)))
    M[:, : net_size(n, 2)] = Ab
    assert np.allclose(M @ Ab, Ab @ A, atol=1e-15)
    assert np.array_equal(Ab[: net_size(n, 2)], A)


@pytest.mark.parametrize("n", [5, 7])
def test_float_matrix_equals_sympy(n):
    for rings_out in (2, 3, 5):
        S = subdivision_matrix_sympy(n, "bclss", rings_out)
        F = subdivision_matrix_float(n, "bclss", rings_out).toarray()
        assert np.abs(np.array(S.evalf(20), dtype=float) - F).max() < 1e-16


@pytest.mark.parametrize("n", [3, 5, 8])
def test_ring_points_and_sizes(n):
    """Ring k holds k n canonical points, in the vector order of point_index."""
    from generator.local_net import ring_points, ring_size

    assert ring_size(n, 0) == 1
    start = 1
    for k in (1, 2, 3):
        pts = ring_points(n, k)
        assert len(pts) == ring_size(n, k) == k * n
        assert all(a + b == k and a >= 1 and b >= 0 for a, b, _ in pts)
        assert [point_index(n, *p) for p in pts] == list(range(start, start + k * n))
        start += k * n


@pytest.mark.parametrize("scheme", ["loop", "bclss"])
def test_subdivision_rows_are_affine_stencils(scheme):
    """Every level-(m+1) point is an affine combination of level-m points (weights sum to 1)."""
    from generator.arithmetic import SYMPY
    from generator.local_net import subdivision_rows

    rows = subdivision_rows(7, scheme, 2, SYMPY)
    assert len(rows) == net_size(7, 2)
    for row in rows:
        assert abs(sp.N(sum(row.values()) - 1, 40)) < 1e-35
