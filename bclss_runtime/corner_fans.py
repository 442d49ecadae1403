"""Connectivity of a valid mesh from each vertex's fan of corners, without sorting edges.

The fast path of :func:`bclss_runtime.connectivity.build`. Corner ``c = 3 f + k`` of face
``f`` sits at vertex ``v = F[f, k]`` and is half-edge ``c`` of the face, running from ``v``
to its *head* ``F[f, k+1]``; the face's third vertex is the corner's *third*
``F[f, k+2]``. Around ``v`` the faces are the triangles ``(v, head, third)``, and the next
one counter-clockwise is the corner whose head is this corner's third. So the one-ring of
``v`` (docs/local_net.md) is found among ``v``'s own corners alone: the corners are grouped
by vertex (one counting sort), each vertex's heads are matched against its thirds, and the
fan is walked from the first outgoing half-edge (interior vertex) or from the boundary one.
The twin of ring slot ``s`` (half-edge ``v -> p_s``) is the half-edge ``p_s -> v`` before
corner ``s - 1`` in its face, and the sorted edge list comes from ranking each vertex's
larger neighbours, so no global sort of the 3 m half-edges is done.

Vertices are processed in blocks of equal (or, to keep the number of numpy calls small on
small meshes, padded) number of corners k, as ``(k, G)`` arrays, in chunks that bound the
temporaries: first every fan is matched and walked (:func:`_walk`), then, once the
valences and so the ring offsets are known, the walked fans are written out
(:func:`_write`). With the rings only (:func:`fan_rings`, what classification and the
readers' validation ask for) the walked fans are kept instead, as a :class:`FanRings`: the
CSR rings are written on first use, and classification reads each valence's rings
ring-major straight from the fans. Any irregularity (an edge used twice in one direction, an edge of more
than two faces, a vertex whose corners form more than one fan, an interior vertex of
valence < 3, a vertex without faces, a fan of more than :data:`MAX_CORNERS` faces) makes
:func:`fan_connectivity` return None: the checked path of
:mod:`bclss_runtime.connectivity` then names the offending edge or vertex. On a valid
mesh both give the same arrays (``tests/runtime/test_corner_fans.py``).
"""

import sys

import numpy as np

__all__ = ["MAX_CORNERS", "FanRings", "fan_connectivity", "fan_rings"]

MAX_CORNERS = 255
"""Vertices with more faces than this are left to the checked path (the matching costs k^2)."""

_CHUNK = 1 << 20  # elements of a chunk's (k, k, G) matching temporaries
# Corners are grouped by vertex with scipy's counting sort (3x faster than numpy's sort)
# above _SCIPY_ABOVE corners if scipy.sparse is loaded anyway, else above _SORT_BELOW,
# where the sort's extra time outweighs the 0.1-0.5 s of importing scipy.sparse.
_SCIPY_ABOVE = 1 << 15
_SORT_BELOW = 1 << 22
_SMALL = 1 << 16  # extra (padded) work up to which blocks of different k are merged
_PAD = -1  # ring entry / corner of a padding slot; never a vertex, never "owned"
_PAD_T = -2  # third of a padding corner: matches no head
_INT32_MAX = np.iinfo(np.int32).max


def fan_connectivity(F, n, rings_only=False):
    """Connectivity of faces ``F`` from the vertex fans, or None if the mesh is irregular.

    Parameters
    ----------
    F : (m,3) int64 array
        Faces, indices in ``[0, n)``, no repeated index within a face.
    n : int
    rings_only : bool
        Only valences, boundary flags and one-rings.

    Returns
    -------
    arrays : dict or None
        ``valence``, ``is_boundary_vertex``, ``ring_offsets``, ``ring`` and, unless
        ``rings_only``, ``edges``, ``face_edges``, ``edge_halfedges`` and ``ring_edges``,
        with the dtypes and meaning of
        :class:`~bclss_runtime.connectivity.MeshConnectivity`, and
        ``start`` (each vertex's first outgoing half-edge) and ``boundary_half`` (the
        half-edges without twin, ascending). None whenever something is not a regular
        fan (see the module docstring).
    """
    if rings_only:
        rings = fan_rings(F, n)
        return None if rings is None else dict(
            valence=rings.valence, is_boundary_vertex=rings.is_boundary_vertex,
            ring_offsets=rings.ring_offsets, ring=rings.ring)
    walked = _walk_fans(F, n, full=True)
    if walked is None:
        return None
    valence, bnd, fans, n_owned = walked
    m = F.shape[0]
    offsets = _offsets(valence)
    R = int(offsets[-1])
    out = _Out(R, n, 3 * m, offsets, n_owned)
    while fans:  # free each chunk once written
        _write(fans.pop(), out)
    face_edges = out.face_edges.astype(np.int64)
    return dict(
        valence=valence, is_boundary_vertex=bnd, ring_offsets=offsets, ring=out.ring[:R],
        edges=out.edges.astype(np.int64).T,  # (E, 2) views of (2, E): refinement's layout
        face_edges=face_edges.reshape(m, 3),
        edge_halfedges=out.edge_half.astype(np.int64).T,
        ring_edges=face_edges.take(out.spoke[:R]),
        start=out.start,
        boundary_half=np.sort(out.start[bnd]),
    )


def fan_rings(F, n):
    """Valences, boundary flags and one-rings of faces ``F``, or None if the mesh is irregular.

    The same checks and rings as ``fan_connectivity(F, n, rings_only=True)``, returned as a
    :class:`FanRings` that keeps the walked fans and writes the CSR ``ring`` only when it is
    first read.
    """
    walked = _walk_fans(F, n, full=False)
    return None if walked is None else FanRings(n, walked[0], walked[1], walked[2])


def _offsets(valence):
    offsets = np.zeros(valence.size + 1, dtype=np.int64)
    np.cumsum(valence, out=offsets[1:])
    return offsets


def _walk_fans(F, n, full):
    """Match and walk every vertex's fan: (valence, boundary, fans, n_owned) or None."""
    m = F.shape[0]
    nh = 3 * m
    if nh >= 2**31 - 2 or n >= 2**31 - 2 or m == 0:
        return None
    ht = np.empty((m, 3, 2), dtype=np.int32)  # per corner (head, third), packed in an int64
    ht[:, :2, 0] = F[:, 1:]
    ht[:, 2, 0] = F[:, 0]
    ht[:, 1:, 1] = F[:, :2]
    ht[:, 0, 1] = F[:, 2]
    indptr, corner, ht = _corners_by_vertex(F, ht.view(np.int64).ravel(), n)
    nfa = np.diff(indptr)
    if int(nfa.max()) > MAX_CORNERS or int(nfa.min()) == 0:
        return None
    fans = []
    bnd = np.zeros(n, dtype=bool)
    n_owned = np.zeros(n, dtype=np.int64) if full else None
    for K, verts in _blocks(nfa):
        G = max(1, _CHUNK // (K * K))
        for s in range(0, verts.size, G):
            fan = _walk(verts[s:s + G], K, nfa, indptr, ht, corner if full else None)
            if fan is None:
                return None
            bnd[fan.verts] = fan.boundary
            if full:
                n_owned[fan.verts] = fan.n_owned
            fans.append(fan)
    del ht, corner
    valence = nfa.astype(np.int64)
    valence += bnd
    return valence, bnd, fans, n_owned


class FanRings:
    """Valences, boundary flags and one-rings of a valid mesh, the rings kept as walked fans.

    The attributes of :class:`~bclss_runtime.rings.RingTopology` (``n_vertices``,
    ``valence``, ``is_boundary_vertex``, ``ring_offsets``, ``ring``); ``ring`` is written
    from the fans on first use, as :func:`fan_connectivity` writes it. Classification reads
    the rings it needs straight from the fans instead (:meth:`interior_rings`), so a mesh
    that is only validated or classified never has its CSR rings written.
    """

    def __init__(self, n, valence, bnd, fans):
        self.n_vertices = int(n)
        self.valence = valence
        self.is_boundary_vertex = bnd
        self.ring_offsets = _offsets(valence)
        self._fans = fans
        self._ring = None

    @property
    def ring(self):
        """(R,) int64: the CSR rings (written on first use)."""
        if self._ring is None:
            R = int(self.ring_offsets[-1])
            out = _Out(R, self.n_vertices, 0, self.ring_offsets, None)
            for fan in self._fans:
                _write(fan, out)
            self._ring = out.ring[:R]
        return self._ring

    def interior_rings(self, n, size):
        """The rings of the interior vertices of valence ``n``, ring-major, from the fans.

        Yields ``(verts, ring)``: ascending vertex ids (all of them over the pieces, in
        order) and their rings as an (n, G) int32 array, ``ring[j, g]`` = neighbour j of
        vertex g, as :func:`~bclss_runtime.rings.gather_rings` gives them (``ring_major``),
        in pieces of at most ``size`` vertices.
        """
        for fan in self._fans:
            if not fan.k_lo <= n <= fan.k_hi:
                continue
            take = fan.kv == n
            take &= ~fan.boundary
            if take.all():
                verts, ring = fan.verts, fan.ring[:n]
            else:
                cols = np.flatnonzero(take)
                if cols.size == 0:
                    continue
                verts, ring = fan.verts.take(cols), fan.ring[:n].take(cols, axis=1)
            for s in range(0, verts.size, size):
                yield verts[s:s + size], ring[:, s:s + size]


def _corners_by_vertex(F, payload, n):
    """Corners grouped by vertex, ascending within a vertex: (indptr, corner, payload)."""
    tail = F.ravel()
    nh = tail.size
    if nh < _SCIPY_ABOVE or (nh < _SORT_BELOW and "scipy.sparse" not in sys.modules):
        key = tail << 32
        key |= np.arange(nh, dtype=np.int64)
        key.sort()
        corner = key.astype(np.int32)  # the low 32 bits
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(tail, minlength=n), out=indptr[1:])
        return indptr, corner, np.take(payload, corner)
    import scipy.sparse as sp

    # one entry per corner, in row c and column tail[c]: CSR -> CSC is a counting sort
    A = sp.csr_matrix((payload, tail.astype(np.int32), np.arange(nh + 1, dtype=np.int32)),
                      shape=(nh, n)).tocsc()
    if not A.has_sorted_indices:
        A.sort_indices()
    return A.indptr.astype(np.int64), A.indices, A.data


def _blocks(nfa):
    """(K, vertices) blocks: equal number of corners, merged with padding while that is cheap."""
    count = np.bincount(nfa)
    ks = np.flatnonzero(count).tolist()
    count = count.tolist()
    blocks, lo = [], 0
    while lo < len(ks):
        hi, exact, verts = lo, count[ks[lo]] * ks[lo] ** 2, count[ks[lo]]
        while hi + 1 < len(ks):
            k = ks[hi + 1]
            more = exact + count[k] * k * k
            if (verts + count[k]) * k * k > more + _SMALL:  # padding costs
                break
            hi, exact, verts = hi + 1, more, verts + count[k]
        k_lo, k_hi = ks[lo], ks[hi]
        if lo == 0 and hi == len(ks) - 1:  # one block of every vertex
            blocks.append((k_hi, np.arange(nfa.size)))
            break
        sel = nfa == k_lo if k_lo == k_hi else (nfa >= k_lo) & (nfa <= k_hi)
        blocks.append((k_hi, np.flatnonzero(sel)))
        lo = hi + 1
    return blocks


class _Fan:
    """The walked fans of a chunk of G vertices, in walk order, as (K+1, G) arrays."""

    __slots__ = ("verts", "kv", "k_lo", "k_hi", "boundary", "ring", "corner", "rank", "owned",
                 "n_owned")


def _walk(verts, K, nfa, indptr, ht, corner):
    """Match and walk the fans of ``verts`` (at most K corners each); None if irregular.

    ``corner`` (the corner ids in vertex order) is given for the full connectivity, None
    for rings only.
    """
    G = verts.size
    sink = K * G
    if G == nfa.size:  # every vertex (verts is 0 .. n-1)
        kv, base = nfa, indptr[:-1]
    else:
        kv, base = nfa.take(verts), indptr.take(verts)
    idx = np.add.outer(np.arange(K), base)  # (K, G) positions in vertex order
    k_lo = int(kv.min())
    padded = k_lo < K
    if padded:
        pad = np.arange(K)[:, None] >= kv  # (K, G)
        np.minimum(idx, ht.size - 1, out=idx)  # stay in bounds; padding is overwritten
    HT = ht.take(idx).view(np.int32).reshape(K, G, 2)
    Hs = np.empty(sink + 1, dtype=np.int32)  # heads, with the walk's sink appended
    H = Hs[:sink].reshape(K, G)
    H[...] = HT[:, :, 0]
    Hs[sink] = _PAD
    T = np.ascontiguousarray(HT[:, :, 1])
    if padded:
        np.putmask(H, pad, _PAD)
        np.putmask(T, pad, _PAD_T)
    dt = np.int8 if K < 127 else np.int16
    eq = T[None, :, :] == H[:, None, :]  # eq[i, j]: head i is third j
    n_heads = eq.sum(axis=0, dtype=dt)  # per third: heads equal to it (1; 0 at the fan's end)
    if n_heads.max() > 1:
        return None  # an edge used twice in the same direction
    succ = np.multiply(eq, np.arange(K, dtype=dt)[:, None, None], dtype=dt).sum(axis=0, dtype=dt)
    ends = n_heads == 0  # the corner's third is no head: the fan ends there (or padding)
    end = ends & ~pad if padded else ends
    boundary = end.any(axis=0)
    if k_lo < 3 and (~boundary & (kv < 3)).any():
        return None
    col = np.arange(G)
    if boundary.any():
        first = eq.sum(axis=1, dtype=dt) == 0  # per head: no third equals it (the start)
        if padded:
            first &= ~pad
        start = np.where(boundary, first.argmax(axis=0), 0)
    else:
        start = np.zeros(G, dtype=np.intp)  # interior: the first outgoing half-edge
    del eq
    # successor as a flat index into (K, G); the fan's end, padding and the corner before
    # the start of a closed fan lead to the sink
    nxt = np.empty(sink + 1, dtype=np.intp)
    flat = nxt[:sink].reshape(K, G)
    np.multiply(succ, G, out=flat, dtype=np.intp)
    flat += col
    ends |= succ == start.astype(dt)
    np.putmask(flat, ends, sink)
    nxt[sink] = sink
    walk = np.empty((K + 1, G), dtype=np.intp)
    np.multiply(start, G, out=walk[0])
    walk[0] += col
    for s in range(1, K + 1):
        nxt.take(walk[s - 1], out=walk[s])
    if ((walk != sink).sum(axis=0) != kv).any():
        return None  # the fan closes or ends early: more than one fan at the vertex
    fan = _Fan()
    fan.verts, fan.kv, fan.boundary = verts, kv, boundary
    fan.k_lo, fan.k_hi = k_lo, K
    ring = np.empty((K + 1, G), dtype=np.int32)  # the ring in walk order (padding beyond)
    Hs.take(walk[:K], out=ring[:K])
    ring[K] = _PAD
    if boundary.any():  # a boundary vertex's last ring entry: the third of its last corner
        b = np.flatnonzero(boundary)
        last = walk.ravel().take((kv[b] - 1) * G + b)
        ring.ravel()[kv[b] * G + b] = T.ravel().take(last)
    fan.ring = ring
    if corner is not None:
        Cs = np.empty(sink + 1, dtype=np.int32)
        corner.take(idx, out=Cs[:sink].reshape(K, G))
        Cs[sink] = _PAD
        fan.corner = Cs.take(walk[:K])
        # rank of each larger neighbour among the vertex's larger neighbours: its edge's
        # place in the sorted edge list
        owned = ring > verts.astype(np.int32)  # padding is never owned
        key = np.where(owned, ring, _INT32_MAX)  # the others sort last
        fan.rank = (key[None, :, :] < key[:, None, :]).sum(axis=1, dtype=np.int16)
        fan.owned = owned
        fan.n_owned = owned.sum(axis=0)
    return fan


class _Out:
    """The output arrays :func:`_write` fills (each with a sink slot where noted)."""

    def __init__(self, R, n, nh, offsets, n_owned):
        self.offsets = offsets
        self.ring = np.empty(R + 1, dtype=np.int64)  # + sink
        self.full = n_owned is not None
        if not self.full:
            return
        self.edge_off = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(n_owned, out=self.edge_off[1:])
        E = int(self.edge_off[-1])
        self.edges = np.empty((2, E), dtype=np.int32)  # int64 when handed out
        self.edge_half = np.empty((2, E), dtype=np.int32)
        self.face_edges = np.empty(nh, dtype=np.int32)
        self.spoke = np.empty(R + 1, dtype=np.int32)  # a half-edge of each spoke (+ sink)
        self.start = np.empty(n, dtype=np.int64)


def _prev(c):
    """The half-edge before half-edges ``c >= 0`` in their faces (ending at c's tail)."""
    q = c // 3
    q *= 3
    p = c - 1
    np.add(p, 3, out=p, where=c == q)  # c = 3 f: the face's last half-edge 3 f + 2
    return p


def _write(fan, out):
    """Write a chunk's walked fans into the outputs at their ring slots and edges."""
    Kp, G = fan.ring.shape
    K = Kp - 1
    ring = fan.ring
    closed = not fan.boundary.any()
    offv = out.offsets.take(fan.verts)
    if closed and fan.kv.min() == K:  # every ring fills rows 0..K-1
        spos = (offv[None, :] + np.arange(K)[:, None]).T.copy()
        out.ring[spos] = ring[:K].T
    else:
        val = fan.kv + fan.boundary
        slots = np.arange(Kp)[:, None]
        spos = offv[None, :] + slots  # (K+1, G) ring slots; beyond a ring: the sink
        np.putmask(spos, slots >= val, out.ring.size - 1)
        spos = spos.T.copy()  # vertex by vertex: the writes run along the ring
        out.ring[spos] = ring.T
    if not out.full:
        return
    cw = fan.corner  # (K, G); entries beyond a fan are padding
    col = np.arange(G)
    # the slots of larger neighbours (each edge once), vertex by vertex, as flat (s, g)
    own = np.flatnonzero(fan.owned.T)
    g, s = np.divmod(own, Kp)
    own = s * G + g
    eid = np.repeat(out.edge_off.take(fan.verts), fan.n_owned) + fan.rank.ravel().take(own)
    out.edges[0, eid] = np.repeat(fan.verts, fan.n_owned)
    out.edges[1, eid] = ring.ravel().take(own)
    # slot s: half-edge v -> p_s is corner s (none for a boundary fan's last slot), and
    # p_s -> v the half-edge before corner s - 1 (cyclically; none at a boundary start)
    out_h = np.where(s < K, cw.ravel().take(np.minimum(own, K * G - 1)), -1)
    before = own - G
    first = s == 0
    before[first] = ((fan.kv - 1) * G + col).take(g[first])
    in_h = _prev(cw.ravel().take(before))
    if not closed:
        in_h[first & fan.boundary.take(g)] = -1
    out.edge_half[0, eid] = out_h
    out.edge_half[1, eid] = in_h
    if closed:  # every spoke has both half-edges
        out.face_edges[out_h] = eid
        out.face_edges[in_h] = eid
        if spos.shape[1] == K:
            out.spoke[spos] = cw.T
        else:  # padded: slot K lies beyond every closed ring (the sink)
            out.spoke[spos[:, :K]] = cw.T
    else:
        for h in (out_h, in_h):
            ok = h >= 0
            out.face_edges[h[ok]] = eid[ok]
        spoke = np.empty((Kp, G), dtype=np.int32)
        spoke[:K] = cw
        last = (fan.kv - 1) * G + col  # a boundary fan's last slot: p_K -> v only
        spoke.ravel()[last + G] = _prev(cw.ravel().take(last))
        out.spoke[spos] = spoke.T
    out.start[fan.verts] = cw[0]
