"""A text summary of a mesh file (the ``bclss info MESH`` command)."""

import os

import numpy as np

from .mesh import mesh_connectivity
from .mesh_io import read_mesh

__all__ = ["mesh_summary", "connectivity_summary"]

_FIRST = 10


def connectivity_summary(conn):
    """Summary lines of a :class:`~bclss_runtime.mesh.MeshConnectivity` as one string.

    Lists vertices, edges, faces, components, genus, boundary loops (and their lengths),
    the valence histogram of interior and boundary vertices, and the extraordinary
    vertices (interior, valence != 6): their count and the first few indices.
    """
    val = conn.valence
    bd = conn.is_boundary_vertex
    lines = [
        f"vertices: {conn.n_vertices}",
        f"edges: {conn.n_edges}",
        f"faces: {conn.n_faces}",
        f"components: {conn.n_components}",
        f"genus: {conn.genus}",
        f"boundary loops: {len(conn.boundary_loops)}"
        + (f" (lengths {', '.join(str(len(b)) for b in conn.boundary_loops)})" if conn.boundary_loops else ""),
    ]
    for label, sel in (("interior", ~bd), ("boundary", bd)):
        if sel.any():
            counts = np.bincount(val[sel])
            hist = ", ".join(f"{k}: {c}" for k, c in enumerate(counts) if c)
            lines.append(f"valence histogram ({label}): {hist}")
    extra = np.flatnonzero(~bd & (val != 6))
    shown = ", ".join(str(int(v)) for v in extra[:_FIRST]) + (", ..." if extra.size > _FIRST else "")
    lines.append(f"extraordinary vertices (interior, valence != 6): {extra.size}" + (f" [{shown}]" if extra.size else ""))
    return "\n".join(lines)


def mesh_summary(path):
    """Summary of a mesh file as a multi-line string.

    Parameters
    ----------
    path : str or os.PathLike
        A mesh file readable by :func:`~bclss_runtime.mesh_io.read_mesh`.

    Returns
    -------
    summary : str
        ``mesh: <path>`` followed by :func:`connectivity_summary`.

    Raises
    ------
    MeshError
        Unreadable or invalid file (names it).
    """
    V, F = read_mesh(path)
    return f"mesh: {os.fspath(path)}\n" + connectivity_summary(mesh_connectivity(V, F))
