"""What a format reader returns before validation, and how the file numbers its elements.

A reader (``obj_format``, ``ply_format``, ``off_format``, ``stl_format``) turns a file's
bytes into a :class:`RawMesh`: all the file's vertices, the faces as 0-based indices into
them (polygons fan-triangulated on request) and a :class:`FileNumbering` that names a
vertex or face the way the file does (OBJ counts from 1, PLY and OFF from 0; line numbers
where the format is text), so :mod:`~bclss_runtime.mesh_io` can re-word a validation
error in the file's own terms.
"""

from typing import NamedTuple

import numpy as np

from .errors import MeshError

__all__ = ["RawMesh", "FileNumbering", "StlNumbering", "faces_from_polygons", "first_index"]


class FileNumbering:
    """Names of a file's vertices and faces, as the file numbers them.

    Parameters
    ----------
    base : int
        0 or 1: the number of the first vertex (and face) in the file's own terms.
    vertex_lines, face_lines : (n,) / (m_file,) int64 arrays, optional
        1-based line number of each vertex / face record (text formats).
    """

    face_word = "face"

    def __init__(self, base, vertex_lines=None, face_lines=None):
        self.base = int(base)
        self.vertex_lines = vertex_lines
        self.face_lines = face_lines

    def _where(self, lines, i):
        tail = f"; line {int(lines[i])}" if lines is not None else ""
        return f"({self.base}-based, as in the file{tail})"

    def vertex(self, i):
        """Phrase naming file vertex ``i`` (0-based position in the file)."""
        return f"vertex {int(i) + self.base} {self._where(self.vertex_lines, i)}"

    def face(self, j):
        """Phrase naming file face ``j`` (0-based position among the file's faces)."""
        return f"{self.face_word} {int(j) + self.base} {self._where(self.face_lines, j)}"

    def edge(self, a, b):
        """Phrase naming the edge between file vertices ``a`` and ``b``."""
        return (f"the edge between vertices {int(a) + self.base} and {int(b) + self.base} "
                f"({self.base}-based, as in the file)")

    @property
    def is_zero_based(self):
        return self.base == 0


class StlNumbering(FileNumbering):
    """STL has no vertex numbers: a vertex is named by its coordinates and first corner.

    Parameters
    ----------
    V : (n,3) float64 array
        The welded vertices.
    first_corner : (n,) int64 array
        ``3 * facet + corner`` where each vertex first occurs.
    face_lines : (m,) int64 array, optional
        Line of each ``facet`` keyword (ASCII STL).
    precision : numpy scalar type
        The file's coordinate type (``np.float32`` for binary STL), for printing.
    """

    face_word = "facet"

    def __init__(self, V, first_corner, face_lines=None, precision=np.float64):
        super().__init__(1, None, face_lines)
        self.V = V
        self.first_corner = first_corner
        self.precision = precision

    def vertex(self, i):
        x, y, z = (str(self.precision(c)) for c in self.V[i])  # shortest repr at the file's precision
        c = int(self.first_corner[i])
        return f"the vertex at ({x}, {y}, {z}) (first met as corner {c % 3 + 1} of facet {c // 3 + 1})"

    def face(self, j):
        tail = f"; line {int(self.face_lines[j])}" if self.face_lines is not None else ""
        return f"facet {int(j) + 1} (1-based: the {_ordinal(int(j) + 1)} in the file{tail})"

    def edge(self, a, b):
        return f"the edge between {self.vertex(a)} and {self.vertex(b)}"

    @property
    def is_zero_based(self):
        return False


def _count(k, noun):
    """``"1 face"``, ``"2 faces"``."""
    k = int(k)
    return f"{k} {noun}{'' if k == 1 else 's'}"


def _ordinal(k):
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


class RawMesh(NamedTuple):
    """A mesh as read from a file, not yet validated.

    Attributes
    ----------
    V : (n,3) float64 array
        All the file's vertices, in file order (STL: welded corners, see ``stl_format``).
    F : (m,3) int64 array
        Triangles as 0-based indices into ``V``, every index checked to be in range.
    tri_face : (m,) int64 array or None
        The file face each triangle comes from (``None``: triangle ``j`` is face ``j``).
    n_triangulated : int
        Number of polygons that were fan-triangulated.
    numbering : FileNumbering
    file_ids : (n,) int64 array or None
        The file's 0-based id of each vertex of ``V`` (``None``: ``arange(n)``; STL: the
        corner ``3 * facet + corner`` where it first occurs).
    """

    V: np.ndarray
    F: np.ndarray
    tri_face: object
    n_triangulated: int
    numbering: FileNumbering
    file_ids: object = None


def first_index(mask):
    """Index of the first True of a boolean array (caller knows there is one)."""
    return int(np.argmax(mask))


def faces_from_polygons(path, refs, counts, numbering, triangulate):
    """Triangles from polygons given as a flat vertex list and per-face counts.

    Parameters
    ----------
    path : str
        For messages.
    refs : (counts.sum(),) int64 array
        0-based vertex indices of all faces, face after face.
    counts : (m_file,) int64 array
        Number of vertices of each face.
    numbering : FileNumbering
        Names the faces in messages.
    triangulate : bool
        Fan-triangulate faces with more than 3 vertices (``(v0, vi, vi+1)``); otherwise
        such a face is an error.

    Returns
    -------
    F : (m,3) int64 array
    tri_face : (m,) int64 array or None
        Source face of each triangle (``None`` when every face is a triangle).
    n_triangulated : int

    Raises
    ------
    MeshError
        A face with fewer than 3 vertices; a polygon without ``triangulate``. Names the
        first such face (number and line) and how many there are.
    """
    short = counts < 3
    if short.any():
        j = first_index(short)
        raise MeshError(
            f"{path}: {numbering.face(j)} has only {int(counts[j])} vertices; a face needs at "
            f"least 3 ({_count(short.sum(), 'such face')})", face=j)
    poly = counts > 3
    if not poly.any():
        return refs.reshape(-1, 3), None, 0
    n_poly = int(poly.sum())
    if not triangulate:
        j = first_index(poly)
        raise MeshError(
            f"{path}: {numbering.face(j)} has {int(counts[j])} vertices: only triangular faces "
            f"are read unless polygons are fan-triangulated (triangulate=True; CLI: --triangulate); "
            f"{n_poly} polygon{'s' if n_poly > 1 else ''} in the file", face=j)
    n_tri = counts - 2
    tri_face = np.repeat(np.arange(counts.size, dtype=np.int64), n_tri)
    first = (np.cumsum(counts) - counts)[tri_face]
    k = np.arange(tri_face.size, dtype=np.int64) - (np.cumsum(n_tri) - n_tri)[tri_face]
    F = np.stack([refs[first], refs[first + 1 + k], refs[first + 2 + k]], axis=1)
    return F, tri_face, n_poly
