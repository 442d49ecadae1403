"""Benchmark of the certified bounds (CPU seconds; the machine is shared, so wall time is noisy).

Prints, from one run:

1. one box evaluation (D at the centre and its gradient over the box, the mean-value test)
   in arb balls (python-flint), in mpmath's ``iv`` intervals, and per box in the float64
   interval arrays over a batch of 4096 boxes: the figures behind the choice of library;
2. per valence (BCLSS, default n = 5, 7..18): the certified r_min / r_max (the widths and box
   budget of ``bclss-tables certify``) and the monotone-row flags psi3_elliptic /
   psi45_hyperbolic, with boxes, depth and CPU seconds, beside the sampled computation of the
   same bounds (generator.shape_chart.valence_chart without the chart, the peer);
3. the checker (decode + re-prove every box, no search) over the same certificates.

Goals: certify under 10 minutes for n = 5, 7..18 on 2 cores, the checker under 1 minute. The
run is serial, so its CPU total bounds the time on 2 cores from above (the CLI's ``--workers 2``
splits the valences between two processes).

    python benchmarks/bench_certify.py [--valence 5,7-18] [--scheme bclss]
"""

import argparse
import time

import numpy as np


def _box_scalar(poly, tri, u, v, C, S, t, make):
    """D(alpha + t beta) at a box centre and its gradient over the box, in a scalar interval type."""
    from generator.curvature_enclosure import Dual, e_forms
    from generator.enclosures import DERIVS, MONOMIALS

    mono = [(int(a), int(b)) for a, b in MONOMIALS]
    lo, hi = poly.coeffs.lo[tri], poly.coeffs.hi[tri]

    def evaluate(x, y, order):
        px, py = [make(1, 1)], [make(1, 1)]
        for _ in range(4):
            px.append(px[-1] * x)
            py.append(py[-1] * y)
        m = [px[a] * py[b] for a, b in mono]
        out = []
        for i in range(5):
            d = {}
            for k, key in enumerate(DERIVS[:order]):
                acc = make(0, 0)
                for j in range(15):
                    acc = acc + make(lo[i, k, j], hi[i, k, j]) * m[j]
                d[key] = acc
            out.append(d)
        return out

    box = evaluate(u, v, 10)
    keys = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
    P = [{k: Dual(box[i][k], (box[i][(k[0] + 1, k[1])], box[i][(k[0], k[1] + 1)])) for k in keys} for i in range(5)]
    Z = {k: P[2][k] + (P[3][k] * C + P[4][k] * S) * t for k in keys}
    e, _ = e_forms(P[0], P[1], Z)
    g = e[0] * e[2] - e[1] * e[1]
    return g


def bench_one_box(poly):
    import mpmath
    from flint import arb

    from generator.certify import Boxes, test_boxes

    u0, v0, w = 0.2, 0.15, 1e-3
    res = {}
    makers = {
        "arb": (lambda a, b: arb(0.5 * (a + b), 0.5 * (b - a) if b > a else 0), arb),
        "mpmath iv": (lambda a, b: mpmath.iv.mpf([a, b]), None),
    }
    for name, (make, _) in makers.items():
        u, v = make(u0, u0 + w), make(v0, v0 + w)
        C, S = make(0.5, 0.5001), make(0.8, 0.8001)
        t = make(0.7, 0.7)
        t0 = time.process_time()
        k = 0
        while time.process_time() - t0 < 1.0:
            _box_scalar(poly, 1, u, v, C, S, t, make)
            k += 1
        res[name] = (time.process_time() - t0) / k
    N = 4096
    rng = np.random.default_rng(0)
    L = np.tile(np.array([[10, 10, 12, 0]]), (N, 1))
    i = np.stack([rng.integers(0, 2 ** 10, N), rng.integers(0, 2 ** 10, N), rng.integers(0, 2 ** 12, N),
                  np.zeros(N, np.int64)], axis=1)
    bx = Boxes(rng.integers(0, 12, N), L, i)
    test_boxes(poly, bx, "min", 0.6)
    t0 = time.process_time()
    test_boxes(poly, bx, "min", 0.6)
    res["float64 interval arrays (full box test, per box of 4096)"] = (time.process_time() - t0) / N
    return res


def main():
    from bclss_runtime.table_file import load_tables
    from generator.certificates import check_leaves, decode, roots_for
    from generator.certificate_tables import FLAG_BOXES, MAX_BOXES, WIDTHS
    from generator.bound_certificates import certify_bound
    from generator.table1 import outward
    from generator.certify import prove
    from generator.cli import parse_valences
    from generator.enclosures import patch_polynomials
    from generator.shape_chart import valence_chart

    ap = argparse.ArgumentParser()
    ap.add_argument("--valence", default="5,7-18")
    ap.add_argument("--scheme", default="bclss", choices=("bclss", "loop"))
    args = ap.parse_args()
    valences = [n for n in parse_valences(args.valence, 5) if n != 6]
    tables = load_tables()

    print("1. one box evaluation (n = 7), CPU seconds")
    for name, sec in bench_one_box(patch_polynomials(7, args.scheme)).items():
        print(f"   {name:58s} {sec * 1e3:9.3f} ms")

    print(f"\n2. certify ({args.scheme}) beside the sampled computation (valence_chart, chart=False)")
    print("    n  claim             enclosure                          width     boxes  depth  cert s  sampled s")
    proofs, total, total_s, w0 = [], 0.0, 0.0, time.perf_counter()
    for n in valences:
        t0 = time.process_time()
        valence_chart(n, args.scheme, chart=False)
        sampled = time.process_time() - t0
        total_s += sampled
        poly = patch_polynomials(n, args.scheme)
        for flag, kind in (("psi3_elliptic", "min"), ("psi45_hyperbolic", "max")):
            if not int(tables.get(n, args.scheme, flag)):
                continue
            t0 = time.process_time()
            res = prove(poly, kind, 0.0, max_boxes=FLAG_BOXES)
            sec = time.process_time() - t0
            total += sec
            if res.ok:
                proofs.append((n, kind, 0.0, res.tree))
            print(f"   {n:2d}  {flag:16s}  {'proven' if res.ok else 'NOT PROVEN':34s}  {'':7s}  {res.leaves:7d}"
                  f"  {res.depth:5d}  {sec:6.1f}")
        for kind in ("min", "max"):
            val = float(tables.get(n, args.scheme, f"r_{kind}"))
            if val in (0.0, 1.0):
                continue
            at = np.asarray(tables.get(n, args.scheme, f"r_{kind}_at"), dtype=float)
            t0 = time.process_time()
            c = certify_bound(n, args.scheme, kind, val, at, widths=WIDTHS, max_boxes=MAX_BOXES)
            sec = time.process_time() - t0
            total += sec
            proofs.append((n, kind, c.T, c.proof.tree))
            print(f"   {n:2d}  r_{kind:14s}  {outward(c.lower, c.upper)}  {c.upper - c.lower:.1e}"
                  f"  {c.proof.leaves:7d}  {c.proof.depth:5d}  {sec:6.1f}  {sampled if kind == 'min' else 0:9.1f}")
    print(f"   total certify {total:.1f} s CPU, {time.perf_counter() - w0:.1f} s wall with the sampled peer "
          f"(goal: under 600 s on 2 cores); sampled {total_s:.1f} s CPU")

    print("\n3. checker (decode + re-prove every box, no search)")
    t0, w0 = time.process_time(), time.perf_counter()
    boxes = 0
    for n, kind, T, tree in proofs:
        leaves = decode(tree, roots_for(kind))
        check_leaves(patch_polynomials(n, args.scheme), leaves, kind, T)
        boxes += len(leaves)
    print(f"   {boxes} boxes re-proven in {time.process_time() - t0:.1f} s CPU, {time.perf_counter() - w0:.1f} s wall "
          f"(goal: under 60 s)")


if __name__ == "__main__":
    main()
