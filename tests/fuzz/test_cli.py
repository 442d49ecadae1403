"""The ``bclss`` and ``bclss-tables`` commands on valid and broken files, bad outputs,
refinements too large to make, interruptions, and random command lines.

Every command runs as its own process with an address-space cap and a timeout
(``isolation.run_cli``). Invariants: exit status 0 with a correct output, or status 2
with ``bclss: error:`` naming the file / parameter at fault and no traceback (argparse
usage errors are status 2 too); the input file is unchanged; the output folder holds
nothing but the outputs (no temporary files, also after Ctrl-C or SIGTERM).
"""

import hashlib
import json
import os
import shutil
import signal
import tempfile
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bclss_runtime.bundled import data_path
from bclss_runtime.classification import classify
from bclss_runtime.mesh_io import read_mesh, write_mesh

from . import meshes as M
from .invariants import defect, record_correct, record_typed
from .isolation import run_cli, shipped_tables, start_cli
from .strategies import FULL, budget

pytestmark = pytest.mark.fuzz


@pytest.fixture
def folder():
    d = tempfile.mkdtemp()
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def _mesh_file(folder, fmt, name="in"):
    V, F = M.icosphere(1)
    V = V * (1 + 0.2 * np.sin(3 * V[:, :1]))  # not a sphere: some vertices become hybrid or hyperbolic
    path = os.path.join(folder, f"{name}.{fmt}")
    write_mesh(path, V, F)
    return path, V, F


def _typed_failure(res, where, key, names=()):
    """Status 2, ``bclss: error:`` / argparse usage naming one of ``names``, no traceback."""
    err = res.stderr
    if res.timed_out or res.returncode != 2 or "Traceback" in err:
        defect(key, f"{where}: {res.describe()}; wanted status 2 and a one-line error"
               + (f" naming {' or '.join(map(str, names))}" if names else "")
               + (f"\n{err[-1200:]}" if "Traceback" in err else ""))
    if names and not any(str(n) in err for n in names):
        defect(f"{key}:culprit", f"{where}: the error {err.strip()[-300:]!r} does not name {' or '.join(map(str, names))}")
    record_typed()


def _only(folder, expected, where, key):
    left = sorted(set(os.listdir(folder)) - set(expected))
    if left:
        defect(key, f"{where}: left {left} in the output folder")


VALID = [("info", "obj"), ("subdivide", "ply"), ("classify", "off"), ("correct", "stl"), ("correct-optimize", "obj")]
if FULL:
    VALID = [(c, f) for c in ("info", "subdivide", "classify", "correct", "correct-optimize")
             for f in ("obj", "off", "ply", "stl")]


@pytest.mark.parametrize("command,fmt", VALID)
def test_valid_file(command, fmt, folder):
    src, V, F = _mesh_file(folder, fmt)
    before = _digest(src)
    out = os.path.join(folder, "out.obj")
    argv = {"info": ["info", src], "subdivide": ["subdivide", src, "-o", out, "--levels", "2"],
            "classify": ["classify", src, "--json"],
            "correct": ["correct", src, "-o", out, "--method", "symmetric"],
            "correct-optimize": ["correct", src, "-o", out, "--method", "optimize"]}[command]
    res = run_cli("bclss", *argv)
    where = f"bclss {' '.join(argv[:1])} on a .{fmt} file"
    if res.returncode != 0:
        defect(f"cli-{command}", f"{where}: {res.describe()}")
    if _digest(src) != before:
        defect("cli-input-modified", f"{where}: the input file changed")
    Vr, Fr = read_mesh(src)
    if command == "subdivide" and len(read_mesh(out)[1]) != 16 * len(Fr):
        defect("cli-subdivide", f"{where}: output has {len(read_mesh(out)[1])} faces, wanted {16 * len(Fr)}")
    if command == "classify":
        counts = json.loads(res.stdout)["counts"]
        if counts != classify(Vr, Fr, tables=shipped_tables()).counts():
            defect("cli-classify", f"{where}: --json counts {counts} differ from classify()")
    if command.startswith("correct") and len(read_mesh(out)[1]) % len(Fr):
        defect("cli-correct", f"{where}: output faces not a multiple of the input's")
    _only(folder, {os.path.basename(src), "out.obj"}, where, "cli-leftovers")
    record_correct()


BROKEN = [("info", "directory", "obj"), ("classify", "fifo", "ply"), ("subdivide", "truncated", "off"),
          ("info", "garbage", "stl"), ("correct", "empty", "obj"), ("info", "missing", "obj")]
if FULL:
    BROKEN = [(c, k, f) for c in ("info", "subdivide", "classify", "correct", "figure")
              for k in ("directory", "fifo", "truncated", "garbage", "empty", "missing")
              for f in ("obj", "off", "ply", "stl")]


def _broken_file(folder, kind, fmt):
    path = os.path.join(folder, f"bad.{fmt}")
    if kind == "directory":
        os.mkdir(path)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "truncated":
        good, _, _ = _mesh_file(folder, fmt, "good")
        data = open(good, "rb").read()
        os.unlink(good)
        open(path, "wb").write(data[: len(data) // 3])
    elif kind == "garbage":
        open(path, "wb").write(np.random.default_rng(1).bytes(3000))
    elif kind == "empty":
        open(path, "wb").close()
    return path


@pytest.mark.parametrize("command,kind,fmt", BROKEN)
def test_broken_file(command, kind, fmt, folder):
    path = _broken_file(folder, kind, fmt)
    out = os.path.join(folder, "out.obj")
    argv = {"info": ["info", path], "classify": ["classify", path], "subdivide": ["subdivide", path, "-o", out],
            "correct": ["correct", path, "-o", out],
            "figure": ["figure", path, "-o", os.path.join(folder, "f.png")]}[command]
    res = run_cli("bclss", *argv, timeout=60)
    where = f"bclss {command} on a {kind} .{fmt} file"
    _typed_failure(res, where, "cli-broken-file", names=("bad." + fmt,))
    if kind != "missing" and "no such file" in res.stderr.lower():
        defect("cli-nonregular-input", f"{where}: reported {res.stderr.strip()!r} for a path that exists; wanted "
               f"'is a directory' / 'not a regular file' / what is wrong with it")
    _only(folder, {os.path.basename(path)}, where, "cli-leftovers")


def _bad_outputs(folder):
    d = os.path.join(folder, "adir")
    os.mkdir(d)
    f = os.path.join(folder, "afile")
    open(f, "w").close()
    missing = os.path.join(folder, "no", "such", "dir")
    return {"figure-missing-dir": ("figure", os.path.join(missing, "x.png")), "figure-directory": ("figure", d),
            "figure-bad-suffix": ("figure", os.path.join(folder, "x.xyz")),
            "figure-under-a-file": ("figure", os.path.join(f, "x.png")),
            "demo-existing-file": ("demo", f), "demo-under-a-file": ("demo", os.path.join(f, "sub")),
            "subdivide-directory": ("subdivide", d), "correct-missing-dir": ("correct", os.path.join(missing, "x.obj"))}


BAD_OUTPUTS = ["figure-missing-dir", "figure-directory", "demo-existing-file", "subdivide-directory"]
if FULL:
    BAD_OUTPUTS += ["figure-bad-suffix", "figure-under-a-file", "demo-under-a-file", "correct-missing-dir"]


@pytest.mark.parametrize("case", BAD_OUTPUTS)
def test_bad_output_path(case, folder):
    src, _, _ = _mesh_file(folder, "obj")
    command, target = _bad_outputs(folder)[case]
    argv = [command] + ([] if command == "demo" else [src]) + ["-o", target] + (
        ["--levels", "1"] if command in ("figure", "demo") else [])
    res = run_cli("bclss", *argv, timeout=180)
    where = f"bclss {' '.join(argv).replace(folder, '<tmp>')}"
    _typed_failure(res, where, "cli-output-path", names=(target, os.path.basename(target)))
    if command in ("figure", "demo") and res.stdout.strip():
        defect("cli-output-path-late", f"{where}: the output path was refused only after the work "
               f"(printed {res.stdout.strip().splitlines()[0]!r}); wanted it checked first")


def test_subdivide_size_guard(folder):
    src = str(data_path("bunny.obj"))
    out = os.path.join(folder, "x.obj")
    res = run_cli("bclss", "subdivide", src, "-o", out, "--levels", "10", timeout=120)
    where = "bclss subdivide bunny.obj -o x.obj --levels 10 (945 M faces)"
    if "MemoryError" in res.stderr:
        defect("size-guard", f"{where}: allocated until MemoryError; wanted status 2 naming the estimate and the limit")
    _typed_failure(res, where, "size-guard", names=("levels",))
    _only(folder, set(), where, "cli-leftovers")


TABLE_CASES = [("bclss", ["classify", "MESH", "--tables", "T"]), ("bclss", ["info", "--tables", "T"]),
               ("bclss-tables", ["table1", "--from-tables", "--tables", "T"]),
               ("bclss-tables", ["chart", "--valence", "7", "-o", "OUT", "--tables", "T"])]


TABLE_KINDS = ("garbage", "directory", "fifo", "empty", "missing")
TABLE_RUNS = [(p, a, k) for (p, a) in TABLE_CASES for k in TABLE_KINDS] if FULL else [
    TABLE_CASES[0] + ("garbage",), TABLE_CASES[1] + ("directory",), TABLE_CASES[2] + ("fifo",),
    TABLE_CASES[3] + ("empty",)]


@pytest.mark.parametrize("program,argv,kind", TABLE_RUNS, ids=[f"{a[0]}-{k}" for _, a, k in TABLE_RUNS])
def test_bad_tables_option(program, argv, kind, folder):
    src, _, _ = _mesh_file(folder, "obj")
    t = os.path.join(folder, "t.h5")
    if kind == "garbage":
        open(t, "wb").write(b"\x89HDF\r\n\x1a\n" + bytes(500))
    elif kind == "directory":
        os.mkdir(t)
    elif kind == "fifo":
        os.mkfifo(t)
    elif kind == "empty":
        open(t, "wb").close()
    args = [src if a == "MESH" else t if a == "T" else os.path.join(folder, "c.png") if a == "OUT" else a for a in argv]
    res = run_cli(program, *args, timeout=60)
    where = f"{program} {argv[0]} --tables <{kind}>"
    _typed_failure(res, where, "cli-bad-tables", names=("t.h5",))
    if kind not in ("missing",) and ("does not exist" in res.stderr or "no such file" in res.stderr.lower()):
        defect("cli-nonregular-tables", f"{where}: {res.stderr.strip()!r} for a path that exists")


def _interrupt_when(proc, folder, ready, timeout=90):
    """Wait until ``ready(names)`` holds for the folder's contents, then return them."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        names = os.listdir(folder)
        if ready(names):
            return names
        time.sleep(0.002)
    return None


INTERRUPTS = [("subdivide", signal.SIGINT), ("figure", signal.SIGINT), ("generate", signal.SIGTERM)]
if FULL:
    INTERRUPTS += [("subdivide", signal.SIGTERM), ("correct", signal.SIGINT), ("figure", signal.SIGTERM),
                   ("generate", signal.SIGINT), ("demo", signal.SIGINT), ("demo", signal.SIGTERM)]


# The children get default SIGINT / SIGTERM (a background session would have them ignored
# and this test would interrupt nothing). An interrupt that landed in contextlib's __exit__
# of atomic_output, before its generator resumed, used to leave the temporary file (about
# 1 run in 3 here); the signal handlers now remove the live temporary files themselves.
@pytest.mark.parametrize("command,sig", INTERRUPTS,
                         ids=[f"{c}-{s.name}" for c, s in INTERRUPTS])
def test_interrupted_write(command, sig, folder):
    """Interrupt while the output is being written: nothing but complete outputs remains."""
    out_dir = os.path.join(folder, "out")
    os.mkdir(out_dir)
    bunny = str(data_path("bunny.obj"))
    target = {"subdivide": "x.obj", "correct": "x.obj", "figure": "x.png", "generate": "t.h5", "demo": None}[command]
    argv = {"subdivide": ("bclss", "subdivide", bunny, "-o", os.path.join(out_dir, "x.obj"), "--levels", "3"),
            "correct": ("bclss", "correct", bunny, "-o", os.path.join(out_dir, "x.obj"), "--method", "optimize"),
            "figure": ("bclss", "figure", bunny, "-o", os.path.join(out_dir, "x.png"), "--levels", "1"),
            "generate": ("bclss-tables", "generate", "--valence", "5", "--no-charts", "--quiet",
                         "-o", os.path.join(out_dir, "t.h5")),
            "demo": ("bclss", "demo", "-o", out_dir, "--levels", "1")}[command]
    proc = start_cli(argv[0], *argv[1:])
    try:
        seen = _interrupt_when(proc, out_dir, lambda names: bool(names))
        if seen is not None:
            proc.send_signal(sig)
        proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    where = f"{' '.join(argv[:2])} interrupted by {sig.name} while {seen} existed"
    if seen is None:
        pytest.skip(f"{' '.join(argv[:2])} finished before anything was written")
    left = sorted(os.listdir(out_dir))
    complete = {"bunny_symmetric.obj", "bunny_optimize.obj", "bunny_curvature.png"} if command == "demo" else {target}
    partial = [n for n in left if n not in complete]
    for name in set(left) & complete:
        p = os.path.join(out_dir, name)
        if name.endswith(".png") and not open(p, "rb").read()[-12:].endswith(b"IEND\xaeB`\x82"):
            partial.append(f"{name} (truncated PNG)")
        if name.endswith(".obj"):
            try:
                read_mesh(p)
            except Exception:
                partial.append(f"{name} (unreadable)")
    if any("truncated" in p or "unreadable" in p for p in partial):
        defect("interrupted-write-partial", f"{where}: left {partial} in the output folder: the output is "
               "written in place, not under a temporary name and renamed")
    if partial:
        defect("interrupted-write", f"{where}: left {partial} in the output folder; wanted no temporary or "
               "partial files")
    record_correct()


OPTIONS = st.lists(st.sampled_from([
    ["--levels", "0"], ["--levels", "2"], ["--levels", "-1"], ["--levels", "x"], ["--scheme", "loop"],
    ["--scheme", "Loop"], ["--json"], ["--method", "symmetric"], ["--method", "optimize"], ["--method", "nope"],
    ["--eps", "1e-3"], ["--eps", "0"], ["--eps", "nan"], ["--eps", "1e-300"], ["--tables", "MISSING"],
    ["--tables", "DIR"], ["-o", "OUT"], ["-o", "DIR"], ["-o", "OUTPNG"], ["--valence", "7"], ["--valence", "6"],
    ["--valence", "2-1"], ["--from-tables"], ["--no-charts"], ["--bogus"], ["MESH"], ["BROKEN"]]), max_size=5)


@budget(3, 60)
@given(program=st.sampled_from(["bclss", "bclss", "bclss-tables"]), data=st.data())
def test_random_command_line(program, data):
    """Random (mostly wrong) command lines: status 0 or 2, never a traceback."""
    commands = {"bclss": ["info", "subdivide", "classify", "correct", "figure", "frobnicate"],
                "bclss-tables": ["table1", "chart", "generate"]}[program]
    command = data.draw(st.sampled_from(commands), label="command")
    opts = data.draw(OPTIONS, label="options")
    with tempfile.TemporaryDirectory() as folder:
        src, _, _ = _mesh_file(folder, "obj")
        os.mkdir(os.path.join(folder, "dir"))
        open(os.path.join(folder, "broken.ply"), "wb").write(b"ply\nformat ascii 1.0\nelement vertex 9\nend_header\n1 2\n")
        subst = {"MESH": src, "BROKEN": os.path.join(folder, "broken.ply"), "MISSING": os.path.join(folder, "none.h5"),
                 "DIR": os.path.join(folder, "dir"), "OUT": os.path.join(folder, "o.obj"),
                 "OUTPNG": os.path.join(folder, "o.png")}
        argv = [command] + [subst.get(a, a) for o in opts for a in o]
        if program == "bclss-tables" and command == "generate" and "-o" not in argv:
            argv += ["-o", os.path.join(folder, "g.h5")]  # never the repository's tables
        if program == "bclss-tables" and command == "generate" and "--no-charts" not in argv:
            argv += ["--no-charts", "--valence", "5"]
        res = run_cli(program, *argv, timeout=300)
    where = f"{program} {' '.join(argv)}".replace(folder, "<tmp>")
    if res.timed_out or res.returncode not in (0, 2) or "Traceback" in res.stderr:
        defect("cli-random", f"{where}: {res.describe()}" + (f"\n{res.stderr[-1200:]}" if "Traceback" in res.stderr else ""))
    if res.returncode == 2:
        record_typed()
    else:
        record_correct()
