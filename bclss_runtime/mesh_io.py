"""Reading and writing triangle mesh files: OBJ, PLY, STL, OFF.

The readers are this package's own, vectorised with numpy (no optional dependency;
see ``obj_format``, ``ply_format``, ``stl_format``, ``off_format``):

* **OBJ**: the topology of the *position* indices (``f 1/4/7 ...`` reads ``1``), so a
  textured closed model stays closed; 1-based, negative indices relative.
* **PLY**: ASCII, binary little- and big-endian; ``x, y, z`` and ``vertex_indices``.
* **STL**: binary and ASCII; equal corners are welded, vertices numbered in order of
  first appearance (see ``stl_format``).
* **OFF**: ASCII, including ``COFF`` / ``NOFF`` / ``STOFF`` variants.

Polygons are an error unless ``triangulate=True`` fan-triangulates them; unreferenced
vertices are an error unless ``drop_unreferenced=True`` drops them. After reading, the
mesh is validated with :func:`~bclss_runtime.mesh.validate_mesh` and any error is re-worded
in the file's numbering (OBJ 1-based, with line numbers), prefixed with the path.

Writers: OBJ and OFF (ASCII, shortest round-trip float representation), PLY (binary
little-endian, float64), STL (binary, float32). Files are written atomically
(:mod:`~bclss_runtime.atomic_write`).

Why our own readers (measured on this project's 2-core machine, December 2026, 1.31 M
faces; ``benchmarks/bench_io.py``): meshio refuses every textured OBJ (it ties ``vt`` to
``v``); trimesh splits OBJ vertices at UV seams unless ``maintain_order=True`` and takes
about as long as our whole validated read for the OBJ, 3.4 s for ASCII PLY; plyfile, made
for PLY, needs 2.7 s for a binary face list unless told its length in advance
(``known_list_len``) and 9 s for ASCII; numpy-stl reads binary STL well, but that is one
``np.frombuffer`` call and it does not weld. So the ``io`` extra is empty: reading and
writing mesh files needs nothing beyond numpy.
"""

import os
import stat
from typing import NamedTuple

import numpy as np

from .atomic_write import atomic_output, check_output_path
from .errors import MeshError, ParameterError
from .mesh import Mesh, validate_mesh

__all__ = ["MESH_FORMATS", "MeshFile", "read_mesh", "read_mesh_file", "write_mesh",
           "check_mesh_output"]

MESH_FORMATS = {".obj": "obj", ".ply": "ply", ".off": "off", ".stl": "stl"}


class MeshFile(NamedTuple):
    """A mesh read from a file, with what reading it did.

    Attributes
    ----------
    V : (n,3) float64 array, read-only
    F : (m,3) int64 array, read-only
        Validated, 0-based into ``V`` (the arrays of ``mesh``).
    path : str
    format : str
        ``"obj"``, ``"ply"``, ``"stl"`` or ``"off"``.
    kept : (n,) int64 array
        The file's 0-based id of each vertex of ``V`` (``arange(n)`` when nothing was
        dropped; STL: the corner ``3 * facet + corner`` where it first occurs).
    n_dropped : int
        Unreferenced vertices dropped (``drop_unreferenced=True``).
    n_triangulated : int
        Polygons fan-triangulated (``triangulate=True``).
    mesh : Mesh
        The validated mesh with its connectivity: pass it to the library's functions to
        skip their validation (:class:`~bclss_runtime.mesh.Mesh`).
    """

    V: np.ndarray
    F: np.ndarray
    path: str
    format: str
    kept: np.ndarray
    n_dropped: int
    n_triangulated: int
    mesh: Mesh


def _fspath(path):
    """``os.fspath(path)``, or a ParameterError saying what a path may be."""
    try:
        path = os.fspath(path)
    except TypeError:
        raise ParameterError(f"path must be a str or os.PathLike, got {type(path).__name__} {path!r}") from None
    if isinstance(path, bytes):
        try:
            path = path.decode("utf-8")
        except UnicodeDecodeError:
            raise ParameterError(f"path {path!r} is not a valid UTF-8 file name") from None
    return path


def _format_of(path, action):
    fmt = MESH_FORMATS.get(os.path.splitext(path)[1].lower())
    if fmt is None:
        raise MeshError(f"{path}: cannot {action}: unknown mesh file extension "
                        f"{os.path.splitext(path)[1] or '(none)'!r} (supported: {', '.join(sorted(MESH_FORMATS))})")
    return fmt


def _reader(fmt):
    if fmt == "obj":
        from .obj_format import read_obj as read
    elif fmt == "ply":
        from .ply_format import read_ply as read
    elif fmt == "stl":
        from .stl_format import read_stl as read
    else:
        from .off_format import read_off as read
    return read


def _file_bytes(path):
    """The bytes of ``path``, or a MeshError saying why not."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise MeshError(f"{path}: no such file") from None
    except OSError as exc:
        raise MeshError(f"{path}: cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise MeshError(f"{path}: is a directory, not a mesh file")
    if not stat.S_ISREG(st.st_mode):
        from .atomic_write import file_kind

        kind = file_kind(st.st_mode)
        raise MeshError(f"{path}: is {kind}, not a regular mesh file")
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise MeshError(f"{path}: cannot read: {exc.strerror}") from None
    if not data:
        raise MeshError(f"{path}: empty file (0 bytes)")
    return data


def read_mesh_file(path, *, triangulate=False, drop_unreferenced=False):
    """Read and validate a triangle mesh file, with details of what was done.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.obj``, ``.ply``, ``.stl`` or ``.off`` file (format from the extension).
    triangulate : bool, optional
        Fan-triangulate polygons (``(v0, vi, vi+1)``); otherwise a face with more than 3
        vertices is an error naming it.
    drop_unreferenced : bool, optional
        Drop vertices no face uses and renumber; otherwise they are an error.

    Returns
    -------
    mesh : MeshFile

    Raises
    ------
    MeshError
        Missing file, directory, FIFO or other special file, empty file, unknown
        extension, unreadable or truncated data, NaN coordinates, out-of-range indices,
        polygons (without ``triangulate``), unreferenced vertices (without
        ``drop_unreferenced``), or a mesh :func:`~bclss_runtime.mesh.validate_mesh`
        rejects (non-manifold, degenerate face, inconsistent orientation, ...). The
        message starts with the path and names vertices and faces as the file does (OBJ:
        1-based, with line numbers). The ``vertex`` / ``face`` attributes hold 0-based
        positions in the file's vertex / face order (``edge``: a pair of file vertices).
    """
    mesh, path, fmt, raw, kept, n_dropped = _read(path, triangulate, drop_unreferenced, Mesh)
    return MeshFile(mesh.V, mesh.F, path, fmt, kept, n_dropped, raw.n_triangulated, mesh)


def _read(path, triangulate, drop_unreferenced, validate):
    """Read ``path`` and validate its mesh with ``validate(V, F)`` (Mesh or validate_mesh).

    Returns (what ``validate`` returned, path, format, raw mesh, file ids of the kept
    vertices, number dropped).
    """
    path = _fspath(path)
    fmt = _format_of(path, "read")
    data = _file_bytes(path)
    try:
        raw = _reader(fmt)(path, data, triangulate=triangulate)
    except MeshError:
        raise
    except Exception as exc:  # pragma: no cover - a reader bug; never let it escape untyped
        raise MeshError(f"{path}: cannot read as {fmt.upper()}: {type(exc).__name__}: {exc}") from exc
    del data
    n = raw.V.shape[0]
    file_ids = raw.file_ids if raw.file_ids is not None else np.arange(n, dtype=np.int64)
    used = np.bincount(raw.F.ravel(), minlength=n) > 0
    V, F, keep = raw.V, raw.F, np.arange(n, dtype=np.int64)
    n_dropped = int(n - used.sum())
    if n_dropped:
        unused = np.flatnonzero(~used)
        if not drop_unreferenced:
            names = ", ".join(str(int(i) + raw.numbering.base) for i in unused[:5])
            more = f", ... ({unused.size} in all)" if unused.size > 5 else ""
            raise MeshError(
                f"{path}: {raw.numbering.vertex(unused[0])} is not used by any face "
                f"(unreferenced vertices {names}{more}); read with drop_unreferenced=True "
                f"(CLI: --drop-unreferenced) to drop them", vertex=unused[0])
        new_id = np.cumsum(used) - 1
        keep = np.flatnonzero(used)
        V, F = V[keep], new_id[F]
    try:
        checked = validate(V, F)
    except MeshError as exc:
        raise _in_file_terms(path, exc, raw, keep, n_dropped) from None
    return checked, path, fmt, raw, file_ids[keep], n_dropped


def read_mesh(path, *, triangulate=False, drop_unreferenced=False):
    """Read and validate a triangle mesh file.

    Parameters
    ----------
    path : str or os.PathLike
    triangulate, drop_unreferenced : bool, optional
        As in :func:`read_mesh_file`.

    Returns
    -------
    V : (n,3) float64 array
    F : (m,3) int64 array
        Validated (oriented manifold, no unreferenced vertices); writable arrays of
        their own (``read_mesh_file(path).mesh`` gives the validated Mesh instead).

    Raises
    ------
    MeshError
        As :func:`read_mesh_file`.

    Notes
    -----
    The same checks as :func:`read_mesh_file`, without building the connectivity it
    returns with its Mesh (:func:`~bclss_runtime.mesh.validate_mesh`: valences and rings
    only), so reading alone costs less.
    """
    (V, F), *_ = _read(path, triangulate, drop_unreferenced, validate_mesh)
    return V, F


def _in_file_terms(path, exc, raw, keep, n_dropped):
    """Re-word a validation error from ``(V, F)`` positions into the file's numbering.

    ``keep[i]`` is the position in ``raw.V`` of validated vertex ``i``.
    """
    num = raw.numbering
    ids = raw.file_ids if raw.file_ids is not None else np.arange(raw.V.shape[0], dtype=np.int64)
    parts, vertex, face, edge = [], None, None, None
    if exc.face is not None:
        face = int(raw.tri_face[exc.face]) if raw.tri_face is not None else exc.face
        where = num.face(face)
        if raw.tri_face is not None:
            k = exc.face - int(np.searchsorted(raw.tri_face, face))
            n_tri = int(np.count_nonzero(raw.tri_face == face))
            if n_tri > 1:
                where += f", triangle {k + 1} of the {n_tri} of its fan"
        parts.append(where)
    if exc.edge is not None:
        a, b = int(keep[exc.edge[0]]), int(keep[exc.edge[1]])
        edge = (int(ids[a]), int(ids[b]))
        parts.append(num.edge(a, b))
    if exc.vertex is not None:
        v = int(keep[exc.vertex])
        vertex = int(ids[v])
        parts.append(num.vertex(v))
    renumbered = not num.is_zero_based or n_dropped or raw.tri_face is not None
    message = f"{path}: "
    if parts:
        message += "; ".join(parts) + ": "
    message += str(exc)
    if parts and renumbered:
        message += (" [the numbers in this last part are 0-based positions in the mesh as read"
                    + (", after dropping unreferenced vertices" if n_dropped else "")
                    + (", after triangulation" if raw.tri_face is not None else "") + "]")
    return MeshError(message, vertex=vertex, face=face, edge=edge)


def check_mesh_output(path):
    """Check before any work that a mesh can be written to ``path``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    path : str

    Raises
    ------
    MeshError
        Unknown extension, the target is a directory or special file, its directory is
        missing or not writable (see :func:`~bclss_runtime.atomic_write.check_output_path`).
    """
    return check_output_path(path, MESH_FORMATS, error=MeshError)


def _writer(fmt):
    if fmt == "obj":
        from .obj_format import write_obj as write
    elif fmt == "ply":
        from .ply_format import write_ply as write
    elif fmt == "stl":
        from .stl_format import write_stl as write
    else:
        from .off_format import write_off as write
    return write


def write_mesh(path, V, F, *, validate=True):
    """Write a triangle mesh file atomically (temporary file in the same directory, then rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.obj`` (ASCII, 1-based), ``.ply`` (binary little-endian, float64
        vertices), ``.stl`` (binary, float32: vertices are rounded) or ``.off`` (ASCII);
        the extension selects the format. OBJ and OFF write every coordinate with the
        shortest representation that reads back to the same float64.
    V : (n,3) array_like of float
    F : (m,3) array_like of int
        Never modified.
    validate : bool, optional
        Validate the mesh first (default). ``False`` only checks shapes and dtypes, for
        meshes the library has just produced.

    Raises
    ------
    MeshError
        Invalid mesh ("not written: ..."), unknown extension, target is a directory,
        missing or read-only directory, write failure; names ``path``. On any failure,
        Ctrl-C or SIGTERM the target keeps its old contents and no temporary file is left.
    """
    path = _fspath(path)
    fmt = _format_of(path, "write")
    check_mesh_output(path)
    if validate:
        try:
            V, F = validate_mesh(V, F)
        except MeshError as exc:
            raise MeshError(f"{path}: not written: {exc}", vertex=exc.vertex, face=exc.face,
                            edge=exc.edge) from None
    else:
        V = np.ascontiguousarray(V, dtype=np.float64)
        F = np.ascontiguousarray(F, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
            raise MeshError(f"{path}: not written: V must be (n, 3) and F (m, 3), got {V.shape} and {F.shape}")
    write = _writer(fmt)
    with atomic_output(path, error=MeshError) as tmp:
        with open(tmp, "wb") as fh:
            try:
                write(fh, V, F)
            except MeshError as exc:  # a limit of the format
                raise MeshError(f"{path}: not written: {exc}") from None
