"""STL reading and welding (bclss_runtime.stl_format through mesh_io).

Truth: corners decoded here with numpy from the binary layout, welding redone with a
Python dict (first sight numbers a vertex), assimp's test models (the same spider in ASCII
and binary), and trimesh where installed.
"""

import struct
from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import read_mesh, read_mesh_file, write_mesh
from bclss_runtime.stl_format import read_stl

from .synthetic_meshes import cone

ASSIMP = Path(__file__).resolve().parents[1] / "data" / "assimp"
RECORD = np.dtype([("n", "<f4", (3,)), ("c", "<f4", (3, 3)), ("a", "<u2")])


def binary_stl(corners, header=b"test".ljust(80, b" ")):
    corners = np.asarray(corners, dtype=np.float32).reshape(-1, 3, 3)
    rec = np.zeros(corners.shape[0], RECORD)
    rec["c"] = corners
    return header + struct.pack("<I", corners.shape[0]) + rec.tobytes()


def weld_by_dict(corners):
    ids, V, F = {}, [], []
    for c in np.asarray(corners).reshape(-1, 3).tolist():
        c = tuple(x + 0.0 for x in c)  # -0.0 == 0.0
        if c not in ids:
            ids[c] = len(V)
            V.append(c)
        F.append(ids[c])
    return np.array(V), np.array(F).reshape(-1, 3)


def spider_corners():
    data = (ASSIMP / "Spider_binary.stl").read_bytes()
    n = struct.unpack_from("<I", data, 80)[0]
    assert len(data) == 84 + 50 * n
    return np.frombuffer(data, RECORD, n, 84)["c"]


def test_binary_welding_matches_first_sight_numbering():
    C = spider_corners()
    raw = read_stl("s", (ASSIMP / "Spider_binary.stl").read_bytes())
    V, F = weld_by_dict(C.astype(np.float64))
    assert np.array_equal(raw.V, V) and np.array_equal(raw.F, F)
    assert V.shape == (722, 3) and F.shape == (1368, 3)


def test_ascii_and_binary_spider_weld_alike():
    a = read_stl("a", (ASSIMP / "Spider_ascii.stl").read_bytes())
    b = read_stl("b", (ASSIMP / "Spider_binary.stl").read_bytes())
    assert np.array_equal(a.F, b.F)
    assert np.abs(a.V - b.V).max() < 1e-6  # 6-decimal text vs float32: 5.0e-7 measured


def test_degenerate_facet_named_as_in_the_file():
    C = spider_corners()
    bad = np.flatnonzero((C[:, 0] == C[:, 1]).all(1) & (C[:, 1] == C[:, 2]).all(1))
    j = int(bad[0])  # 924: a facet whose three corners are one point
    with pytest.raises(MeshError) as info:
        read_mesh(ASSIMP / "Spider_binary.stl")
    assert str(info.value).startswith(f"{ASSIMP / 'Spider_binary.stl'}: facet {j + 1} (1-based: the {j + 1}th in the file): ")
    assert "degenerate" in str(info.value) and info.value.face == j
    text = (ASSIMP / "Spider_ascii.stl").read_text().split("\n")
    line = [i for i, t in enumerate(text, 1) if t.strip().startswith("facet")][j]
    with pytest.raises(MeshError, match=f"facet {j + 1} \\(1-based: the {j + 1}th in the file; line {line}\\)"):
        read_mesh(ASSIMP / "Spider_ascii.stl")


def test_two_solids_and_negative_zero(tmp_path):
    m = read_mesh_file(ASSIMP / "triangle_with_two_solids.stl")
    assert np.array_equal(m.V, [[1, 1, 0], [-1, 1, 0], [0, -1, 0], [3, 3, 0], [2, 3, 0], [0, 2, 0]])
    assert np.array_equal(m.F, [[0, 1, 2], [3, 4, 5]]) and np.array_equal(m.kept, [0, 1, 2, 3, 4, 5])
    # two triangles sharing an edge whose corners differ only in the sign of zero
    C = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, -0.0, 0], [1, 1, 0], [-0.0, 1, -0.0]]]
    (tmp_path / "z.stl").write_bytes(binary_stl(C))
    m = read_mesh_file(tmp_path / "z.stl")
    assert m.V.shape == (4, 3) and np.array_equal(m.F, [[0, 1, 2], [1, 3, 2]])
    assert np.array_equal(m.kept, [0, 1, 2, 4])  # corner 3 * facet + k of first sight


def test_binary_header_starting_with_solid(tmp_path):
    C = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]]
    (tmp_path / "s.stl").write_bytes(binary_stl(C, b"solid but binary".ljust(80)))
    V, F = read_mesh(tmp_path / "s.stl")
    assert np.array_equal(V, C[0]) and np.array_equal(F, [[0, 1, 2]])
    data = binary_stl(C, b"solid but binary".ljust(80))
    (tmp_path / "s.stl").write_bytes(data[:-1])
    with pytest.raises(MeshError, match=r"s\.stl: starts with 'solid' but holds binary data; as binary STL its "
                                        r"header declares 1 facets \(134 bytes\), the file has 133 bytes"):
        read_mesh(tmp_path / "s.stl")


def test_trimesh_reads_the_same_triangles(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    t = trimesh.load(ASSIMP / "Spider_binary.stl", process=False)
    raw = read_stl("s", (ASSIMP / "Spider_binary.stl").read_bytes())
    assert np.array_equal(np.asarray(t.triangles), raw.V[raw.F])
    V, F = cone(6)
    write_mesh(tmp_path / "c.stl", V, F)
    t = trimesh.load(tmp_path / "c.stl", process=False)
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N /= np.linalg.norm(N, axis=1)[:, None]
    assert np.abs(np.asarray(t.face_normals) - N).max() < 1e-6  # stored as float32: 6e-8 measured


ASCII_OK = ("solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n"
            "  endloop\n endfacet\nendsolid x\n")
BAD = {
    "empty.stl": (b"", r"empty file"),
    "short.stl": (b"garbage", r"not an STL file \(7 bytes: too short for binary STL"),
    "size.stl": (b"x" * 80 + struct.pack("<I", 3) + b"y" * 60,
                 r"not a valid STL file: as binary STL its header declares 3 facets \(234 bytes\) but the file has 144"),
    "zero.stl": (b"x" * 80 + struct.pack("<I", 0), r"binary STL with 0 facets"),
    "nofacet.stl": (b"solid x\nendsolid x\n", r"ASCII STL without any 'facet'"),
    "two.stl": (ASCII_OK.replace("   vertex 0 1 0\n", "").encode(), r"facet 1 \(1-based; line 2\) has 2 vertices"),
    "cut.stl": (ASCII_OK[:ASCII_OK.index("  endloop")].encode(), r"ASCII STL is truncated or malformed: 1 facets begun, 0 ended"),
    "number.stl": (ASCII_OK.replace("vertex 1 0 0", "vertex 1 O 0").encode(), r"line 5: cannot read 'O'"),
    "nan.stl": (binary_stl([[[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]]), r"facet 1 \(1-based\) has a NaN or infinite coordinate in corner 2"),
    "nul.stl": (b"solid \x00" + b"x" * 200, r"starts with 'solid' but holds binary data"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_stl_files(tmp_path, name):
    data, pattern = BAD[name]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MeshError, match=f"^{path}: {pattern}"):
        read_mesh(path)


def test_ascii_ok(tmp_path):
    (tmp_path / "a.stl").write_text(ASCII_OK)
    V, F = read_mesh(tmp_path / "a.stl")
    assert np.array_equal(V, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert np.array_equal(F, [[0, 1, 2]])


def python_stl_corners(data):
    """Corners of a binary or ASCII STL, decoded here with struct / str.split."""
    n = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else -1
    if len(data) == 84 + 50 * n:
        return np.frombuffer(data, RECORD, n, 84)["c"].astype(np.float64).reshape(-1, 3, 3)
    words = data.decode("latin-1").split()
    return np.array([[float(w) for w in words[i + 1:i + 4]] for i, w in enumerate(words)
                     if w.lower() == "vertex"]).reshape(-1, 3, 3)


@pytest.mark.slow
def test_every_pybullet_stl_loads_or_names_its_fault():
    import glob
    import os

    from .mesh_file_reference import fault_is_real

    pybullet_data = pytest.importorskip("pybullet_data")
    root = pybullet_data.getDataPath()
    files = sorted(glob.glob(os.path.join(root, "**", "*.stl"), recursive=True)
                   + glob.glob(os.path.join(root, "**", "*.STL"), recursive=True))
    assert len(files) > 80
    loaded = 0
    for path in files:
        C = python_stl_corners(open(path, "rb").read())
        V, F = weld_by_dict(C)
        try:
            m = read_mesh_file(path)
        except MeshError as exc:
            assert str(exc).startswith(f"{path}: "), str(exc)
            # attributes are file ids: a vertex's first corner, a facet's position
            vertex = None if exc.vertex is None else int(F.ravel()[exc.vertex])
            edge = None if exc.edge is None else tuple(int(F.ravel()[c]) for c in exc.edge)
            named = MeshError(str(exc), vertex=vertex, face=exc.face, edge=edge)
            assert fault_is_real(named, V, F.tolist(), F, list(range(len(F)))), str(exc)
            continue
        loaded += 1
        assert np.array_equal(m.V[m.F], C), path
        assert np.array_equal(m.V, V) and np.array_equal(m.F, F), path
    assert loaded > 0
