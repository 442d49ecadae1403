"""Whole pipelines after the topology redesign, beside the runtime they replaced.

The redesign carries one validated topology through every stage (bclss_runtime.mesh.Mesh,
bclss_runtime.subdivision.Refiner) instead of re-deriving it from (V, F) at each stage.
This script times the pipelines the redesign targets, in this checkout and, in the same
run, in a checkout of the runtime before it (``--baseline DIR``, e.g. a worktree of commit
1de5c4d: ``git worktree add /tmp/bclss-old 1de5c4d``), each in a fresh subprocess,
medians of ``--repeat`` runs:

* ``correct_symmetric`` on the 100 k-vertex random sphere hull (goal: >= 3x faster than
  before, and not slower than ``correct_optimize`` on the same mesh);
* ``bclss figure --levels 3`` on the bundled bunny, as a whole process (goal: >= 2x);
* ``correct_optimize`` on the same hull, for reference.

    python benchmarks/bench_pipeline.py --baseline /tmp/bclss-old [--hull 100000] [--repeat 3]
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_SETUP = """
import sys, time, numpy as np
sys.path.insert(0, {bench!r})
from bench_correct import sphere_hull
from bclss_runtime.table_file import load_tables
tables = load_tables()
V, F = sphere_hull({hull}, seed=1)
"""

CASES = {
    "correct_symmetric, hull": "from bclss_runtime.symmetric_correction import correct_symmetric as f\n"
                               "t = time.perf_counter(); f(V, F, tables=tables); print(time.perf_counter() - t)",
    "correct_optimize, hull": "from bclss_runtime.local_optimisation import correct_optimize as f\n"
                              "t = time.perf_counter(); f(V, F, tables=tables); print(time.perf_counter() - t)",
}


def in_process(tree, case, hull):
    code = _SETUP.format(bench=str(ROOT / "benchmarks"), hull=hull) + CASES[case]
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tree)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return float(out.stdout.strip().splitlines()[-1])


def figure_process(tree, outdir):
    code = "import sys; from bclss_runtime.cli import main; sys.exit(main(sys.argv[1:]))"
    bunny = str(Path(tree) / "bclss_runtime" / "data" / "bunny.obj")
    env = dict(os.environ, PYTHONPATH=str(tree))
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, "figure", bunny, "-o", str(Path(outdir) / "f.png"),
                          "--levels", "3"], capture_output=True, text=True, env=env, cwd=tree)
    dt = time.perf_counter() - t
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return dt


def median(fn, repeat):
    return statistics.median(fn() for _ in range(repeat))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default=None, help="checkout of the runtime before the redesign")
    ap.add_argument("--hull", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    trees = {"ours": ROOT}
    if args.baseline:
        trees["before"] = Path(args.baseline).resolve()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, tree in trees.items():
            for case in CASES:
                res[name, case] = median(lambda: in_process(tree, case, args.hull), args.repeat)
            res[name, "bclss figure --levels 3, bunny"] = median(lambda: figure_process(tree, tmp), args.repeat)
    goals = {"correct_symmetric, hull": 3.0, "bclss figure --levels 3, bunny": 2.0, "correct_optimize, hull": None}
    print(f"{'case':<36} {'ours':>9} {'before':>9} {'before/ours':>12}  goal")
    for case, goal in goals.items():
        ours = res["ours", case]
        before = res.get(("before", case))
        ratio = f"{before / ours:12.2f}" if before else f"{'-':>12}"
        bf = f"{before:9.3f}" if before else f"{'-':>9}"
        print(f"{case:<36} {ours:9.3f} {bf} {ratio}  {'>= %gx' % goal if goal else ''}")
    sym, opt = res["ours", "correct_symmetric, hull"], res["ours", "correct_optimize, hull"]
    print(f"correct_symmetric / correct_optimize (ours): {sym / opt:.2f} (goal <= 1)")


if __name__ == "__main__":
    main()
