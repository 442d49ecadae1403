"""Seconds per valence for eigenfunctions + chart + bounds at the shipped resolution.

Goals on the 2-core machine: `bclss-tables table1` from scratch < 20 s; the whole chart
generation for 5, 7..64 (both schemes, main and check resolution) < 3 minutes.

No library computes shape charts. The peer in the same run is the direct method the
paper used: evaluate D on every sample of every segment at every (r, theta) cell
(``generator.shape_chart.brute_force_chart``), timed on a subset of chart columns at
the shipped resolution and extrapolated to the full chart, beside ours.

    python benchmarks/bench_charts.py [--valence 5,7-64] [--workers 2]
"""

import argparse
import time

from generator.cli import parse_valences


def _one(n):
    from generator.chart_tables import chart_datasets

    t = time.perf_counter()
    for scheme in ("bclss", "loop"):
        chart_datasets(n, scheme)
    return n, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--valence", default="5,7-64")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    valences = parse_valences(args.valence, minimum=5)

    t0 = time.perf_counter()
    from generator.table1 import format_table1, table1_from_scratch

    rows = table1_from_scratch()
    print(format_table1(rows))
    print(f"table 1 from scratch (incl. symbolic set-up): {time.perf_counter() - t0:.1f} s (goal < 20 s)")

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
        per_col = (time.perf_counter() - t) / cols.size
        agree = np.mean(ref == c.chart[:, cols])
        print(f"n = {n}: ours {ours:.2f} s for chart + boundaries + polished bounds; brute force "
              f"{per_col:.2f} s per column -> {per_col * c.chart_theta.size:.0f} s for the "
              f"{c.chart_theta.size}-column chart alone (peer / ours = {per_col * c.chart_theta.size / ours:.0f}); "
              f"cells agree on the sampled columns: {agree:.4%}")

    t0 = time.perf_counter()
    from generator.build_tables import worker_pool

    with worker_pool(args.workers) as pool:
        for n, dt in pool.map(_one, valences):
            print(f"n = {n:2d}: {dt:5.2f} s (bclss + loop, chart + check resolution)")
    total = time.perf_counter() - t0
    print(f"chart generation for {args.valence}: {total:.1f} s wall with {args.workers} workers (goal < 180 s)")


if __name__ == "__main__":
    main()
