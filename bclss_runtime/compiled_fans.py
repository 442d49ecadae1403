"""Optional compiled kernel (numba) for the fan connectivity, rings only or full.

The same computation as :func:`bclss_runtime.corner_fans.fan_connectivity` -- corners
grouped by vertex in ascending corner order (a counting sort), each vertex's heads
matched against its thirds, the fan walked from the first outgoing half-edge (interior
vertex) or from the boundary one, and for the full connectivity each edge numbered by its
place among the smaller end's larger neighbours -- one vertex at a time in compiled code
instead of as blocks of numpy arrays. It gives the same arrays bit for bit, in the same
layout, and declines (returns None) whenever the numpy path would: an edge used twice in
one direction, a vertex whose corners form more than one fan, an interior vertex of
valence < 3, a vertex without faces or with more than
:data:`~bclss_runtime.corner_fans.MAX_CORNERS` faces. A declined mesh goes to the
checked path of :mod:`bclss_runtime.connectivity`, which names the fault.
``tests/runtime/test_compiled_fans.py`` compares both paths on valid and invalid meshes.

It is used only when numba is installed (``pip install "bclss[fast]"``) and the
environment variable ``BCLSS_COMPILED`` is not ``0``, and only for the full connectivity
(``Mesh``, subdivision): for meshes of at least :data:`MIN_CORNERS` corners (below that,
importing numba costs more than it saves) and, once the kernel is loaded in the process
(:func:`loaded`), for every mesh. Rings only (classification, validation, reading) always
take the numpy path, which is faster at every measured size in a fresh process
(``benchmarks/bench_compiled.py``; figures at :data:`MIN_CORNERS`). Without numba the numpy path runs, with the same results. The
kernel is compiled on first use and cached by numba (beside this module, or in the user's
cache directory); the first call after installing takes a few seconds longer.
"""

import os

import numpy as np

from .corner_fans import MAX_CORNERS

__all__ = ["MIN_CORNERS", "NOT_USED", "enabled", "loaded", "ring_fans"]

MIN_CORNERS = 1 << 23
"""Full connectivities of fewer corners (3 m) take the numpy path unless the kernel is loaded.

Measured by ``benchmarks/bench_compiled.py`` (2026-12-24, 2 cores shared, load 2.3-3.4;
sphere hulls, medians of 5 fresh processes, CPU ms): the first full build in a fresh
process, numpy path against kernel (importing numba and loading the cached kernel
included), 73 / 473 at 100 k vertices, 195 / 607 at 300 k, 842-1276 / 1110-1227 at 1 M
(two runs: even), 2408 / 1608 at 2 M, 3961 / 2715 at 3 M; with the kernel loaded it is
faster at every size (61 / 26 at 100 k, 620 / 514 at 1 M, 2802 / 2150 at 3 M). So a single
call gains from between 1 M and 2 M vertices (6 M - 12 M corners) on: 2^23 corners, about
1.4 M vertices. Rings only the numpy path wins in a fresh process at every size (835 / 1511
at 3 M vertices, 18 M corners), so :func:`ring_fans` leaves them to it. With the kernel
loaded it won from 1 M vertices on in that run (170 / 193 at 1 M, 666 / 783 at 3 M) but not
in a quieter one (load 0.5-1.1: 198 / 148 at 1 M, 610 / 535 at 3 M)."""

NOT_USED = "not used"
"""What :func:`ring_fans` returns when the kernel does not apply (no numba, rings only, small mesh)."""

_KERNEL = []  # the compiled function, once made; [None] if numba is missing


def enabled():
    """Is the compiled kernel available (numba importable, not disabled by ``BCLSS_COMPILED=0``)?"""
    if os.environ.get("BCLSS_COMPILED", "1") == "0":
        return False
    return _kernel() is not None


def loaded():
    """Has the kernel been compiled (or loaded from numba's cache) in this process already?

    Then full connectivities of any size use it: what :data:`MIN_CORNERS` avoids,
    importing numba and loading the kernel, is paid.
    """
    return bool(_KERNEL) and _KERNEL[0] is not None and bool(_KERNEL[0].signatures)


def _kernel():
    if not _KERNEL:
        try:
            import numba
        except ImportError:
            _KERNEL.append(None)
        else:
            _KERNEL.append(numba.njit(cache=True, nogil=True)(_fans_kernel))
    return _KERNEL[0]


def ring_fans(F, n, force=False, full=False):
    """Valences, boundary flags and rings (and, with ``full``, edges) of faces ``F``, compiled.

    Parameters
    ----------
    F : (m,3) int64 array
        Faces, indices in ``[0, n)``, no repeated index within a face.
    n : int
    force : bool
        Use the kernel whatever the mesh size, rings only too (tests).
    full : bool
        Also the edge arrays of the full connectivity.

    Returns
    -------
    arrays : dict, None or NOT_USED
        ``valence`` (n,) int64, ``is_boundary_vertex`` (n,) bool, ``ring_offsets``
        (n+1,) int64 and ``ring`` (R,) int64 and, with ``full``, ``edges``,
        ``face_edges``, ``edge_halfedges``, ``ring_edges``, ``start`` and
        ``boundary_half``: equal to
        :func:`~bclss_runtime.corner_fans.fan_connectivity`'s; None where that
        declines the mesh; :data:`NOT_USED` when the kernel does not apply (no numba,
        switched off, rings only, or fewer than :data:`MIN_CORNERS` corners before the
        kernel is loaded).
    """
    m = F.shape[0]
    if not force and (not full or (3 * m < MIN_CORNERS and not loaded())):
        return NOT_USED
    if not enabled():
        return NOT_USED
    if 3 * m >= 2**31 - 2 or n >= 2**31 - 2 or m == 0:
        return None
    F = np.ascontiguousarray(F, dtype=np.int64)
    ring = np.empty(3 * m + n, dtype=np.int64)  # at most K + 1 entries per vertex
    valence = np.empty(n, dtype=np.int64)
    boundary = np.empty(n, dtype=np.bool_)
    offsets = np.empty(n + 1, dtype=np.int64)
    size = 3 * m + n if full else 0
    spoke = np.empty(size, dtype=np.int64)  # a half-edge of each spoke, then its edge
    start = np.empty(n if full else 0, dtype=np.int64)
    face_edges = np.empty(3 * m if full else 0, dtype=np.int64)
    edges = np.empty((2, size), dtype=np.int32)  # at most one edge per ring slot (E unknown)
    edge_half = np.empty((2, size), dtype=np.int32)
    E = _kernel()(F, int(n), MAX_CORNERS, full, valence, boundary, offsets, ring, spoke, start,
                  face_edges, edges, edge_half)
    if E < 0:
        return None
    R = int(offsets[n])
    arrays = dict(valence=valence, is_boundary_vertex=boundary, ring_offsets=offsets, ring=ring[:R])
    if full:
        arrays.update(edges=edges[:, :E].astype(np.int64).T,  # (E, 2) views of (2, E), as there
                      face_edges=face_edges.reshape(m, 3),
                      edge_halfedges=edge_half[:, :E].astype(np.int64).T,
                      ring_edges=spoke[:R], start=start, boundary_half=np.sort(start[boundary]))
    return arrays


def _fans_kernel(F, n, max_corners, full, valence, boundary, offsets, ring, spoke, start,
               face_edges, edges, edge_half):  # pragma: no cover - compiled
    """The kernel: fills the outputs and returns the number of edges (0 for rings only), or -1.

    -1: declined. With ``full``, ``spoke`` holds the spoke edge of every ring slot on return.
    """
    m = F.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            indptr[F[f, k] + 1] += 1
    for v in range(n):
        c = indptr[v + 1]
        if c == 0 or c > max_corners:
            return -1
        indptr[v + 1] = indptr[v] + c
    pos = indptr[:n].copy()
    H = np.empty(3 * m, dtype=np.int32)  # per corner in vertex order: head, third, corner id
    T = np.empty(3 * m, dtype=np.int32)
    C = np.empty(3 * m if full else 0, dtype=np.int32)
    for f in range(m):  # ascending corner order within each vertex
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        p = pos[a]
        H[p], T[p] = b, c
        if full:
            C[p] = 3 * f
        pos[a] = p + 1
        p = pos[b]
        H[p], T[p] = c, a
        if full:
            C[p] = 3 * f + 1
        pos[b] = p + 1
        p = pos[c]
        H[p], T[p] = a, b
        if full:
            C[p] = 3 * f + 2
        pos[c] = p + 1
    succ = np.empty(max_corners, dtype=np.int64)
    n_heads = np.empty(max_corners, dtype=np.int64)
    walk = np.empty(max_corners, dtype=np.int64)  # the corners in fan order (full)
    off = 0
    n_edges = 0
    offsets[0] = 0
    for v in range(n):
        s0 = indptr[v]
        K = indptr[v + 1] - s0
        bnd = False
        for j in range(K):  # per third: the head equal to it (the next corner ccw)
            t = T[s0 + j]
            cnt = 0
            nxt = 0
            for i in range(K):
                if H[s0 + i] == t:
                    cnt += 1
                    nxt = i
            if cnt > 1:
                return -1  # an edge used twice in the same direction
            n_heads[j] = cnt
            succ[j] = nxt
            if cnt == 0:
                bnd = True  # the fan ends at corner j
        if K < 3 and not bnd:
            return -1
        first = 0
        if bnd:  # the first corner whose head is no third
            for i in range(K):
                h = H[s0 + i]
                found = False
                for j in range(K):
                    if T[s0 + j] == h:
                        found = True
                        break
                if not found:
                    first = i
                    break
        c = first
        count = 0
        last = first
        while c >= 0:
            if count == K:
                return -1  # the walk goes on past K corners
            ring[off + count] = H[s0 + c]
            walk[count] = c
            count += 1
            last = c
            if n_heads[c] == 0 or succ[c] == first:
                c = -1
            else:
                c = succ[c]
        if count != K:
            return -1  # the fan closes or ends early: more than one fan
        val = K + 1 if bnd else K
        if bnd:
            ring[off + K] = T[s0 + last]
        if full:
            start[v] = C[s0 + walk[0]]
            for s in range(val):
                p = ring[off + s]
                h_out = C[s0 + walk[s]] if s < K else -1  # v -> p_s
                if s == 0 and bnd:
                    h_in = -1
                else:  # p_s -> v: the half-edge before corner s - 1 (cyclically) in its face
                    q = C[s0 + walk[s - 1 if s > 0 else K - 1]]
                    h_in = q - 1 if q % 3 else q + 2
                spoke[off + s] = h_out if s < K else h_in
                if p > v:  # the edge (v, p): its place among v's larger neighbours
                    rank = 0
                    for t in range(val):
                        if v < ring[off + t] < p:
                            rank += 1
                    e = n_edges + rank
                    edges[0, e] = v
                    edges[1, e] = p
                    edge_half[0, e] = h_out
                    edge_half[1, e] = h_in
                    if h_out >= 0:
                        face_edges[h_out] = e
                    if h_in >= 0:
                        face_edges[h_in] = e
            for s in range(val):
                if ring[off + s] > v:
                    n_edges += 1
        valence[v] = val
        boundary[v] = bnd
        off += val
        offsets[v + 1] = off
    if full:
        for r in range(off):
            spoke[r] = face_edges[spoke[r]]
    return n_edges
