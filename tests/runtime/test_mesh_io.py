"""Mesh file I/O (bclss_runtime.mesh_io): API, round trips, bad input, and the bundled mesh."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh, data_path
from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import MESH_FORMATS, MeshFile, check_mesh_output, read_mesh, read_mesh_file, write_mesh

from .synthetic_meshes import cone, grid

ROOT = Path(__file__).resolve().parents[2]
FORMATS = sorted(f[1:] for f in MESH_FORMATS)


def hard_values(n, seed=0):
    """Float64 values that stress a text round trip: 17 significant digits, tiny and huge
    exponents, subnormals, negative zero, integers."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(3 * n) * 10.0 ** rng.integers(-300, 300, 3 * n)
    x[::7] = rng.random(x[::7].size)  # 0.xxxxxxxxxxxxxxxxx
    x[1::11] = 5e-324 * rng.integers(1, 1000, x[1::11].size)  # subnormals
    x[2::13] = -0.0
    x[3::17] = rng.integers(-1000, 1000, x[3::17].size)
    return x.reshape(n, 3)


def test_bundled_bunny():
    p = data_path("bunny.obj")
    assert os.path.isfile(p) and os.path.isfile(data_path("bunny.LICENSE.txt"))
    assert "zlib" in open(data_path("bunny.LICENSE.txt")).read()
    V, F = bundled_mesh("bunny")
    assert V.shape == (453, 3) and F.shape == (902, 3)
    with pytest.raises(MeshError, match="no bundled mesh"):
        bundled_mesh("dragon")


def test_no_optional_package_is_needed(tmp_path):
    # the bunny and every format work with meshio, trimesh, plyfile and stl unimportable
    code = (
        "import sys\n"
        "for m in ('meshio', 'trimesh', 'plyfile', 'stl', 'pybullet_data'): sys.modules[m] = None\n"
        "from bclss_runtime.bundled import bundled_mesh\n"
        "from bclss_runtime.mesh_io import read_mesh, write_mesh\n"
        "V, F = bundled_mesh('bunny')\n"
        "for ext in ('obj', 'ply', 'stl', 'off'):\n"
        f"    p = {str(tmp_path)!r} + '/b.' + ext\n"
        "    write_mesh(p, V, F); V2, F2 = read_mesh(p); assert F2.shape == F.shape\n"
        "print(V.shape, F.shape)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and "(453, 3) (902, 3)" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("ext", ["obj", "ply", "off"])
def test_round_trip_exact(tmp_path, bunny, ext):
    V, F = bunny
    V = hard_values(V.shape[0])  # topology of the bunny, nasty coordinates
    V0, F0 = V.copy(), F.copy()
    path = tmp_path / f"b.{ext}"
    write_mesh(path, V, F)
    assert np.array_equal(V, V0) and np.array_equal(F, F0)  # inputs untouched
    assert [p.name for p in tmp_path.iterdir()] == [f"b.{ext}"]  # no temp file left
    m = read_mesh_file(path)
    assert m.V.dtype == np.float64 and m.F.dtype == np.int64
    assert np.array_equal(m.V.view(np.uint64), V.view(np.uint64))  # bit for bit, -0.0 included
    assert np.array_equal(m.F, F)
    assert m[:-1] == MeshFile(m.V, m.F, str(path), ext, m.kept, 0, 0, m.mesh)[:-1]
    assert m.mesh.V is m.V and m.mesh.F is m.F  # the validated Mesh carries the same arrays
    assert np.array_equal(m.kept, np.arange(V.shape[0]))


def test_round_trip_stl(tmp_path, bunny):
    V, F = bunny
    V32 = V.astype(np.float32).astype(np.float64)  # STL stores float32
    path = tmp_path / "b.stl"
    write_mesh(path, V32, F)
    m = read_mesh_file(path)
    # same facets, corner for corner; vertices renumbered in order of first appearance
    assert np.array_equal(m.V[m.F], V32[F])
    _, first = np.unique(F.ravel(), return_index=True)
    order = F.ravel()[np.sort(first)]
    assert np.array_equal(m.V, V32[order])
    assert np.array_equal(m.kept, np.sort(first))  # corner 3 * facet + k of first appearance
    # float64 input is rounded to float32 by the format
    write_mesh(path, V, F)
    assert np.array_equal(read_mesh_file(path).V, V32[order])


@pytest.mark.parametrize("ext", FORMATS)
def test_round_trip_with_boundary(tmp_path, ext):
    V, F = grid(5, 4)
    write_mesh(tmp_path / f"g.{ext}", V, F)
    V2, F2 = read_mesh(tmp_path / f"g.{ext}")
    assert F2.shape == F.shape and V2.shape == V.shape
    assert np.allclose(V2[F2], V[F], atol=1e-6)  # float32 STL: error 6e-8 here


@pytest.fixture
def cone_files(tmp_path):
    V, F = cone(7)
    for ext in FORMATS:
        write_mesh(tmp_path / f"c.{ext}", V, F)
    return tmp_path, V, F


def test_written_obj_and_stl_read_by_trimesh(cone_files):
    trimesh = pytest.importorskip("trimesh")
    d, V, F = cone_files
    t = trimesh.load(d / "c.obj", process=False, maintain_order=True)
    assert np.array_equal(t.vertices, V) and np.array_equal(t.faces, F)
    t = trimesh.load(d / "c.stl", process=False)  # unmerged: 3 corners per facet
    assert np.array_equal(np.asarray(t.triangles), V.astype(np.float32)[F].astype(np.float64))


def test_written_ply_read_by_plyfile(cone_files):
    plyfile = pytest.importorskip("plyfile")
    d, V, F = cone_files
    p = plyfile.PlyData.read(str(d / "c.ply"))
    assert np.array_equal(np.stack([p["vertex"][c] for c in "xyz"], 1), V)
    assert np.array_equal(np.stack(p["face"]["vertex_indices"]), F)


def test_written_off_read_by_meshio(cone_files):
    meshio = pytest.importorskip("meshio")
    d, V, F = cone_files
    m = meshio.off.read(str(d / "c.off"))
    assert np.array_equal(m.points, V) and np.array_equal(m.cells_dict["triangle"], F)


def test_written_mode_honours_umask(tmp_path):
    V, F = cone(5)
    old = os.umask(0o022)
    try:
        write_mesh(tmp_path / "a.ply", V, F)
        os.umask(0o027)
        write_mesh(tmp_path / "b.obj", V, F)
    finally:
        os.umask(old)
    assert oct(os.stat(tmp_path / "a.ply").st_mode & 0o777) == "0o644"
    assert oct(os.stat(tmp_path / "b.obj").st_mode & 0o777) == "0o640"


def test_write_is_fast_enough_to_skip_validation(tmp_path):
    # validate=False writes what it is given (here a non-manifold pair of faces)
    V = np.eye(3).repeat(2, axis=0)[:4]
    F = np.array([[0, 1, 2], [0, 1, 2]])
    with pytest.raises(MeshError, match=r"x\.ply: not written: .*orientation"):
        write_mesh(tmp_path / "x.ply", V[:3], F)
    write_mesh(tmp_path / "x.ply", V[:3], F, validate=False)
    with pytest.raises(MeshError, match=r"x\.ply: .*orientation"):
        read_mesh(tmp_path / "x.ply")
    with pytest.raises(MeshError, match=r"y\.obj: not written: V must be \(n, 3\)"):
        write_mesh(tmp_path / "y.obj", V[:, :2], F, validate=False)


def test_write_rejects_invalid_mesh_and_keeps_target(tmp_path, bunny):
    path = tmp_path / "out.obj"
    path.write_text("keep me")
    V, F = bunny
    with pytest.raises(MeshError, match="out.obj: not written"):
        write_mesh(path, V, F[:, :2])
    with pytest.raises(MeshError, match=r"out\.vtk: cannot write: unknown mesh file extension '\.vtk'"):
        write_mesh(tmp_path / "out.vtk", V, F)
    assert path.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.obj"]


def test_write_errors_name_the_target(tmp_path, bunny):
    V, F = bunny
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(MeshError, match=r"d\.obj: cannot write: it is a directory"):
        write_mesh(tmp_path / "d.obj", V, F)
    with pytest.raises(MeshError, match=r"x\.obj: cannot write: directory .*nope does not exist"):
        write_mesh(tmp_path / "nope" / "x.obj", V, F)
    assert check_mesh_output(tmp_path / "ok.stl") == str(tmp_path / "ok.stl")
    with pytest.raises(MeshError, match=r"ok\.txt: cannot write: unknown extension"):
        check_mesh_output(tmp_path / "ok.txt")


def test_directory_and_fifo_inputs(tmp_path):
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(MeshError, match=r"d\.obj: is a directory, not a mesh file"):
        read_mesh(tmp_path / "d.obj")
    os.mkfifo(tmp_path / "p.ply")  # must not block waiting for a writer
    with pytest.raises(MeshError, match=r"p\.ply: is a FIFO \(named pipe\), not a regular mesh file"):
        read_mesh(tmp_path / "p.ply")
    with pytest.raises(MeshError, match=r"null\.stl: is a character device"):
        os.symlink("/dev/null", tmp_path / "null.stl")
        read_mesh(tmp_path / "null.stl")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads unreadable files")
def test_unreadable_input(tmp_path):
    p = tmp_path / "u.obj"
    p.write_text("v 0 0 0\n")
    os.chmod(p, 0)
    with pytest.raises(MeshError, match=r"u\.obj: cannot read: Permission denied"):
        read_mesh(p)


BAD_FILES = {
    "missing.obj": (None, "no such file"),
    "empty.ply": (b"", r"empty file \(0 bytes\)"),
    "mesh.xyz": (b"1 2 3\n", r"cannot read: unknown mesh file extension '\.xyz'"),
    "noext": (b"1 2 3\n", r"cannot read: unknown mesh file extension '\(none\)'"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_raise_mesh_error_naming_the_file(tmp_path, name):
    data, pattern = BAD_FILES[name]
    path = tmp_path / name
    if data is not None:
        path.write_bytes(data)
    with pytest.raises(MeshError, match=f"^{path}: {pattern}"):
        read_mesh(path)


@pytest.mark.parametrize("ext", FORMATS)
def test_truncated_files_of_every_format(tmp_path, bunny, ext):
    V, F = bunny
    full = tmp_path / f"full.{ext}"
    write_mesh(full, V, F)
    data = full.read_bytes()
    for cut in (len(data) // 3, len(data) - 7):  # mid-line (an OBJ cut at a line end is just a smaller OBJ)
        path = tmp_path / f"cut.{ext}"
        path.write_bytes(data[:cut])
        with pytest.raises(MeshError, match=f"^{path}: "):
            read_mesh(path)
