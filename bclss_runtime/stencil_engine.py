"""The stencil engine: subdivision and limit rules as blocks of gathers.

A *stencil block* is ``(rows (R,), cols (w,R), weights (w,) or (w,R))``: output row
``rows[r]`` is ``sum_c weights[c(, r)] * V[cols[c, r]]``. The blocks of one level
(:func:`subdivision_blocks`) cover every output row exactly once: one block per group of
vertices of equal valence (:func:`vertex_blocks`, also the limit stencils) and per edge
rule (:func:`edge_blocks`: BCLSS spokes, Loop's interior rule, boundary midpoints).
:func:`apply_blocks` evaluates them with vectorised gathers, without forming a matrix;
:func:`csr_from_blocks` forms the sparse operator ``S`` instead. Both sum a block's
columns in the same order, so ``S @ V`` and :func:`apply_blocks` agree bit for bit.

The rules are those of docs/stencils.md; the topology they read is a
:class:`~bclss_runtime.refinement.RefinementLevel`.
"""

import numpy as np
import scipy.sparse as sp

from .refinement import opposite_vertex
from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta, loop_kappa

__all__ = ["CHUNK", "chunks", "vertex_blocks", "modified_groups", "edge_blocks",
           "subdivision_blocks", "apply_blocks", "csr_from_blocks"]

CHUNK = 16384  # rows per gather: keeps temporaries small and cache-resident


def chunks(size, step=CHUNK):
    """(start, stop) pairs covering ``range(size)`` in steps of ``step``."""
    return ((s, min(s + step, size)) for s in range(0, size, step))


def vertex_blocks(lev, limit=False):
    """Vertex-point (or, with ``limit``, limit-point) stencils of every vertex."""
    for (k, b), (verts, ring, _) in lev.groups.items():
        if b:
            w = np.array((2 / 3, 1 / 6, 1 / 6) if limit else (0.75, 0.125, 0.125))
        else:
            a = float(loop_kappa(k) if limit else loop_beta(k))
            w = np.full(k + 1, a)
            w[0] = 1.0 - k * a
        for s, t in chunks(verts.size):
            if b:
                cols = np.stack([verts[s:t], ring[0, s:t], ring[-1, s:t]])
            else:
                cols = np.empty((k + 1, t - s), dtype=np.int64)
                cols[0] = verts[s:t]
                cols[1:] = ring[:, s:t]
            yield verts[s:t], cols, w


def modified_groups(lev):
    """[(valence, (verts, ring, ring_edges))] of the interior groups the BCLSS modifies."""
    return [
        (k, grp) for (k, b), grp in lev.groups.items() if not b and bool(is_bclss_modified(k))
    ]


def edge_blocks(lev, scheme):
    """Edge-point stencils: BCLSS spokes, Loop's interior rule, boundary midpoints."""
    n = lev.n
    n_edges = lev.edges.shape[1]
    spoke = np.zeros(n_edges, dtype=bool)
    if scheme == "bclss":
        mods = modified_groups(lev)
        if mods:
            n_mod_ends = np.bincount(
                np.concatenate([re.ravel() for _, (_, _, re) in mods]), minlength=n_edges
            )
            spoke = n_mod_ends == 1  # 2: joins two extraordinary vertices -> Loop
            for k, (verts, ring, ring_edges) in mods:
                sel = spoke[ring_edges]  # (k,G)
                if not sel.any():
                    continue
                c = bclss_spoke_weights(k)
                w = np.empty((k + 1, k))  # column j: weights of spoke j
                w[0] = 0.375
                w[1:] = c[(np.arange(k)[:, None] - np.arange(k)[None, :]) % k]
                j, g = np.nonzero(sel)
                for s, t in chunks(g.size, max(1, CHUNK // k)):
                    gg, jj = g[s:t], j[s:t]
                    cols = np.empty((k + 1, t - s), dtype=np.int64)
                    cols[0] = verts[gg]
                    cols[1:] = ring[:, gg]
                    yield n + ring_edges[jj, gg], cols, w[:, jj]
    half = lev.edge_half
    boundary = (half < 0).any(axis=0)
    plain = np.flatnonzero(~boundary & ~spoke)
    w = np.array([0.375, 0.375, 0.125, 0.125])
    for s, t in chunks(plain.size):
        e = plain[s:t]
        cols = np.empty((4, t - s), dtype=np.int64)
        cols[:2] = lev.edges[:, e]
        cols[2] = opposite_vertex(lev.faces, half[0, e])
        cols[3] = opposite_vertex(lev.faces, half[1, e])
        yield n + e, cols, w
    bnd = np.flatnonzero(boundary)
    for s, t in chunks(bnd.size):
        e = bnd[s:t]
        yield n + e, lev.edges[:, e], np.array([0.5, 0.5])


def subdivision_blocks(lev, scheme):
    """All stencil blocks of one subdivision step of ``lev`` (vertex points, then edge points)."""
    yield from vertex_blocks(lev)
    yield from edge_blocks(lev, scheme)


def apply_blocks(blocks, V, n_out):
    """``S @ V`` without forming S; same summation order as the CSR rows."""
    out = np.empty((n_out, 3))
    buf = np.empty((CHUNK, 3))
    acc = np.empty((CHUNK, 3))
    for rows, cols, w in blocks:
        r = rows.size
        if r > buf.shape[0]:
            buf, acc = np.empty((r, 3)), np.empty((r, 3))
        a, t = acc[:r], buf[:r]
        per_row = w.ndim == 2
        np.take(V, cols[0], axis=0, out=a)
        a *= w[0, :, None] if per_row else w[0]
        for c in range(1, cols.shape[0]):
            np.take(V, cols[c], axis=0, out=t)
            t *= w[c, :, None] if per_row else w[c]
            a += t
        out[rows] = a
    return out


def csr_from_blocks(blocks, n_out, n_in):
    """The (n_out, n_in) CSR operator of ``blocks``, entries in summation order."""
    blocks = list(blocks)
    row_len = np.zeros(n_out, dtype=np.int64)
    for rows, cols, _ in blocks:
        row_len[rows] = cols.shape[0]
    indptr = np.zeros(n_out + 1, dtype=np.int64)
    np.cumsum(row_len, out=indptr[1:])
    nnz = int(indptr[-1])
    itype = np.int32 if max(nnz, n_in, n_out) < 2**31 - 1 else np.int64
    indices = np.empty(nnz, dtype=itype)
    data = np.empty(nnz)
    for rows, cols, w in blocks:
        pos = indptr[rows][None, :] + np.arange(cols.shape[0])[:, None]
        indices[pos] = cols
        data[pos] = w if w.ndim == 2 else w[:, None]
    return sp.csr_matrix((data, indices, indptr.astype(itype)), shape=(n_out, n_in))
