"""Seconds for Table 1 from scratch and for the whole chart part of the tables.

Goals on the 2-core machine: `bclss-tables table1` from scratch < 8 s alone; the whole chart
generation for 5, 7..64 (both schemes, main and check resolution) < 150 s on 2 workers.
Wall time depends on what else runs on the machine, so CPU time is printed beside it, per
valence and in total.

No library computes shape charts. The peer in the same run is the direct method the
paper used: evaluate D on every sample of every segment at every (r, theta) cell
(``generator.shape_chart.brute_force_chart``), timed on a subset of chart columns at
the shipped resolution and extrapolated to the full chart, beside ours.

    python benchmarks/bench_charts.py [--valence 5,7-64] [--workers 2] [--no-table1] [--no-peer]

Where the time goes (cProfile / line_profiler, CPU seconds, valences 5, 7, 14, 19, 25, 40,
64, both schemes, k = 16 with chart + k = 24 check + mid-point boundaries, one process):

    before (full (samples, theta) root arrays)        49.0 s
      refinement rounds around the attaining samples  33.4  (68 %: 3-13 k points x 1440
                                                       angles of roots, min / argmin)
      grid roots, argmin / argmax, flags               7.8  (16 %)
      chart sign sets (np.add.at counting)             5.0  (10 %)
      SLSQP polish                                     1.5  (3 %)
      eigenstructure / ring nets / box spline          2.2  (4 %)
      mid-point boundaries (interpolation evidence)    1.2  (2.5 %)
    after                                             10.1 s  (4.9x less)
      refinement rounds                                3.9  (of which block bounds and exact
                                                       blocks 3.0, point evaluation 0.5)
      grid: block bounds, columns, per-triangle        1.9
      SLSQP polish (+ sorting its start points)        1.9  (unchanged)
      chart sign sets                                  1.5
      eigenstructure / ring nets / box spline          1.1
      mid-point boundaries                             0.3

Table 1 from scratch (n = 5, 7..14, bclss, k = 16, no chart; CPU seconds, one process):

    before  imports 0.7, box-spline solve 0.7, eigen set-up 0.4, grid 1.7,
            refinement rounds 17-22, polish 0.5-1           about 21-25 s cpu
    after   imports 0.7, box-spline solve 0.3, eigen set-up 0.35, grid 0.25,
            refinement rounds 1.7, polish 0.5               about 3.8 s cpu

(All figures measured while other jobs shared the 2 cores; CPU time, not wall time.)

What changed: per-angle extremes over the samples come from enclosures of r_lo / r_hi on
blocks of 24 angles (``generator.boundary_search``): only the (sample, block) pairs that can
attain an extreme (3-15 %) are evaluated, exactly, so the values are those of the full
arrays; the chart's sign sets share one root computation and are unions of half-lines
(running extremes) plus one difference array (np.bincount); the box-spline system is
assembled as rational rows directly. Same samples, same polish, same datasets.
"""

import argparse
import time

from generator.cli import parse_valences


def _one(n):
    from generator.chart_tables import chart_datasets

    t, c = time.perf_counter(), time.process_time()
    for scheme in ("bclss", "loop"):
        chart_datasets(n, scheme)
    return n, time.perf_counter() - t, time.process_time() - c


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--valence", default="5,7-64")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-table1", action="store_true", help="skip Table 1 from scratch")
    ap.add_argument("--no-peer", action="store_true", help="skip the brute-force peer")
    args = ap.parse_args()
    valences = parse_valences(args.valence, minimum=5)

    print(f"{'case':58s} {'ours':>18s}   {'goal / peer':s}")
    if not args.no_table1:
        t0, c0 = time.perf_counter(), time.process_time()
        from generator.table1 import format_table1, table1_from_scratch

        rows = table1_from_scratch()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(format_table1(rows))
        print(f"{'table 1 from scratch (incl. imports, symbolic set-up)':58s} {wall:6.1f} s ({cpu:5.1f} cpu)   goal < 8 s")

    if not args.no_peer:
        import numpy as np

        from generator.chart_tables import K_MAIN
        from generator.shape_chart import brute_force_chart, valence_chart

        for n in (7, 14):
            t = time.perf_counter()
            c = valence_chart(n, "bclss", k=K_MAIN)
            ours = time.perf_counter() - t
            cols = np.arange(0, c.chart_theta.size, c.chart_theta.size // 12)
            t = time.perf_counter()
            ref = brute_force_chart(n, "bclss", K_MAIN, c.chart_r, c.chart_theta[cols])
            peer = (time.perf_counter() - t) / cols.size * c.chart_theta.size
            agree = np.mean(ref == c.chart[:, cols])
            print(f"{f'n = {n}: chart + boundaries + polished bounds (bclss)':58s} {ours:6.2f} s"
                  f"{'':12s}   brute force {peer:.0f} s for the chart alone (x{peer / ours:.0f}), "
                  f"cells agree on the sampled columns: {agree:.4%}")

    t0 = time.perf_counter()
    from generator.build_tables import worker_pool

    cpu = 0.0
    with worker_pool(args.workers) as pool:
        for n, dt, dc in pool.map(_one, valences):
            cpu += dc
            print(f"{f'n = {n:2d}: bclss + loop, chart + check resolution':58s} {dt:6.2f} s ({dc:5.2f} cpu)")
    total = time.perf_counter() - t0
    print(f"{f'chart generation for {args.valence}, {args.workers} workers':58s} {total:6.1f} s ({cpu:5.1f} cpu)"
          f"   goal < 150 s wall")


if __name__ == "__main__":
    main()
