"""Joint minimum-norm solves of coupled 1-ring systems (local optimisation, paper 4.3).

Clusters of constraint vertices whose 1-rings share moving vertices are solved together
(docs/corrections.md): small ones as batched dense pseudo-inverses, large ones by sparse
normal equations; where a stacked system is rank-deficient the d0 rows are dropped (the
limit points may then move) and, if still deficient, the least-squares minimum-norm
solution is used and the cluster is reported as not exact.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["solve_clusters"]

_DENSE_MAX_ROWS = 48
_RANK_RTOL = 1e-10


def solve_clusters(ec, ei, ecol, ew, rhs, cl_of_c, n_cl, members, n_cols):
    """Joint min-norm solves of the coupled clusters (module docstring).

    ``ec, ei, ecol, ew``: triplets (constraint vertex, row 0..5, column, weight) of the
    coupled clusters; ``rhs`` (nc,6,3); ``cl_of_c`` cluster of each constraint vertex
    (-1: not coupled); ``members`` the coupled constraint vertices.
    Returns (dV (n_cols,3), dropped (n_cl,), exact (n_cl,)).
    """
    dV = np.zeros((n_cols, 3))
    dropped = np.zeros(n_cl, dtype=bool)
    exact = np.ones(n_cl, dtype=bool)
    # local numbering of constraint vertices and columns inside each cluster
    m_cl = cl_of_c[members]
    order = np.argsort(m_cl, kind="stable")
    members = members[order]
    m_cl = m_cl[order]
    n_mem = np.bincount(m_cl, minlength=n_cl)
    first = np.concatenate([[0], np.cumsum(n_mem)[:-1]])
    local_c = np.full(cl_of_c.size, -1, dtype=np.int64)
    local_c[members] = np.arange(members.size) - first[m_cl]
    col_cl = np.full(n_cols, -1, dtype=np.int64)
    col_cl[ecol] = cl_of_c[ec]
    cols_used = np.flatnonzero(col_cl >= 0)
    o = np.argsort(col_cl[cols_used], kind="stable")
    cols_used = cols_used[o]
    n_colc = np.bincount(col_cl[cols_used], minlength=n_cl)
    cfirst = np.concatenate([[0], np.cumsum(n_colc)[:-1]])
    local_col = np.full(n_cols, -1, dtype=np.int64)
    local_col[cols_used] = np.arange(cols_used.size) - cfirst[col_cl[cols_used]]
    R = 6 * n_mem
    small = R <= _DENSE_MAX_ROWS
    # dense buckets by padded (rows, cols)
    rb = 12 * np.ceil(R / 12).astype(np.int64)
    cb = 8 * np.ceil(n_colc / 8).astype(np.int64)
    e_cl = cl_of_c[ec]
    for key in np.unique(rb[small] * 100000 + cb[small]):
        Rk, Ck = int(key // 100000), int(key % 100000)
        cls_k = np.flatnonzero(small & (rb == Rk) & (cb == Ck))
        slot = np.full(n_cl, -1, dtype=np.int64)
        slot[cls_k] = np.arange(cls_k.size)
        A = np.zeros((cls_k.size, Rk, Ck))
        B = np.zeros((cls_k.size, Rk, 3))
        sel = slot[e_cl] >= 0
        A[slot[e_cl[sel]], 6 * local_c[ec[sel]] + ei[sel], local_col[ecol[sel]]] = ew[sel]
        mk = members[slot[cl_of_c[members]] >= 0]
        B[slot[cl_of_c[mk]][:, None], 6 * local_c[mk][:, None] + np.arange(6)[None, :]] = rhs[mk]
        X, drop, ok = _batched_min_norm(A, B, R[cls_k])
        dropped[cls_k], exact[cls_k] = drop, ok
        cu = cols_used[slot[col_cl[cols_used]] >= 0]
        dV[cu] = X[slot[col_cl[cu]], local_col[cu]]
    big = np.flatnonzero(~small)
    if big.size:
        e_order = np.argsort(e_cl, kind="stable")
        e_start = np.searchsorted(e_cl[e_order], big)
        e_stop = np.searchsorted(e_cl[e_order], big, side="right")
        m_start = np.searchsorted(m_cl, big)
        m_stop = np.searchsorted(m_cl, big, side="right")
        c_start = np.searchsorted(col_cl[cols_used], big)
        c_stop = np.searchsorted(col_cl[cols_used], big, side="right")
    for q, c in enumerate(big):
        sel = e_order[e_start[q]:e_stop[q]]
        mk = members[m_start[q]:m_stop[q]]
        rows = 6 * local_c[ec[sel]] + ei[sel]
        J = sp.csr_matrix((ew[sel], (rows, local_col[ecol[sel]])), shape=(R[c], n_colc[c]))
        Bc = np.zeros((R[c], 3))
        Bc[(6 * local_c[mk])[:, None] + np.arange(6)[None, :]] = rhs[mk]
        X, drop, ok = _sparse_min_norm(J, Bc)
        dropped[c], exact[c] = drop, ok
        cu = cols_used[c_start[q]:c_stop[q]]
        dV[cu] = X[local_col[cu]]
    return dV, dropped, exact


def _batched_min_norm(A, B, nrows):
    """Min-norm solutions of a stack of systems; drop d0 rows where rank-deficient."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    tol = _RANK_RTOL * s[:, :1]
    rank = (s > tol).sum(axis=1)
    drop = rank < nrows
    if drop.any():
        A = A.copy()
        B = B.copy()
        A[drop, 0::6] = 0.0
        B[drop, 0::6] = 0.0
        U2, s2, Vt2 = np.linalg.svd(A[drop], full_matrices=False)
        U[drop], s[drop], Vt[drop] = U2, s2, Vt2
    tol = _RANK_RTOL * s[:, :1]
    sinv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    X = np.swapaxes(Vt, 1, 2) @ (sinv[:, :, None] * (np.swapaxes(U, 1, 2) @ B))
    res = np.linalg.norm(A @ X - B, axis=(1, 2))
    ok = res <= 1e-9 * np.maximum(np.linalg.norm(B, axis=(1, 2)), 1e-300)
    return X, drop, ok


def _sparse_min_norm(J, B):
    """Min-norm solution of a large sparse system via ``J J^T y = B``."""
    J = J.tocsr()
    dropped = False
    for attempt in range(3):
        if attempt == 1:
            keep = np.ones(J.shape[0])
            keep[0::6] = 0.0
            D = sp.diags(keep)
            J, B = (D @ J).tocsr(), B * keep[:, None]
            dropped = True
        N = (J @ J.T).tocsc()
        if attempt == 2:
            d = N.diagonal()
            N = (N + sp.diags(np.where(d > 0, 1e-12 * d.max(), 1.0))).tocsc()
        elif dropped:
            d = N.diagonal()
            N = (N + sp.diags(np.where(d > 0, 0.0, 1.0))).tocsc()  # dropped rows: identity
        try:
            y = spla.splu(N).solve(B)
        except RuntimeError:
            continue
        X = J.T @ y
        res = np.linalg.norm(J @ X - B)
        if np.isfinite(res) and res <= 1e-9 * max(np.linalg.norm(B), 1e-300):
            return X, dropped, True
        if attempt == 2:
            return X, dropped, False
    return np.zeros((J.shape[1], 3)), dropped, False
