"""Joint minimum-norm solves (bclss_runtime.joint_solve) against numpy's pseudo-inverse.

The clusters are random sparse systems in the solver's triplet form: ``ec`` (constraint
vertex), ``ei`` (its row 0..5), ``ecol`` (column), ``ew`` (weight). The independent truth is
``numpy.linalg.pinv`` of the dense matrix the triplets describe.
"""

import numpy as np
import pytest

from bclss_runtime.joint_solve import solve_clusters


def _system(rng, clusters, n_cols, per_row=5):
    """Triplets of random clusters: list of (constraint vertices, their columns)."""
    ec, ei, ecol, ew = [], [], [], []
    cl_of_c = np.full(sum(len(c) for c, _ in clusters), -1, dtype=np.int64)
    for k, (cons, cols) in enumerate(clusters):
        cl_of_c[cons] = k
        for c in cons:
            for i in range(6):
                pick = rng.choice(cols, size=per_row, replace=False)
                ec += [c] * per_row
                ei += [i] * per_row
                ecol += pick.tolist()
                ew += rng.normal(size=per_row).tolist()
    ec, ei, ecol, ew = (np.array(a) for a in (ec, ei, ecol, ew))
    rhs = rng.normal(size=(cl_of_c.size, 6, 3))
    return ec, ei, ecol, np.asarray(ew, dtype=np.float64), rhs, cl_of_c


def _dense(ec, ei, ecol, ew, cons, cols):
    A = np.zeros((6 * len(cons), len(cols)))
    row = {c: 6 * j for j, c in enumerate(cons)}
    col = {c: j for j, c in enumerate(cols)}
    for c, i, k, w in zip(ec, ei, ecol, ew):
        if c in row:
            A[row[c] + i, col[k]] += w
    return A


@pytest.mark.parametrize("sizes", [(2, 3), (9,), (1, 12)])  # 9 and 12 vertices: the sparse path (> 48 rows)
def test_clusters_are_the_pseudo_inverse_solutions(sizes):
    rng = np.random.default_rng(sum(sizes))
    clusters, c0, k0 = [], 0, 0
    for m in sizes:
        n_cols = 14 * m  # more columns than the 6 m rows: solvable exactly, minimum norm
        clusters.append((list(range(c0, c0 + m)), list(range(k0, k0 + n_cols))))
        c0, k0 = c0 + m, k0 + n_cols + 3  # three columns no cluster uses
    ec, ei, ecol, ew, rhs, cl_of_c = _system(rng, clusters, k0)
    members = np.arange(cl_of_c.size)
    dV, dropped, exact = solve_clusters(ec, ei, ecol, ew, rhs, cl_of_c, len(sizes), members, k0)
    assert not dropped.any() and exact.all()
    used = np.zeros(k0, dtype=bool)
    for cons, cols in clusters:
        A = _dense(ec, ei, ecol, ew, cons, cols)
        X = np.linalg.pinv(A) @ rhs[cons].reshape(-1, 3)
        # measured: 9.4e-16 (dense) and 1.8e-15 (sparse normal equations) of max |X|
        np.testing.assert_allclose(dV[cols], X, rtol=0, atol=5e-15 * np.abs(X).max())
        used[cols] = True
    assert (dV[~used] == 0).all()


def test_rank_deficient_cluster_drops_the_d0_rows():
    """Two constraint vertices whose rows are identical: the stacked system is rank-deficient,
    so the d0 rows (0 and 6) are dropped and the rest is solved by its pseudo-inverse."""
    rng = np.random.default_rng(7)
    ec, ei, ecol, ew, rhs, cl_of_c = _system(rng, [([0], list(range(20)))], 20)
    ec = np.concatenate([ec, np.ones_like(ec)])  # vertex 1: the same rows as vertex 0
    ei, ecol, ew = (np.concatenate([a, a]) for a in (ei, ecol, ew))
    cl_of_c = np.array([0, 0])
    rhs = rng.normal(size=(2, 6, 3))
    rhs[1] = rhs[0]
    rhs[1, 0] += 1.0  # only the d0 rows conflict
    dV, dropped, exact = solve_clusters(ec, ei, ecol, ew, rhs, cl_of_c, 1, np.array([0, 1]), 20)
    assert dropped.all() and exact.all()
    A = _dense(ec, ei, ecol, ew, [0, 1], list(range(20)))
    B = rhs.reshape(-1, 3).copy()
    A[0::6], B[0::6] = 0.0, 0.0
    np.testing.assert_allclose(dV, np.linalg.pinv(A) @ B, rtol=0, atol=1e-15)  # measured 2.8e-16, |dV| 0.64
