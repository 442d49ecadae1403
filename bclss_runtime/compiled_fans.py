"""Optional compiled kernel (numba) for the rings-only fan connectivity of large meshes.

The same computation as :func:`bclss_runtime.corner_fans.fan_connectivity` with
``rings_only=True`` -- corners grouped by vertex in ascending corner order (a counting
sort), each vertex's heads matched against its thirds, the fan walked from the first
outgoing half-edge (interior vertex) or from the boundary one -- one vertex at a time in
compiled code instead of as blocks of numpy arrays. It gives the same arrays bit for bit
and declines (returns None) whenever the numpy path would: an edge used twice in one
direction, a vertex whose corners form more than one fan, an interior vertex of valence
< 3, a vertex without faces or with more than
:data:`~bclss_runtime.corner_fans.MAX_CORNERS` faces. A declined mesh goes to the
checked path of :mod:`bclss_runtime.connectivity`, which names the fault.
``tests/runtime/test_compiled_fans.py`` compares both paths on valid and invalid meshes.

It is used only when numba is installed (``pip install "bclss[fast]"``), the mesh has at
least :data:`MIN_CORNERS` corners (below that, importing numba costs more than it saves)
and the environment variable ``BCLSS_COMPILED`` is not ``0``. Without numba the numpy
path runs, with the same results. The kernel is compiled on first use and cached by
numba beside this module (``cache=True``); the first call after installing takes a few
seconds longer.
"""

import os

import numpy as np

from .corner_fans import MAX_CORNERS

__all__ = ["MIN_CORNERS", "NOT_USED", "enabled", "ring_fans"]

MIN_CORNERS = 1 << 16
"""Meshes with fewer corners (3 m) take the numpy path."""

NOT_USED = "not used"
"""What :func:`ring_fans` returns when the kernel does not apply (no numba, small mesh)."""

_KERNEL = []  # the compiled function, once made; [None] if numba is missing


def enabled():
    """Is the compiled kernel available (numba importable, not disabled by ``BCLSS_COMPILED=0``)?"""
    if os.environ.get("BCLSS_COMPILED", "1") == "0":
        return False
    return _kernel() is not None


def _kernel():
    if not _KERNEL:
        try:
            import numba
        except ImportError:
            _KERNEL.append(None)
        else:
            _KERNEL.append(numba.njit(cache=True, nogil=True)(_ring_fans))
    return _KERNEL[0]


def ring_fans(F, n, force=False):
    """Valences, boundary flags and rings of faces ``F`` by the compiled kernel.

    Parameters
    ----------
    F : (m,3) int64 array
        Faces, indices in ``[0, n)``, no repeated index within a face.
    n : int
    force : bool
        Use the kernel whatever the mesh size (tests).

    Returns
    -------
    arrays : dict, None or NOT_USED
        ``valence`` (n,) int64, ``is_boundary_vertex`` (n,) bool, ``ring_offsets``
        (n+1,) int64 and ``ring`` (R,) int64, equal to
        :func:`~bclss_runtime.corner_fans.fan_connectivity`'s; None where that
        declines the mesh; :data:`NOT_USED` when the kernel does not apply.
    """
    m = F.shape[0]
    if not force and 3 * m < MIN_CORNERS:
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
    if not _kernel()(F, int(n), MAX_CORNERS, valence, boundary, offsets, ring):
        return None
    return dict(valence=valence, is_boundary_vertex=boundary, ring_offsets=offsets,
                ring=ring[:offsets[n]])


def _ring_fans(F, n, max_corners, valence, boundary, offsets, ring):  # pragma: no cover - compiled
    """The kernel: fills the outputs and returns True, or returns False (declined)."""
    m = F.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            indptr[F[f, k] + 1] += 1
    for v in range(n):
        c = indptr[v + 1]
        if c == 0 or c > max_corners:
            return False
        indptr[v + 1] = indptr[v] + c
    pos = indptr[:n].copy()
    H = np.empty(3 * m, dtype=np.int32)  # per corner in vertex order: head and third
    T = np.empty(3 * m, dtype=np.int32)
    for f in range(m):  # ascending corner order within each vertex
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        p = pos[a]
        H[p], T[p] = b, c
        pos[a] = p + 1
        p = pos[b]
        H[p], T[p] = c, a
        pos[b] = p + 1
        p = pos[c]
        H[p], T[p] = a, b
        pos[c] = p + 1
    succ = np.empty(max_corners, dtype=np.int64)
    n_heads = np.empty(max_corners, dtype=np.int64)
    off = 0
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
                return False  # an edge used twice in the same direction
            n_heads[j] = cnt
            succ[j] = nxt
            if cnt == 0:
                bnd = True  # the fan ends at corner j
        if K < 3 and not bnd:
            return False
        start = 0
        if bnd:  # the first corner whose head is no third
            for i in range(K):
                h = H[s0 + i]
                found = False
                for j in range(K):
                    if T[s0 + j] == h:
                        found = True
                        break
                if not found:
                    start = i
                    break
        c = start
        count = 0
        last = start
        while c >= 0:
            if count == K:
                return False  # the walk goes on past K corners
            ring[off + count] = H[s0 + c]
            count += 1
            last = c
            if n_heads[c] == 0 or succ[c] == start:
                c = -1
            else:
                c = succ[c]
        if count != K:
            return False  # the fan closes or ends early: more than one fan
        if bnd:
            ring[off + K] = T[s0 + last]
        val = K + 1 if bnd else K
        valence[v] = val
        boundary[v] = bnd
        off += val
        offsets[v + 1] = off
    return True
