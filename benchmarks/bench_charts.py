"""Seconds per valence for eigenfunctions + chart + bounds at the shipped resolution.

Goals on the 2-core machine: `bclss-tables table1` from scratch < 20 s; the whole chart
generation for 5, 7..64 (both schemes, main and check resolution) < 3 minutes.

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

    t0 = time.perf_counter()
    from generator.build_tables import worker_pool

    with worker_pool(args.workers) as pool:
        for n, dt in pool.map(_one, valences):
            print(f"n = {n:2d}: {dt:5.2f} s (bclss + loop, chart + check resolution)")
    total = time.perf_counter() - t0
    print(f"chart generation for {args.valence}: {total:.1f} s wall with {args.workers} workers (goal < 180 s)")


if __name__ == "__main__":
    main()
