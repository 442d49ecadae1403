"""PLY reading (bclss_runtime.ply_format through mesh_io).

Truth: files built here byte by byte from known arrays (numpy structured dtypes, struct),
real files from assimp's test models, and plyfile's reading where installed.
"""

import struct
from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import read_mesh, read_mesh_file, write_mesh

from .synthetic_meshes import cone

ASSIMP = Path(__file__).resolve().parents[1] / "data" / "assimp"
PYRAMID_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], dtype=np.float64)
PYRAMID_POLYS = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 3, 2, 1]]
PYRAMID_TRIS = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 3, 2], [0, 2, 1]]


def header(fmt, nv, vprops, nf, fprops, extra=""):
    lines = ["ply", f"format {fmt} 1.0", "comment made by the test", extra.strip(),
             f"element vertex {nv}", *[f"property {t} {n}" for n, t in vprops],
             f"element face {nf}", *[f"property {t} {n}" for n, t in fprops], "end_header"]
    return ("\n".join(line for line in lines if line) + "\n").encode()


def binary_pyramid(order):
    """Vertices float32 x, y, z among normals and a uchar colour; faces: uchar count,
    uint32 indices, then an int flag; an 'edge' element before the faces."""
    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    vprops = [("nx", "float"), ("x", "float"), ("red", "uchar"), ("y", "float"), ("z", "float")]
    extra = "element edge 2\nproperty int vertex1\nproperty int vertex2"
    head = header(fmt, 5, vprops, 5, [("vertex_indices", "list uchar uint"), ("flags", "int")])
    head = head.replace(b"element face", extra.encode() + b"\nelement face")
    body = b"".join(struct.pack(order + "ffBff", 9.0, x, 7, y, z) for x, y, z in PYRAMID_V)
    body += struct.pack(order + "4i", 0, 1, 1, 2)
    for f in PYRAMID_POLYS:
        body += struct.pack(order + "B" + "I" * len(f) + "i", len(f), *f, -1)
    return head + body


@pytest.mark.parametrize("order", ["<", ">"])
def test_binary_both_byte_orders_with_extra_properties(tmp_path, order):
    path = tmp_path / "p.ply"
    path.write_bytes(binary_pyramid(order))
    with pytest.raises(MeshError, match=r"p\.ply: face 4 \(0-based, as in the file\) has 4 vertices"):
        read_mesh(path)
    m = read_mesh_file(path, triangulate=True)
    assert np.array_equal(m.V, PYRAMID_V) and np.array_equal(m.F, PYRAMID_TRIS)
    assert m.n_triangulated == 1 and m.format == "ply"


@pytest.mark.parametrize("order", ["<", ">"])
def test_binary_pyramid_as_plyfile_reads_it(tmp_path, order):
    plyfile = pytest.importorskip("plyfile")
    path = tmp_path / "p.ply"
    path.write_bytes(binary_pyramid(order))
    p = plyfile.PlyData.read(str(path))
    assert [list(f) for f in p["face"]["vertex_indices"]] == PYRAMID_POLYS
    assert np.array_equal(np.stack([p["vertex"][c] for c in "xyz"], 1), PYRAMID_V)


def test_binary_uniform_and_mixed_runs(tmp_path):
    # 3000 faces: runs of triangles and quads of varying lengths, read run by run
    rng = np.random.default_rng(3)
    sizes = np.repeat(rng.choice([3, 4], 40), rng.integers(1, 150, 40))
    polys = [list(rng.integers(0, 5, k)) for k in sizes]
    head = header("binary_little_endian", 5, [("x", "double"), ("y", "double"), ("z", "double")],
                  len(polys), [("vertex_indices", "list uchar int")])
    body = PYRAMID_V.astype("<f8").tobytes() + b"".join(struct.pack("<B" + "i" * len(f), len(f), *f) for f in polys)
    path = tmp_path / "runs.ply"
    path.write_bytes(head + body)
    from bclss_runtime.ply_format import read_ply

    raw = read_ply(str(path), path.read_bytes(), triangulate=True)
    expected = [[f[0], f[i], f[i + 1]] for f in polys for i in range(1, len(f) - 1)]
    assert np.array_equal(raw.F, expected) and raw.n_triangulated == int((sizes == 4).sum())


def test_ascii_polygons(tmp_path):
    text = header("ascii", 5, [("x", "float"), ("y", "float"), ("z", "float"), ("s", "float")], 5,
                  [("vertex_index", "list uchar int")]).decode()
    text += "".join(f"{x} {y} {z} 0.5\n" for x, y, z in PYRAMID_V)
    text += "".join(f"{len(f)} {' '.join(map(str, f))}\n" for f in PYRAMID_POLYS)
    path = tmp_path / "a.ply"
    path.write_text(text)
    with pytest.raises(MeshError, match=r"a\.ply: face 4 \(0-based, as in the file; line 21\) has 4 vertices"):
        read_mesh(path)
    V, F = read_mesh(path, triangulate=True)
    assert np.array_equal(V, PYRAMID_V) and np.array_equal(F, PYRAMID_TRIS)


def test_assimp_files_agree_with_plyfile():
    plyfile = pytest.importorskip("plyfile")
    for name in ("cube_binary.ply", "cube.ply"):
        m = read_mesh_file(ASSIMP / name, triangulate=True)
        p = plyfile.PlyData.read(str(ASSIMP / name))
        assert np.array_equal(m.V, np.stack([p["vertex"][c] for c in "xyz"], 1).astype(np.float64))
        faces = p["face"]
        polys = [list(f) for f in faces[faces.properties[0].name]]
        assert np.array_equal(m.F, [[f[0], f[i], f[i + 1]] for f in polys for i in range(1, len(f) - 1)])


def test_assimp_cube_counts():
    # cube_binary.ply: 8 vertices, 12 triangles (its header); cube.ply: 6 quads
    m = read_mesh_file(ASSIMP / "cube_binary.ply")
    assert m.V.shape == (8, 3) and m.F.shape == (12, 3) and m.n_triangulated == 0
    m = read_mesh_file(ASSIMP / "cube.ply", triangulate=True)
    assert m.V.shape == (8, 3) and m.F.shape == (12, 3) and m.n_triangulated == 6


def test_written_ply_is_binary_float64(tmp_path):
    V, F = cone(5)
    write_mesh(tmp_path / "c.ply", V, F)
    data = (tmp_path / "c.ply").read_bytes()
    head, body = data.split(b"end_header\n")
    assert b"format binary_little_endian 1.0" in head and b"property double x" in head
    assert np.array_equal(np.frombuffer(body, "<f8", V.size).reshape(-1, 3), V)
    rec = np.frombuffer(body, [("n", "u1"), ("v", "<i4", (3,))], offset=V.size * 8)
    assert (rec["n"] == 3).all() and np.array_equal(rec["v"], F)


VALID_HEAD = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
BAD = {
    "magic.ply": (b"PLY\n", r"not a PLY file"),
    "noend.ply": (VALID_HEAD.encode(), r"no 'end_header' line"),
    "format.ply": (b"ply\nformat binary_middle_endian 1.0\nend_header\n", r"header line 2: unknown format"),
    "type.ply": (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", r"header line 4: unknown type"),
    "noxyz.ply": (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                  b"element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0\n", r"lacks property z"),
    "noface.ply": ((VALID_HEAD + "end_header\n0 0 0\n1 0 0\n0 1 0\n").encode(), r"no 'face' element"),
    "floatlist.ply": ((VALID_HEAD + "element face 1\nproperty list uchar float vertex_indices\nend_header\n"
                       "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode(), r"floating-point type"),
    "range.ply": ((VALID_HEAD + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n").encode(),
                  r"face 0 \(0-based, as in the file; line 13\) refers to vertex 3, outside \[0, 3\)"),
    "count.ply": ((VALID_HEAD + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n1 0 0\n0 1 0\n3 0 1\n").encode(), r"line 13: face 0 has 3 values"),
    "vcount.ply": ((VALID_HEAD + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0\n0 1 0\n3 0 1 2\n").encode(), r"line 11: vertex 1 has 2 values, the header declares 3"),
    "number.ply": ((VALID_HEAD + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 0\n0 1 zero\n3 0 1 2\n").encode(), r"line 12: cannot read 'zero' as a vertex coordinate"),
    "short.ply": ((VALID_HEAD + "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode(), r"truncated: element 'face' needs 2 lines, 1 are left"),
    "nan.ply": ((VALID_HEAD + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                 "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n").encode(),
                r"vertex 1 \(0-based, as in the file; line 11\): vertex 1 has a NaN"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_ply_files(tmp_path, name):
    data, pattern = BAD[name]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MeshError, match=f"^{path}: .*{pattern}"):
        read_mesh(path)


def test_truncated_binary(tmp_path):
    data = binary_pyramid("<")
    path = tmp_path / "t.ply"
    for cut in (len(data) - 1, len(data) - 30, data.index(b"end_header") + 40):
        path.write_bytes(data[:cut])
        with pytest.raises(MeshError, match=r"t\.ply: PLY data is truncated in element"):
            read_mesh(path, triangulate=True)
