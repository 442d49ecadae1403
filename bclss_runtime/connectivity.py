"""Connectivity of a validated, oriented, manifold triangle mesh, built in one pass.

:func:`build` checks that the faces form an oriented 2-manifold (with boundary) and
returns its :class:`MeshConnectivity` (or, with ``rings_only``, just the
:class:`~bclss_runtime.rings.RingTopology`): the sorted unique edge list with face
incidence, valences, counter-clockwise one-rings, boundary edges, vertices and loops.
Every violation raises :class:`~bclss_runtime.errors.MeshError` naming the offending
face, edge or vertex. It is the one place where topology is derived from a face list;
every later level of refinement derives its own by index arithmetic
(:mod:`bclss_runtime.refinement`), and :class:`bclss_runtime.mesh.Mesh` carries the
result between stages, so a mesh is validated once.

Two paths give the same arrays. A valid mesh takes the fast one,
:mod:`bclss_runtime.corner_fans`: corners grouped by vertex with one counting sort, each
vertex's fan matched and walked among its own corners, no sort of the half-edges. Any
mesh that path declines goes to :func:`checked_build`: the half-edges sorted by
``(lo, hi, direction)`` (a counting sort by ``lo``, scipy's COO -> CSR conversion; an
argsort when a triple repeats), twins as neighbours in edge order, the fans walked
through the twins, and every check with its precise error.
"""

from dataclasses import dataclass, field

import numpy as np

from . import compiled_fans
from .corner_fans import FanRings, fan_connectivity, fan_rings
from .errors import MeshError
from .rings import RingTopology

__all__ = ["MeshConnectivity", "build", "checked_build", "listing"]

_MAX_LISTED = 5


def listing(indices):
    """Short text listing the first few offending indices and their count."""
    indices = np.asarray(indices).ravel()
    head = ", ".join(str(int(i)) for i in indices[:_MAX_LISTED])
    more = f", ... ({indices.size} in all)" if indices.size > _MAX_LISTED else ""
    return head + more


@dataclass(frozen=True, eq=False)
class MeshConnectivity:
    """Connectivity of a validated, oriented, manifold triangle mesh.

    Half-edge ``h = 3 f + k`` runs from ``faces[f, k]`` to ``faces[f, (k+1) % 3]``.
    All arrays are read-only.

    Attributes
    ----------
    n_vertices : int
        Number of vertices n.
    faces : (m,3) int64 array
        The faces (counter-clockwise).
    edges : (E,2) int64 array
        Unique undirected edges ``(i, j)``, ``i < j``, sorted lexicographically.
    face_edges : (m,3) int64 array
        ``face_edges[f, k]`` is the edge of side ``faces[f, k] -> faces[f, (k+1)%3]``.
    edge_halfedges : (E,2) int64 array
        Column 0: the half-edge running ``i -> j``, column 1: ``j -> i``; -1 if absent
        (boundary edge).
    edge_faces : (E,2) int64 array
        The faces of those half-edges (-1 if absent). Computed on first use, like
        ``edge_opposite`` and ``is_boundary_edge`` (subdivision does not need them).
    edge_opposite : (E,2) int64 array
        The vertex opposite the edge in those faces (-1 if absent).
    valence : (n,) int64 array
        Number of neighbours of each vertex.
    ring_offsets : (n+1,) int64 array
        CSR offsets into ``ring`` and ``ring_edges``.
    ring : (2E,) int64 array
        One-ring of vertex v: ``ring[ring_offsets[v]:ring_offsets[v+1]]``, counter-
        clockwise seen from outside (the p_1..p_n of docs/local_net.md, starting at an
        arbitrary neighbour). For a boundary vertex it runs from the boundary neighbour
        ``b`` with boundary half-edge ``v -> b`` to the other boundary neighbour.
    ring_edges : (2E,) int64 array
        Edge index of each spoke ``(v, ring[...])``.
    is_boundary_edge : (E,) bool array
    is_boundary_vertex : (n,) bool array
    boundary_loops : tuple of (k,) int64 arrays
        Each boundary loop's vertices in the direction of its boundary half-edges
        (the surface lies to the left), starting at its smallest half-edge index.
    n_components : int
        Number of connected components (a property, computed on first use: it is the
        one graph traversal the rest of the connectivity does not need).
    genus : int
        Total genus, ``(2 c - chi - b) / 2`` with chi = n - E + m, c components and
        b boundary loops (a property, like ``n_components``).
    """

    n_vertices: int
    faces: np.ndarray
    edges: np.ndarray
    face_edges: np.ndarray
    edge_halfedges: np.ndarray
    valence: np.ndarray
    ring_offsets: np.ndarray
    ring: np.ndarray
    ring_edges: np.ndarray
    is_boundary_vertex: np.ndarray
    boundary_loops: tuple
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_components(self):
        """Number of connected components (computed on first use)."""
        if "n_components" not in self._cache:
            self._cache["n_components"] = int(_n_components(self.edges, self.n_vertices))
        return self._cache["n_components"]

    def _derived(self, name, make):
        if name not in self._cache:
            a = make()
            a.setflags(write=False)
            self._cache[name] = a
        return self._cache[name]

    @property
    def edge_faces(self):
        """(E,2) int64: faces of the edge's half-edges, -1 if absent (computed on first use)."""
        return self._derived("edge_faces", lambda: self.edge_halfedges // 3)  # -1 stays -1

    @property
    def edge_opposite(self):
        """(E,2) int64: vertex opposite the edge in those faces, -1 if absent (first use)."""
        def make():
            third = self.faces[:, [2, 0, 1]].ravel()  # opposite each half-edge in its face
            h = self.edge_halfedges
            return np.where(h >= 0, np.take(third, np.maximum(h, 0)), -1)
        return self._derived("edge_opposite", make)

    @property
    def is_boundary_edge(self):
        """(E,) bool: the edge has one face (computed on first use)."""
        return self._derived("is_boundary_edge", lambda: (self.edge_halfedges < 0).any(axis=1))

    @property
    def genus(self):
        """Total genus ``(2 c - chi - b) / 2`` (computed on first use)."""
        return int((2 * self.n_components - self.euler_characteristic
                    - len(self.boundary_loops)) // 2)

    @property
    def n_faces(self):
        """Number of faces m."""
        return int(self.faces.shape[0])

    @property
    def n_edges(self):
        """Number of unique edges E."""
        return int(self.edges.shape[0])

    @property
    def euler_characteristic(self):
        """n - E + m."""
        return self.n_vertices - self.n_edges + self.n_faces

    def one_ring(self, v):
        """Counter-clockwise one-ring of vertex ``v`` as a (valence,) int64 array."""
        v = int(v)
        if not 0 <= v < self.n_vertices:
            raise MeshError(f"vertex {v} outside [0, {self.n_vertices})", vertex=v)
        return self.ring[self.ring_offsets[v] : self.ring_offsets[v + 1]]


def _frozen(F):
    """``F`` itself if it is a read-only array owning its data (a Mesh's), else a copy.

    :class:`~bclss_runtime.mesh.Mesh` freezes its faces before building, so that the
    connectivity shares them instead of holding the faces a second time.
    """
    if F.flags.writeable or not F.flags.owndata:
        return F.copy()
    return F


def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)


def build(F, n, rings_only=False):
    """Validate the topology of coerced faces and build their connectivity.

    Parameters
    ----------
    F : (m,3) int64 array
        Faces, indices in ``[0, n)``, no repeated index in a face (:func:`~bclss_runtime.mesh.coerce_mesh`).
    n : int
        Number of vertices.
    rings_only : bool
        Return only the :class:`~bclss_runtime.rings.RingTopology` (valences, boundary
        flags, one-rings): the same checks, less work.

    Returns
    -------
    conn : MeshConnectivity or RingTopology
        (or, rings only on the numpy path, a :class:`~bclss_runtime.corner_fans.FanRings`)

    Raises
    ------
    MeshError
        Non-manifold edge or vertex, inconsistent orientation, duplicated face,
        interior vertex of valence < 3.

    Notes
    -----
    A valid mesh takes the fast path (:mod:`bclss_runtime.corner_fans`: each vertex's
    fan from its own corners, no sort of the half-edges; the full connectivity of a large
    mesh the same in compiled code when numba is installed, :mod:`bclss_runtime.compiled_fans`).
    Anything it does not accept goes to :func:`checked_build`, which gives the same result on a valid mesh and
    otherwise raises the MeshError naming the offending edge or vertex.
    """
    fans = compiled_fans.ring_fans(F, n, full=not rings_only)
    if fans is compiled_fans.NOT_USED:  # the numpy path; rings only: kept as walked fans
        fans = fan_rings(F, n) if rings_only else fan_connectivity(F, n)
    if fans is None:  # an irregular mesh, or one the fast path leaves to the checks
        from .mesh import check_referenced

        check_referenced(F, n)
        return checked_build(F, n, rings_only)
    if isinstance(fans, FanRings):
        return fans
    if rings_only:
        return RingTopology(n_vertices=int(n), valence=fans["valence"],
                            is_boundary_vertex=fans["is_boundary_vertex"],
                            ring_offsets=fans["ring_offsets"], ring=fans["ring"])
    bh = fans["boundary_half"]
    if bh.size:
        loops = _boundary_loops(bh, F.ravel(), F[:, [1, 2, 0]].ravel(), fans["start"])
    else:
        loops = []
    F = _frozen(F)
    conn = dict(fans)
    del conn["boundary_half"], conn["start"]
    _readonly(F, *conn.values(), *loops)
    return MeshConnectivity(n_vertices=int(n), faces=F, boundary_loops=tuple(loops), **conn)


def checked_build(F, n, rings_only=False):
    """:func:`build` by a sort of the half-edges, with every check and its precise error.

    The slow path: taken when :func:`~bclss_runtime.corner_fans.fan_connectivity`
    declines the mesh (it is invalid, or has a vertex of more than
    :data:`~bclss_runtime.corner_fans.MAX_CORNERS` faces); same parameters and result.
    """
    m = F.shape[0]
    nh = 3 * m
    tail = F.ravel()
    head = F[:, [1, 2, 0]].ravel()
    lo = np.minimum(tail, head)
    hi = np.maximum(tail, head)
    direction = (tail > head).astype(np.int64)  # 0: lo -> hi, 1: hi -> lo
    fast = _sorted_halfedges(lo, hi, direction, n, with_edges=not rings_only)
    if fast is not None and rings_only:
        # twins are neighbours in edge order; no edge numbering needed
        order, first = fast[0], fast[1]
        twin = np.full(nh, -1, dtype=np.int64)
        i = np.flatnonzero(~first[1:])
        a, b = order[i], order[i + 1]
        twin[a] = b
        twin[b] = a
        face_edges = None
    elif fast is not None:
        # every (lo, hi, direction) once: at most two half-edges per edge, one each way
        order, first, dir_sorted, edges = fast
        n_edges = edges.shape[0]
        edge_sorted = np.cumsum(first) - 1
        face_edges = np.empty(nh, dtype=np.int64)
        face_edges[order] = edge_sorted
        slot_sorted = 2 * edge_sorted + dir_sorted
        edge_half = np.full(2 * n_edges, -1, dtype=np.int64)
        edge_half[slot_sorted] = order
        slot = 2 * face_edges + direction
    else:
        face_edges, edges, slot, edge_half = _checked_edges(lo, hi, direction, n)
        n_edges = edges.shape[0]
    if face_edges is not None:
        twin = edge_half[slot ^ 1]
        edge_half = edge_half.reshape(n_edges, 2)
    # prev(3f + k) = 3f + (k + 2) % 3, so twin[prev] is a column rotation of twin
    nxt = twin.reshape(m, 3)[:, [2, 0, 1]].ravel()  # next outgoing half-edge ccw around the tail

    n_faces_at = np.bincount(tail, minlength=n)
    boundary_half = np.flatnonzero(twin < 0)
    n_out_boundary = np.bincount(tail[boundary_half], minlength=n)
    if (n_out_boundary > 1).any():
        verts = np.flatnonzero(n_out_boundary > 1)
        raise MeshError(
            f"non-manifold (bow-tie) vertex {int(verts[0])}: its faces form "
            f"{int(n_out_boundary[verts[0]])} separate fans (vertices {listing(verts)})", vertex=verts[0]
        )
    is_bv = n_out_boundary == 1
    valence = n_faces_at + is_bv
    thin = np.flatnonzero((valence < 3) & ~is_bv & (n_faces_at > 0))
    if thin.size:  # e.g. two faces glued back to back: no surface around the vertex
        raise MeshError(
            f"degenerate interior vertex {int(thin[0])}: valence {int(valence[thin[0]])} < 3 "
            f"(faces glued back to back; vertices {listing(thin)})", vertex=thin[0]
        )
    start = np.full(n, nh, dtype=np.int64)  # first outgoing half-edge ...
    np.minimum.at(start, tail, np.arange(nh, dtype=np.int64))
    start[tail[boundary_half]] = boundary_half  # ... or the boundary one
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(valence, out=offsets[1:])
    ring = np.empty(offsets[-1], dtype=np.int64)
    ring_edges = None if rings_only else np.empty(offsets[-1], dtype=np.int64)
    # walk the fans of all vertices with the same number of faces at once
    bverts = np.flatnonzero(is_bv)
    last = np.empty(n, dtype=np.int64) if bverts.size else None
    bad_step, bad_verts = np.iinfo(np.int64).max, []
    for k in np.unique(n_faces_at):
        k = int(k)
        verts = np.flatnonzero(n_faces_at == k)
        st = start[verts]
        H = np.empty((k, verts.size), dtype=np.int64)
        h = st
        for s in range(k):
            bad = h < 0
            if s:
                bad |= h == st
            if bad.any():  # the fan ends (or closes) early: more than one fan
                if s < bad_step:
                    bad_step, bad_verts = s, []
                if s == bad_step:
                    bad_verts.append(verts[bad])
                break
            H[s] = h
            h = nxt[h]
        else:
            idx = offsets[verts][None, :] + np.arange(k)[:, None]
            ring[idx] = head[H]
            if not rings_only:
                ring_edges[idx] = face_edges[H]
            if last is not None:
                last[verts] = H[k - 1]
    if bad_verts:
        verts = np.sort(np.concatenate(bad_verts))
        raise MeshError(
            f"non-manifold (bow-tie) vertex {int(verts[0])}: its faces form more "
            f"than one fan (vertices {listing(verts)})", vertex=verts[0]
        )
    if bverts.size:
        lb = last[bverts]
        closing = lb - lb % 3 + (lb + 2) % 3  # prev
        ring[offsets[bverts + 1] - 1] = tail[closing]
        if not rings_only:
            ring_edges[offsets[bverts + 1] - 1] = face_edges[closing]
    if rings_only:
        return RingTopology(n_vertices=int(n), valence=valence, is_boundary_vertex=is_bv,
                            ring_offsets=offsets, ring=ring)

    loops = _boundary_loops(boundary_half, tail, head, start)
    face_edges = face_edges.reshape(m, 3)
    F = _frozen(F)
    _readonly(F, edges, face_edges, edge_half, valence, offsets, ring, ring_edges, is_bv, *loops)
    return MeshConnectivity(
        n_vertices=int(n),
        faces=F,
        edges=edges,
        face_edges=face_edges,
        edge_halfedges=edge_half,
        valence=valence,
        ring_offsets=offsets,
        ring=ring,
        ring_edges=ring_edges,
        is_boundary_vertex=is_bv,
        boundary_loops=tuple(loops),
    )


def _checked_edges(lo, hi, direction, n):
    """Edge list by a stable argsort, with the manifold and orientation checks.

    The slow path of :func:`_connectivity`, taken only when some ``(lo, hi, direction)``
    repeats; it raises the MeshError naming the offending edge.
    """
    nh = lo.size
    key = lo * np.int64(n) + hi
    order = np.argsort(key, kind="stable")
    skey = key[order]
    first = np.empty(nh, dtype=bool)
    first[0] = True
    np.not_equal(skey[1:], skey[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    n_edges = starts.size
    edge_sorted = np.cumsum(first) - 1
    face_edges = np.empty(nh, dtype=np.int64)
    face_edges[order] = edge_sorted
    os_ = order[starts]
    edges = np.stack([lo[os_], hi[os_]], axis=1)
    count = np.diff(np.append(starts, nh))
    over = np.flatnonzero(count > 2)
    if over.size:
        e = int(over[0])
        faces = np.sort(order[starts[e] : starts[e] + count[e]] // 3)
        raise MeshError(
            f"non-manifold edge {e} ({edges[e, 0]}, {edges[e, 1]}) is shared by "
            f"{count[e]} faces {faces.tolist()} (non-manifold edges {listing(over)})", edge=edges[e], face=faces[0]
        )
    slot = 2 * face_edges + direction
    per_slot = np.bincount(slot, minlength=2 * n_edges)
    clash = np.flatnonzero(per_slot > 1)
    if clash.size:
        e = int(clash[0] // 2)
        faces = np.sort(order[starts[e] : starts[e] + count[e]] // 3)
        raise MeshError(
            f"inconsistent orientation at edge {e} ({edges[e, 0]}, {edges[e, 1]}): "
            f"faces {faces.tolist()} both traverse it in the same direction "
            f"(flipped or duplicated face; edges {listing(clash // 2)})", edge=edges[e], face=faces[-1]
        )
    edge_half = np.full(2 * n_edges, -1, dtype=np.int64)
    edge_half[slot] = np.arange(nh, dtype=np.int64)
    return face_edges, edges, slot, edge_half


def _sorted_halfedges(lo, hi, direction, n, with_edges=True):
    """Half-edges sorted by ``(lo, hi, direction)`` in O(m + n), or None if one repeats.

    A counting sort by ``lo`` (scipy's COO -> CSR conversion) followed by sorting each
    row's few entries, instead of an O(m log m) argsort of the 3 m keys. On a valid mesh
    every ``(lo, hi, direction)`` occurs once, so the CSR data (the half-edge ids) come
    out in key order. If a triple repeats (inconsistent orientation, a duplicated face or
    a non-manifold edge) the CSR conversion sums the duplicates and None is returned,
    so that :func:`_checked_edges` can name the offending edge.

    Returns
    -------
    order : (3m,) int64 array
        The permutation.
    first : (3m,) bool array
        ``order[i]`` starts a new edge.
    dir_sorted : (3m,) int64 array
        ``direction[order]``.
    edges : (E,2) int64 array
        Unique edges, lexicographic.
    """
    import scipy.sparse as sp

    nh = lo.size
    M = sp.csr_matrix((np.arange(1, nh + 1, dtype=np.int64), (lo, 2 * hi + direction)),
                      shape=(n, 2 * n))
    if M.nnz != nh:
        return None
    order = M.data - 1
    col = M.indices.astype(np.int64)
    hs = col >> 1
    first = np.empty(nh, dtype=bool)
    first[0] = True
    np.not_equal(hs[1:], hs[:-1], out=first[1:])
    row_start = M.indptr[:-1]
    first[row_start[row_start < nh]] = True
    if not with_edges:
        return order, first, None, None
    starts = np.flatnonzero(first)
    edges = np.stack([lo[order[starts]], hs[starts]], axis=1)
    return order, first, col & 1, edges


def _n_components(edges, n):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix(
        (np.ones(edges.shape[0], dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(n, n)
    )
    return connected_components(g, directed=False)[0]


def _boundary_loops(boundary_half, tail, head, start):
    """Boundary loops as ordered vertex arrays, by list ranking (pointer doubling)."""
    nb = boundary_half.size
    if nb == 0:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    index_of = np.full(tail.size, -1, dtype=np.int64)
    index_of[boundary_half] = np.arange(nb, dtype=np.int64)
    succ = index_of[start[head[boundary_half]]]
    nodes = np.arange(nb, dtype=np.int64)
    g = coo_matrix((np.ones(nb, dtype=np.int8), (nodes, succ)), shape=(nb, nb))
    n_loops, label = connected_components(g, directed=True, connection="weak")
    first = np.full(n_loops, nb, dtype=np.int64)
    np.minimum.at(first, label, nodes)
    is_end = succ == first[label]
    nx = np.where(is_end, nodes, succ)
    dist = (~is_end).astype(np.int64)
    for _ in range(int(np.ceil(np.log2(max(nb, 2)))) + 1):
        dist = dist + dist[nx]
        nx = nx[nx]
    length = np.bincount(label, minlength=n_loops)
    rank = length[label] - 1 - dist
    order = np.lexsort((rank, label))
    verts = tail[boundary_half[order]]
    splits = np.cumsum(length)[:-1]
    return [np.ascontiguousarray(a) for a in np.split(verts, splits)]
