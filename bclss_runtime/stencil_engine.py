"""The stencil engine: subdivision and limit rules as blocks of gathers.

A *stencil block* is ``(rows (R,) or a slice, cols (w,R), weights (w,) or (w,R))``: output row
``rows[r]`` is ``sum_c weights[c(, r)] * V[cols[c, r]]``. The blocks of one level
(:func:`subdivision_blocks`) cover every output row exactly once: one block per group of
vertices of equal valence (:func:`vertex_blocks`, also the limit stencils) and per edge
rule (:func:`edge_blocks`: BCLSS spokes, Loop's interior rule, boundary midpoints).
:func:`apply_blocks` evaluates them with vectorised gathers, without forming a matrix;
:func:`csr_from_blocks` forms the sparse operator ``S`` instead. Both sum a block's
columns in the same order, so ``S @ V`` and :func:`apply_blocks` agree bit for bit. A small
level 0 (:func:`padded_level`) is applied with fewer, padded blocks
(``subdivision_blocks(..., padded=True)``), which give the same bits.

The rules are those of docs/stencils.md; the topology they read is a
:class:`~bclss_runtime.refinement.RefinementLevel`.
"""

from functools import lru_cache

import numpy as np

from .refinement import opposite_corners
from .row_copy import put_rows
from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta, loop_kappa

__all__ = ["CHUNK", "SMALL_LEVEL", "chunks", "vertex_blocks", "modified_groups", "edge_blocks",
           "subdivision_blocks", "padded_level", "apply_blocks", "csr_from_blocks"]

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
    yield from _plain_edge_blocks(lev, spoke)


def _plain_edge_blocks(lev, spoke):
    """Loop's interior edge rule (on the edges not in ``spoke``) and boundary midpoints."""
    n = lev.n
    n_edges = lev.edges.shape[1]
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


def subdivision_blocks(lev, scheme, padded=False):
    """All stencil blocks of one subdivision step of ``lev`` (vertex points, then edge points).

    ``padded`` (for ``apply_blocks(..., pad=True)``, where :func:`padded_level` allows it):
    the vertex points and the BCLSS spokes of a small level 0 as one padded block each,
    made from the connectivity's CSR rings.
    """
    if padded:
        yield _padded_vertex_block(lev.conn)
        spoke = None
        if scheme == "bclss":
            block, spoke = _padded_spoke_block(lev.conn, lev.n, lev.edges.shape[1])
            if block is not None:
                yield block
        yield from _plain_edge_blocks(lev, spoke)
        return
    yield from vertex_blocks(lev)
    yield from edge_blocks(lev, scheme)


# -- padded blocks of small levels ------------------------------------------------------
# On a small mesh the fixed cost of a block (a handful of numpy calls) outweighs its work,
# so all vertex points form one block, and all BCLSS spokes another: a stencil with fewer
# terms than the block's width is padded with terms -0.0 * (a zero row appended to V),
# which add nothing bit for bit (x + -0.0 == x for every x, -0.0 included), so the sums
# equal those of the per-group blocks exactly.

SMALL_LEVEL = 1 << 13
"""Levels of at most this many vertices, made from a connectivity, take padded blocks."""


def padded_level(lev):
    """May ``lev``'s stencils be applied as padded blocks (small, from a connectivity, no
    vertex of a valence far above the rest)?"""
    conn = lev.conn
    if conn is None or lev.n > SMALL_LEVEL:
        return False
    val = np.asarray(conn.valence)
    return int(val.max()) * val.size <= 2 * int(val.sum()) + 1024


def _padded_table(tables, width):
    """Rows of ``tables`` ((k, w) arrays), each padded with -0.0 to ``width``, as the
    columns of a (width, K) array (a block's weights are its columns, taken by row)."""
    out = np.full((width, sum(len(t) for t in tables)), -0.0)
    r = 0
    for t in tables:
        out[:t.shape[1], r:r + len(t)] = t.T
        r += len(t)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=256)
def _vertex_table(keys, width):
    """Vertex-point weights by key ``2 k + boundary`` (row), padded to ``width``."""
    rows = [np.full((1, width), -0.0)] * (keys[-1] + 1)
    for key in keys:
        rows[key] = _vertex_weights(key // 2, bool(key % 2), False)[None, :]
    return _padded_table(rows, width)


@lru_cache(maxsize=256)
def _spoke_table(ks, width):
    """(table, base): BCLSS spoke weights, column ``base[k] + j`` spoke j of valence k."""
    base = np.zeros(ks[-1] + 1, dtype=np.int64)
    base[list(ks)] = np.cumsum((0,) + ks[:-1])
    base.setflags(write=False)
    return _padded_table([_spoke_weights(k).T for k in ks], width), base


def _padded_vertex_block(conn):
    n = conn.n_vertices
    val = np.asarray(conn.valence)
    bnd = np.asarray(conn.is_boundary_vertex)
    off = np.asarray(conn.ring_offsets)
    terms = np.where(bnd, 2, val)  # ring terms of the rule: all neighbours, or the two boundary ones
    width = int(terms.max())
    slot = np.arange(width)[:, None]
    idx = off[:-1] + slot
    if bnd.any():
        idx[1, bnd] = off[1:][bnd] - 1  # the boundary neighbours: first and last of the ring
    np.minimum(idx, off[-1] - 1, out=idx)
    cols = np.empty((width + 1, n), dtype=np.int64)
    cols[0] = np.arange(n)
    cols[1:] = np.where(slot < terms, np.asarray(conn.ring).take(idx), n)
    key = 2 * val + bnd
    table = _vertex_table(tuple(np.flatnonzero(np.bincount(key)).tolist()), width + 1)
    return slice(0, n), cols, table.take(key, axis=1)


def _padded_spoke_block(conn, n, n_edges):
    """(block or None, spoke mask): the BCLSS spokes of every modified vertex, padded."""
    val = np.asarray(conn.valence)
    owner = np.flatnonzero(~np.asarray(conn.is_boundary_vertex) & is_bclss_modified(val))
    if owner.size == 0:
        return None, None
    k = val.take(owner)
    width = int(k.max())
    slot = np.arange(width)[:, None]
    idx = np.asarray(conn.ring_offsets).take(owner) + slot
    valid = slot < k
    np.minimum(idx, val.sum() - 1, out=idx)
    ring_e = np.asarray(conn.ring_edges).take(idx)
    spoke = np.bincount(ring_e[valid], minlength=n_edges) == 1  # 2: joins two modified vertices
    j, g = np.nonzero(valid & spoke.take(ring_e))
    if j.size == 0:
        return None, spoke
    cols = np.empty((width + 1, j.size), dtype=np.int64)
    owner.take(g, out=cols[0])
    np.copyto(cols[1:], n)
    np.copyto(cols[1:], np.asarray(conn.ring).take(idx.take(g, axis=1)), where=valid.take(g, axis=1))
    table, base = _spoke_table(tuple(np.flatnonzero(np.bincount(k)).tolist()), width + 1)
    rows = n + ring_e[j, g]
    return (rows, cols, table.take(base.take(k.take(g)) + j, axis=1)), spoke


def apply_blocks(blocks, V, n_out, pad=False):
    """``S @ V`` without forming S; same summation order as the CSR rows.

    A block's terms ``w_c V[cols[c]]`` are gathered at once, (w, R, 3), and summed over
    c by ``np.add.reduce`` along the first axis, which adds them one after the other
    (term 0, then + term 1, ...), as the CSR rows list them. ``pad``: the blocks are
    ``subdivision_blocks(..., padded=True)``, whose padding terms read row ``len(V)``, a zero row.
    """
    out = np.empty((n_out, 3))
    if pad:  # small: coordinates as rows (3, n + 1), the zero column last
        VT = np.zeros((3, V.shape[0] + 1))
        VT[:, :-1] = V.T
        for rows, cols, w in blocks:
            P = np.take(VT, cols, axis=1)  # (3, w, R): long inner loops on a small mesh
            P *= w if w.ndim == 2 else w[:, None]
            out[rows] = np.add.reduce(P, axis=1).T
        return out
    for rows, cols, w in blocks:
        if isinstance(rows, slice):
            out[rows] = _block_sum(V, cols, w)
        else:
            put_rows(out, rows, np.ascontiguousarray(_block_sum(V, cols, w)), 3)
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
