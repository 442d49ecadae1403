"""OFF reading (bclss_runtime.off_format through mesh_io); truth: hand-written files and
assimp's test models (faces copied from the file's text), meshio where installed."""

from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import read_mesh, read_mesh_file

ASSIMP = Path(__file__).resolve().parents[1] / "data" / "assimp"


def test_assimp_cube_quads():
    path = ASSIMP / "Cube.off"
    with pytest.raises(MeshError, match=r"Cube\.off: face 0 \(0-based, as in the file; line 11\) has 4 vertices: "
                                        r"only triangular faces"):
        read_mesh(path)
    m = read_mesh_file(path, triangulate=True)
    quads = [[0, 1, 3, 2], [2, 3, 5, 4], [4, 5, 7, 6], [6, 7, 1, 0], [1, 7, 5, 3], [6, 0, 2, 4]]  # the file's lines 11-16
    assert np.array_equal(m.F, [[q[0], q[i], q[i + 1]] for q in quads for i in (1, 2)])
    assert m.V.shape == (8, 3) and m.n_triangulated == 6 and m.format == "off"
    assert np.array_equal(np.abs(m.V), np.full((8, 3), 0.5))


def test_counts_far_beyond_the_file_fail_at_once():
    # assimp's OutOfMemory.off declares 353535235358 vertices in a 309-byte file
    with pytest.raises(MeshError, match=r"OutOfMemory\.off: line 2 declares 353535235358 vertices and 6 faces "
                                        r"\(353535235364 lines\), but only 14 lines follow"):
        read_mesh(ASSIMP / "OutOfMemory.off")


def test_variants_colours_comments(tmp_path):
    text = ("# a tetrahedron\nCOFF 4 4 6\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n\n0 1 0 0 0 255 255\n"
            "0 0 1 1 1 1 1 # last vertex\n3 0 2 1 0.5 0.5 0.5\n3 0 1 3\n3 1 2 3\n3 0 3 2 1 0 0 1\n")
    (tmp_path / "t.off").write_text(text)
    m = read_mesh_file(tmp_path / "t.off")
    assert np.array_equal(m.V, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert np.array_equal(m.F, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


def test_meshio_reads_a_plain_off_alike(tmp_path):
    meshio = pytest.importorskip("meshio")
    rng = np.random.default_rng(2)
    V = rng.standard_normal((4, 3)).round(6)
    F = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]
    (tmp_path / "p.off").write_text("OFF\n4 4 6\n" + "".join(f"{a} {b} {c}\n" for a, b, c in V.tolist())
                                    + "".join(f"3 {a} {b} {c}\n" for a, b, c in F))
    ours = read_mesh_file(tmp_path / "p.off")
    peer = meshio.off.read(str(tmp_path / "p.off"))
    assert np.array_equal(peer.points, ours.V) and np.array_equal(peer.cells_dict["triangle"], ours.F)


TETRA = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
BAD = {
    "word.off": ("PLY\n", r"not an OFF file \(it starts with 'PLY', not 'OFF'\)"),
    "4d.off": ("4OFF\n1 1 0\n0 0 0 0\n3 0 0 0\n", r"4OFF \(4-D or n-D OFF\) is not supported"),
    "binary.off": ("OFF BINARY\n", r"binary OFF is not supported"),
    "nocounts.off": ("OFF\n", r"OFF file ends before the vertex and face counts"),
    "counts.off": ("OFF\n4\n", r"line 2: expected 'n_vertices n_faces n_edges', found 1 values"),
    "badcount.off": ("OFF\n4 x 0\n", r"line 2: cannot read 'x' as a count"),
    "short.off": ("OFF\n4 1 0\n0 0 0\n1 0\n0 1 0\n0 0 1\n3 0 1 2\n", r"line 4: vertex 1 has 2 coordinates, needs 3"),
    "list.off": ("OFF\n4 4 0\n" + TETRA + "3 0 2 1\n3 0 1\n3 1 2 3\n3 0 3 2\n",
                 r"face 1 \(0-based, as in the file; line 8\) declares 3 vertices but lists 2"),
    "range.off": ("OFF\n4 4 0\n" + TETRA + "3 0 2 1\n3 0 1 3\n3 1 2 4\n3 0 3 2\n",
                  r"face 2 \(0-based, as in the file; line 9\) refers to vertex 4, outside \[0, 4\)"),
    "unused.off": ("OFF\n5 4 0\n" + TETRA + "9 9 9\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n",
                   r"vertex 4 \(0-based, as in the file; line 7\) is not used by any face .*--drop-unreferenced"),
    "flip.off": ("OFF\n4 4 0\n" + TETRA + "3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 2 3\n",
                 r"face 3 \(0-based, as in the file; line 10\); the edge between vertices 0 and 2 \(0-based, as in the "
                 r"file\): inconsistent orientation"),
    "nul.off": ("OFF\n\x00", r"not a text OFF file"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_off_files(tmp_path, name):
    text, pattern = BAD[name]
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(MeshError, match=f"^{path}: {pattern}"):
        read_mesh(path)


def test_drop_unreferenced_renumbers_and_reports(tmp_path):
    path = tmp_path / "u.off"
    path.write_text("OFF\n6 4 0\n9 9 9\n" + TETRA + "8 8 8\n3 1 3 2\n3 1 2 4\n3 2 3 4\n3 1 4 3\n")
    m = read_mesh_file(path, drop_unreferenced=True)
    assert m.n_dropped == 2 and np.array_equal(m.kept, [1, 2, 3, 4])
    assert np.array_equal(m.F, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    # a fault after renumbering is still named in the file's numbers
    path.write_text("OFF\n6 4 0\n9 9 9\n" + TETRA + "8 8 8\n3 1 3 2\n3 1 2 4\n3 2 3 4\n3 1 3 4\n")
    with pytest.raises(MeshError) as info:
        read_mesh(path, drop_unreferenced=True)
    assert str(info.value).startswith(f"{path}: face 3 (0-based, as in the file; line 12); the edge between "
                                      f"vertices 1 and 3 (0-based, as in the file): inconsistent orientation")
    assert "after dropping unreferenced vertices" in str(info.value)
    assert info.value.face == 3 and info.value.edge == (1, 3)
