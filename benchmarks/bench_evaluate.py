"""Exact limit evaluation on the bunny against reaching the surface by subdividing, in one run.

Ours: ``bclss_runtime.evaluate`` at ``--points`` (default 1,000,000) random (face, u, v) of
the bundled bunny (902 faces), derivatives to order 2 (positions, first and second
derivatives, normals, Gauss and mean curvature), both schemes. Figures: CPU seconds (median of
``--repeat`` runs; the machine may be shared, so CPU time rather than wall time), evaluations
per second (wall seconds beside them), and the set-up alone (validation, isolation by
subdivision, classification: ``evaluate`` of 1 point).

Peers, on the same points: subdividing L levels (ours, and libigl's ``igl.loop`` if installed,
which uses Warren's weight: timing only) and then interpolating the level-L limit positions
linearly over the level-L triangle holding each point: its error against the exact values and
its time. The error falls by about 4 per level, so the level needed for our accuracy (1e-14) is
extrapolated from the last two levels and printed: far beyond any memory.

Isolation: 20 random points on an irregular mesh (the bunny subdivided twice, 14,432 faces,
with 3,000 random edge flips: thousands of adjacent extraordinary vertices), BCLSS: ours refines
the isolation region only (bclss_runtime.evaluation_levels); the peer is the same evaluation
refining the whole mesh (what the runtime did before), same run; the outputs must be equal bit
for bit.

Regular mesh: ``--points`` random points on a torus whose vertices all have valence 6 (1,920
faces), both schemes: ours evaluates each chunk of points in world coordinates (no eigen frame:
all its pieces are regular; bclss_runtime.evaluation_kernels); the peer is the same evaluation
with every chunk taking the eigen frame (what main did before), same run; the outputs must be
equal bit for bit. (On the bunny the chunks mix regular and eigen pieces and take the frame.)

Usage: ``python benchmarks/bench_evaluate.py [--points N] [--repeat 3] [--levels 5]``.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

import bclss_runtime.evaluation as evaluation
import bclss_runtime.evaluation_levels as evaluation_levels
from bclss_runtime import Mesh, bundled_mesh, evaluate, limit_positions, load_tables, subdivide
from bclss_runtime.evaluation import _CHILD_J, _CHILD_SHIFT

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tests.runtime.synthetic_meshes import flip_edges, torus  # noqa: E402  (the mesh builders the tests use)


_WALL = {}


def _cpu(fn, repeat):
    """Median CPU seconds of ``repeat`` calls and the last result; the median wall seconds of
    the same calls go to ``_WALL["last"]``."""
    times, walls, out = [], [], None
    for _ in range(repeat):
        t, w = time.process_time(), time.perf_counter()
        out = fn()
        times.append(time.process_time() - t)
        walls.append(time.perf_counter() - w)
    _WALL["last"] = statistics.median(walls)
    return statistics.median(times), out


def _descend(f, s, t, levels):
    """Level-L face and parameters of the points (vectorised; children 4f + c)."""
    f, s, t = f.copy(), s.copy(), t.copy()
    for _ in range(levels):
        w0 = 1 - s - t
        c = np.where(w0 >= 0.5, 0, np.where(s >= 0.5, 1, np.where(t >= 0.5, 2, 3)))
        J, sh = _CHILD_J[c], _CHILD_SHIFT[c]
        s, t = J[:, 0, 0] * s + J[:, 0, 1] * t + sh[:, 0], J[:, 1, 0] * s + J[:, 1, 1] * t + sh[:, 1]
        f = 4 * f + c
    return f, s, t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--levels", type=int, default=5)
    args = ap.parse_args()
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    tables = load_tables()
    rng = np.random.default_rng(0)
    N = args.points
    f = rng.integers(0, mesh.n_faces, N)
    u, v = rng.random(N), rng.random(N)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    try:
        import igl
    except ImportError:
        igl = None
    print(f"bunny: {mesh.n_vertices} vertices, {mesh.n_faces} faces; {N:,} random parameters; CPU seconds, "
          f"median of {args.repeat}")
    for scheme in ("bclss", "loop"):
        evaluate(mesh, None, f[:1000], u[:1000], v[:1000], scheme=scheme, tables=tables)  # warm the tables
        setup, _ = _cpu(lambda: evaluate(mesh, None, f[:1], u[:1], v[:1], scheme=scheme, tables=tables), args.repeat)
        cpu, e = _cpu(lambda: evaluate(mesh, None, f, u, v, scheme=scheme, tables=tables), args.repeat)
        wall = _WALL["last"]
        levels = ", ".join(f"{lv}: {c / N:.1%}" for lv, c in enumerate(np.bincount(e.level)))
        print(f"\n[{scheme}] ours: evaluate with derivatives (order 2): {cpu:.3f} s = {N / cpu:,.0f} evaluations/s "
              f"(wall {wall:.3f} s; set-up {setup:.3f} s; points by isolation level {levels})")
        e0, _ = _cpu(lambda: evaluate(mesh, None, f, u, v, derivatives=0, scheme=scheme, tables=tables), 1)
        print(f"    positions only: {e0:.3f} s = {N / e0:,.0f} evaluations/s (wall {_WALL['last']:.3f} s)")
        errs = []
        for L in range(1, args.levels + 1):
            t_sub, (VL, FL) = _cpu(lambda: subdivide(mesh, levels=L, scheme=scheme), 1)
            t_lim, lim = _cpu(lambda: limit_positions(VL, FL, scheme), 1)
            t_int = time.process_time()
            fl, s, t = _descend(f, u, v, L)
            tri = lim[FL[fl]]  # (N, 3, 3)
            approx = (1 - s - t)[:, None] * tri[:, 0] + s[:, None] * tri[:, 1] + t[:, None] * tri[:, 2]
            t_int = time.process_time() - t_int
            err = np.linalg.norm(approx - e.position, axis=1).max() / diag
            errs.append(err)
            peer = ""
            if igl is not None and scheme == "loop":
                t_igl, _ = _cpu(lambda: igl.loop(V, F, L), 1)
                peer = f"; peer igl.loop to level {L}: {t_igl:.3f} s (Warren's weight: another surface)"
            print(f"    subdivide to level {L} ({FL.shape[0]:,} faces) + limit stencil + linear interpolation: "
                  f"{t_sub + t_lim + t_int:.3f} s, max error {err:.1e} of the bounding-box diagonal{peer}")
        rate = errs[-1] / errs[-2]
        need = args.levels + np.log(1e-14 / errs[-1]) / np.log(rate)
        print(f"    error ratio per level {rate:.2f}: 1e-14 would need about level {need:.0f} "
              f"({mesh.n_faces * 4.0 ** need:.1e} faces)")
    if igl is None:
        print("\npeer igl.loop: libigl not installed")
    _isolation(args.repeat, tables)
    _regular(args.points, args.repeat, tables)


_FIELDS = ("position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature", "mean_curvature")


def _regular(N, repeat, tables):
    mesh = Mesh(*torus())
    rng = np.random.default_rng(1)
    f = rng.integers(0, mesh.n_faces, N)
    u, v = rng.random(N), rng.random(N)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    framed = evaluation.framed_pieces

    def every_chunk_framed(pieces):
        return np.ones(pieces.shape[0], dtype=bool)

    for scheme in ("bclss", "loop"):
        run = lambda: evaluate(mesh, None, f, u, v, scheme=scheme, tables=tables)  # noqa: E731
        run()  # warm
        cpu, wall, res = ([], []), ([], []), [None, None]
        for _ in range(repeat):  # interleaved: the machine's load falls on both alike
            for k, rule in enumerate((framed, every_chunk_framed)):
                evaluation.framed_pieces = rule
                try:
                    t, w = time.process_time(), time.perf_counter()
                    res[k] = run()
                    cpu[k].append(time.process_time() - t)
                    wall[k].append(time.perf_counter() - w)
                finally:
                    evaluation.framed_pieces = framed
        (ours_t, peer_t), (ours_w, peer_w) = ([statistics.median(x) for x in c] for c in (cpu, wall))
        same = all(getattr(res[0], k).tobytes() == getattr(res[1], k).tobytes() for k in _FIELDS)
        print(f"\n[regular torus, {scheme}] {N:,} points on {mesh.n_faces:,} faces (all valence 6): ours (world "
              f"coordinates) {ours_t:.3f} s = {N / ours_t:,.0f} evaluations/s (wall {ours_w:.3f} s); peer, every "
              f"chunk in the eigen frame: {peer_t:.3f} s (wall {peer_w:.3f} s); equal bit for bit: {same}")


def _isolation(repeat, tables):
    V, F = subdivide(*bundled_mesh("bunny"), 2, "loop")
    mesh = Mesh(V, flip_edges(F, np.random.default_rng(0), 3000))
    rng = np.random.default_rng(2)
    f = rng.integers(0, mesh.n_faces, 20)
    u, v = 0.5 * rng.random(20), 0.5 * rng.random(20)
    ours_t, ours = _cpu(lambda: evaluate(mesh, None, f, u, v, tables=tables), repeat)
    region = evaluation_levels.isolation_region
    evaluation_levels.isolation_region = lambda conn, faces, rings: np.arange(conn.faces.shape[0])
    try:
        whole_t, whole = _cpu(lambda: evaluate(mesh, None, f, u, v, tables=tables), repeat)
    finally:
        evaluation_levels.isolation_region = region
    same = all(np.array_equal(getattr(ours, k), getattr(whole, k), equal_nan=True)
               for k in ("position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature", "mean_curvature"))
    extraordinary = int((np.asarray(mesh.connectivity.valence) != 6).sum())
    print(f"\n[isolation, bclss] 20 points on {mesh.n_faces:,} faces ({extraordinary:,} extraordinary vertices), "
          f"levels up to {ours.level.max()}: ours (local region) {ours_t:.3f} s; peer, the whole mesh refined: "
          f"{whole_t:.3f} s; equal bit for bit: {same}")


if __name__ == "__main__":
    main()
