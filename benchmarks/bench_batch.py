"""Throughput of ``bclss batch``: serial, a local Dask cluster of 1 and 2 workers, and a peer.

Writes N meshes of 10 k - 100 k faces (perturbed icospheres, perturbed tori, the bundled
bunny Loop-subdivided 2 or 3 times, with a little noise; half OBJ, half binary PLY) to a
temporary folder and corrects them all (``method="optimize"``) with

* ``serial=True`` (this process, no Dask);
* a local Dask cluster of 1 and of 2 single-threaded workers, as ``workers=N`` starts
  it (started before the timed run; the start-up is printed on its own);
* the peer: the same per-mesh function over ``concurrent.futures.ProcessPoolExecutor``
  with 2 spawned single-threaded processes (the standard library's pool: no journal, no
  resume, no recovery from a lost worker; its start-up is inside its time).

For each it prints the wall time, the throughput in meshes per second, the speed-up over
serial, and the overhead of the batch machinery per mesh: ``(workers x wall time - sum of
the per-mesh times) / N``, where a per-mesh time is the task's own wall time (hash, read,
correct, write, hash of the output), as its record says. The machine is shared: the CPU
time of the per-mesh work is printed too, and figures vary from run to run.

    python benchmarks/bench_batch.py [--meshes 200] [--min-faces 10000] [--max-faces 100000]
"""

import argparse
import multiprocessing
import os
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bclss_runtime.batch import collect_inputs, dask_client, run_batch
from bclss_runtime.batch_task import run_job
from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.mesh_io import write_mesh
from bclss_runtime.subdivision import subdivide

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.fuzz import meshes  # noqa: E402  (the mesh builders the tests use)

_SINGLE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def make_library(folder, n, min_faces, max_faces, seed=0):
    """n mesh files cycling icosphere / torus / bunny, face counts in [min_faces, max_faces]."""
    rng = np.random.default_rng(seed)
    ico = {k: subdivide(*meshes.icosphere(0), levels=k, scheme="loop") for k in (4, 5, 6)}  # 5120, 20480, 81920
    bunny = {k: subdivide(*bundled_mesh("bunny"), levels=k, scheme="loop") for k in (2, 3)}  # 14432, 57728
    ico = {k: m for k, m in ico.items() if min_faces <= m[1].shape[0] <= max_faces}
    bunny = {k: m for k, m in bunny.items() if min_faces <= m[1].shape[0] <= max_faces}
    faces = []
    for i in range(n):
        kind = ("ico", "torus", "bunny")[i % 3]
        if kind == "ico" and ico:
            V, F = ico[list(ico)[rng.integers(len(ico))]]
            V = V / np.linalg.norm(V, axis=1, keepdims=True) * (1 + 0.02 * rng.standard_normal((V.shape[0], 1)))
        elif kind == "bunny" and bunny:
            V, F = bunny[list(bunny)[rng.integers(len(bunny))]]
            V = V + 1e-4 * rng.standard_normal(V.shape)
        else:
            m = int(rng.uniform(min_faces, max_faces))
            nv = max(3, int(np.sqrt(m / 4)))
            V, F = meshes.torus(max(3, m // (2 * nv)), nv, R=1.0, r=0.35)
            V = V + 0.002 * rng.standard_normal(V.shape)
        write_mesh(os.path.join(folder, f"{kind}{i:03d}{'.obj' if i % 2 else '.ply'}"), V, F)
        faces.append(F.shape[0])
    return faces


def _report(label, n, wall, records, workers, serial_wall=None, driver_cpu=None):
    done = [r for r in records if r["status"] in ("done", "skipped")]
    work = sum(r["seconds"] for r in records)
    cpu = sum(r["cpu_seconds"] for r in records)
    overhead = (workers * wall - work) / n
    speed = f"  x{serial_wall / wall:4.2f} serial" if serial_wall else ""
    print(f"{label:<34} {wall:7.1f} s  {n / wall:6.2f} meshes/s{speed}  per-mesh work {work / n * 1e3:6.1f} ms "
          f"(cpu {cpu / n * 1e3:6.1f} ms)  overhead {overhead * 1e3:6.1f} ms/mesh  [{len(done)}/{n} done]")
    if driver_cpu is not None:
        # on an idle machine the run takes at least the larger of: the busiest worker's CPU
        # time, and all the CPU time (workers + this process) spread over the cores
        bound = n / max(cpu / workers, (cpu + driver_cpu) / (os.cpu_count() or 1))
        print(f"    this process (scheduler, client, records): cpu {driver_cpu / n * 1e3:5.1f} ms/mesh; "
              f"CPU-time bound on an idle machine {bound:5.2f} meshes/s")
    return cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, default=200)
    ap.add_argument("--min-faces", type=int, default=10_000)
    ap.add_argument("--max-faces", type=int, default=100_000)
    args = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="bench_batch_")
    try:
        src = os.path.join(tmp, "in")
        os.makedirs(src)
        t = time.perf_counter()
        faces = make_library(src, args.meshes, args.min_faces, args.max_faces)
        n = len(faces)
        print(f"{n} meshes, {min(faces):,}-{max(faces):,} faces (median {int(np.median(faces)):,}), "
              f"written in {time.perf_counter() - t:.1f} s; {os.cpu_count()} cores (shared machine)")

        def out(name):
            d = os.path.join(tmp, name)
            shutil.rmtree(d, ignore_errors=True)
            return d

        t = time.perf_counter()
        recs = run_batch([src], out("serial"), serial=True, progress=False)
        serial_wall = time.perf_counter() - t
        serial_cpu = _report("serial (this process)", n, serial_wall, recs, 1)
        print(f"    serial CPU-time throughput {n / serial_cpu:5.2f} meshes/s")
        levels = np.bincount([r["level"] for r in recs if r["level"] is not None])
        print(f"    output levels (count per level 0, 1, 2, ...): {levels.tolist()}; "
              f"corrected vertices {sum(len(r['corrected'] or ()) for r in recs)}")
        shutil.rmtree(os.path.join(tmp, "serial"))

        for w in (1, 2):
            t = time.perf_counter()
            with dask_client(workers=w) as client:  # the local cluster run_batch(workers=w) starts
                start = time.perf_counter() - t
                t, c = time.perf_counter(), time.process_time()
                recs = run_batch([src], out(f"w{w}"), scheduler=client, progress=False)
                wall, driver = time.perf_counter() - t, time.process_time() - c
            _report(f"Dask, workers={w} (start {start:.1f} s)", n, wall, recs, w, serial_wall, driver)
            shutil.rmtree(os.path.join(tmp, f"w{w}"))

        jobs = [{"input": p, "output": os.path.join(tmp, "peer", rel), "tables": None,
                 "settings": recs[0]["settings"]} for p, rel in collect_inputs([src])]
        os.makedirs(os.path.join(tmp, "peer"))
        saved = {k: os.environ.get(k) for k in _SINGLE_THREAD}
        os.environ.update(dict.fromkeys(_SINGLE_THREAD, "1"))  # as Dask's workers: one BLAS thread each
        t = time.perf_counter()
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
            recs = list(pool.map(run_job, jobs))
        _report("peer: ProcessPoolExecutor(2)", n, time.perf_counter() - t, recs, 2, serial_wall)
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
