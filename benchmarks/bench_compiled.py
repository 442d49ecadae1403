"""Where the optional compiled fan kernel (numba) beats the numpy path: ``MIN_CORNERS``.

:data:`bclss_runtime.compiled_fans.MIN_CORNERS` decides, in a process that has not loaded
the kernel yet, from what size on the connectivity is built in compiled code. This script
measures both paths of ``connectivity.build`` on convex hulls of random sphere points
(``bench_correct.sphere_hull``; valences 3..~12, like a scanned mesh), rings only (what
``classify`` and ``validate_mesh`` build) and full (what ``Mesh`` and subdivision build):

* ``numpy``: ``BCLSS_COMPILED=0``, the first call in a fresh process (a one-shot call)
  and the median of the calls after it;
* ``numba``: the kernel forced on at every size; the first call in a fresh process
  (importing numba and loading the cached kernel: the cost ``MIN_CORNERS`` weighs) and
  the median of the calls after it (a process that has loaded the kernel, where every
  size uses it); the kernel is forced for rings too, which the runtime leaves to numpy;
* the peer, libigl in the same run: ``igl.vertex_triangle_adjacency`` (rings: each
  vertex's faces, unordered, no checks) and ``igl.unique_edge_map`` (full), later calls.

Every figure is a median over ``--repeat`` fresh processes (first calls) or over the calls
after the first in those processes, CPU (``time.process_time``) and wall. The kernel is
compiled once before the runs (numba's cache), as after the first use on a machine.

    python benchmarks/bench_compiled.py [--points 100000,300000,1000000,3000000] [--repeat 5]
                                        [--kinds rings,full]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_WORKER = r'''
import json, sys, time
t_start = (time.process_time(), time.perf_counter())
import numpy as np
from bclss_runtime import compiled_fans, connectivity
_ring_fans = compiled_fans.ring_fans  # the kernel at every size and for rings too where it is on (BCLSS_COMPILED=1)
compiled_fans.ring_fans = lambda F, n, force=False, full=False: _ring_fans(F, n, force=True, full=full)
path, kind, calls, peer = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "igl"
F = np.load(path)["F"]
n = int(F.max()) + 1
if peer:  # libigl: vertex -> faces (rings), the unique-edge map (full)
    import igl
    F = np.ascontiguousarray(F, dtype=np.int64)
    build = (lambda: igl.vertex_triangle_adjacency(F, n)) if kind == "rings" else (lambda: igl.unique_edge_map(F))
else:
    build = lambda: connectivity.build(F, n, rings_only=(kind == "rings"))
out = []
for _ in range(calls):
    c, w = time.process_time(), time.perf_counter()
    conn = build()
    out.append((time.process_time() - c, time.perf_counter() - w))
    del conn
print(json.dumps(dict(calls=out, loaded=compiled_fans.loaded())))
'''


def _hull(cache, points):
    path = Path(cache) / f"bench_compiled_hull_{points}.npz"
    if not path.exists():
        import numpy as np

        sys.path.insert(0, str(ROOT / "benchmarks"))
        from bench_correct import sphere_hull

        np.savez(path, F=sphere_hull(points)[1])
    return path


def _run(path, kind, compiled, calls, peer=False):
    env = dict(os.environ, PYTHONPATH=str(ROOT), BCLSS_COMPILED=compiled)
    out = subprocess.run([sys.executable, "-c", _WORKER, str(path), kind, str(calls), "igl" if peer else "ours"],
                         capture_output=True, text=True, env=env, cwd=str(ROOT))
    if out.returncode:
        raise RuntimeError(out.stderr)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if res["loaded"] != (compiled == "1"):
        raise RuntimeError(f"kernel loaded = {res['loaded']} with BCLSS_COMPILED={compiled}")
    return res["calls"]


def _ms(pair):
    return f"{1e3 * pair[0]:7.0f} ({1e3 * pair[1]:5.0f})"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="100000,300000,1000000,3000000")
    ap.add_argument("--repeat", type=int, default=5, help="fresh processes per figure")
    ap.add_argument("--kinds", default="rings,full", help="rings, full or both")
    ap.add_argument("--calls", type=int, default=4, help="calls per process (the first is cold)")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()),
                    help="directory for the generated hulls (reused)")
    args = ap.parse_args(argv)
    sizes = [int(p) for p in args.points.split(",")]
    paths = {p: _hull(args.cache, p) for p in sizes}
    _run(paths[sizes[0]], "full", "1", 1)  # compile the kernel into numba's cache once
    _run(paths[sizes[0]], "rings", "1", 1)
    load = os.getloadavg()[0]
    print(f"connectivity.build on sphere hulls; ms CPU (wall); first call = median of "
          f"{args.repeat} fresh processes, later = median of their {args.calls - 1} later calls "
          f"each; load average {load:.1f} on {os.cpu_count()} cores at start")
    print("peer (libigl, same processes' size, later calls): rings = igl.vertex_triangle_adjacency (each "
          "vertex's faces, unordered, no checks), full = igl.unique_edge_map (edges and their faces); ours "
          "also orders every ring and validates the mesh")
    print(f"{'vertices':>9s} {'corners':>9s} {'kind':5s} {'numpy first':>15s} {'numba first':>15s} "
          f"{'numpy later':>15s} {'numba later':>15s} {'igl later':>15s}")
    for p in sizes:
        F_rows = 2 * p - 4
        for kind in args.kinds.split(","):
            fig = {}
            for label, compiled in (("numpy", "0"), ("numba", "1")):
                runs = [_run(paths[p], kind, compiled, args.calls) for _ in range(args.repeat)]
                first = [r[0] for r in runs]
                later = [c for r in runs for c in r[1:]]
                med = lambda xs: (statistics.median(x[0] for x in xs),
                                  statistics.median(x[1] for x in xs))
                fig[label] = (med(first), med(later) if later else (float("nan"),) * 2)
            peer = [c for _ in range(args.repeat) for c in _run(paths[p], kind, "0", args.calls, peer=True)[1:]]
            peer = (statistics.median(x[0] for x in peer), statistics.median(x[1] for x in peer))
            print(f"{p:9d} {3 * F_rows:9d} {kind:5s} {_ms(fig['numpy'][0])} {_ms(fig['numba'][0])} "
                  f"{_ms(fig['numpy'][1])} {_ms(fig['numba'][1])} {_ms(peer)}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
