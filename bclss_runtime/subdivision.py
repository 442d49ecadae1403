"""Loop and BCLSS subdivision of triangle meshes, as sparse operators and as a mesh map.

Rules (docs/stencils.md):

* ``scheme="loop"``: Loop (1987) with his original weight
  ``beta_n = (5/8 - (3/8 + cos(2 pi/n)/4)**2) / n`` (not Warren's ``3/(8n)``, which
  libigl, gpytoolbox and open3d use). Vertex point ``(1 - n beta) p + beta sum(ring)``;
  edge point ``3/8 (ends) + 1/8 (opposite vertices)``.
* ``scheme="bclss"``: Loop everywhere except the spoke edges of an *interior* vertex of
  valence n >= 5, n != 6, whose edge points become ``e_j = 3/8 p0 + sum_i c_{i-j} p_i``
  (:func:`~bclss_runtime.stencils.bclss_spoke_weights`, ring counter-clockwise; docs/stencils.md).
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

:class:`Refiner` is the one object that carries a validated topology down the levels
(like OpenSubdiv's ``Far::TopologyRefiner``): every public function that subdivides
builds one from a :class:`~bclss_runtime.mesh.Mesh` and steps it, and the corrections
read the next level's rings from it instead of validating the refined mesh again.
"""


import numpy as np

from .mesh import as_mesh
from .parameters import check_int, check_output_size, check_scheme
from .refinement import child_faces, level_from_connectivity, refine
from .rings import RingTopology, modified_vertices
from .stencil_engine import apply_blocks, csr_from_blocks, padded_level, subdivision_blocks

__all__ = ["subdivision_matrix", "subdivide", "Refiner"]


class Refiner:
    """A validated mesh's topology, refined level by level by index arithmetic.

    Parameters
    ----------
    conn : MeshConnectivity
        Of the level-0 mesh (:attr:`bclss_runtime.mesh.Mesh.connectivity`).
    scheme : {"bclss", "loop"}

    Attributes
    ----------
    level : int
        Steps taken so far.
    lev : RefinementLevel
        Topology of the current level (faces, edges, vertex groups with their rings);
        None after a ``final`` step.
    faces : (m_l,3) int64 array
        Faces of the current level.
    tracked : (t,) int64 array
        The level-0 interior vertices of valence >= 5, != 6 (ascending). Their ids are
        kept by refinement and every new vertex is regular, so these are the only
        irregular interior vertices of every level >= 1.

    Notes
    -----
    Old vertex ``v``'s spoke edge ``e`` becomes its ring vertex ``n + e`` at the next
    level, and its spoke edge there is ``2e`` (v the smaller end of e) or ``2e + 1``:
    :meth:`rings` derives the tracked vertices' rings this way, starting where the
    connectivity of the refined mesh would start them (the child of the first outgoing
    half-edge), without validating the refined mesh.
    """

    def __init__(self, conn, scheme="bclss"):
        self.scheme = check_scheme(scheme)
        self.lev = level_from_connectivity(conn)
        self.faces = self.lev.faces
        self.level = 0
        self._val = np.asarray(conn.valence)
        self._bv = np.asarray(conn.is_boundary_vertex)
        self.tracked = np.flatnonzero(modified_vertices(conn))
        self._tv = self._val[self.tracked]
        self._conn = conn  # the tracked vertices' spoke edges are taken from it on first use
        self._ring_edges = self._owner = None
        self._ring = self._ring_base = None  # rings(): _ring, or _ring_base + the spoke edges

    def _spoke_edges(self):
        """The tracked vertices' spoke edges at the current level (flat, ring order)."""
        if self._ring_edges is None:
            conn, tv = self._conn, self._tv
            toff = np.zeros(self.tracked.size + 1, dtype=np.int64)
            np.cumsum(tv, out=toff[1:])
            within = np.arange(toff[-1], dtype=np.int64) - np.repeat(toff[:-1], tv)
            flat = np.repeat(np.asarray(conn.ring_offsets)[self.tracked], tv) + within
            self._ring_edges = np.asarray(conn.ring_edges)[flat]
            self._owner = np.repeat(self.tracked, tv)
            self._conn = None
        return self._ring_edges

    @property
    def is_boundary_vertex(self):
        """(n_l,) bool: boundary flags of the current level's vertices."""
        return self._bv

    @property
    def n_vertices(self):
        """Number of vertices of the current level."""
        return int(self._val.size)

    def step(self, V, final=False):
        """One subdivision step of positions ``V`` on the current level.

        Parameters
        ----------
        V : (n_l,3) float64 array
        final : bool
            No further step will follow: only the next faces are built (saves the
            memory of the next level's edge list); :meth:`rings` stays available.

        Returns
        -------
        V_next : (n_{l+1},3) float64 array
        """
        lev = self.lev
        if lev is None:
            raise RuntimeError("Refiner: no step after a final step")  # internal misuse
        n_l, E_l = lev.n, lev.edges.shape[1]
        small = padded_level(lev)
        V = apply_blocks(subdivision_blocks(lev, self.scheme, padded=small), V, n_l + E_l, pad=small)
        self._ring, self._ring_base = None, n_l  # after a final step made on first use
        bnd_edge = (lev.edge_half < 0).any(axis=0)
        self._val = np.concatenate([self._val, np.where(bnd_edge, 4, 6)])
        self._bv = np.concatenate([self._bv, bnd_edge])
        if final:  # free the edge list and groups before the child faces are made
            lev.groups, lev.edges, lev.edge_half = {}, None, None
            faces = child_faces(lev)
            self.lev = None
        else:
            faces = child_faces(lev)
            re = self._spoke_edges()
            self._ring = n_l + re
            self._ring_edges = 2 * re + (self._owner != lev.edges[0, re])
            self.lev = refine(lev, faces)
        self.faces = faces
        self.level += 1
        return V

    def rings(self):
        """:class:`~bclss_runtime.rings.RingTopology` of the current level (level >= 1).

        Valences and boundary flags of every vertex; rings of the tracked vertices
        (empty rings for all others, which are regular).
        """
        if self._ring_base is None:
            raise RuntimeError("Refiner.rings: take a step first")  # internal misuse
        N = self._val.size
        length = np.zeros(N, dtype=np.int64)
        length[self.tracked] = self._tv
        offsets = np.zeros(N + 1, dtype=np.int64)
        np.cumsum(length, out=offsets[1:])
        # tracked vertices are ascending, so their rings are already in offset order
        return RingTopology(n_vertices=int(N), valence=self._val, is_boundary_vertex=self._bv,
                            ring_offsets=offsets,
                            ring=self._ring if self._ring is not None else self._ring_base + self._spoke_edges())


def subdivision_matrix(V, F=None, scheme="bclss"):
    """One subdivision step as a sparse operator.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
        Vertex positions (validated; the operator depends on connectivity only).
    F : (m,3) array_like of int
        Faces, counter-clockwise (omit when ``V`` is a Mesh).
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
    docs/stencils.md.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> S, F1 = subdivision_matrix(V, F, "loop")
    >>> S.shape, F1.shape
    ((10, 4), (16, 3))
    """
    check_scheme(scheme)
    lev = level_from_connectivity(as_mesh(V, F).connectivity)
    S = csr_from_blocks(subdivision_blocks(lev, scheme), lev.n + lev.edges.shape[1], lev.n)
    return S, child_faces(lev)


def subdivide(V, F=None, levels=1, scheme="bclss", max_faces=None):
    """Subdivide a triangle mesh ``levels`` times.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
        Vertex positions; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise (omit when ``V`` is a Mesh).
    levels : int, >= 0
        Number of steps; 0 returns validated copies.
    scheme : {"bclss", "loop"}
        The rules (module docstring).
    max_faces : int, optional
        Refuse to produce more faces than this (default
        :data:`~bclss_runtime.parameters.MAX_FACES`, 2**26).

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
        Unknown scheme, negative ``levels``, or an output above ``max_faces`` (checked
        before anything is allocated).

    Notes
    -----
    docs/stencils.md. Connectivity is computed once; later levels derive theirs by index
    arithmetic (:class:`Refiner`). Each level is evaluated per stencil group (vertices of
    one valence, edges of one rule) with vectorised gathers; no sparse matrix is formed.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> V2, F2 = subdivide(V, F, levels=2, scheme="bclss")
    >>> V2.shape, F2.shape
    ((34, 3), (64, 3))
    """
    check_scheme(scheme)
    levels = check_int(levels, "levels", 0)
    mesh = as_mesh(V, F)
    check_output_size(mesh.n_faces, levels, max_faces)
    if levels == 0:
        return np.array(mesh.V), np.array(mesh.F)
    ref = Refiner(mesh.connectivity, scheme)
    V = mesh.V
    for step in range(levels):
        V = ref.step(V, final=step + 1 == levels)
    return V, ref.faces
