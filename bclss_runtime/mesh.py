"""Triangle meshes ``(V, F)``: coercion, validation, and the validated :class:`Mesh`.

A mesh is ``V : (n,3) float64`` vertex positions and ``F : (m,3) int64`` faces whose
corners run counter-clockwise seen from outside. :func:`coerce_mesh` checks shapes,
dtypes, index range, finiteness, degenerate faces and unreferenced vertices;
:func:`~bclss_runtime.connectivity.build` checks that the mesh is an oriented
2-manifold (with boundary) and builds its connectivity. :class:`Mesh` does both once
and carries the result: every public function accepts either plain arrays ``(V, F)``
(validated on entry) or a ``Mesh`` (validated already), and internal stages pass the
topology on instead of re-deriving it. Every violation raises
:class:`~bclss_runtime.errors.MeshError` naming the offending face, edge or vertex.

Unreferenced (isolated) vertices are an error, not silently dropped: dropping them
renumbers the vertices, which a caller holding per-vertex data must know about. Call
:func:`remove_unreferenced_vertices` explicitly to drop them.
"""

import numpy as np

from . import connectivity as _connectivity
from .connectivity import MeshConnectivity, listing
from .errors import MeshError, ParameterError
from .rings import RingTopology

__all__ = [
    "Mesh",
    "MeshConnectivity",
    "RingTopology",
    "as_mesh",
    "coerce_mesh",
    "mesh_connectivity",
    "validate_mesh",
    "validated_rings",
    "remove_unreferenced_vertices",
]


def _as_array(x, what):
    try:
        return np.asarray(x)
    except (ValueError, TypeError) as exc:  # ragged nested lists, odd objects
        raise MeshError(f"{what} cannot be read as an array: {exc}") from None


def coerce_mesh(V, F, copy=True, check_unreferenced=True):
    """Check and convert a triangle mesh once, at the public boundary.

    Parameters
    ----------
    V : (n,3) array_like of real numbers
        Vertex positions (any real integer or float dtype).
    F : (m,3) array_like of integers
        Faces as vertex indices, counter-clockwise seen from outside.
    copy : bool
        True (default): return copies. False: the inputs themselves where they already
        are C-contiguous float64 / int64 (for callers that only read them).
    check_unreferenced : bool
        False leaves the unreferenced-vertex check to the caller
        (:func:`~bclss_runtime.connectivity.build` makes it on its checked path; its
        fast path declines a mesh with a vertex without faces).

    Returns
    -------
    V : (n,3) float64 array
        C-contiguous copy (or the input, see ``copy``); the input is never modified.
    F : (m,3) int64 array
        C-contiguous copy (or the input).

    Raises
    ------
    MeshError
        Wrong shape or dtype, no vertices or no faces, an index outside ``[0, n)``,
        NaN/inf coordinates, a degenerate face (repeated vertex index) or an
        unreferenced vertex; the message names the first offending face or vertex.

    Notes
    -----
    Topological checks (manifoldness, orientation) are :func:`mesh_connectivity`'s.
    """
    V = _as_array(V, "V")
    F = _as_array(F, "F")
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"V must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"F must have shape (m, 3) (triangles), got {F.shape}")
    if V.dtype.kind not in "iuf":
        raise MeshError(f"V must hold real numbers, got dtype {V.dtype}")
    if F.dtype.kind not in "iu":
        raise MeshError(f"F must hold integer vertex indices, got dtype {F.dtype}")
    n, m = V.shape[0], F.shape[0]
    if n == 0:
        raise MeshError("mesh has no vertices")
    if m == 0:
        raise MeshError("mesh has no faces")
    if (F.dtype.kind == "i" and F.min() < 0) or F.max() >= n:  # the details only on failure
        bad = (F >= n) | (F < 0) if F.dtype.kind == "i" else (F >= n)
        faces = np.flatnonzero(bad.any(axis=1))
        f = int(faces[0])
        raise MeshError(
            f"face {f} has vertex index {int(F[f][bad[f]][0])} outside [0, {n}) "
            f"(faces {listing(faces)})", face=f
        )
    V = np.array(V, dtype=np.float64, order="C", copy=True if copy else None)
    F = np.array(F, dtype=np.int64, order="C", copy=True if copy else None)
    if not np.isfinite(V).all():
        verts = np.flatnonzero(~np.isfinite(V).all(axis=1))
        raise MeshError(
            f"vertex {int(verts[0])} has a NaN or infinite coordinate "
            f"(vertices {listing(verts)})", vertex=verts[0]
        )
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    degenerate = a == b
    degenerate |= b == c
    degenerate |= c == a
    if degenerate.any():
        faces = np.flatnonzero(degenerate)
        f = int(faces[0])
        raise MeshError(
            f"face {f} is degenerate (repeated vertex index: {F[f].tolist()}) "
            f"(faces {listing(faces)})", face=f
        )
    if check_unreferenced:
        check_referenced(F, n)
    return V, F


def check_referenced(F, n):
    """Raise MeshError naming the first vertex of ``range(n)`` that no face of ``F`` uses."""
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    if not used.all():
        verts = np.flatnonzero(~used)
        raise MeshError(
            f"vertex {int(verts[0])} is not used by any face (unreferenced vertices "
            f"{listing(verts)}); drop them with remove_unreferenced_vertices(V, F)", vertex=verts[0]
        )


def remove_unreferenced_vertices(V, F):
    """Drop the vertices no face uses and renumber the faces.

    Parameters
    ----------
    V : (n,3) array_like
        Vertex positions.
    F : (m,3) array_like of int
        Faces.

    Returns
    -------
    V : (k,3) float64 array
        The used vertices, in their original order.
    F : (m,3) int64 array
        Faces renumbered into the new ``V``.
    kept : (k,) int64 array
        ``kept[i]`` is the old index of new vertex ``i``.

    Raises
    ------
    MeshError
        For any problem :func:`coerce_mesh` reports other than unreferenced vertices.
    """
    V = _as_array(V, "V")
    F = _as_array(F, "F")
    if F.ndim == 2 and F.dtype.kind in "iu" and V.ndim == 2 and F.size:
        n = V.shape[0]
        if (F.min() >= 0) and (F.max() < n):
            used = np.bincount(np.asarray(F, dtype=np.int64).ravel(), minlength=n) > 0
            kept = np.flatnonzero(used)
            new_index = np.cumsum(used) - 1
            V, F = coerce_mesh(V[kept], new_index[F])
            return V, F, kept
    V, F = coerce_mesh(V, F)  # raises the precise error
    return V, F, np.arange(V.shape[0], dtype=np.int64)


class Mesh:
    """A validated triangle mesh: its arrays and its topology, built once.

    Parameters
    ----------
    V : (n,3) array_like of real numbers
        Vertex positions (copied to a read-only float64 array).
    F : (m,3) array_like of integers
        Faces, counter-clockwise seen from outside (copied to read-only int64).

    Raises
    ------
    MeshError
        Everything :func:`coerce_mesh` and :func:`mesh_connectivity` check.

    Attributes
    ----------
    V : (n,3) float64 array, read-only
    F : (m,3) int64 array, read-only
    connectivity : MeshConnectivity
        Edges, rings, boundary, genus (:mod:`bclss_runtime.connectivity`).

    Notes
    -----
    Pass a Mesh to the public functions (``subdivide(mesh, levels=2)``,
    ``classify(mesh)``) to skip their validation; :func:`~bclss_runtime.mesh_io.read_mesh_file`
    returns one. The arrays are read-only so that the topology cannot go stale.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> m = Mesh(V, F)
    >>> m.n_vertices, m.n_faces, m.connectivity.genus
    (4, 4, 0)
    """

    __slots__ = ("V", "F", "connectivity")

    def __init__(self, V, F):
        V, F = coerce_mesh(V, F, check_unreferenced=False)  # build() checks, where its fast path cannot
        F.setflags(write=False)  # frozen first: the connectivity then shares F (no second copy)
        self._set(V, F, _connectivity.build(F, V.shape[0]))

    def _set(self, V, F, conn):
        V.setflags(write=False)
        F.setflags(write=False)
        object.__setattr__(self, "V", V)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "connectivity", conn)

    @classmethod
    def _trusted(cls, V, F, conn):
        """A Mesh from arrays and connectivity the library built itself (no checks)."""
        self = cls.__new__(cls)
        self._set(np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64), conn)
        return self

    def __setattr__(self, name, value):
        raise AttributeError("Mesh is immutable; make a new one")

    @property
    def n_vertices(self):
        """Number of vertices n."""
        return int(self.V.shape[0])

    @property
    def n_faces(self):
        """Number of faces m."""
        return int(self.F.shape[0])

    def with_positions(self, V):
        """The same topology with other vertex positions (checked: shape and finiteness)."""
        V = np.array(V, dtype=np.float64, order="C")
        if V.shape != self.V.shape:
            raise MeshError(f"new positions have shape {V.shape}, the mesh has {self.V.shape}")
        bad = ~np.isfinite(V).all(axis=1)
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise MeshError(f"vertex {v} has a NaN or infinite coordinate", vertex=v)
        return Mesh._trusted(V, self.F, self.connectivity)

    def __repr__(self):
        return f"Mesh({self.n_vertices} vertices, {self.n_faces} faces)"


def as_mesh(V, F=None):
    """A :class:`Mesh` from ``(V, F)`` arrays, or ``V`` itself if it is a Mesh.

    The entry of every public function. Raises ParameterError if a Mesh is given
    together with faces, MeshError for an invalid mesh.
    """
    if isinstance(V, Mesh):
        if F is not None:
            raise ParameterError("pass either a Mesh or the arrays V, F, not a Mesh and faces")
        return V
    if F is None:
        raise MeshError("F: the faces are missing (pass V, F or a Mesh)")
    return Mesh(V, F)


def validate_mesh(V, F):
    """Fully validate a mesh and return its coerced arrays.

    Parameters
    ----------
    V : (n,3) array_like
    F : (m,3) array_like of int

    Returns
    -------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Raises
    ------
    MeshError
        Everything :func:`coerce_mesh` and :func:`mesh_connectivity` check.
    """
    V, F = coerce_mesh(V, F, check_unreferenced=False)
    _connectivity.build(F, V.shape[0], rings_only=True)
    return V, F


def mesh_connectivity(V, F=None):
    """Validate a triangle mesh and compute its connectivity.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
        Vertex positions (only checked, not stored), or a validated Mesh.
    F : (m,3) array_like of int
        Faces, counter-clockwise seen from outside.

    Returns
    -------
    conn : MeshConnectivity

    Raises
    ------
    MeshError
        Everything :func:`coerce_mesh` checks, and: a non-manifold edge (more than two
        faces), inconsistent orientation (an edge used twice in the same direction, or
        a duplicated face), a non-manifold (bow-tie) vertex whose faces form more than
        one fan. The message names the edge (its two vertices and the faces) or vertex.

    Notes
    -----
    docs/local_net.md (one-ring order p_1..p_n).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> c = mesh_connectivity(V, F)
    >>> c.n_edges, c.genus, c.one_ring(0).tolist()
    (6, 0, [2, 1, 3])
    """
    return as_mesh(V, F).connectivity


def validated_rings(V, F=None):
    """Validate a mesh and return its coerced positions and 1-rings.

    For callers that need valences, boundary flags and counter-clockwise 1-rings and
    nothing else (classification): the same checks, without the edge list, spoke edges,
    opposite vertices or boundary loops when plain arrays are given.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
    F : (m,3) array_like of int

    Returns
    -------
    V : (n,3) float64 array
    topo : RingTopology or MeshConnectivity
        (A Mesh's connectivity is returned as it is.)

    Raises
    ------
    MeshError
        As :func:`mesh_connectivity`.
    """
    if isinstance(V, Mesh) or F is None:
        mesh = as_mesh(V, F)
        return mesh.V, mesh.connectivity
    V, F = coerce_mesh(V, F, copy=False, check_unreferenced=False)  # read only, never kept
    return V, _connectivity.build(F, V.shape[0], rings_only=True)
