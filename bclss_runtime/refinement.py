"""Topology of regular 1-to-4 refinement, derived level by level by index arithmetic.

Internal to :mod:`bclss_runtime.subdivision` and :mod:`bclss_runtime.limit`. A
:class:`RefinementLevel` holds what the stencils need: faces, face edges, the edge list
with its half-edges, and the vertices grouped by (valence, on boundary) with their
counter-clockwise one-rings. The first level comes from
:func:`~bclss_runtime.mesh.mesh_connectivity` (one sort); every later one from
:func:`refine` without sorting.

Numbering (level l -> l+1, n vertices, E edges, m faces at level l):

* vertices: old ``v`` keeps ``v``; the midpoint of edge ``e`` is ``n + e``;
* faces: face ``f = (a, b, c)`` with side midpoints ``m_k`` (side k runs from corner k
  to corner k+1) becomes ``4f + k = (corner k, m_k, m_{k+2})`` for k = 0, 1, 2 and
  ``4f + 3 = (m_0, m_1, m_2)``;
* edges: ``2e`` and ``2e + 1`` are the halves ``(i, n+e)`` and ``(j, n+e)`` of edge
  ``e = (i, j)``, ``i < j``; ``2E + 3f + t`` is the inner edge ``(m_t, m_{t+1})`` of
  face f, stored with its smaller index first;
* half-edge ``3f + k`` runs from ``faces[f, k]`` to ``faces[f, (k+1) % 3]``.

Index arrays are stored column-major where that makes the hot gathers contiguous:
``edges`` and ``edge_half`` are (2, E), rings are (k, G).

The one-rings of old vertices keep their order (spoke ``e`` becomes vertex ``n + e``),
so the counter-clockwise order that the BCLSS spoke rule needs is carried through all
levels; the rings of new vertices are built counter-clockwise too.
"""

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["RefinementLevel", "level_from_connectivity", "child_faces", "refine", "opposite_corners"]


@dataclass
class RefinementLevel:
    """Topology of one level (see the module docstring for the numbering).

    Attributes
    ----------
    n : int
        Number of vertices.
    faces : (m,3) int64 array
    face_edges : (m,3) int64 array
        Edge of side k of each face.
    edges : (2,E) int64 array
        ``edges[:, e] = (i, j)`` with ``i < j``.
    edge_half : (2,E) int64 array
        Half-edge ``i -> j`` and ``j -> i`` (``3f + k``), -1 where absent (boundary).
    groups : Mapping
        ``groups[(k, on_boundary)] = (verts (G,), ring (k,G), ring_edges (k,G))``:
        counter-clockwise one-ring and spoke edges of each vertex (a column); a
        boundary vertex's ring runs from one boundary neighbour to the other. For a
        level made from a connectivity, built on first use.
    conn : MeshConnectivity or None
        The connectivity a level 0 was made from (its CSR rings serve the padded stencil
        blocks of a small level, :func:`~bclss_runtime.stencil_engine.padded_level`).
    """

    n: int
    faces: np.ndarray
    face_edges: np.ndarray
    edges: np.ndarray
    edge_half: np.ndarray
    groups: Mapping
    conn: object = None


class _ConnectivityGroups(Mapping):
    """The vertex groups of a level 0, made from its connectivity on first use."""

    def __init__(self, conn):
        self._conn, self._groups = conn, None

    def _get(self):
        if self._groups is None:
            self._groups, self._conn = _groups(self._conn), None
        return self._groups

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())


def level_from_connectivity(conn):
    """The :class:`RefinementLevel` of a validated mesh's connectivity."""
    return RefinementLevel(
        n=conn.n_vertices,
        faces=np.asarray(conn.faces),
        face_edges=np.asarray(conn.face_edges),
        edges=np.ascontiguousarray(conn.edges.T),
        edge_half=np.ascontiguousarray(conn.edge_halfedges.T),
        groups=_ConnectivityGroups(conn),
        conn=conn,
    )


def _groups(conn):
    """``RefinementLevel.groups`` of a connectivity: its vertices by (valence, boundary)."""
    groups = {}
    off, ring, ring_edges = conn.ring_offsets, conn.ring, conn.ring_edges
    keys = conn.valence * 2 + conn.is_boundary_vertex
    count = np.bincount(keys)
    present = np.flatnonzero(count)
    if keys.size <= 1 << 16:  # small: one stable sort instead of a pass per group
        order = np.argsort(keys, kind="stable")
        ends = np.cumsum(count[present]).tolist()
        by_key = (order[a:b] for a, b in zip([0] + ends[:-1], ends))
    else:
        by_key = (np.flatnonzero(keys == key) for key in present)
    for key, verts in zip(present.tolist(), by_key):
        k, b = key // 2, bool(key % 2)
        idx = off.take(verts) + np.arange(k)[:, None]
        groups[(k, b)] = (verts, ring.take(idx), ring_edges.take(idx))
    return groups


def opposite_vertex(faces, half):
    """Vertex opposite half-edges ``half`` (all >= 0) in their faces."""
    return np.take(opposite_corners(faces), half)


def opposite_corners(faces):
    """(3m,) array: the vertex opposite half-edge ``3 f + k`` in face f, ``faces[f, (k+2) % 3]``."""
    third = np.empty_like(faces)
    third[:, 1:] = faces[:, :2]
    third[:, 0] = faces[:, 2]
    return third.ravel()


# column maps of the (m,12) child arrays into a per-face source array
_CHILD_FACES = [0, 3, 5, 1, 4, 3, 2, 5, 4, 3, 4, 5]  # source [F(3), mid(3)]
_CHILD_EDGES = [0, 8, 5, 1, 6, 3, 2, 7, 4, 6, 7, 8]  # source [tail(3), head(3), inner(3)]


def child_faces(lev):
    """Faces ``(4m,3)`` of the next level."""
    m = lev.faces.shape[0]
    src = np.concatenate([lev.faces, lev.face_edges + lev.n], axis=1)
    return np.take(src, _CHILD_FACES, axis=1).reshape(4 * m, 3)


def refine(lev, faces_next):
    """The next :class:`RefinementLevel`, by index arithmetic on ``lev``.

    Parameters
    ----------
    lev : RefinementLevel
    faces_next : (4m,3) int64 array
        ``child_faces(lev)``.
    """
    n, F, fe, edges, half = lev.n, lev.faces, lev.face_edges, lev.edges, lev.edge_half
    m, n_edges = F.shape[0], edges.shape[1]
    e2 = 2 * n_edges
    src = np.empty((m, 9), dtype=np.int64)
    d = F > F[:, [1, 2, 0]]  # side k runs hi -> lo
    np.multiply(fe, 2, out=src[:, 0:3])
    src[:, 0:3] += d  # half of side k at corner k
    np.add(src[:, 0:3], 1, out=src[:, 3:6])
    src[:, 3:6] -= 2 * d  # half of side k at corner k+1
    src[:, 6:9] = np.arange(e2, e2 + 3 * m, dtype=np.int64).reshape(m, 3)  # inner edges
    new_fe = np.take(src, _CHILD_EDGES, axis=1).reshape(4 * m, 3)
    del src, d

    mid = n + fe
    mid_next = mid[:, [1, 2, 0]]
    new_edges = np.empty((2, e2 + 3 * m), dtype=np.int64)
    new_edges[0, 0:e2:2] = edges[0]
    new_edges[0, 1:e2:2] = edges[1]
    new_edges[1, 0:e2:2] = np.arange(n, n + n_edges, dtype=np.int64)
    new_edges[1, 1:e2:2] = new_edges[1, 0:e2:2]
    np.minimum(mid, mid_next, out=new_edges[0, e2:].reshape(m, 3))
    np.maximum(mid, mid_next, out=new_edges[1, e2:].reshape(m, 3))

    hA, hB = half[0], half[1]
    okA, okB = hA >= 0, hB >= 0
    fA, kA = np.divmod(hA, 3)
    fB, kB = np.divmod(hB, 3)
    new_half = np.empty((2, e2 + 3 * m), dtype=np.int64)
    new_half[0, 0:e2:2] = np.where(okA, 12 * fA + 3 * kA, -1)
    new_half[1, 0:e2:2] = np.where(okB, 12 * fB + 3 * ((kB + 1) % 3) + 2, -1)
    new_half[0, 1:e2:2] = np.where(okB, 12 * fB + 3 * kB, -1)
    new_half[1, 1:e2:2] = np.where(okA, 12 * fA + 3 * ((kA + 1) % 3) + 2, -1)
    f12 = 12 * np.arange(m, dtype=np.int64)[:, None]
    center = (f12 + np.array([9, 10, 11])).ravel()
    corner = (f12 + np.array([4, 7, 1])).ravel()  # corner face t+1, side 1
    fwd = (mid < mid_next).ravel()
    new_half[0, e2:] = np.where(fwd, center, corner)
    new_half[1, e2:] = np.where(fwd, corner, center)
    del center, corner, fwd, mid_next, f12

    both = np.flatnonzero(okA & okB)
    only_a = np.flatnonzero(okA & ~okB)
    only_b = np.flatnonzero(okB & ~okA)
    new_count = {(6, False): both.size, (4, True): only_a.size + only_b.size}
    groups = {}
    for key in set(lev.groups) | {k for k, c in new_count.items() if c}:
        old = lev.groups.get(key)
        n_old = 0 if old is None else old[0].size
        size = n_old + new_count.get(key, 0)
        k = key[0]
        verts = np.empty(size, dtype=np.int64)
        ring = np.empty((k, size), dtype=np.int64)
        ring_e = np.empty((k, size), dtype=np.int64)
        if old is not None:
            v0, _, re0 = old
            verts[:n_old] = v0
            np.add(re0, n, out=ring[:, :n_old])
            np.multiply(re0, 2, out=ring_e[:, :n_old])
            ring_e[:, :n_old] += edges[0][re0] != v0  # the half at v0's end
        groups[key] = [verts, ring, ring_e, n_old]

    lo, hi = edges[0], edges[1]
    fe_flat = fe.ravel()

    def side(f3, k, shift):  # (mid vertex, inner edge) of side (k + shift) % 3 of face f
        kk = k + shift
        kk -= 3 * (kk >= 3)
        return n + fe_flat[f3 + kk], e2 + f3 + kk

    if both.size:
        verts, ring, ring_e, s = groups[(6, False)]
        e, a3, ka, b3, kb = both, 3 * fA[both], kA[both], 3 * fB[both], kB[both]
        (m_b1, _), (m_b2, i_b2) = side(b3, kb, 1), side(b3, kb, 2)
        (m_a1, _), (m_a2, i_a2) = side(a3, ka, 1), side(a3, ka, 2)
        verts[s:] = n + e
        for row, val in enumerate((lo[e], m_b1, m_b2, hi[e], m_a1, m_a2)):
            ring[row, s:] = val
        for row, val in enumerate((2 * e, e2 + b3 + kb, i_b2, 2 * e + 1, e2 + a3 + ka, i_a2)):
            ring_e[row, s:] = val
    if only_a.size or only_b.size:
        verts, ring, ring_e, s = groups[(4, True)]
        if only_a.size:
            e, a3, ka = only_a, 3 * fA[only_a], kA[only_a]
            (m_1, _), (m_2, i_2) = side(a3, ka, 1), side(a3, ka, 2)
            t = s + e.size
            verts[s:t] = n + e
            ring[:, s:t] = np.stack([hi[e], m_1, m_2, lo[e]])
            ring_e[:, s:t] = np.stack([2 * e + 1, e2 + a3 + ka, i_2, 2 * e])
            s = t
        if only_b.size:
            e, b3, kb = only_b, 3 * fB[only_b], kB[only_b]
            (m_1, _), (m_2, i_2) = side(b3, kb, 1), side(b3, kb, 2)
            verts[s:] = n + e
            ring[:, s:] = np.stack([lo[e], m_1, m_2, hi[e]])
            ring_e[:, s:] = np.stack([2 * e, e2 + b3 + kb, i_2, 2 * e + 1])
    return RefinementLevel(
        n=n + n_edges,
        faces=faces_next,
        face_edges=new_fe,
        edges=new_edges,
        edge_half=new_half,
        groups={key: tuple(g[:3]) for key, g in groups.items()},
    )
