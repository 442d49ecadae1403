"""Opening the tables: time to first use, beside ``python -c "import numpy"`` in the same run.

Cases (each process case is a fresh interpreter, median of ``--repeat`` runs; wall time
and the child's CPU time, which is the steadier figure on a shared machine):

* ``import bclss_runtime`` as a process, beside ``python -c "import numpy"``.
* ``load_tables()`` cold: the first call in a fresh process (h5py import, header, root
  digest; no group read); goal < 50 ms. Reference: the same process reading every
  dataset (``read_all()``, what the format_version 1 reader did on every open).
* ``bclss classify <bundled bunny>`` as a whole process; goal < 1 s wall. Reference:
  ``python -c "import numpy"``.
* ``classify(V, F)`` on the bunny in process with ``tables=None`` (the cached tables)
  against the tables passed in, after one warm-up call each, calls interleaved
  (5 x ``--repeat`` each); goal: within 2x.

In-process figures are wall times (``time.perf_counter``) and, for the cold load, CPU
times (``time.process_time``) too.

Usage: ``python benchmarks/bench_tables.py [--repeat 7]``.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time

from bclss_runtime.bundled import data_path


def _child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _process(args, repeat):
    """Median wall and CPU seconds of running ``args`` as a fresh process; its last stdout line."""
    walls, cpus, out = [], [], ""
    for _ in range(repeat):
        c0, t0 = _child_cpu(), time.perf_counter()
        r = subprocess.run(args, capture_output=True, text=True, env=dict(os.environ, PYTHONWARNINGS="ignore"))
        walls.append(time.perf_counter() - t0)
        cpus.append(_child_cpu() - c0)
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(args)} failed:\n{r.stderr}")
        out = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    return statistics.median(walls), statistics.median(cpus), out


def _inner(step, repeat):
    """Median wall and CPU seconds of ``step`` timed inside a fresh process, after
    ``import bclss_runtime``."""
    code = ("import time, bclss_runtime; w, c = time.perf_counter(), time.process_time(); "
            f"{step}; print(time.perf_counter() - w, time.process_time() - c)")
    runs = [_process([sys.executable, "-c", code], 1)[2].split() for _ in range(repeat)]
    return (statistics.median(float(r[0]) for r in runs), statistics.median(float(r[1]) for r in runs))


def _median_calls(fns, repeat):
    """Median wall seconds of each function, calls interleaved (load drift hits both alike)."""
    for fn in fns:
        fn()  # warm-up: reads the groups, fills the cache
    times = [[] for _ in fns]
    for _ in range(repeat):
        for fn, out in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def _row(case, ours, ref, ref_name, goal):
    print(f"{case:<44} {ours * 1e3:9.1f} ms  {ref_name:<30} {ref * 1e3:9.1f} ms  {ours / ref:6.2f}x  {goal}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    R = args.repeat
    py = sys.executable
    bunny = str(data_path("bunny.obj"))
    script = os.path.join(os.path.dirname(py), "bclss")  # the installed entry point, if any
    bclss = [script] if os.path.isfile(script) else [
        py, "-c", "import sys; from bclss_runtime.cli import main; sys.exit(main(sys.argv[1:]))"]

    np_wall, np_cpu, _ = _process([py, "-c", "import numpy"], R)
    rt_wall, rt_cpu, _ = _process([py, "-c", "import bclss_runtime"], R)
    cold = _inner("bclss_runtime.load_tables()", R)
    eager = _inner("bclss_runtime.load_tables().read_all()", max(3, R // 2))
    cl_wall, cl_cpu, _ = _process(bclss + ["classify", bunny], R)

    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.classification import classify
    from bclss_runtime.table_file import load_tables

    V, F = bundled_mesh()
    tables = load_tables()
    t_none, t_passed = _median_calls([lambda: classify(V, F), lambda: classify(V, F, tables)], 5 * R)

    print(f"median of {R} runs; machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print(f"{'case':<44} {'ours':>12}  {'peer / reference':<30} {'':>12}  {'ratio':>7}  goal")
    _row("import bclss_runtime (process, wall)", rt_wall, np_wall, 'python -c "import numpy"', "numpy + package")
    _row("import bclss_runtime (process, CPU)", rt_cpu, np_cpu, 'python -c "import numpy"', "numpy + package")
    _row("load_tables() cold, in process (wall)", cold[0], eager[0], "load + read every dataset", "< 50 ms")
    _row("load_tables() cold, in process (CPU)", cold[1], eager[1], "load + read every dataset", "< 50 ms")
    _row("bclss classify bunny (process, wall)", cl_wall, np_wall, 'python -c "import numpy"', "< 1 s wall")
    _row("bclss classify bunny (process, CPU)", cl_cpu, np_cpu, 'python -c "import numpy"', "")
    _row("classify(V, F) bunny, tables=None", t_none, t_passed, "classify(V, F, tables)", "within 2x")


if __name__ == "__main__":
    main()
