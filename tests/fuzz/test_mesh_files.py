"""Mesh files of every format: valid, truncated, garbage, empty, a directory, a FIFO.

``write_mesh`` then ``read_mesh`` must give the mesh back (STL: the same triangles, its
vertices merged and reordered), leave nothing but the file (created with the mode a
plain ``open`` would give it: 0o666 minus the umask), and never modify its inputs. A
broken file must give a MeshError naming the file (a path that exists is not "no such
file"), never a hang. A file holding an invalid mesh must name the culprit in the
file's own numbering: OBJ counts vertices from 1, PLY and OFF from 0. OBJ files may use
negative (relative) indices and ``v/vt/vn`` face corners.
"""

import os
import shutil
import signal
import tempfile
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bclss_runtime.mesh_io import read_mesh, write_mesh

from . import meshes as M
from .invariants import defect, expect_ok, expect_typed_error, names_culprit, record_correct
from .isolation import default_signals, run_isolated
from .strategies import FUZZ, budget, invalid_meshes, valid_meshes

pytestmark = pytest.mark.fuzz

FORMATS = ("obj", "off", "ply", "stl")


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _triangles(V, F):
    """Order-free form of a mesh: the sorted rows of each triangle's 9 corner coordinates,
    each triangle rotated to start at its smallest corner (orientation kept)."""
    rows = []
    for t in np.asarray(V)[np.asarray(F)]:
        k = min(range(3), key=lambda i: tuple(t[i]))
        rows.append(tuple(np.roll(t, -k, axis=0).ravel()))
    return np.array(sorted(rows))


@FUZZ
@given(case=valid_meshes(allow_degenerate=False), fmt=st.sampled_from(FORMATS))
def test_write_read_roundtrip(case, fmt):
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, f"mesh.{fmt}")
        where = f"write_mesh('mesh.{fmt}') / read_mesh on {case.name}"
        expect_ok(run_isolated(write_mesh, path, case.V, case.F), where, key="write-valid")
        left = sorted(os.listdir(folder))
        mode = os.stat(path).st_mode & 0o777 if os.path.exists(path) else None
        got = expect_ok(run_isolated(read_mesh, path), where, key="read-valid")
    finally:
        shutil.rmtree(folder)
    if left != [f"mesh.{fmt}"]:
        defect("write-leftovers", f"{where}: the folder holds {left}, wanted only mesh.{fmt}")
    if mode != 0o666 & ~_umask():
        defect("write-mode", f"{where}: the file has mode {oct(mode)}, wanted {oct(0o666 & ~_umask())} "
               "(0o666 minus the umask, as open() would create it)")
    V, F = got
    if fmt == "stl":  # binary STL holds float32: compare with the rounded corners
        V32 = np.asarray(case.V, dtype=np.float32).astype(np.float64)
        same = len(V) == len(np.unique(V32, axis=0)) and np.array_equal(_triangles(V, F), _triangles(V32, case.F))
    else:
        same = np.array_equal(V, case.V) and np.array_equal(F, case.F)
    if not same:
        defect("roundtrip", f"{where}: read back {len(V)} vertices / {len(F)} faces that differ from the "
               f"{len(case.V)} / {len(case.F)} written")
    record_correct()


def _broken(kind, fmt, folder, rng, cut):
    """Path of a broken file of one kind."""
    path = os.path.join(folder, f"broken.{fmt}")
    if kind in ("truncated", "garbage tail"):
        V, F = M.icosphere(1)
        good = os.path.join(folder, f"good.{fmt}")
        write_mesh(good, V, F)
        data = open(good, "rb").read()
        os.unlink(good)
        data = data[: int(cut * len(data))] if kind == "truncated" else data[: int(cut * len(data))] + rng.bytes(64)
        open(path, "wb").write(data)
    elif kind == "garbage":
        open(path, "wb").write(rng.bytes(int(rng.integers(1, 4000))))
    elif kind == "empty":
        open(path, "wb").close()
    elif kind == "directory":
        os.mkdir(path)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "text in binary header":
        open(path, "wb").write(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nend_header\n\x00\x01")
    elif kind == "unknown extension":
        path = os.path.join(folder, "broken.xyz")
        open(path, "w").write("v 0 0 0\n")
    elif kind == "quads":
        text = {"obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n",
                "off": "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"}.get(fmt)
        if text is None:
            return None
        open(path, "w").write(text)
    return path


BROKEN = ("truncated", "garbage tail", "garbage", "empty", "directory", "fifo", "text in binary header",
          "unknown extension", "quads")


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("kind", BROKEN)
@budget(1, 15)
@given(cut=st.floats(0.02, 0.98), seed=st.integers(0, 2**32 - 1))
def test_broken_file(kind, fmt, cut, seed):
    folder = tempfile.mkdtemp()
    try:
        path = _broken(kind, fmt, folder, np.random.default_rng(seed), cut)
        if path is None:
            return
        out = run_isolated(read_mesh, path, timeout=30)
    finally:
        shutil.rmtree(folder)
    where = f"read_mesh({kind} .{fmt} file{f', cut at {cut:.0%}' if 'trunc' in kind or 'tail' in kind else ''})"
    if out.kind == "ok" and kind in ("truncated", "garbage tail"):
        V0, F0 = M.icosphere(1)
        V, F = out.value
        prefix = (fmt != "stl" and np.array_equal(V, V0[: len(V)]) and np.array_equal(F, F0[: len(F)])) or (
            fmt == "stl" and set(map(tuple, _triangles(V, F))) <= set(map(tuple, _triangles(V0, F0))))
        if not prefix:
            defect("broken-file", f"{where}: read a mesh that is not part of the file's ({len(V)} vertices)")
        record_correct()
        return
    name = os.path.basename(path)
    exists = kind not in ("missing",)
    expect_typed_error(out, where, key=f"broken-file-{kind}", error_names=("MeshError",),
                       culprit=lambda m: name in m and not (exists and "no such file" in m.lower()),
                       culprit_text=f"the file {name}" + (" (it exists: not 'no such file')" if exists else ""))


def _obj_text(V, F, style, rng):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()]
    n = len(V)
    if style in ("textured", "normals", "uv"):
        lines += [f"vt {rng.random()!r} {rng.random()!r}" for _ in range(n)]
        lines += ["vn 0 0 1"]
    for f in F.tolist():
        if style == "negative":  # relative: -1 is the last vertex defined so far
            lines.append("f " + " ".join(str(i - n) for i in f))
        elif style == "textured":
            lines.append("f " + " ".join(f"{i + 1}/{i + 1}/1" for i in f))
        elif style == "normals":
            lines.append("f " + " ".join(f"{i + 1}//1" for i in f))
        elif style == "uv":
            lines.append("f " + " ".join(f"{i + 1}/{i + 1}" for i in f))
        else:
            lines.append("f " + " ".join(str(i + 1) for i in f))
    return "\n".join(["# fuzz", "o part", "g group", "s off"] + lines) + "\n"


@pytest.mark.parametrize("style", ("negative", "textured", "normals", "uv"))
@budget(2, 60)
@given(case=valid_meshes(allow_union=False), seed=st.integers(0, 2**32 - 1))
def test_obj_face_forms(style, case, seed):
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, "mesh.obj")
        open(path, "w").write(_obj_text(case.V, case.F, style, np.random.default_rng(seed)))
        out = run_isolated(read_mesh, path)
    finally:
        shutil.rmtree(folder)
    where = f"read_mesh(OBJ with {style} face indices) on {case.name}"
    V, F = expect_ok(out, where, key=f"obj-{style}")
    if not (np.array_equal(V, case.V) and np.array_equal(F, case.F)):
        defect(f"obj-{style}", f"{where}: read a different mesh ({len(V)} vertices, {len(F)} faces)")
    record_correct()


FILE_KINDS = ("unreferenced vertex", "bow-tie vertex", "flipped face", "non-manifold edge", "duplicate face",
              "index out of range")


def _write_raw(path, fmt, V, F):
    """Write a possibly invalid mesh without bclss (which would refuse it)."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    if fmt == "obj":
        text = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
        text += "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in F.tolist())
    elif fmt == "off":
        text = f"OFF\n{len(V)} {len(F)} 0\n" + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
        text += "".join("3 " + " ".join(map(str, f)) + "\n" for f in F.tolist())
    else:  # ascii ply
        text = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\nproperty double y\n"
                f"property double z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
        text += "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
        text += "".join("3 " + " ".join(map(str, f)) + "\n" for f in F.tolist())
    open(path, "w").write(text)
    return len(V)  # lines before the first face (OBJ)


@pytest.mark.parametrize("fmt", ("obj", "off", "ply"))
@pytest.mark.parametrize("kind", FILE_KINDS)
@budget(1, 25)
@given(data=st.data())
def test_invalid_mesh_file_numbering(kind, fmt, data):
    """The culprit in the file's numbering (OBJ: vertices from 1)."""
    case = data.draw(invalid_meshes(kinds=(kind,)), label="case")
    if fmt == "ply":  # a PLY file declares 32-bit indices: an index that does not fit is another error
        F = np.asarray(case.F)
        case.F = np.where(F >= 2**31 - 1, len(case.V) + F % 1000, F)
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, f"bad.{fmt}")
        face_line0 = _write_raw(path, fmt, case.V, case.F)
        out = run_isolated(read_mesh, path)
    finally:
        shutil.rmtree(folder)
    shift = 1 if fmt == "obj" else 0
    cul = case.culprits
    in_file = {"vertex": {v + shift for v in cul.get("vertex", ())},
               "edge": {(a + shift, b + shift) for a, b in cul.get("edge", ())}}
    if cul.get("face"):  # faces have no number in the file: their ordinal (0- or 1-based) or OBJ line
        in_file["face"] = {f + d for f in cul["face"] for d in (0, 1)} | (
            {f + face_line0 + 1 for f in cul["face"]} if fmt == "obj" else set())
    where = f"read_mesh(.{fmt} file with {case!r})"
    expect_typed_error(out, where, key=f"file-numbering-{fmt}", error_names=("MeshError",),
                       culprit=lambda m: f"bad.{fmt}" in m and names_culprit(m, in_file),
                       culprit_text=f"the file and {in_file} ({'1-based' if shift else '0-based'} as in the file)")


@pytest.mark.parametrize("fmt", FORMATS)
def test_interrupted_write_leaves_nothing(fmt):
    """Ctrl-C (SIGINT) while write_mesh writes: no temporary file stays behind."""
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.subdivision import subdivide

    V, F = subdivide(*bundled_mesh(), levels=3 if fmt != "stl" else 2)
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, f"big.{fmt}")
        pid = os.fork()
        if pid == 0:  # pragma: no cover - child
            try:
                default_signals()
                signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C: KeyboardInterrupt
                write_mesh(path, V, F)
            finally:
                os._exit(0)
        seen, deadline = [], time.monotonic() + 60
        while time.monotonic() < deadline:
            seen = [n for n in os.listdir(folder) if n != f"big.{fmt}"]
            if seen or os.path.exists(path):
                break
            time.sleep(0.002)
        os.kill(pid, signal.SIGINT)
        os.waitpid(pid, 0)
        left = sorted(os.listdir(folder))
        complete = left == [f"big.{fmt}"] and len(read_mesh(path)[1]) == len(F)
    finally:
        shutil.rmtree(folder)
    where = f"write_mesh(big.{fmt}, {len(F)} faces) interrupted by SIGINT while {seen or 'writing'} existed"
    if not seen:
        pytest.skip("the write finished before it could be interrupted")
    if left and not complete:
        defect("interrupted-write", f"{where}: left {left} in the folder; wanted nothing (or the complete file)")
    record_correct()


@pytest.mark.parametrize("fmt", ("obj", "ply"))
def test_concurrent_writes(fmt):
    """Two processes writing the same file: one complete file, no temporary left."""
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.subdivision import subdivide

    V1, F1 = bundled_mesh()
    V2, F2 = subdivide(V1, F1, levels=1)
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, f"same.{fmt}")
        pids = []
        for V, F in ((V1, F1), (V2, F2), (V1, F1), (V2, F2)):
            pid = os.fork()
            if pid == 0:  # pragma: no cover - child
                try:
                    write_mesh(path, V, F)
                finally:
                    os._exit(0)
            pids.append(pid)
        for pid in pids:
            os.waitpid(pid, 0)
        left = sorted(os.listdir(folder))
        got = read_mesh(path) if left == [f"same.{fmt}"] else None
    finally:
        shutil.rmtree(folder)
    if got is None or len(got[1]) not in (len(F1), len(F2)):
        defect("concurrent-write", f"4 concurrent write_mesh(same.{fmt}): folder holds {left}")
    record_correct()
