"""Loop and BCLSS subdivision of triangle meshes, as sparse operators and as a mesh map.

Rules (SPEC section 2):

* ``scheme="loop"``: Loop (1987) with his original weight
  ``beta_n = (5/8 - (3/8 + cos(2 pi/n)/4)**2) / n`` (not Warren's ``3/(8n)``, which
  libigl, gpytoolbox and open3d use). Vertex point ``(1 - n beta) p + beta sum(ring)``;
  edge point ``3/8 (ends) + 1/8 (opposite vertices)``.
* ``scheme="bclss"``: Loop everywhere except the spoke edges of an *interior* vertex of
  valence n >= 5, n != 6, whose edge points become ``e_j = 3/8 p0 + sum_i c_{i-j} p_i``
  (:func:`~bclss_runtime.stencils.bclss_spoke_weights`, ring counter-clockwise).
  An edge joining two such vertices is a spoke of both and takes Loop's plain edge rule;
  this can happen only at the first step (afterwards no two are adjacent). Interior
  extraordinary vertices next to the boundary keep the BCLSS rule: their 1-ring is
  complete.
* Boundaries (both schemes): crease rules. Boundary edge point ``1/2, 1/2``; boundary
  vertex point ``3/4 p + 1/8 (b0 + b1)`` with b0, b1 its two boundary neighbours;
  boundary vertices never take the BCLSS spoke rule.

Output order: the old vertices first (their vertex points, in input order), then one new
vertex per edge, in edge-list order; for the first level that is the sorted unique edge
list of :func:`~bclss_runtime.mesh.mesh_connectivity` (``edges``, lexicographic
``(i, j)`` with ``i < j``). Face ``f = (a, b, c)`` with side midpoints ``m0 = m(ab)``,
``m1 = m(bc)``, ``m2 = m(ca)`` becomes faces ``4f .. 4f+3`` =
``(a, m0, m2), (b, m1, m0), (c, m2, m1), (m0, m1, m2)``, orientation kept.

For ``levels >= 2`` the refined topology is derived by index arithmetic, not by sorting:
the level-(l+1) edge list is ``2e, 2e+1`` = the halves ``(i, n+e), (j, n+e)`` of old edge
``e = (i, j)``, then ``2E + 3f + t`` = the inner edges ``(m_t, m_{t+1})`` of face f.
Hence ``subdivide(V, F, 2)`` equals ``subdivide(*subdivide(V, F), 1)`` up to a
permutation of the vertices created at the second level (the first-level ones keep
their indices; positions agree up to summation order).
"""

import numpy as np
import scipy.sparse as sp

from .errors import ParameterError
from .mesh import mesh_connectivity
from .refinement import child_faces, level_from_connectivity, opposite_vertex, refine
from .stencils import bclss_spoke_weights, is_bclss_modified, loop_beta, loop_kappa

__all__ = ["SCHEMES", "subdivision_matrix", "subdivide"]

SCHEMES = ("bclss", "loop")


def _check_scheme(scheme):
    if not isinstance(scheme, str) or scheme not in SCHEMES:
        raise ParameterError(f"scheme must be one of {SCHEMES}, got {scheme!r}")


_CHUNK = 16384  # rows per gather: keeps temporaries small and cache-resident


# A stencil block is (rows (R,), cols (w,R), weights (w,) or (w,R)): output row rows[r]
# is sum_c weights[c(, r)] * V[cols[c, r]]. The blocks of one level cover every output
# row exactly once. Applying a block sums its columns in order c = 0, 1, ..., the order
# in which the CSR row stores them, so S @ V and subdivide agree exactly.


def _chunks(size, step=_CHUNK):
    return ((s, min(s + step, size)) for s in range(0, size, step))


def _vertex_blocks(lev, limit=False):
    """Vertex-point (or, with ``limit``, limit-point) stencils of every vertex."""
    for (k, b), (verts, ring, _) in lev.groups.items():
        if b:
            w = np.array((2 / 3, 1 / 6, 1 / 6) if limit else (0.75, 0.125, 0.125))
        else:
            a = float(loop_kappa(k) if limit else loop_beta(k))
            w = np.full(k + 1, a)
            w[0] = 1.0 - k * a
        for s, t in _chunks(verts.size):
            if b:
                cols = np.stack([verts[s:t], ring[0, s:t], ring[-1, s:t]])
            else:
                cols = np.empty((k + 1, t - s), dtype=np.int64)
                cols[0] = verts[s:t]
                cols[1:] = ring[:, s:t]
            yield verts[s:t], cols, w


def _modified_groups(lev):
    return [
        (k, grp) for (k, b), grp in lev.groups.items() if not b and bool(is_bclss_modified(k))
    ]


def _edge_blocks(lev, scheme):
    """Edge-point stencils: BCLSS spokes, Loop's interior rule, boundary midpoints."""
    n = lev.n
    n_edges = lev.edges.shape[1]
    spoke = np.zeros(n_edges, dtype=bool)
    if scheme == "bclss":
        mods = _modified_groups(lev)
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
                for s, t in _chunks(g.size, max(1, _CHUNK // k)):
                    gg, jj = g[s:t], j[s:t]
                    cols = np.empty((k + 1, t - s), dtype=np.int64)
                    cols[0] = verts[gg]
                    cols[1:] = ring[:, gg]
                    yield n + ring_edges[jj, gg], cols, w[:, jj]
    half = lev.edge_half
    boundary = (half < 0).any(axis=0)
    plain = np.flatnonzero(~boundary & ~spoke)
    w = np.array([0.375, 0.375, 0.125, 0.125])
    for s, t in _chunks(plain.size):
        e = plain[s:t]
        cols = np.empty((4, t - s), dtype=np.int64)
        cols[:2] = lev.edges[:, e]
        cols[2] = opposite_vertex(lev.faces, half[0, e])
        cols[3] = opposite_vertex(lev.faces, half[1, e])
        yield n + e, cols, w
    bnd = np.flatnonzero(boundary)
    for s, t in _chunks(bnd.size):
        e = bnd[s:t]
        yield n + e, lev.edges[:, e], np.array([0.5, 0.5])


def _subdivision_blocks(lev, scheme):
    yield from _vertex_blocks(lev)
    yield from _edge_blocks(lev, scheme)


def _apply_blocks(blocks, V, n_out):
    """``S @ V`` without forming S; same summation order as the CSR rows."""
    out = np.empty((n_out, 3))
    buf = np.empty((_CHUNK, 3))
    acc = np.empty((_CHUNK, 3))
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


def _csr_from_blocks(blocks, n_out, n_in):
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


def subdivision_matrix(V, F, scheme="bclss"):
    """One subdivision step as a sparse operator.

    Parameters
    ----------
    V : (n,3) array_like
        Vertex positions (validated; the operator depends on connectivity only).
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    scheme : {"bclss", "loop"}
        The rules (module docstring).

    Returns
    -------
    S : (n + E, n) scipy.sparse.csr_matrix, float64
        ``V1 = S @ V``. Rows ``0..n-1`` are vertex points, row ``n + e`` the edge point
        of edge ``e`` of the sorted unique edge list. Rows sum to 1. Entries of a row
        are stored in the order in which :func:`subdivide` sums them, so
        ``S @ V == subdivide(V, F)[0]`` exactly.
    F1 : (4m,3) int64 array
        Faces of the subdivided mesh.

    Raises
    ------
    MeshError
        If the mesh is invalid (:func:`~bclss_runtime.mesh.mesh_connectivity`).
    ParameterError
        Unknown scheme (also a ValueError).

    Notes
    -----
    SPEC section 2.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> S, F1 = subdivision_matrix(V, F, "loop")
    >>> S.shape, F1.shape
    ((10, 4), (16, 3))
    """
    _check_scheme(scheme)
    conn = mesh_connectivity(V, F)
    lev = level_from_connectivity(conn)
    S = _csr_from_blocks(_subdivision_blocks(lev, scheme), lev.n + lev.edges.shape[1], lev.n)
    return S, child_faces(lev)


def subdivide(V, F, levels=1, scheme="bclss"):
    """Subdivide a triangle mesh ``levels`` times.

    Parameters
    ----------
    V : (n,3) array_like
        Vertex positions; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    levels : int, >= 0
        Number of steps; 0 returns validated copies.
    scheme : {"bclss", "loop"}
        The rules (module docstring).

    Returns
    -------
    V : (n_l,3) float64 array
        Vertex positions of the refined mesh (old vertices first, then one per edge).
    F : (4**levels m,3) int64 array
        Its faces.

    Raises
    ------
    MeshError
        If the mesh is invalid.
    ParameterError
        Unknown scheme or negative ``levels`` (also a ValueError).

    Notes
    -----
    SPEC section 2. Connectivity is computed once; later levels derive theirs by index
    arithmetic. Each level is evaluated per stencil group (vertices of one valence,
    edges of one rule) with vectorised gathers, no sparse matrix is formed.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> V2, F2 = subdivide(V, F, levels=2, scheme="bclss")
    >>> V2.shape, F2.shape
    ((34, 3), (64, 3))
    """
    _check_scheme(scheme)
    if isinstance(levels, (bool, np.bool_)) or not isinstance(levels, (int, np.integer)) or levels < 0:
        raise ParameterError(f"levels must be an integer >= 0, got {levels!r}")
    conn = mesh_connectivity(V, F)
    V = np.array(V, dtype=np.float64, order="C")
    lev = level_from_connectivity(conn)
    del conn
    faces = lev.faces
    for step in range(int(levels)):
        V = _apply_blocks(_subdivision_blocks(lev, scheme), V, lev.n + lev.edges.shape[1])
        if step + 1 == levels:  # last level: only the faces are needed
            lev.groups, lev.edges, lev.edge_half = {}, None, None
            faces = child_faces(lev)
        else:
            lev = refine(lev, child_faces(lev))
    if levels == 0:
        faces = np.array(faces, dtype=np.int64)  # writable copy of the validated input
    return V, faces


def subdivide_tracking_rings(conn, V, levels, scheme="bclss"):
    """Subdivide a validated mesh and carry the 1-rings of its irregular vertices along.

    Internal to the correction modules: they work on the subdivided mesh and need the
    counter-clockwise 1-rings of the old interior vertices of valence >= 5, != 6 (every
    new vertex is regular), which this derives by index arithmetic instead of validating
    the refined mesh again: old vertex v's spoke edge ``e`` becomes its ring vertex
    ``n + e``, and its spoke edge at the next level is ``2e`` (v the smaller end of e)
    or ``2e + 1``. The rings start where :func:`~bclss_runtime.mesh.mesh_connectivity`
    of the refined mesh starts them (the child of the first outgoing half-edge).

    Parameters
    ----------
    conn : MeshConnectivity
        Of the input mesh.
    V : (n,3) float64 array
    levels : int, >= 1
    scheme : {"bclss", "loop"}

    Returns
    -------
    V : (n_l,3) float64 array
    F : (4**levels m,3) int64 array
        As :func:`subdivide`.
    topo : RingTopology
        Valences and boundary flags of every vertex, rings of the old interior vertices
        of valence >= 5, != 6 (empty rings for all others).
    """
    out = None
    for out in subdivision_levels_tracking_rings(conn, V, levels, scheme):
        pass
    return out[1:]


def subdivision_levels_tracking_rings(conn, V, levels, scheme="bclss"):
    """Generator of ``(level, V, F, topo)`` for level = 1 .. ``levels``.

    As :func:`subdivide_tracking_rings`, yielding every level on the way (each one step
    from the previous one), so a caller can stop at the first level that suits it.
    """
    from .eigencoefficients import RingTopology

    _check_scheme(scheme)
    V = np.array(V, dtype=np.float64, order="C")
    lev = level_from_connectivity(conn)
    val = np.asarray(conn.valence)
    bv = np.asarray(conn.is_boundary_vertex)
    track = np.flatnonzero(~bv & np.asarray(is_bclss_modified(val)))
    tv = val[track]
    toff = np.zeros(track.size + 1, dtype=np.int64)
    np.cumsum(tv, out=toff[1:])
    within = np.arange(toff[-1], dtype=np.int64) - np.repeat(toff[:-1], tv)
    flat = np.repeat(np.asarray(conn.ring_offsets)[track], tv) + within
    re = np.asarray(conn.ring_edges)[flat]
    owner = np.repeat(track, tv)
    for step in range(int(levels)):
        n_l, E_l = lev.n, lev.edges.shape[1]
        V = _apply_blocks(_subdivision_blocks(lev, scheme), V, n_l + E_l)
        ring = n_l + re
        bnd_edge = (lev.edge_half < 0).any(axis=0)
        val = np.concatenate([val, np.where(bnd_edge, 4, 6)])
        bv = np.concatenate([bv, bnd_edge])
        faces = child_faces(lev)
        if step + 1 < levels:
            re = 2 * re + (owner != lev.edges[0, re])
            lev = refine(lev, faces)
        N = val.size
        length = np.zeros(N, dtype=np.int64)
        length[track] = tv
        offsets = np.zeros(N + 1, dtype=np.int64)
        np.cumsum(length, out=offsets[1:])
        # tracked vertices are ascending, so their rings are already in offset order
        yield step + 1, V, faces, RingTopology(n_vertices=int(N), valence=val, is_boundary_vertex=bv,
                                               ring_offsets=offsets, ring=ring)
