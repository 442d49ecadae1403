"""Mesh file I/O (bclss_runtime.mesh_io) and the bundled mesh."""

import os

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh, data_path
from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import read_mesh, write_mesh

pytest.importorskip("meshio")


@pytest.fixture(scope="module")
def bunny():
    return bundled_mesh("bunny")


@pytest.mark.parametrize("ext", ["obj", "ply", "off", "stl"])
def test_round_trip(tmp_path, bunny, ext):
    V, F = bunny
    V0, F0 = V.copy(), F.copy()
    path = tmp_path / f"b.{ext}"
    write_mesh(path, V, F)
    assert np.array_equal(V, V0) and np.array_equal(F, F0)
    assert [p.name for p in tmp_path.iterdir()] == [f"b.{ext}"]  # no temp file left
    V2, F2 = read_mesh(path)
    assert V2.dtype == np.float64 and F2.dtype == np.int64
    if ext == "stl":  # STL is not indexed: meshio merges identical points in its own order
        assert V2.shape == V.shape and F2.shape == F.shape
        # the bunny's points are distinct: map each read point to its original by exact match
        _, first, inverse = np.unique(np.vstack([V, V2]), axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        assert first.size == V.shape[0] and (first < V.shape[0]).all()
        old = first[inverse[V.shape[0]:]]  # read vertex i is original vertex old[i]
        np.testing.assert_array_equal(V[old], V2)
        # the same oriented triangles (each rotated to start at its smallest id), same order
        np.testing.assert_array_equal(_canonical(old[F2]), _canonical(F))
    else:
        assert np.array_equal(V2, V) and np.array_equal(F2, F)


def _canonical(F):
    """Each face cyclically rotated to start at its smallest vertex id (orientation kept)."""
    k = np.argmin(F, axis=1)
    return np.take_along_axis(F, (k[:, None] + np.arange(3)) % 3, axis=1)


def test_bundled_bunny():
    p = data_path("bunny.obj")
    assert os.path.isfile(p) and os.path.isfile(data_path("bunny.LICENSE.txt"))
    assert "zlib" in open(data_path("bunny.LICENSE.txt")).read()
    V, F = bundled_mesh("bunny")
    assert V.shape == (453, 3) and F.shape == (902, 3)
    with pytest.raises(MeshError, match="no bundled mesh"):
        bundled_mesh("dragon")


BAD_FILES = {
    "missing.obj": None,
    "garbage.obj": b"\x89\xfe\xff garbage \x00",
    "quads.off": b"OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n",
    "truncated.ply": b"ply\nformat ascii 1.0\nelement vertex 3\n",
    "empty.obj": b"# nothing\n",
    "badindex.obj": b"v 0 0 0\nv 1 0 0\nf 1 2 3\n",
    "nonmanifold.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
    "short.stl": b"solid x\nfacet normal 0 0 1\n outer loop\n",
    "mesh.xyz": b"1 2 3\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_raise_mesh_error_naming_the_file(tmp_path, name):
    path = tmp_path / name
    if BAD_FILES[name] is not None:
        path.write_bytes(BAD_FILES[name])
    with pytest.raises(MeshError, match=name.replace(".", r"\.")):
        read_mesh(path)


def test_write_rejects_invalid_mesh_and_keeps_target(tmp_path, bunny):
    path = tmp_path / "out.obj"
    path.write_text("keep me")
    V, F = bunny
    with pytest.raises(MeshError, match="out.obj: not written"):
        write_mesh(path, V, F[:, :2])
    with pytest.raises(MeshError, match="extension"):
        write_mesh(tmp_path / "out.vtk", V, F)
    assert path.read_text() == "keep me"
