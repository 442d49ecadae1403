"""Seconds per valence for the eigen part of the tables (issue: foundation).

Goal on the 2-core machine: valences 3..64 in under 30 s in total; the symbolic block
derivation happens once (closed forms), then each valence is a 40-digit evaluation.

    python benchmarks/bench_generate.py [--valence 3-64]
"""

import argparse
import time

from generator.cli import parse_valences


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--valence", default="3-64")
    args = ap.parse_args()
    t0 = time.perf_counter()
    from generator.eigenstructure import closed_forms
    from generator.eigen_tables import eigen_datasets

    closed_forms()
    t_sym = time.perf_counter() - t0
    print(f"symbolic block derivation (once for all n): {t_sym:.2f} s")
    total = t_sym
    for n in parse_valences(args.valence):
        t = time.perf_counter()
        for scheme in ("loop", "bclss"):
            eigen_datasets(n, scheme)
        dt = time.perf_counter() - t
        total += dt
        print(f"n = {n:3d}: {dt:6.3f} s (loop + bclss)")
    print(f"total: {total:.2f} s (goal < 30 s for 3..64)")


if __name__ == "__main__":
    main()
