"""Seconds per valence for the eigen part of the tables (issue: foundation).

Goal on the 2-core machine: valences 3..64 in under 30 s in total; the symbolic block
derivation happens once (closed forms), then each valence is a 40-digit evaluation.
Peer in the same run: LAPACK's dense eigensolver (numpy.linalg.eig) on the same float A,
timed, with its eigenvalues compared to ours. It is much faster and its eigenvalues agree,
but it returns an arbitrary basis of the 3-fold eigenspace of mu (v3, v4, v5 mixed) and no
normalised left eigenvectors, which is why the tables use the Fourier closed forms.

    python benchmarks/bench_generate.py [--valence 3-64]
"""

import argparse
import time

import numpy as np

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
    from generator.local_net import two_ring_matrix

    total = peer_total = 0.0
    total += t_sym
    worst = 0.0
    for n in parse_valences(args.valence):
        t = time.perf_counter()
        data = [eigen_datasets(n, scheme) for scheme in ("loop", "bclss")]
        dt = time.perf_counter() - t
        total += dt
        A = [two_ring_matrix(n, scheme) for scheme in ("loop", "bclss")]
        t = time.perf_counter()
        ev = [np.sort(np.linalg.eig(a)[0].real)[::-1] for a in A]
        pt = time.perf_counter() - t
        peer_total += pt
        err = max(np.abs(e - d["eigenvalues"][0]).max() for e, d in zip(ev, data))
        worst = max(worst, err)
        print(f"n = {n:3d}: ours {dt:6.3f} s (loop + bclss, eigenvectors, W, W+ at 40 digits) | "
              f"numpy.linalg.eig {pt:6.4f} s, eigenvalue error {err:.1e}")
    print(f"total: ours {total:.2f} s (goal < 30 s for 3..64); numpy.linalg.eig {peer_total:.2f} s, "
          f"worst eigenvalue error {worst:.1e} (ours: exact closed forms rounded once)")


if __name__ == "__main__":
    main()
