"""The stencil engine: subdivision and limit rules as blocks of gathers.

A *stencil block* is ``(rows (R,) or a slice, cols (w,R), weights (w,) or (w,R))``: output row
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

from functools import lru_cache

import numpy as np

from .refinement import opposite_corners
from .stencils import bclss_spoke_weights, loop_beta, loop_kappa

__all__ = ["CHUNK", "chunks", "vertex_blocks", "modified_groups", "edge_blocks",
           "subdivision_blocks", "apply_blocks", "csr_from_blocks"]

CHUNK = 16384  # rows per gather: keeps temporaries small and cache-resident


def chunks(size, step=CHUNK):
    """(start, stop) pairs covering ``range(size)`` in steps of ``step``."""
    return ((s, min(s + step, size)) for s in range(0, size, step))


@lru_cache(maxsize=None)
def _vertex_weights(k, boundary, limit):
    """Weights of a vertex (or limit) point: centre first, then the ring (read-only)."""
    if boundary:
        w = np.array((2 / 3, 1 / 6, 1 / 6) if limit else (0.75, 0.125, 0.125))
    else:
        a = float(loop_kappa(k) if limit else loop_beta(k))
        w = np.full(k + 1, a)
        w[0] = 1.0 - k * a
    w.setflags(write=False)
    return w


@lru_cache(maxsize=None)
def _spoke_weights(k):
    """(k+1, k) read-only: column j holds the BCLSS weights of spoke j (centre, ring)."""
    c = bclss_spoke_weights(k)
    w = np.empty((k + 1, k))
    w[0] = 0.375
    w[1:] = c[(np.arange(k)[:, None] - np.arange(k)[None, :]) % k]
    w.setflags(write=False)
    return w


_EDGE_W = np.array([0.375, 0.375, 0.125, 0.125])
_BOUNDARY_EDGE_W = np.array([0.5, 0.5])
_EDGE_W.setflags(write=False)
_BOUNDARY_EDGE_W.setflags(write=False)


def vertex_blocks(lev, limit=False):
    """Vertex-point (or, with ``limit``, limit-point) stencils of every vertex."""
    for (k, b), (verts, ring, _) in lev.groups.items():
        w = _vertex_weights(k, b, limit)
        step = max(1, CHUNK * 4 // (k + 1))  # about CHUNK * 4 gathered rows per block
        for s, t in chunks(verts.size, step):
            if b:
                cols = np.stack([verts[s:t], ring[0, s:t], ring[-1, s:t]])
            else:
                cols = np.empty((k + 1, t - s), dtype=np.int64)
                cols[0] = verts[s:t]
                cols[1:] = ring[:, s:t]
            yield verts[s:t], cols, w


def modified_groups(lev):
    """[(valence, (verts, ring, ring_edges))] of the interior groups the BCLSS modifies."""
    return [(k, grp) for (k, b), grp in lev.groups.items() if not b and k >= 5 and k != 6]


def edge_blocks(lev, scheme):
    """Edge-point stencils: BCLSS spokes, Loop's interior rule, boundary midpoints."""
    n = lev.n
    n_edges = lev.edges.shape[1]
    spoke = None
    if scheme == "bclss":
        mods = modified_groups(lev)
        if mods:
            ends = [re.ravel() for _, (_, _, re) in mods]
            n_mod_ends = np.bincount(ends[0] if len(ends) == 1 else np.concatenate(ends),
                                     minlength=n_edges)
            spoke = n_mod_ends == 1  # 2: joins two extraordinary vertices -> Loop
            for k, (verts, ring, ring_edges) in mods:
                f = np.flatnonzero(spoke.take(ring_edges))  # (spoke j, vertex g) as j G + g
                if f.size == 0:
                    continue
                w = _spoke_weights(k)
                for s, t in chunks(f.size, max(1, CHUNK // k)):
                    j, g = np.divmod(f[s:t], verts.size)
                    cols = np.empty((k + 1, t - s), dtype=np.int64)
                    verts.take(g, out=cols[0])
                    ring.take(g, axis=1, out=cols[1:])
                    yield n + ring_edges.ravel().take(f[s:t]), cols, w.take(j, axis=1)
    half = lev.edge_half
    boundary = (half < 0).any(axis=0)
    interior = ~boundary if spoke is None else ~boundary & ~spoke
    third = None
    for s, t in chunks(n_edges):
        ok = interior[s:t]
        if ok.all():
            e, rows = slice(s, t), slice(n + s, n + t)
        else:
            e = s + np.flatnonzero(ok)
            rows = n + e
            if e.size == 0:
                continue
        if third is None:
            third = opposite_corners(lev.faces)
        cols = np.empty((4, t - s if isinstance(e, slice) else e.size), dtype=np.int64)
        cols[:2] = lev.edges[:, e]
        cols[2:] = third.take(half[:, e])
        yield rows, cols, _EDGE_W
    bnd = np.flatnonzero(boundary)
    for s, t in chunks(bnd.size):
        e = bnd[s:t]
        yield n + e, lev.edges.take(e, axis=1), _BOUNDARY_EDGE_W


def subdivision_blocks(lev, scheme):
    """All stencil blocks of one subdivision step of ``lev`` (vertex points, then edge points)."""
    yield from vertex_blocks(lev)
    yield from edge_blocks(lev, scheme)


def apply_blocks(blocks, V, n_out):
    """``S @ V`` without forming S; same summation order as the CSR rows.

    A block's terms ``w_c V[cols[c]]`` are gathered at once, (w, R, 3), and summed over
    c by ``np.add.reduce`` along the first axis, which adds them one after the other
    (term 0, then + term 1, ...), as the CSR rows list them.
    """
    out = np.empty((n_out, 3))
    for rows, cols, w in blocks:
        out[rows] = _block_sum(V, cols, w)
    return out


def _block_sum(V, cols, w):
    P = np.take(V, cols, axis=0)
    P *= w[:, :, None] if w.ndim == 2 else w[:, None, None]
    return np.add.reduce(P, axis=0)


def csr_from_blocks(blocks, n_out, n_in):
    """The (n_out, n_in) CSR operator of ``blocks``, entries in summation order."""
    import scipy.sparse as sp  # here, not at import: subdividing does not need scipy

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
