"""The subdivision levels of exact evaluation: the control mesh, and a local refinement for isolation.

Internal to :mod:`bclss_runtime.evaluation` (docs/exact_evaluation.md). Level 0 is the control
mesh. Points on faces that need isolation (two or three extraordinary corners, or a BCLSS spoke
rule reaching the face) are evaluated on a refinement, and only the neighbourhood of those faces
is refined: the **isolation region**, every face with a corner within ``ISOLATION_RINGS - 1``
edges of a corner of a face that needs it, closed so that it is a manifold mesh (a region vertex
whose region faces form more than one fan gets all its faces). Refined as a mesh of its own, the
region gives on the descendants of those faces exactly (bit for bit) the positions and the
topology that refining the whole mesh gives:

* what the evaluation reads at level d (the 12-point or n + 6-point nets of the descendants,
  their valences, boundary flags and BCLSS-modified flags) lies within one level-d edge of the
  faces; a level-d vertex's position depends on the level d-1 vertices within one edge of it,
  and its rule on the valences and boundary flags of the ends of its edge or of itself. Going
  up the levels this stays within two level-0 edges of the faces for positions and one edge for
  rules, so the region needs the faces with a corner within one edge (``ISOLATION_RINGS`` = 2):
  there every vertex within one edge has all its faces. We take one ring more (3) as margin;
* the region keeps the mesh's order of faces and of vertices, so its vertices' rings start where
  the mesh's do, and each vertex's stencil sums in the same order.

tests/runtime/test_evaluation_levels.py checks the equality against refining the whole mesh on
irregular meshes, and that one ring (``ISOLATION_RINGS`` = 1) breaks it for the BCLSS.
"""

import numpy as np

from .evaluation_patches import REFINE, LevelData, classify_faces
from .mesh import Mesh
from .parameters import check_output_size
from .rings import modified_vertices

__all__ = ["ISOLATION_RINGS", "Levels", "isolation_region"]

ISOLATION_RINGS = 3
"""The region holds the faces with a corner within ``ISOLATION_RINGS - 1`` edges of a corner of a
face to isolate: 2 suffices (module docstring), 1 does not (test_evaluation_levels); 3 for margin."""


def isolation_region(conn, faces, rings):
    """Level-0 faces refined to isolate ``faces``, sorted.

    Parameters
    ----------
    conn : MeshConnectivity
    faces : (k,) int64
        Faces that need isolation.
    rings : int
        The region holds every face with a corner within ``rings - 1`` edges of a corner of
        ``faces``, and the stars of the vertices where those faces would meet in several fans
        (until none is left), so that the region is a manifold mesh.

    Returns
    -------
    (r,) int64
    """
    F = conn.faces
    n = conn.n_vertices
    near = np.zeros(n, dtype=bool)
    near[F[faces].ravel()] = True
    edges = conn.edges
    for _ in range(rings - 1):
        grow = near[edges[:, 0]] | near[edges[:, 1]]
        near[edges[grow].ravel()] = True
    inside = near[F].any(axis=1)
    ef = conn.edge_faces
    star = np.bincount(F.ravel(), minlength=n)
    while True:
        # fans of the region's faces at each vertex: faces - edges whose two faces are both in
        k = np.bincount(F[inside].ravel(), minlength=n)
        both = (ef >= 0).all(axis=1) & inside[np.maximum(ef[:, 0], 0)] & inside[np.maximum(ef[:, 1], 0)]
        shared = np.bincount(edges[both].ravel(), minlength=n)
        bowtie = (k > 0) & (k < star) & (k - shared > 1)
        if not bowtie.any():
            return np.flatnonzero(inside)
        inside |= bowtie[F].any(axis=1)


class Levels:
    """Level data of the mesh and of its isolation region's refinements, built on demand.

    Parameters
    ----------
    mesh : Mesh
    scheme : {"bclss", "loop"}
    max_faces : int, optional
        Refuse to refine the region beyond this many faces.

    Attributes
    ----------
    region_of : (m,) int64 or None
        For each level-0 face its index among the region's faces (the level-0 face of the
        refinement whose children are ``4 r .. 4 r + 3``), -1 outside; set by :meth:`isolate`.
    """

    def __init__(self, mesh, scheme, max_faces=None):
        self.mesh, self.scheme, self.max_faces = mesh, scheme, max_faces
        self.modifies = scheme == "bclss"
        conn = mesh.connectivity
        mod = modified_vertices(conn) if self.modifies else np.zeros(mesh.n_vertices, dtype=bool)
        self.levels = [LevelData(mesh.F, mesh.V, np.asarray(conn.valence), np.asarray(conn.is_boundary_vertex),
                                 np.asarray(conn.ring_offsets), np.asarray(conn.ring), mod)]
        self._kinds = [classify_faces(self.levels[0], np.arange(mesh.n_faces), self.modifies)]
        self.region_of = None
        self._needed = None

    def isolate(self, faces):
        """Make the isolation region of the level-0 faces ``faces`` (REFINE, distinct) the one
        that levels >= 1 refine (once, before they are used)."""
        from .subdivision import Refiner

        if self.region_of is not None:  # internal: one region per evaluation
            raise RuntimeError("exact evaluation: the isolation region is set once")
        mesh = self.mesh
        conn = mesh.connectivity
        region = isolation_region(conn, faces, ISOLATION_RINGS)
        self.region_of = np.full(mesh.n_faces, -1, dtype=np.int64)
        self.region_of[region] = np.arange(region.size)
        self._needed = self.region_of[faces]
        if region.size == mesh.n_faces:
            sub = mesh
        else:  # keep the mesh's order of faces and vertices: rings start where the mesh's do
            used = np.zeros(mesh.n_vertices, dtype=bool)
            used[mesh.F[region].ravel()] = True
            ids = np.flatnonzero(used)
            rank = np.cumsum(used) - 1
            sub = Mesh(mesh.V[ids], rank[mesh.F[region]])
        self._sub, self._V = sub, sub.V
        self._refiner = Refiner(sub.connectivity, self.scheme)

    def get(self, depth):
        """LevelData of level ``depth`` (the region's refinement at depth >= 1)."""
        while len(self.levels) <= depth:
            check_output_size(self._sub.n_faces, len(self.levels), self.max_faces,
                              what="isolating faces for exact evaluation: subdivision")
            ref = self._refiner
            self._V = ref.step(self._V)
            mod = np.zeros(self._V.shape[0], dtype=bool)
            if self.modifies:
                mod[ref.tracked] = True
            self.levels.append(LevelData.from_groups(ref.faces, self._V, ref.lev.groups, mod))
        return self.levels[depth]

    def kinds(self, depth):
        """(kind, corner) of the faces of level ``depth`` (classify_faces), computed once: at
        depth >= 1 only for the children of the faces that need isolation (depth 1) or of the
        previous level's REFINE faces (no point reaches another face there), -1 elsewhere."""
        while len(self._kinds) <= depth:
            d = len(self._kinds)
            lev = self.get(d)
            parents = self._needed if d == 1 else np.flatnonzero(self._kinds[d - 1][0] == REFINE)
            faces = ((parents[:, None] << 2) + np.arange(4)).ravel()
            kind = np.full(lev.faces.shape[0], -1, dtype=np.int64)
            corner = np.zeros(lev.faces.shape[0], dtype=np.int64)
            kind[faces], corner[faces] = classify_faces(lev, faces, self.modifies)
            self._kinds.append((kind, corner))
        return self._kinds[depth]
