"""bclss batch: inputs, records against direct library calls, faults, resume, clusters.

The reference for every batch run is the library called directly on the same file
(:func:`correct_mesh` / :func:`classify` / :func:`report`); the cluster runs (a local
Dask cluster, and a real ``dask scheduler`` with two ``dask worker`` processes on
127.0.0.1, one of them killed mid-run) are checked against the serial run, record by
record, and their output meshes bit by bit.
"""

import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from bclss_runtime.batch import collect_inputs, run_batch
from tests.fuzz import meshes
from bclss_runtime.batch_records import FIELDS, JOURNAL, RECORDS_CSV, RECORDS_JSONL, stable, summarize
from bclss_runtime.batch_task import file_sha256
from bclss_runtime.errors import MeshError, ParameterError, UsageError
from bclss_runtime.mesh_io import read_mesh, write_mesh

N_GOOD, N_BAD = 37, 5


# ---- meshes (built here: icospheres by Loop subdivision of the icosahedron, tori, the bunny) ----

def icosphere(levels, rng, noise):
    from bclss_runtime.subdivision import subdivide

    V, F = subdivide(*meshes.icosphere(0), levels=levels, scheme="loop")
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    return V * (1 + noise * rng.standard_normal((V.shape[0], 1))), F


def torus(nu, nv, rng, noise):
    V, F = meshes.torus(nu, nv, R=1.0, r=0.35)
    return V + noise * rng.standard_normal(V.shape), F


BAD_FILES = {
    "bad_index.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    "empty.stl": "",
    "nonmanifold.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
    "garbage.off": "this is not an OFF file\n",
    "truncated.ply": "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                     "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n",
}


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """A folder of 37 good meshes (OBJ, PLY, OFF, STL; one level of sub-folders) and 5 bad files."""
    from bclss_runtime.bundled import bundled_mesh

    root = tmp_path_factory.mktemp("library")
    (root / "spheres").mkdir()
    (root / "tori").mkdir()
    rng = np.random.default_rng(7)
    exts = (".obj", ".ply", ".off", ".obj")
    for k in range(20):
        write_mesh(root / "spheres" / f"ico{k:02d}{exts[k % 4]}", *icosphere(1 + k % 2, rng, 0.04))
    for k in range(14):
        write_mesh(root / "tori" / f"torus{k:02d}{exts[k % 4]}", *torus(12 + k, 8, rng, 0.01))
    write_mesh(root / "ico_ascii.stl", *icosphere(1, rng, 0.03))
    write_mesh(root / "bunny.obj", *bundled_mesh("bunny"))
    from bclss_runtime.subdivision import subdivide

    write_mesh(root / "bunny1.ply", *subdivide(*bundled_mesh("bunny"), levels=1, scheme="loop"))
    for name, text in BAD_FILES.items():
        (root / name).write_text(text)
    (root / "README.txt").write_text("not a mesh")
    return root


def _writer_stamps_time(tmp):
    """True if the mesh writer puts the time into the file (meshio's writers do; bclss's own do not)."""
    V, F = meshes.icosphere(0)
    d = tmp / "writer-check"
    d.mkdir(exist_ok=True)
    write_mesh(d / "w1.obj", V, F)
    time.sleep(0.002)
    write_mesh(d / "w2.obj", V, F)
    return (d / "w1.obj").read_bytes() != (d / "w2.obj").read_bytes()


def _comparable(rec, outdir, drop_output_hash):
    r = stable(rec)
    if r["output"] is not None:
        r["output"] = os.path.relpath(r["output"], outdir)
    if drop_output_hash:
        r.pop("output_sha256")
    return r


def assert_same_results(recs_a, dir_a, recs_b, dir_b, tmp):
    """Records equal but for timings / memory / host, and output meshes bit-identical.

    With a writer that stamps the time into the file the output files cannot be equal
    byte for byte; their decoded vertices and faces still must be, exactly.
    """
    stamps = _writer_stamps_time(tmp)
    assert [r["input"] for r in recs_a] == [r["input"] for r in recs_b]
    for a, b in zip(recs_a, recs_b):
        assert _comparable(a, dir_a, stamps) == _comparable(b, dir_b, stamps), a["input"]
        if a["output"] is not None:
            (Va, Fa), (Vb, Fb) = read_mesh(a["output"]), read_mesh(b["output"])
            assert Va.tobytes() == Vb.tobytes() and Fa.tobytes() == Fb.tobytes(), a["output"]
            if not stamps:
                assert open(a["output"], "rb").read() == open(b["output"], "rb").read()


@pytest.fixture(scope="module")
def serial_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_batch([library], out, serial=True, progress=False), out


# ---- inputs ----

def test_collect_inputs_files_folders_globs(library, tmp_path):
    entries = collect_inputs([library])
    names = [rel for _, rel in entries]
    assert len(entries) == N_GOOD + N_BAD  # README.txt is not a mesh extension
    assert "spheres/ico00.obj" in names and "tori/torus13.ply" in names and "README.txt" not in names
    assert all(os.path.isabs(p) for p, _ in entries)
    top = [rel for rel in names if "/" not in rel]
    assert top == sorted(top)
    # a glob: matches relative to the pattern's fixed folders; duplicates keep their first place
    g = collect_inputs([str(library / "spheres" / "ico0*.obj"), str(library / "spheres" / "ico00.obj")])
    assert [rel for _, rel in g] == ["ico00.obj", "ico03.obj", "ico04.obj", "ico07.obj", "ico08.obj"]
    g = collect_inputs([str(library / "**" / "*.ply")])
    assert "tori/torus01.ply" in [rel for _, rel in g] and "truncated.ply" in [rel for _, rel in g]
    # the output directory inside an input directory is not searched
    assert len(collect_inputs([library], outdir=library / "spheres")) == N_GOOD + N_BAD - 20
    # hidden files (a writer's temporary files) are not collected
    (tmp_path / ".x.obj.tmp.obj").write_text("v 0 0 0\n")
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    assert [rel for _, rel in collect_inputs([tmp_path])] == ["a.obj"]


@pytest.mark.parametrize("arg, message", [
    ("missing.obj", "no such file or directory"),
    ("*.nothing", "matches no mesh file"),
])
def test_collect_inputs_refuses(tmp_path, arg, message):
    with pytest.raises(UsageError, match=message):
        collect_inputs([str(tmp_path / arg)])
    (tmp_path / "empty").mkdir()
    with pytest.raises(UsageError, match="no mesh files"):
        collect_inputs([tmp_path / "empty"])
    with pytest.raises(UsageError, match="no inputs"):
        collect_inputs([])


# ---- serial run against the library ----

def test_serial_records_match_the_library(library, serial_run):
    from bclss_runtime.correction import correct_mesh, report

    records, out = serial_run
    assert len(records) == N_GOOD + N_BAD
    assert all(set(r) == set(FIELDS) for r in records)
    by_name = {os.path.relpath(r["input"], library): r for r in records}
    assert sorted(n for n, r in by_name.items() if r["status"] == "failed") == sorted(BAD_FILES)
    for name, r in by_name.items():
        path = str(library / name)
        assert r["input"] == path and r["input_sha256"] == file_sha256(path)
        if name in BAD_FILES:
            with pytest.raises(MeshError) as direct:
                read_mesh(path)
            assert (r["error_class"], r["error_message"]) == ("MeshError", str(direct.value))
            assert r["output"] is None and not os.path.exists(out / name)
            continue
        V, F = read_mesh(path)
        res = correct_mesh(V, F)
        rep = report(res, V)
        assert r["status"] == "done" and (r["vertices"], r["faces"]) == (V.shape[0], F.shape[0])
        assert r["before"] == res.before.counts() and r["after"] == res.after.counts()
        assert r["corrected"] == rep["corrected"] and r["level"] == rep["level"]
        assert r["uncorrectable"] == [u["vertex"] for u in rep["uncorrectable"]]
        assert r["max_relative_limit_move"] == rep["max_relative_limit_move"]
        assert r["output"] == str(out / name) and r["output_sha256"] == file_sha256(r["output"])
        V1, F1 = read_mesh(r["output"])
        assert (r["output_vertices"], r["output_faces"]) == (V1.shape[0], F1.shape[0])
        np.testing.assert_array_equal(F1, res.F)
        np.testing.assert_allclose(V1, res.V, rtol=0, atol=1e-15 * np.abs(res.V).max())  # text formats: exact
        assert r["seconds"] > 0 and r["peak_rss_mib"] > 10
    # the bunny has the README's 20 hybrid vertices, all corrected
    bunny = by_name["bunny.obj"]
    assert bunny["before"]["hybrid"] == 20 and bunny["after"]["hybrid"] == 0 and len(bunny["corrected"]) == 20
    s = summarize(records)
    assert (s["done"], s["failed"], s["skipped"]) == (N_GOOD, N_BAD, 0)
    assert s["before"]["hybrid"] == sum(r["before"]["hybrid"] for r in records if r["before"])
    assert s["failures"] == {"MeshError": N_BAD}


def test_record_files(serial_run):
    import csv

    records, out = serial_run
    lines = (out / RECORDS_JSONL).read_text().splitlines()
    assert [json.loads(line) for line in lines] == records
    rows = list(csv.DictReader(open(out / RECORDS_CSV, newline="")))
    assert [row["input"] for row in rows] == [r["input"] for r in records]
    for row, r in zip(rows, records):
        assert row["status"] == r["status"] and row["error_class"] == (r["error_class"] or "")
        if r["status"] == "done":
            assert int(row["before_hybrid"]) == r["before"]["hybrid"]
            assert [int(x) for x in row["corrected"].split()] == r["corrected"]
    assert not (out / JOURNAL).exists()


@pytest.mark.parametrize("task, options", [
    ("correct", {"method": "symmetric", "eps": 1e-3}),
    ("classify", {"scheme": "loop"}),
])
def test_task_and_options_reach_the_library(library, tmp_path, task, options):
    from bclss_runtime.classification import classify
    from bclss_runtime.correction import correct_mesh

    files = [library / "bunny.obj", library / "spheres" / "ico01.ply", library / "bad_index.obj"]
    recs = run_batch(files, tmp_path, task=task, options=options, serial=True, progress=False)
    assert [r["status"] for r in recs] == ["done", "done", "failed"]
    for f, r in zip(files[:2], recs):
        V, F = read_mesh(f)
        if task == "classify":
            assert r["before"] == classify(V, F, **options).counts() and r["after"] is None
            assert r["output"] is None
        else:
            res = correct_mesh(V, F, **options)
            assert (r["level"], r["corrected"], r["after"]) == (res.level, res.vertex.tolist(), res.after.counts())
            assert r["settings"]["options"] == options
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted([RECORDS_CSV, RECORDS_JSONL] + (["bunny.obj", "ico01.ply"] if task == "correct" else []))


# ---- refused before any work ----

@pytest.mark.parametrize("kwargs, error, message", [
    ({"options": {"method": "optimize", "eps": 1e-3}}, ParameterError, "eps applies to method 'symmetric'"),
    ({"options": {"margin": -1}}, ParameterError, "margin"),
    ({"options": {"colour": "red"}}, ParameterError, "does not apply"),
    ({"task": "classify", "options": {"method": "symmetric"}}, ParameterError, "does not apply"),
    ({"task": "classify", "options": {"max_faces": 10**6}}, ParameterError, "does not apply"),
    ({"options": {"max_faces": 0}}, ParameterError, "max_faces"),
    ({"task": "smooth"}, ParameterError, "task"),
    ({"serial": True, "workers": 2}, ParameterError, "serial"),
    ({"workers": 0}, ParameterError, "workers"),
    ({"tables": "/no/such/tables.h5"}, ParameterError, "tables"),
])
def test_bad_arguments_are_refused_before_any_work(library, tmp_path, kwargs, error, message):
    out = tmp_path / "out"
    with pytest.raises(error, match=message):
        run_batch([library / "bunny.obj"], out, progress=False, **kwargs)
    assert not out.exists()


def test_max_faces_applies_to_the_inputs(library, tmp_path):
    # the bunny needs 2 isolation steps (902 * 16 = 14432 faces): refused per mesh, not up front
    recs = run_batch([library / "bunny.obj", library / "tori" / "torus00.obj"], tmp_path,
                     options={"max_faces": 5000}, serial=True, progress=False)
    assert [r["status"] for r in recs] == ["failed", "done"]
    assert recs[0]["error_class"] == "ParameterError" and "5,000" in recs[0]["error_message"]


def test_outputs_that_collide_or_replace_inputs_are_refused(library, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "m.obj").write_bytes((library / "bunny.obj").read_bytes())
    with pytest.raises(UsageError, match="would both be written"):
        run_batch([tmp_path / "a" / "m.obj", tmp_path / "b" / "m.obj"], tmp_path / "out", serial=True)
    with pytest.raises(UsageError, match="replace the input"):
        run_batch([tmp_path / "a" / "m.obj"], tmp_path / "a", serial=True)
    assert (tmp_path / "a" / "m.obj").read_bytes() == (library / "bunny.obj").read_bytes()


def test_without_dask_runs_serially_with_a_note(library, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    recs = run_batch([library / "bunny.obj", library / "empty.stl"], tmp_path, workers=2, progress=False)
    assert "Dask is not installed" in capsys.readouterr().err
    assert [r["status"] for r in recs] == ["done", "failed"]
    with pytest.raises(ImportError, match="bclss\\[distributed\\]"):
        run_batch([library / "bunny.obj"], tmp_path, scheduler="tcp://127.0.0.1:1", progress=False)


# ---- resume ----

def test_resume_skips_what_is_done_and_redoes_what_changed(library, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    names = ["bunny.obj", "spheres/ico01.ply", "tori/torus02.off", "empty.stl"]
    for n in names:
        (src / os.path.basename(n)).write_bytes((library / n).read_bytes())
    out = tmp_path / "out"
    first = run_batch([src], out, serial=True, progress=False)
    second = run_batch([src], out, serial=True, progress=False)
    assert [os.path.basename(r["input"]) for r in first] == ["bunny.obj", "empty.stl", "ico01.ply", "torus02.off"]
    assert [r["status"] for r in first] == ["done", "failed", "done", "done"]
    assert [r["status"] for r in second] == ["skipped", "failed", "skipped", "skipped"]
    for a, b in zip(first, second):  # a skipped record is the earlier one
        if b["status"] == "skipped":
            assert {**a, "status": "skipped"} == b
    # a changed input, a deleted output and a tampered output are redone; the rest skipped
    bunny = src / "bunny.obj"
    bunny.write_text(bunny.read_text().replace("v ", "v  ", 1))
    os.unlink(out / "ico01.ply")
    with open(out / "torus02.off", "ab") as fh:
        fh.write(b"\n")
    third = run_batch([src], out, serial=True, progress=False)
    status = {os.path.basename(r["input"]): r["status"] for r in third}
    assert status == {"bunny.obj": "done", "ico01.ply": "done", "torus02.off": "done", "empty.stl": "failed"}
    assert third[0]["input_sha256"] == file_sha256(bunny) != first[0]["input_sha256"]
    # other settings are another job; force redoes everything
    sym = run_batch([src], out, options={"method": "symmetric"}, serial=True, progress=False)
    assert [r["status"] for r in sym] == ["done", "failed", "done", "done"]
    forced = run_batch([src], out, options={"method": "symmetric"}, serial=True, force=True, progress=False)
    assert [r["status"] for r in forced] == ["done", "failed", "done", "done"]


def test_an_interrupted_run_resumes_from_its_journal(library, tmp_path):
    files = [library / "bunny.obj", library / "spheres" / "ico02.off", library / "tori" / "torus03.obj"]
    out = tmp_path / "out"
    full = run_batch(files, out, serial=True, progress=False)
    # as if the run had died after its first record (torn second line, no final files)
    for name in (RECORDS_JSONL, RECORDS_CSV):
        os.unlink(out / name)
    (out / JOURNAL).write_text(json.dumps(full[0]) + "\n" + json.dumps(full[1])[:40])
    resumed = run_batch(files, out, serial=True, progress=False)
    assert [r["status"] for r in resumed] == ["skipped", "done", "done"]
    assert not (out / JOURNAL).exists()
    assert [json.loads(x)["status"] for x in (out / RECORDS_JSONL).read_text().splitlines()] == \
        ["skipped", "done", "done"]


def test_unexpected_exceptions_are_failed_records(library, tmp_path, monkeypatch):
    from bclss_runtime import batch_task

    def broken(path):
        if path.endswith("ico03.obj"):
            raise ZeroDivisionError("a bug")
        return real(path)

    real = batch_task.read_input
    monkeypatch.setattr(batch_task, "read_input", broken)
    files = [library / "spheres" / "ico03.obj", library / "bunny.obj"]
    recs = run_batch(files, tmp_path, serial=True, progress=False)
    assert [r["status"] for r in recs] == ["failed", "done"]
    assert (recs[0]["error_class"], recs[0]["error_message"]) == ("ZeroDivisionError", "a bug")
    assert "ZeroDivisionError" in recs[0]["error_traceback"]


# ---- command line ----

def test_command_line(library, tmp_path, capsys):
    from bclss_runtime.cli import main

    good = [str(library / "bunny.obj"), str(library / "spheres" / "ico05.ply")]
    assert main(["batch", *good, "-o", str(tmp_path / "a"), "--serial", "--quiet", "--method", "symmetric",
                 "--eps", "1e-3"]) == 0
    out = capsys.readouterr().out
    assert "2 inputs: 2 done, 0 failed, 0 skipped" in out and RECORDS_JSONL in out
    rec = json.loads((tmp_path / "a" / RECORDS_JSONL).read_text().splitlines()[0])
    assert rec["settings"]["options"] == {"eps": 1e-3, "method": "symmetric"}
    assert main(["batch", *good, str(library / "empty.stl"), "-o", str(tmp_path / "b"), "--serial", "--quiet",
                 "--task", "classify", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["failed"] == 1
    assert main(["batch", *good, "-o", str(tmp_path / "c"), "--serial", "-a", "1"]) == 2
    assert "-a applies to --method symmetric" in capsys.readouterr().err
    assert main(["batch", *good, "-o", str(tmp_path / "c"), "--task", "classify", "--margin", "0.1"]) == 2
    with pytest.raises(SystemExit):
        main(["batch", *good, "-o", str(tmp_path / "c"), "--serial", "--workers", "2"])
    assert not (tmp_path / "c").exists()


# ---- Dask: a local cluster, and a real scheduler with two workers (one killed mid-run) ----

@pytest.mark.slow
def test_local_cluster_matches_serial(library, serial_run, tmp_path):
    pytest.importorskip("distributed")
    records, out = serial_run
    recs = run_batch([library], tmp_path, workers=2, progress=False)
    assert_same_results(records, out, recs, tmp_path, tmp_path)
    assert len({r["pid"] for r in recs if r["status"] == "done"}) == 2  # both workers took meshes


def _start(args, **kw):
    return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **kw)


def _stop(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A ``dask scheduler`` and two ``dask worker`` processes (no nanny) on 127.0.0.1, free ports."""
    pytest.importorskip("distributed")
    from distributed import Client

    d = tmp_path_factory.mktemp("cluster")
    sched_file = d / "scheduler.json"
    procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)])]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert procs[0].poll() is None and time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        for k in range(2):
            procs.append(_start(["distributed.cli.dask_worker", "--scheduler-file", str(sched_file), "--nthreads",
                                 "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{k}",
                                 "--death-timeout", "30"]))
        address = json.loads(sched_file.read_text())["address"]
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            pids = client.run(os.getpid)
        yield address, {pid: p for p in procs[1:] for pid in pids.values() if pid == p.pid}, pids
    finally:
        for p in reversed(procs):
            _stop(p)


@pytest.mark.slow
def test_remote_cluster_matches_serial_and_survives_a_killed_worker(library, serial_run, cluster, tmp_path):
    from distributed import Client

    records, out = serial_run
    address, workers, pids = cluster
    assert len(workers) == 2  # the worker processes are the subprocesses we started (no nanny)
    recs = run_batch([library], tmp_path / "run1", scheduler=address, progress=False)
    assert_same_results(records, out, recs, tmp_path / "run1", tmp_path)
    assert {r["pid"] for r in recs} == set(workers)

    # again, and kill one worker while it holds tasks: nothing may be missing. The victim is
    # stopped first (SIGSTOP) so that the tasks the scheduler says it holds are exactly the
    # ones it can no longer finish; then killed.
    out2 = tmp_path / "run2"
    victim_addr, victim_pid = sorted(pids.items())[0]
    with Client(address, timeout="30s") as watcher, ThreadPoolExecutor(1) as pool:
        job = pool.submit(run_batch, [library], out2, scheduler=address, progress=False)
        deadline = time.monotonic() + 60
        held = []
        while not held:
            assert time.monotonic() < deadline and not job.done(), "no task reached the victim in time"
            journal = out2 / JOURNAL
            if journal.exists() and journal.read_text().count("\n") >= 3 and watcher.processing(victim_addr):
                os.kill(victim_pid, signal.SIGSTOP)
                time.sleep(0.3)  # what the victim sent before it stopped reaches the scheduler
                held = list(watcher.processing(workers=[victim_addr]).get(victim_addr, ()))
                if not held:
                    os.kill(victim_pid, signal.SIGCONT)
            time.sleep(0.005)
        os.kill(victim_pid, signal.SIGKILL)
        workers[victim_pid].wait(timeout=10)
        recs2 = job.result(timeout=120)
    assert_same_results(records, out, recs2, out2, tmp_path)
    assert [r["status"] for r in recs2].count("done") == N_GOOD
    # the tasks the killed worker held were re-run on the survivor
    held_inputs = {recs2[int(str(k).rsplit("-", 1)[1])]["input"] for k in held}
    survivor = next(p for p in workers if p != victim_pid)
    assert held_inputs and all(r["pid"] == survivor for r in recs2 if r["input"] in held_inputs)
