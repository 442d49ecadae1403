"""Per-stage timings of classification and correction (issue 5).

(i) classify on the convex hull of ~1M random sphere points; (ii) correct_optimize on the
bundled bunny subdivided twice and on a 100k-vertex random hull (joint solve);
(iii) correct_symmetric on the bundled bunny, with the shipped tables.

No library classifies or corrects extraordinary vertices, so each stage is printed beside
the nearest work a peer does on the same mesh in the same run: libigl's discrete Gauss
curvature (igl.gaussian_curvature) for classification, and libigl's Loop subdivision
(igl.loop) to the level the correction ends at, with the ratio peer time / ours.

    python benchmarks/bench_correct.py [--points 1000000]
"""

import argparse
import time

import numpy as np
from scipy.spatial import ConvexHull

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.classification import classify
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import correct_symmetric
from bclss_runtime.table_file import load_tables


def sphere_hull(n, seed=0):
    P = np.random.default_rng(seed).normal(size=(n, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices.astype(np.int64)
    c = P[F].mean(axis=1)
    nrm = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, c) < 0
    F[flip] = F[flip][:, ::-1]  # outward
    return P, F


def timed(label, fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    timed.last = time.perf_counter() - t
    print(f"{label:<58} {timed.last:8.3f} s  (cpu {time.process_time() - c:.3f} s)")
    return out


def peer(label, fn):
    """Time a libigl call on the same input; print it with the ratio peer / ours."""
    ours = timed.last
    try:
        import igl
    except ImportError:
        print(f"    peer {label}: libigl not installed")
        return
    t = time.perf_counter()
    fn(igl)
    dt = time.perf_counter() - t
    print(f"    peer {label:<53} {dt:8.3f} s  (peer / ours = {dt / ours:.2f})")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--hull", type=int, default=100_000)
    args = ap.parse_args(argv)
    tables = load_tables()
    V, F = timed(f"hull of {args.points} sphere points (setup)", lambda: sphere_hull(args.points))
    c = timed(f"(i) classify, {V.shape[0]} vertices", lambda: classify(V, F, tables))
    peer("igl.gaussian_curvature (same mesh)", lambda igl: igl.gaussian_curvature(V, F))
    print(f"    {len(c)} listed, {int((c.valence >= 5).sum())} BCLSS-modified, counts {c.counts()}")
    B, FB = bundled_mesh()
    B2, FB2 = subdivide(B, FB, 2)
    r = timed(f"(ii) correct_optimize, bunny x2 ({B2.shape[0]} vertices)", lambda: correct_optimize(B2, FB2, tables=tables))
    peer(f"igl.loop, bunny x2, {max(r.level, 1)} level(s)", lambda igl: igl.loop(B2, FB2, max(r.level, 1)))
    print(f"    level {r.level}; {r.vertex.size} corrected, {int(r.success.sum())} non-hybrid after, "
          f"{int(r.exact.sum())} exact, {int(r.dropped_d0.sum())} d0 dropped")
    r = timed(f"(ii) correct_optimize, bunny ({B.shape[0]} vertices, default isolation)",
              lambda: correct_optimize(B, FB, tables=tables))
    peer(f"igl.loop, bunny, {max(r.level, 1)} level(s)", lambda igl: igl.loop(B, FB, max(r.level, 1)))
    print(f"    level {r.level}; {r.vertex.size} corrected, {int(r.success.sum())} non-hybrid after, "
          f"{int(r.exact.sum())} exact, {int(r.dropped_d0.sum())} d0 dropped")
    H, FH = sphere_hull(args.hull, seed=1)
    r = timed(f"(ii) correct_optimize, hull ({H.shape[0]} vertices, joint)", lambda: correct_optimize(H, FH, tables=tables))
    peer(f"igl.loop, hull, {max(r.level, 1)} level(s)", lambda igl: igl.loop(H, FH, max(r.level, 1)))
    print(f"    level {r.level}; {r.vertex.size} corrected, {int(r.success.sum())} non-hybrid after, "
          f"{int(r.exact.sum())} exact, {int((r.cluster >= 0).sum())} in clusters "
          f"({np.unique(r.cluster[r.cluster >= 0]).size}), {int(r.dropped_d0.sum())} d0 dropped; "
          f"after {r.after.counts()['hybrid']} hybrid")
    r = timed("(iii) correct_symmetric, bunny (a=0, b=1)", lambda: correct_symmetric(B, FB, tables=tables))
    peer(f"igl.loop, bunny, {max(r.level, 1)} level(s)", lambda igl: igl.loop(B, FB, max(r.level, 1)))
    print(f"    {r.vertex.size} corrected, max predicted limit displacement {r.displacement_bound.max():.3g}")
    r = timed("(iii) correct_symmetric, bunny (eps=1e-4, b=2)", lambda: correct_symmetric(B, FB, b=2, eps=1e-4, tables=tables))
    peer(f"igl.loop, bunny, {max(r.level, 1)} level(s)", lambda igl: igl.loop(B, FB, max(r.level, 1)))
    print(f"    a = {r.a}, level {r.level}, max bound {r.displacement_bound.max():.3g}")


if __name__ == "__main__":
    main()
