"""Meshes shipped with the package (``bclss_runtime/data``).

* ``bunny``: the 453-vertex, 902-face Stanford bunny of the pybullet wheel
  (``pybullet_data/bunny.obj``, zlib licence; see ``data/bunny.LICENSE.txt``). Closed,
  genus 0, 299 extraordinary vertices (valence != 6), no duplicate vertices: it is used
  as stored, nothing is merged.
"""

from importlib.resources import as_file, files

from .errors import MeshError

__all__ = ["BUNDLED_MESHES", "data_path", "bundled_mesh"]

BUNDLED_MESHES = {"bunny": "bunny.obj"}


def data_path(name):
    """Path of a file in ``bclss_runtime/data`` (works after a non-editable install).

    Parameters
    ----------
    name : str
        File name, e.g. ``"bunny.obj"``.

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    MeshError
        No such bundled file.
    """
    resource = files("bclss_runtime").joinpath("data", name)
    if not resource.is_file():
        raise MeshError(f"no bundled data file {name!r}")
    with as_file(resource) as path:  # a real file for a normal (non-zip) install
        return path


def bundled_mesh(name="bunny"):
    """A bundled mesh as validated arrays.

    Parameters
    ----------
    name : str
        One of :data:`BUNDLED_MESHES`.

    Returns
    -------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Raises
    ------
    MeshError
        Unknown name.

    Notes
    -----
    Read by :func:`~bclss_runtime.mesh_io.read_mesh`, which needs no optional package.
    """
    if not isinstance(name, str) or name not in BUNDLED_MESHES:
        raise MeshError(f"no bundled mesh {name!r} (have: {', '.join(BUNDLED_MESHES)})")
    from .mesh_io import read_mesh

    return read_mesh(data_path(BUNDLED_MESHES[name]))
