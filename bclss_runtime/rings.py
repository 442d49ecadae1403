"""One-rings of a mesh's vertices, in one place and one layout.

A vertex's *1-ring* is its neighbours in counter-clockwise order seen from outside (the
p_1..p_n of docs/local_net.md), starting at an arbitrary neighbour for an interior vertex
and, for a boundary vertex, running from one boundary neighbour to the other. The rings
of all vertices are stored in CSR form (``ring_offsets``, ``ring``); a vertex's *closed*
ring is ``[vertex, ring...]``, the column order of the tables' ``W``.

Layout: every array this module hands out is ``(G, n)`` (one row per vertex of a group
of G vertices of valence n) or ``(G, n+1)`` for closed rings. :func:`gather_rings` is
the only place where rings are cut out of the CSR arrays.

* :class:`RingTopology` -- valences, boundary flags and rings: what classification and
  the corrections need of a mesh. :class:`~bclss_runtime.connectivity.MeshConnectivity`
  carries the same attributes; subdivision hands on a RingTopology of the refined mesh
  (holding the rings of the tracked vertices only) without validating it again.
* :class:`RingGroup` -- the interior vertices of one valence with their rings.
* :func:`ring_groups` -- group a topology's interior vertices by valence.
"""

from dataclasses import dataclass

import numpy as np

from .stencils import is_bclss_modified

__all__ = ["RingTopology", "RingGroup", "gather_rings", "closed_rings", "ring_groups",
           "modified_vertices"]


@dataclass(frozen=True, eq=False)
class RingTopology:
    """Valences, boundary flags and counter-clockwise 1-rings of a mesh.

    Attributes
    ----------
    n_vertices : int
    valence : (n,) int64 array
    is_boundary_vertex : (n,) bool array
    ring_offsets : (n+1,) int64 array
    ring : (R,) int64 array
        Counter-clockwise 1-ring of v: ``ring[ring_offsets[v]:ring_offsets[v+1]]``. A
        refined mesh's RingTopology holds only the rings of the tracked vertices (the
        old interior vertices of valence >= 5, != 6); the others are empty.
    """

    n_vertices: int
    valence: np.ndarray
    is_boundary_vertex: np.ndarray
    ring_offsets: np.ndarray
    ring: np.ndarray


def gather_rings(topo, verts, n, ring_major=False):
    """1-rings of vertices of one valence.

    Parameters
    ----------
    topo : RingTopology or MeshConnectivity
    verts : (G,) int64 array
        Vertices whose stored ring has length ``n``.
    n : int
    ring_major : bool
        Return the transpose, ``ring[j, g]`` = neighbour j of vertex g.

    Returns
    -------
    ring : (G, n) int64 array, or (n, G) if ``ring_major``
    """
    off = np.take(np.asarray(topo.ring_offsets), verts)
    j = np.arange(int(n))
    idx = off[None, :] + j[:, None] if ring_major else off[:, None] + j[None, :]
    return np.take(np.asarray(topo.ring), idx)


def closed_rings(topo, verts, n):
    """Closed 1-rings ``[v, p_1..p_n]`` of vertices of one valence, (G, n+1) int64."""
    out = np.empty((np.size(verts), int(n) + 1), dtype=np.int64)
    out[:, 0] = verts
    out[:, 1:] = gather_rings(topo, verts, n)
    return out


def modified_vertices(topo):
    """(n,) bool: interior vertices of valence >= 5, != 6 (those the BCLSS modifies)."""
    return ~np.asarray(topo.is_boundary_vertex) & np.asarray(is_bclss_modified(topo.valence))


@dataclass(frozen=True, eq=False)
class RingGroup:
    """Interior vertices of one valence with their counter-clockwise 1-rings.

    Attributes
    ----------
    n : int
        Valence.
    vertex : (G,) int64 array
    ring : (G,n) int64 array
        Counter-clockwise neighbours (arbitrary start).
    loop_spokes : (G,n) bool array
        Spoke j joins two BCLSS-modified vertices, so it takes Loop's edge rule at the
        first step (always False for ``scheme="loop"`` and for unmodified valences).
    """

    n: int
    vertex: np.ndarray
    ring: np.ndarray
    loop_spokes: np.ndarray

    @property
    def exact_at_level0(self):
        """(G,) bool: no spoke takes Loop's rule, so ``W p`` is exact at level 0."""
        return ~self.loop_spokes.any(axis=1)

    def closed_rings(self):
        """(G, n+1) int64: ``[vertex, ring]``, the column order of ``W``."""
        return np.concatenate([self.vertex[:, None], self.ring], axis=1)


def ring_groups(topo, scheme="bclss", valences=None, subset=None):
    """Group the interior vertices of a mesh by valence.

    Parameters
    ----------
    topo : RingTopology or MeshConnectivity
        Holding at least the rings of the valences asked for.
    scheme : {"bclss", "loop"}
        Decides :attr:`RingGroup.loop_spokes` (all False for Loop).
    valences : iterable of int, optional
        Only these valences (default: every interior valence present, 6 included).
    subset : (k,) int64 array, optional
        Only these vertices (ascending); default all.

    Returns
    -------
    groups : dict of int -> RingGroup
        Ascending by valence; vertices ascending within a group.
    """
    interior = ~np.asarray(topo.is_boundary_vertex)
    val = np.asarray(topo.valence)
    if scheme == "bclss":
        modified = interior & np.asarray(is_bclss_modified(val))
    else:
        modified = np.zeros(val.shape, dtype=bool)
    cand = np.flatnonzero(interior) if subset is None else subset[interior[subset]]
    cval = val[cand]
    present = np.flatnonzero(np.bincount(cval)) if cval.size else np.zeros(0, np.int64)
    if valences is not None:
        present = np.intersect1d(present, np.asarray(list(valences), dtype=np.int64))
    out = {}
    for n in present:
        n = int(n)
        verts = cand[cval == n]
        ring = gather_rings(topo, verts, n)
        out[n] = RingGroup(n, verts, ring, modified[verts][:, None] & modified[ring])
    return out
