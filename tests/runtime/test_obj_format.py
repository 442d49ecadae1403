"""OBJ reading (bclss_runtime.obj_format through mesh_io) on real and hand-made files.

Truth: counts of the files' own lines, a plain-Python line-by-line reading
(``mesh_file_reference``), hand-written expected arrays, and trimesh where installed.
"""

import glob
import os
from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.mesh_io import read_mesh, read_mesh_file

from .mesh_file_reference import boundary_loop_count, fan, fault_is_real, reference_obj

DATA = Path(__file__).resolve().parents[1] / "data"
PYB = DATA / "pybullet"


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


# ---- real files (committed copies from the pybullet wheel) ----------------------------

# name: (v lines, f lines, triangles after fanning, polygons, boundary loops); counted with
# grep/awk on the files (v = `grep -c '^v '`, f = `grep -c '^f '`, triangles = sum(k - 2))
# and the loops by trimesh (process=False, maintain_order=True): all these models are closed
REAL = {
    "duck.obj": (2108, 4212, 4212, 0, 0),  # textured: 2277 vt, position topology closed
    "cube.obj": (8, 12, 12, 0, 0),  # textured cube, 24 vt
    "soccerball.obj": (4526, 5481, 9048, 3567, 0),  # quads and pentagons
    "sphere_smooth.obj": (898, 928, 1792, 864, 0),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_files_load_with_position_topology(name):
    nv, nf, nt, npoly, loops = REAL[name]
    path = PYB / name
    m = read_mesh_file(path, triangulate=True)
    assert m.V.shape == (nv, 3) and m.F.shape == (nt, 3)
    assert m.n_triangulated == npoly and m.n_dropped == 0 and m.format == "obj"
    assert np.array_equal(m.kept, np.arange(nv))
    V, faces, _, _ = reference_obj(path)
    tris, _ = fan(faces)
    assert np.array_equal(m.V, V) and np.array_equal(m.F, tris)
    assert boundary_loop_count(m.F) == loops


def test_textured_closed_duck_stays_closed():
    text = (PYB / "duck.obj").read_text()
    assert text.count("\nvt ") == 2277 and "/" in text  # UV seams: 2277 texture vertices
    V, F = read_mesh(PYB / "duck.obj")
    assert V.shape == (2108, 3)  # never split at seams
    assert boundary_loop_count(F) == 0
    # closed orientable surface: V - E + F = 2 (genus 0)
    edges = {tuple(sorted(e)) for f in F.tolist() for e in zip(f, f[1:] + f[:1])}
    assert V.shape[0] - len(edges) + F.shape[0] == 2


def test_trimesh_agrees_on_triangle_files():
    trimesh = pytest.importorskip("trimesh")
    for name in ("duck.obj", "cube.obj", "teddy2_VHACD_CHs.obj"):
        t = trimesh.load(PYB / name, process=False, force="mesh", maintain_order=True)
        m = read_mesh_file(PYB / name, drop_unreferenced=True)
        assert np.array_equal(np.asarray(t.faces), m.kept[m.F]), name
        assert np.array_equal(np.asarray(t.vertices)[m.kept], m.V), name


def test_polygons_need_triangulate():
    path = PYB / "soccerball.obj"
    _, faces, face_lines, _ = reference_obj(path)
    j = next(i for i, f in enumerate(faces) if len(f) > 3)
    with pytest.raises(MeshError) as info:
        read_mesh(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: face {j + 1} (1-based, as in the file; line {face_lines[j]}) has "
                          f"{len(faces[j])} vertices")
    assert "triangulate=True" in msg and "--triangulate" in msg and "3567 polygons" in msg
    assert info.value.face == j


def test_unreferenced_vertices(tmp_path):
    path = PYB / "teddy2_VHACD_CHs.obj"
    V, faces, _, vertex_lines = reference_obj(path)
    unused = sorted(set(range(len(V))) - {i for f in faces for i in f})
    assert len(unused) == 15
    with pytest.raises(MeshError) as info:
        read_mesh(path)
    msg = str(info.value)
    v = unused[0]
    assert f"vertex {v + 1} (1-based, as in the file; line {vertex_lines[v]}) is not used by any face" in msg
    assert "drop_unreferenced=True" in msg and "--drop-unreferenced" in msg and "15 in all" in msg
    m = read_mesh_file(path, drop_unreferenced=True)
    assert m.n_dropped == 15 and m.V.shape == (len(V) - 15, 3)
    assert np.array_equal(m.kept, [i for i in range(len(V)) if i not in set(unused)])
    assert np.array_equal(m.V, V[m.kept])
    assert np.array_equal(m.kept[m.F], np.array(faces))


def test_bow_tie_named_in_file_numbering():
    path = PYB / "franka_panda_collision_link6.obj"
    V, faces, _, vertex_lines = reference_obj(path)
    tris, src = fan(faces)
    with pytest.raises(MeshError, match="drop_unreferenced"):  # 24 unused vertices too
        read_mesh(path)
    with pytest.raises(MeshError) as info:
        read_mesh(path, drop_unreferenced=True)
    exc = info.value  # exc.vertex: the file's vertex, whatever the renumbering after the drop
    assert "bow-tie" in str(exc) and fault_is_real(exc, V, faces, tris, src)
    assert "after dropping unreferenced vertices" in str(exc)
    assert str(exc).startswith(f"{path}: vertex {exc.vertex + 1} (1-based, as in the file; "
                               f"line {vertex_lines[exc.vertex]}): ")


def test_nan_coordinates_named_with_line():
    path = PYB / "random_urdfs_168.obj"
    with pytest.raises(MeshError) as info:
        read_mesh(path, triangulate=True)
    assert str(info.value).startswith(f"{path}: vertex 1 (1-based, as in the file; line 5): ")
    assert "NaN or infinite" in str(info.value)


@pytest.mark.slow  # 1117 files, each also read line by line in Python: 15-25 s on the loaded 2-core machine
def test_every_pybullet_obj_loads_or_names_its_real_fault():
    pybullet_data = pytest.importorskip("pybullet_data")
    files = sorted(glob.glob(os.path.join(pybullet_data.getDataPath(), "**", "*.obj"), recursive=True))
    assert len(files) > 1000
    loaded = 0
    for path in files:
        V, faces, face_lines, _ = reference_obj(path)
        tris, src = fan(faces)
        try:
            m = read_mesh_file(path, triangulate=True, drop_unreferenced=True)
        except MeshError as exc:
            assert str(exc).startswith(f"{path}: "), str(exc)
            assert fault_is_real(exc, V, faces, tris, src), str(exc)
            continue
        loaded += 1
        assert np.array_equal(m.V, V[m.kept]), path
        assert np.array_equal(m.kept[m.F], tris), path
        assert m.n_dropped == len(V) - len(np.unique(tris)), path
        assert m.n_triangulated == sum(len(f) > 3 for f in faces), path
        # without triangulate: the same mesh, or the first polygon is named
        if m.n_triangulated:
            j = next(i for i, f in enumerate(faces) if len(f) > 3)
            with pytest.raises(MeshError, match=f"face {j + 1} \\(1-based, as in the file; line {face_lines[j]}\\)"):
                read_mesh(path, drop_unreferenced=True)
    assert loaded > 1000  # 1085 of 1117 files in pybullet 3.2.7


# ---- hand-made files --------------------------------------------------------------------

TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
TETRA_F = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]


def test_entry_forms_comments_and_ignored_statements(tmp_path):
    text = ("# comment\r\nmtllib m.mtl\r\no thing\r\ng group\r\ns 1\r\nusemtl m\r\n"
            "v 0 0 0 1.0\r\nv 1 0 0 0.5 0.5 0.5\r\nvt 0 0\r\nvn 0 0 1\r\nvp 0.1\r\n"
            "   v 0 1 0   # indented, trailing comment\r\nv 0 0 \\\r\n 1\r\n"
            "f 1/1/1 3/2/1 2/3/1\r\nf 1//1 2//1 4//1\r\nf 2/1 3/2 4/3\r\n"
            "l 1 2\r\np 3\r\nf 1 4 3 # done\r\n")
    m = read_mesh_file(write(tmp_path, "t.obj", text))
    assert np.array_equal(m.V, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert np.array_equal(m.F, TETRA_F)


def test_cr_only_line_ends_and_bom(tmp_path):
    text = "\ufeff" + (TETRA + "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n").replace("\n", "\r")
    V, F = read_mesh(write(tmp_path, "t.obj", text.encode("utf-8")))
    assert np.array_equal(F, TETRA_F) and V.shape == (4, 3)


def test_negative_indices_are_relative_to_vertices_so_far(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -1 -2\n"  # vertices 1, 3, 2
            "v 0 0 1\nf -4 -3 -1\nf 2 3 -1\nf -4 -1 3\n")  # 1 2 4 / 2 3 4 / 1 4 3
    V, F = read_mesh(write(tmp_path, "neg.obj", text))
    assert np.array_equal(F, TETRA_F)


def test_polygon_without_and_with_triangulate(tmp_path):
    # a square pyramid: the base is one quad (face 5, line 7)
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\n"
            "f 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n# the base\nf 1 4 3 2\n")
    path = write(tmp_path, "pyr.obj", text)
    with pytest.raises(MeshError, match=r"pyr\.obj: face 5 \(1-based, as in the file; line 11\) has 4 "
                                        r"vertices: only triangular faces"):
        read_mesh(path)
    m = read_mesh_file(path, triangulate=True)
    assert m.n_triangulated == 1
    assert np.array_equal(m.F, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 3, 2], [0, 2, 1]])


def test_error_in_a_fan_triangle_names_face_and_triangle(tmp_path):
    # the pentagon's fan has a degenerate second triangle (vertex 3 repeated)
    text = TETRA + "v 1 1 1\nf 1 2 3 3 5\n"
    with pytest.raises(MeshError) as info:
        read_mesh(write(tmp_path, "fan.obj", text), triangulate=True, drop_unreferenced=True)
    msg = str(info.value)
    assert msg.startswith(f"{tmp_path / 'fan.obj'}: face 1 (1-based, as in the file; line 6), "
                          f"triangle 2 of the 3 of its fan: ") and "degenerate" in msg
    assert "after dropping unreferenced vertices, after triangulation" in msg and info.value.face == 0


def test_bow_tie_message_is_one_based(tmp_path):
    # two tetrahedra sharing only vertex 4 (line 6, after two comment lines)
    text = ("# two tetrahedra\n# sharing a vertex\n" + "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
            "v 1 1 2\nv 0 1 2\nv 0 0 2\n"
            "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"
            "f 4 6 5\nf 4 5 7\nf 5 6 7\nf 4 7 6\n")
    with pytest.raises(MeshError) as info:
        read_mesh(write(tmp_path, "bow.obj", text))
    assert str(info.value).startswith(f"{tmp_path / 'bow.obj'}: vertex 4 (1-based, as in the file; line 6): ")
    assert "bow-tie" in str(info.value) and info.value.vertex == 3


BAD = {
    "zero.obj": (TETRA + "f 0 1 2\n", r"face 1 \(1-based, as in the file; line 5\): vertex index 0 is invalid"),
    "over.obj": (TETRA + "f 1 2 3\nf 1 2 9\n", r"face 2 \(1-based, as in the file; line 6\) refers to vertex 9 "
                 r"\(1-based, as in the file\), but the file has only 4 vertices"),
    "back.obj": ("v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n", r"face 1 .*line 3\): relative vertex index '-3' "
                 r"reaches before the first vertex \(only 2 vertices precede the line\)"),
    "float.obj": (TETRA + "f 1 2 3.5\n", r"line 5: cannot read '3\.5' as a vertex index"),
    "slash.obj": (TETRA + "f 1 2 /3\n", r"line 5: cannot read '/3' as a vertex index"),
    "coord.obj": ("v 0 0 0\nv 1 x 0\nf 1 2 1\n", r"line 2: cannot read 'x' as a vertex coordinate"),
    "short.obj": ("v 0 0 0\nv 1 0\nf 1 2 1\n", r"line 2: vertex 2 has 2 coordinates, needs 3"),
    "two.obj": (TETRA + "f 1 2\n", r"face 1 \(1-based, as in the file; line 5\) has only 2 vertices"),
    "nofaces.obj": (TETRA + "l 1 2\n", r"no faces \(no 'f' statements; 4 vertices\)"),
    "empty.obj": ("", r"empty file \(0 bytes\)"),
    "comments.obj": ("# nothing\n\n", r"no vertices"),
    "garbage.obj": (b"\x89\xfe\xff garbage \x00", r"not a text OBJ file \(it contains NUL bytes"),
    "nan.obj": ("v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n",
                r"vertex 2 \(1-based, as in the file; line 2\): .*NaN or infinite"),
    "degenerate.obj": (TETRA + "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 4\n",
                       r"face 4 \(1-based, as in the file; line 8\): .*degenerate"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_obj_files(tmp_path, name):
    text, pattern = BAD[name]
    path = write(tmp_path, name, text)
    with pytest.raises(MeshError, match=f"^{str(path)}: {pattern}"):
        read_mesh(path)


def test_assimp_files():
    # number_formats.obj writes '3.1+e2' (not a number) on line 11; Python's float agrees
    with pytest.raises(ValueError):
        float("3.1+e2")
    with pytest.raises(MeshError, match=r"number_formats\.obj: line 11: cannot read '3\.1\+e2' as a vertex coordinate"):
        read_mesh(DATA / "assimp" / "number_formats.obj")
    with pytest.raises(MeshError, match=r"box_UTF16BE\.obj: not a text OBJ file .*UTF-16"):
        read_mesh(DATA / "assimp" / "box_UTF16BE.obj")


def test_one_pass_blocks_and_the_general_path_read_the_same(tmp_path):
    """A plain file takes the one-pass block parse; a trailing comment sends it the general way."""
    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh()
    V = V * np.exp2(np.arange(V.shape[0]) % 40 - 20)[:, None]  # all kinds of magnitudes
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    plain = write(tmp_path, "plain.obj", "\n".join(lines) + "\n")
    lines[3] += "  # a comment"
    lines[-2] += "  # another"
    general = write(tmp_path, "general.obj", "\n".join(lines) + "\n")
    for p in (plain, general):
        V1, F1 = read_mesh(p)
        assert np.array_equal(V1.view(np.int64), V.view(np.int64))  # bit for bit
        np.testing.assert_array_equal(F1, F)


_PLAIN_BASE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
_VARIANTS = {  # name -> (text, plain layout?)
    "plain": (_PLAIN_BASE, True),
    "crlf": (_PLAIN_BASE.replace("\n", "\r\n"), True),
    "no final newline": (_PLAIN_BASE[:-1], True),
    "spaces": (_PLAIN_BASE.replace(" ", "   ").replace("\n", "  \n"), True),
    "comments and other statements outside the runs": (
        "# made by hand\nmtllib x.mtl\no thing\n" + _PLAIN_BASE.replace("f 1 3", "vt 0 0\nvn 0 0 1\nusemtl a\nf 1 3")
        + "# end\n", True),
    "exponents and signs": (_PLAIN_BASE.replace("v 1 0 0", "v 1e0 -0.0 +.5E-3"), True),
    "a quad": ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 4 3 2\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n", True),
    "a face of two": (_PLAIN_BASE.replace("f 2 3 4", "f 2 3"), True),
    "an empty face": (_PLAIN_BASE.replace("f 2 3 4", "f "), True),
    "out of range": (_PLAIN_BASE.replace("f 2 3 4", "f 2 3 9"), False),
    "index 0": (_PLAIN_BASE.replace("f 2 3 4", "f 2 3 0"), False),
    "relative indices": (_PLAIN_BASE.replace("f 2 3 4", "f -3 -2 -1"), False),
    "four coordinates": (_PLAIN_BASE.replace("v 1 0 0", "v 1 0 0 1"), False),
    "two coordinates": (_PLAIN_BASE.replace("v 1 0 0", "v 1 0"), False),
    "four and two": (_PLAIN_BASE.replace("v 1 0 0\nv 0 1 0", "v 1 0\nv 0 0 1 0"), False),
    "a tab after the keyword": (_PLAIN_BASE.replace("v 1 0 0", "v\t1 0 0"), False),
    "indented": (_PLAIN_BASE.replace("v 1 0 0", "  v 1 0 0"), False),
    "comment in a run": (_PLAIN_BASE.replace("v 1 0 0", "v 1 0 0 # x"), False),
    "comment line in a run": (_PLAIN_BASE.replace("f 1 2 4", "# x\nf 1 2 4"), False),
    "nan": (_PLAIN_BASE.replace("v 1 0 0", "v nan 0 0"), False),
    "slashes": (_PLAIN_BASE.replace("f 1 3 2", "f 1/1 3/2 2/3"), False),
    "continuation": (_PLAIN_BASE.replace("f 1 3 2", "f 1 3 \\\n2"), False),
    "runs split": (_PLAIN_BASE.replace("f 1 4 3", "s 1\nf 1 4 3"), False),
}


@pytest.mark.parametrize("triangulate", [False, True])
@pytest.mark.parametrize("name", list(_VARIANTS))
def test_plain_layout_reads_as_the_general_path(name, triangulate, monkeypatch):
    """The line-by-line reading of plain files gives what the tokenising reader gives, errors too."""
    from bclss_runtime import obj_format

    text, plain = _VARIANTS[name]
    data = text.encode()

    def outcome():
        try:
            return obj_format.read_obj("x.obj", data, triangulate=triangulate)
        except MeshError as exc:
            return exc

    taken = []
    real = obj_format._read_plain
    monkeypatch.setattr(obj_format, "_read_plain", lambda *a: taken.append(real(*a) is not None) or real(*a))
    got = outcome()
    assert taken == [plain] or (isinstance(got, MeshError) and plain)
    monkeypatch.setattr(obj_format, "_read_plain", lambda *a: None)
    ref = outcome()
    if isinstance(ref, MeshError):
        assert isinstance(got, MeshError) and str(got) == str(ref) and got.face == ref.face
        return
    assert not isinstance(got, MeshError), got
    assert np.array_equal(got.V.view(np.int64), ref.V.view(np.int64))
    assert got.F.dtype == ref.F.dtype and np.array_equal(got.F, ref.F)
    assert (got.tri_face is None) == (ref.tri_face is None) and got.n_triangulated == ref.n_triangulated
    if got.tri_face is not None:
        assert np.array_equal(got.tri_face, ref.tri_face)
    assert np.asarray(got.numbering.vertex_lines).tolist() == np.asarray(ref.numbering.vertex_lines).tolist()
    assert np.asarray(got.numbering.face_lines).tolist() == np.asarray(ref.numbering.face_lines).tolist()
