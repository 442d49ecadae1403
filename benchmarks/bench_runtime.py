"""Runtime hot paths beside libigl, in this checkout and (optionally) a baseline checkout.

Cases (goal = peer time / ours, > 1: we are faster):

* ``classify`` on the convex hull of 1 M random sphere points (``bench_correct.sphere_hull``)
  beside ``igl.gaussian_curvature`` on the same mesh (goal >= 0.5; peak memory <= 4x the
  input arrays V, F);
* ``subdivide`` one level of the bundled bunny (902 faces) beside ``igl.loop`` (goal >= 1);
* ``subdivide`` one level of an icosphere with 327,680 faces (goal >= 3);
* ``subdivide`` three levels of an icosphere with 20,480 faces, 1.3 M faces out (goal >= 3;
  peak memory <= 2x the output arrays).

Each tree runs in its own fresh subprocess, every case ``--repeat`` times after a warm-up;
the table prints medians of CPU time (``time.process_time``, all threads of the process)
and of wall time, since the machine is shared. The ratio uses CPU time. Peak memory is
``tracemalloc``'s peak traced during one call (numpy's buffers are traced; libigl's C++
heap is not), and, for ours and the peer alike, the growth of the peak resident set
(``VmHWM``) during one call in a fresh process that has only loaded the mesh.

    python benchmarks/bench_runtime.py [--baseline DIR] [--repeat 5] [--cases classify,...]

``--baseline DIR`` is a checkout of the runtime to compare with, e.g. a worktree of the
branch point: ``git worktree add --detach /tmp/rtperf-base main``. Rows ``ours`` run the
numpy path (``BCLSS_COMPILED=0``, what a user without the ``fast`` extra gets); rows
``ours+nb`` run with the compiled ring kernel where numba is installed
(:mod:`bclss_runtime.compiled_fans`; loaded before the first case, as in a process that has
met a large mesh; ``--no-compiled`` leaves them out).
"""

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

GOALS = {  # case -> (speed goal peer/ours, memory bound as a multiple, of what)
    "classify hull 1M": (0.5, 4.0, "input"),
    "subdivide bunny x1": (1.0, None, "output"),
    "subdivide ico327k x1": (3.0, 2.0, "output"),
    "subdivide ico20k x3": (3.0, 2.0, "output"),
}


def _meshes(tmp, points):
    """Write the benchmark meshes once to an .npz (the hull takes ~20 s to build)."""
    path = Path(tmp) / f"meshes_{points}.npz"
    if path.exists():
        return path
    import trimesh

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_correct import sphere_hull

    from bclss_runtime.bundled import bundled_mesh

    V, F = sphere_hull(points)
    ico7 = trimesh.creation.icosphere(subdivisions=7)
    ico5 = trimesh.creation.icosphere(subdivisions=5)
    B, FB = bundled_mesh("bunny")
    np = __import__("numpy")
    np.savez(path, hull_V=V, hull_F=F, ico7_V=np.array(ico7.vertices),
             ico7_F=np.array(ico7.faces, dtype=np.int64), ico5_V=np.array(ico5.vertices),
             ico5_F=np.array(ico5.faces, dtype=np.int64), bunny_V=B, bunny_F=FB)
    return path


_WORKER = r'''
import gc, json, statistics, sys, time, tracemalloc
import numpy as np

def clear_peak():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False

def status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return -1

def rss_growth(fn):
    gc.collect()
    if not clear_peak():
        return float("nan")
    before = status("VmRSS")
    out = fn()
    peak = status("VmHWM")
    del out
    return peak - before

def timed(fn, repeat):
    fn()
    cpu, wall = [], []
    for _ in range(repeat):
        c, w = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return statistics.median(cpu), statistics.median(wall)

def traced_peak(fn):
    gc.collect()
    tracemalloc.start()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak, out

data = dict(np.load(sys.argv[1]))
repeat = int(sys.argv[2])
cases = sys.argv[3].split(",")
mode, who = (sys.argv[4].split(":") + [""])[:2] if len(sys.argv) > 4 else ("time", "")
import igl
from bclss_runtime.classification import classify
from bclss_runtime.subdivision import subdivide
from bclss_runtime.table_file import load_tables
tables = load_tables()
try:  # with the compiled kernel on (BCLSS_COMPILED=1, numba installed): load it first
    from bclss_runtime import compiled_fans
    if compiled_fans.enabled():
        compiled_fans.ring_fans(data["bunny_F"], data["bunny_V"].shape[0], force=True, full=True)
except ImportError:  # a tree without it
    pass
res = {}
for case in cases:
    if case == "classify hull 1M":
        V, F = data["hull_V"], data["hull_F"]
        ours = lambda: classify(V, F, tables)
        peer = lambda: igl.gaussian_curvature(V, F)
        size_in = V.nbytes + F.nbytes
        size_of = lambda out: size_in
    else:
        key, k = {"subdivide bunny x1": ("bunny", 1), "subdivide ico327k x1": ("ico7", 1),
                  "subdivide ico20k x3": ("ico5", 3)}[case]
        V, F = data[key + "_V"], data[key + "_F"]
        ours = lambda: subdivide(V, F, k)
        peer = lambda: igl.loop(V, F, k)
        size_of = lambda out: out[0].nbytes + out[1].nbytes
    if mode == "rss":  # warm up (lazy imports, caches) on the bunny, then one call
        B, FB = data["bunny_V"], data["bunny_F"]
        classify(B, FB, tables), subdivide(B, FB, 1), igl.loop(B, FB, 1), igl.gaussian_curvature(B, FB)
        res[case] = dict(rss=rss_growth(ours if who == "ours" else peer))
        continue
    r = repeat * (20 if "bunny" in case else 1)
    c_ours, w_ours = timed(ours, r)
    c_peer, w_peer = timed(peer, r)
    peak, out = traced_peak(ours)
    size = size_of(out)
    del out
    res[case] = dict(cpu=c_ours, wall=w_ours, peer_cpu=c_peer, peer_wall=w_peer, peak=peak,
                     size=size)
print(json.dumps(res))
'''


def _worker(tree, args, compiled="1"):
    env = dict(os.environ, PYTHONPATH=str(tree), BCLSS_COMPILED=compiled)
    out = subprocess.run([sys.executable, "-c", _WORKER, *args], capture_output=True, text=True,
                         env=env, cwd=str(tree))
    if out.returncode:
        raise RuntimeError(f"worker in {tree} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_tree(tree, meshes, repeat, cases, compiled="1"):
    """Timings and traced peaks in one process; peak-RSS growth in a fresh one per call."""
    res = _worker(tree, [str(meshes), str(repeat), ",".join(cases)], compiled)
    for case in cases:
        for who in ("ours", "peer"):
            rss = _worker(tree, [str(meshes), "1", case, f"rss:{who}"], compiled)[case]["rss"]
            res[case]["rss" if who == "ours" else "peer_rss"] = rss
    return res


def _s(t):
    """Seconds with four significant digits (the bunny takes well under a millisecond)."""
    return f"{t:9.4f}" if t >= 0.01 else f"{t:9.6f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="checkout of the runtime to compare with")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--cases", default=",".join(GOALS))
    ap.add_argument("--no-compiled", dest="compiled", action="store_false",
                    help="leave out the run with the compiled kernel (numba)")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()),
                    help="directory for the generated meshes (reused)")
    args = ap.parse_args(argv)
    cases = args.cases.split(",")
    meshes = _meshes(args.cache, args.points)
    trees = [("ours", ROOT, "0")]  # the numpy path (the default without the 'fast' extra)
    if args.compiled and importlib.util.find_spec("numba") is not None:
        trees.append(("ours+nb", ROOT, "1"))  # with the compiled kernel (numba installed)
    if args.baseline:
        trees.append(("baseline", args.baseline.resolve(), "0"))
    results = {label: run_tree(tree, meshes, args.repeat, cases, compiled)
               for label, tree, compiled in trees}
    print(f"medians of {args.repeat} runs (bunny: {20 * args.repeat}); CPU s (wall s); "
          f"ratio = peer CPU / ours CPU; peak = tracemalloc peak of one call (x its input "
          f"(i) or output (o) arrays); rss = growth of the peak RSS during one call, fresh process")
    print(f"{'case':22s} {'tree':8s} {'ours cpu (wall)':>21s} {'peer cpu (wall)':>21s} {'ratio':>6s} "
          f"{'goal':>5s} {'peak MB':>8s} {'x size':>7s} {'bound':>6s} {'rss MB':>7s} {'peer rss':>8s}")
    for case in cases:
        goal, bound, of = GOALS[case]
        for label, _, _ in trees:
            r = results[label][case]
            ratio = r["peer_cpu"] / r["cpu"]
            print(f"{case:22s} {label:8s} {_s(r['cpu'])} ({_s(r['wall'])}) "
                  f"{_s(r['peer_cpu'])} ({_s(r['peer_wall'])}) {ratio:6.2f} {goal:5.1f} "
                  f"{r['peak'] / 1e6:8.1f} {r['peak'] / r['size']:6.2f}{of[0]} "
                  f"{'' if bound is None else f'{bound:.1f}':>6s} {r['rss'] / 1e6:7.1f} "
                  f"{r['peer_rss'] / 1e6:8.1f}")


if __name__ == "__main__":
    main()
