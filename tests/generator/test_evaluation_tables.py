"""The complete eigenbasis of A for exact evaluation (generator.evaluation_tables)."""

import mpmath
import numpy as np
import pytest
import sympy as sp

from bclss_runtime.errors import TableError
from bclss_runtime.table_schema import check_group, valence_group
from generator.eigen_tables import to_float
from generator.evaluation_tables import eigenbasis, evaluation_datasets, face_net_columns, level2_nets
from generator.local_net import subdivision_matrix_float, subdivision_matrix_sympy, subdivision_rows

SCHEMES = ["bclss", "loop"]


def _jordan_matrix(B, power=1):
    """J^power of the basis (mpmath): diagonal eigenvalues, chains above the diagonal."""
    K = len(B.eigenvalues)
    J = mpmath.zeros(K, K)
    for i, lam in enumerate(B.eigenvalues):
        J[i, i] = lam
    for i, j in enumerate(B.jordan):
        if j >= 0:
            J[j, i] = 1
    return J**power


def _mp_two_ring(n, scheme):
    from generator.arithmetic import mp_arithmetic

    rows = subdivision_rows(n, scheme, 2, mp_arithmetic())
    A = mpmath.zeros(len(rows), len(rows))
    for i, row in enumerate(rows):
        for c, w in row.items():
            A[i, c] = w
    return A


def _maxabs(M):
    return max(abs(M[i, j]) for i in range(M.rows) for j in range(M.cols))


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8, 13, 16])
def test_basis_is_a_complete_jordan_basis(scheme, n):
    """A R = R J and L R = I at 40 digits (residuals ~1e-38 measured)."""
    B = eigenbasis(n, scheme)
    A = _mp_two_ring(n, scheme)
    assert _maxabs(A * B.right - B.right * _jordan_matrix(B)) < 1e-33
    assert _maxabs(B.left * B.right - mpmath.eye(3 * n + 1)) < 1e-33
    assert (np.array(B.jordan) >= 0).sum() == (1 if n == 3 else 0)
    assert B.eigenvalues[0] == 1 and all(x == 1 for x in B.right[:, 0])


def test_valence_3_is_defective_and_powers_match_exact_sympy():
    """n = 3: 1/16 has algebraic multiplicity 4 and geometric 3 (exact ranks), and
    R J^m L equals the exact rational A^m for m = 1..10 (1e-35 measured 1e-39)."""
    A = subdivision_matrix_sympy(3, "loop")
    assert A == subdivision_matrix_sympy(3, "bclss")
    I = sp.eye(10)
    D = A - sp.Rational(1, 16) * I
    assert 10 - D.rank() == 3 and 10 - (D * D).rank() == 4
    assert sp.roots(A.charpoly().as_expr())[sp.Rational(1, 16)] == 4
    B = eigenbasis(3, "loop")
    Am = sp.eye(10)
    for m in range(1, 11):
        Am = Am * A
        exact = mpmath.matrix([[mpmath.mpf(sp.Rational(Am[i, j]).p) / sp.Rational(Am[i, j]).q for j in range(10)]
                               for i in range(10)])
        ours = B.right * _jordan_matrix(B, m) * B.left
        assert _maxabs(ours - exact) < 1e-35


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("n", [3, 5, 7, 10])
def test_face_depends_only_on_its_n_plus_6_points(scheme, n):
    """The face net is closed under A, and the level-2 nets of sector 0's 12 triangles read
    only face-net points (structural zeros, exact)."""
    cols = face_net_columns(n)
    others = np.setdiff1d(np.arange(3 * n + 1), cols)
    A = subdivision_matrix_float(n, scheme, 2, 2).toarray()
    assert not A[np.ix_(cols, others)].any()
    S = (subdivision_matrix_float(n, scheme, 5, 3) @ subdivision_matrix_float(n, scheme, 3, 2)).toarray()
    points, _, _, _ = level2_nets(n, scheme)
    assert not S[np.ix_(points, others)].any()


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("n", [3, 4, 7])
def test_datasets_round_the_40_digit_values_once(scheme, n):
    d = {k: v[0] for k, v in evaluation_datasets(n, scheme).items()}
    B = eigenbasis(n, scheme)
    assert np.array_equal(d["evaluation/coefficients"], to_float(B.left)[:, face_net_columns(n)])
    S = (subdivision_matrix_float(n, scheme, 5, 3) @ subdivision_matrix_float(n, scheme, 3, 2)).toarray()
    net = S[d["evaluation/net_points"]] @ to_float(B.right)
    assert np.abs(net - d["evaluation/net_values"]).max() < 1e-13 * np.abs(net).max()
    check_group("<test>", valence_group(n, scheme), d)


def test_schema_refuses_broken_evaluation_datasets():
    n = 5
    good = {k: v[0] for k, v in evaluation_datasets(n, "bclss").items()}
    g = valence_group(n, "bclss")
    bad = dict(good)
    del bad["evaluation/jordan"]
    with pytest.raises(TableError, match="evaluation/jordan of the same set is missing"):
        check_group("<t>", g, bad)
    bad = dict(good, **{"evaluation/jordan": np.array([-1] * 15 + [0], dtype=np.int64)})
    with pytest.raises(TableError, match="links mode 15 to mode 0"):
        check_group("<t>", g, bad)
    bad = dict(good, **{"evaluation/net_index": good["evaluation/net_index"] + 100})
    with pytest.raises(TableError, match="net_index"):
        check_group("<t>", g, bad)
    bad = dict(good, **{"evaluation/coefficients": good["evaluation/coefficients"][:, :-1]})
    with pytest.raises(TableError, match="coefficients has shape"):
        check_group("<t>", g, bad)
