"""Reading and writing triangle meshes (OBJ, PLY, OFF, STL) through meshio.

meshio (the ``io`` extra) is imported lazily, on first use. Files are read into validated
``V (n,3) float64, F (m,3) int64`` arrays (:func:`~bclss_runtime.mesh.mesh_connectivity`
checks everything); a missing, unreadable, non-triangle or invalid file raises
:class:`~bclss_runtime.errors.MeshError` naming the file. STL stores each triangle's
corners separately: meshio merges bit-identical points, so an STL file yields an indexed
mesh (vertex order: meshio's, sorted by coordinates). Writing goes to a temporary file in
the target directory that is then renamed over the target, so a failed write never
leaves a truncated file.
"""

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from .errors import MeshError
from .mesh import validate_mesh

__all__ = ["MESH_FORMATS", "read_mesh", "write_mesh"]

MESH_FORMATS = {".obj": "obj", ".ply": "ply", ".off": "off", ".stl": "stl"}
_IGNORED_CELLS = {"vertex", "line"}  # OBJ point / polyline elements carry no faces


def _meshio():
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "reading and writing mesh files needs meshio: pip install 'bclss[io]'"
        ) from exc
    return meshio


def _format_of(path):
    fmt = MESH_FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise MeshError(
            f"{path}: unknown mesh file extension {Path(path).suffix!r} "
            f"(supported: {', '.join(sorted(MESH_FORMATS))})"
        )
    return fmt


def read_mesh(path):
    """Read a triangle mesh file.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.obj``, ``.ply``, ``.off`` or ``.stl`` file.

    Returns
    -------
    V : (n,3) float64 array
    F : (m,3) int64 array
        Validated (oriented manifold, no unreferenced vertices).

    Raises
    ------
    MeshError
        The file is missing, unreadable, has an unknown extension, contains no
        triangles or non-triangle faces, or holds an invalid mesh; names the file.
    ImportError
        meshio is not installed.
    """
    path = os.fspath(path)
    fmt = _format_of(path)
    if not os.path.isfile(path):
        raise MeshError(f"{path}: no such file")
    if fmt == "ply":
        with open(path, "rb") as fh:  # meshio's PLY reader loops forever without it
            if b"end_header" not in fh.read(1 << 16):
                raise MeshError(f"{path}: cannot read as PLY: no complete PLY header")
    meshio = _meshio()
    try:
        # the per-format reader, not meshio.read: that one calls sys.exit on bad files
        with warnings.catch_warnings():  # meshio's STL size check overflows harmlessly
            warnings.simplefilter("ignore", RuntimeWarning)
            mesh = getattr(meshio, fmt).read(path)
    except Exception as exc:  # meshio raises many types on malformed input
        raise MeshError(f"{path}: cannot read as {fmt.upper()}: {type(exc).__name__}: {exc}") from exc
    blocks = [c for c in mesh.cells if c.type not in _IGNORED_CELLS]
    others = sorted({c.type for c in blocks if c.type != "triangle"})
    if others:
        raise MeshError(f"{path}: contains non-triangle faces ({', '.join(others)}); triangulate it first")
    tris = [np.asarray(c.data) for c in blocks]
    if not tris or sum(t.shape[0] for t in tris) == 0:
        raise MeshError(f"{path}: contains no triangles")
    try:
        V, F = validate_mesh(mesh.points, np.concatenate(tris))
    except MeshError as exc:
        raise MeshError(f"{path}: {exc}") from None
    return V, F


def write_mesh(path, V, F):
    """Write a triangle mesh file, atomically (temporary name, then rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.obj``, ``.ply`` (binary), ``.off`` or ``.stl`` (ASCII) file; the
        extension selects the format.
    V : (n,3) array_like
    F : (m,3) array_like of int
        Validated before writing; never modified.

    Raises
    ------
    MeshError
        Invalid mesh, unknown extension, or the file cannot be written; names the file.
    ImportError
        meshio is not installed.
    """
    path = os.fspath(path)
    fmt = _format_of(path)
    try:
        V, F = validate_mesh(V, F)
    except MeshError as exc:
        raise MeshError(f"{path}: not written: {exc}") from None
    meshio = _meshio()
    directory = os.path.dirname(os.path.abspath(path))
    cells = F.astype(np.int32) if F.max() < 2**31 - 1 else F
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f".{os.path.basename(path)}.", suffix=Path(path).suffix, dir=directory
        )
    except OSError as exc:
        raise MeshError(f"{path}: cannot write: {exc}") from exc
    os.close(fd)
    try:
        getattr(meshio, fmt).write(tmp, meshio.Mesh(V, [("triangle", cells)]))
        os.replace(tmp, path)
    except Exception as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise MeshError(f"{path}: cannot write: {type(exc).__name__}: {exc}") from exc
