"""Certified chart boundaries per theta cell: ``bclss-tables certify-cells`` and their checker.

For every ring cell c of a valence's theta grid (:func:`bclss_runtime.cell_bounds.ring_cells`:
the full-circle cells that the ring chart's symmetries map onto each other) the branch
and bound of :func:`generator.certify.prove`, with a t-range per theta cell, proves

- ``lo[c]``: D > 0 for every theta of the cell, every point of the spline ring and every
  r in [0, lo[c]] (kind "min", t = r/(1 - r) in [0, lo_T[c]]);
- ``hi[c]``: D < 0 for every theta of the cell, every point and every r in [hi[c], 1]
  (kind "max", s = (1 - r)/r in [0, hi_S[c]]).

One proof per valence and kind covers sector 0 of the ring (12 patches) with theta over
the whole circle, each theta cell with the range of its ring cell. Segment k of the ring
at theta is segment 0 at theta + 4 pi k/n, a cell of the same ring cell, so the ring cell's
claim holds on the whole ring at every theta of all its cells. Far from the chart
boundary one box covers many cells (it claims the largest range of the cells it meets);
near it boxes are split down to single cells.

Targets. ``lo = m - delta`` with m the smallest sampled r_lo of the ring cell (the table's
values at the ends of its cells and the boundaries computed the same way at a quarter,
half and three quarters of a step, :func:`sampled_extremes`) and ``delta`` the first of
:data:`DELTAS`; likewise ``hi = M + delta``. Where the proof fails at a box, the ring
cells that box meets take the next margin (or claim nothing) and the proof is redone.
Where the target leaves (0, 1) (r_lo = 0 or r_hi = 1 on the cell) or no proof closes,
nothing is claimed (lo = 0, hi = 1): r_lo >= 0 and r_hi <= 1 hold by definition.

Storage (tables/SCHEMA.md): ``bclss/cell_bounds/valence_NN/<scheme>/{grid, lo, hi}``
(read by the runtime) and ``bclss/cell_certificates/valence_NN/<scheme>/{lo_T, lo_scale,
lo_tree, hi_S, hi_scale, hi_tree}``: the ranges per ring cell (0: no claim), the t-scale
of the tree's dyadic t-boxes and the bisection tree over :func:`generator.certify.root_boxes`.
:func:`verify_cell_certificates` re-proves every box without a search and checks the
bounds against the ranges (in arb) and against the table's sampled r_lo / r_hi.
"""

import time

import numpy as np

from bclss_runtime.cell_bounds import BOUNDS_GROUP, PROOFS_GROUP, ring_cells

from .certificates import CertificateError, check_leaves, decode, stored_items
from .bound_certificates import proven_bound
from .certify import prove, root_boxes, theta_cells
from .enclosures import patch_polynomials

__all__ = ["DELTAS", "BOXES_PER_PROOF", "MAX_RETRIES", "sampled_extremes", "certify_cells",
           "cell_datasets", "certify_cell_datasets", "verify_cell_certificates"]

DELTAS = (1e-4, 1e-3, 1e-2)
"""Margins below the sampled r_lo (above the sampled r_hi) tried in turn per ring cell. The
sampled boundaries lie within 3.3e-6 of a finer sampling (tables/SCHEMA.md), so the
margin must exceed that; 1e-4 cost a quarter of the boxes 1e-5 needed (n = 8, with the
box tests of the morning of 2026-12-24: 208k instead of 797k) and gives up 0.03 % of the
proven area. It is also twice the runtime's
NEAR_BOUNDARY, so no certified vertex is flagged near a boundary."""
BOXES_PER_PROOF = 2_000_000
"""Box budget of one attempt (all cells of one valence and kind). The largest proof of the
shipped file has 157 000 leaves (n = 21, lower bounds); with the box tests of the morning of
2026-12-24 n = 16's upper bounds needed 469 000 and did not close within 600 000 tested boxes."""
MAX_RETRIES = 4
"""Attempts after the first, each widening the margin of the cells where the last failed
(and of their neighbours)."""
SAMPLE_OFFSETS = (0.25, 0.5, 0.75)
"""Fractions of a grid step where the boundaries are sampled inside each cell."""


def sampled_extremes(n, scheme, tables):
    """Per ring cell: the smallest sampled r_lo and the largest sampled r_hi.

    The samples are the table's r_lo / r_hi at the ends of every full-circle cell of the
    ring cell and the boundaries computed the same way (``valence_chart``, same samples and
    refinement, no polish) on the grid shifted by :data:`SAMPLE_OFFSETS` of a step.

    Returns
    -------
    lo_min, hi_max : (C,) float64 arrays
    grid : int
    """
    from .chart_tables import K_MAIN
    from .shape_chart import valence_chart

    theta = np.asarray(tables.get(n, scheme, "theta"), np.float64)
    G = theta.size
    cells, _ = ring_cells(n, G)
    lo = [np.asarray(tables.get(n, scheme, "r_lo"), np.float64)]
    hi = [np.asarray(tables.get(n, scheme, "r_hi"), np.float64)]
    lo.append(np.roll(lo[0], -1))  # the cell's right end
    hi.append(np.roll(hi[0], -1))
    step = 2 * np.pi / G
    for frac in SAMPLE_OFFSETS:
        c = valence_chart(n, scheme, k=K_MAIN, chart=False, polish=False, theta_offset=frac * step)
        if c.theta.size != G:
            raise ValueError(f"n = {n}: the chart's theta grid has {c.theta.size} angles, the table's {G}")
        lo.append(c.r_lo)
        hi.append(c.r_hi)
    lo_full, hi_full = np.min(lo, axis=0), np.max(hi, axis=0)
    return lo_full[cells].min(axis=1), hi_full[cells].max(axis=1), G


def _bound_of(kind, target):
    """(range, proven bound) for a target bound: t = b/(1-b) (min) or s = (1-b)/b (max)."""
    rng = float(target / (1.0 - target)) if kind == "min" else float((1.0 - target) / target)
    return rng, proven_bound(kind, rng)


def _certify_kind(poly, kind, n, samp, grid, deltas, log):
    """Prove one kind over the whole circle, every cell with its own range.

    One proof (:func:`generator.certify.prove` with a range per cell) over the 12 root
    boxes. When it fails at a box, the ring cells of the cells that box meets (and their
    neighbours) widen their margin to the next of ``deltas``, or claim nothing (after the
    last margin, or when the box is stuck below half their ranges, where no margin helps),
    and the proof is redone, at most :data:`MAX_RETRIES` times; then nothing is claimed.

    Returns
    -------
    T : (G,) float64
        Per cell its proven range (-1: no claim).
    tree : (K,) uint8; leaves : int; used : (C,) float64 (the margin, NaN: no claim);
    scale : float (the t-scale, a power of two >= every range); attempts : int
    """
    cells, cell_of = ring_cells(n, grid)
    step = np.zeros(len(cells), np.int64)  # index into deltas per ring cell; -1: no claim

    def ranges():
        T = np.full(len(cells), -1.0)
        for c in range(len(cells)):
            if step[c] >= 0:
                b = samp[c] - deltas[step[c]] if kind == "min" else samp[c] + deltas[step[c]]
                if 0.0 < b < 1.0:
                    T[c] = _bound_of(kind, b)[0]
                else:
                    step[c] = -1
        return T

    T_ring = ranges()
    scale = 2.0 ** np.ceil(np.log2(T_ring.max())) if (T_ring > 0).any() else 1.0  # fixed: exact t-ends
    attempts, res = 0, None
    while (T_ring > 0).any() and attempts <= MAX_RETRIES:
        attempts += 1
        res = prove(poly, kind, T_ring[cell_of], max_boxes=BOXES_PER_PROOF, t_scale=scale)
        if res.ok:
            used = np.where(step >= 0, np.asarray(deltas)[np.maximum(step, 0)], np.nan)
            return T_ring[cell_of], res.tree, res.leaves, used, scale, attempts
        _, Lb, ib = res.failed_box
        first, last = theta_cells(Lb[2], ib[2], grid)
        hit = np.unique(cell_of[np.arange(first[0], last[0] + 1)])
        # stuck far below the ranges (t < half of them): no margin helps, claim nothing there
        claimed = T_ring[hit][T_ring[hit] > 0]
        at_zero = res.failure.startswith("undecided") and scale * (ib[3] + 1) / 2.0 ** Lb[3] < 0.5 * claimed.min()
        hit = np.unique(np.clip(np.concatenate([hit - 1, hit, hit + 1]), 0, len(cells) - 1))
        if log is not None:
            log(f"n = {n} {kind}: attempt {attempts} failed ({res.failure}); ring cells {hit.tolist()[:8]}"
                f"{'...' if hit.size > 8 else ''} {'claim nothing' if at_zero else 'widen their margin'}")
        for c in hit:
            step[c] = -1 if at_zero or step[c] < 0 or step[c] + 1 >= len(deltas) else step[c] + 1
        T_ring = ranges()
    if log is not None and res is not None and (T_ring > 0).any():
        log(f"n = {n} {kind}: NOT CERTIFIED after {attempts} attempts ({res.failure})")
    G = len(cell_of)
    return np.full(G, -1.0), np.zeros(0, np.uint8), 0, np.full(len(cells), np.nan), scale, attempts


def certify_cells(n, scheme, tables, kinds=("min", "max"), deltas=DELTAS, log=None):
    """Proven per-cell bounds of one valence.

    Returns
    -------
    result : dict
        ``grid``; per kind ("min" -> lo, "max" -> hi): ``bound`` (C,) per ring cell,
        ``range`` (G,) per full-circle cell (0: no claim), ``tree`` (K,) uint8, ``scale``
        (the t-scale of the tree), ``delta`` (C,) (the margin used; NaN where nothing is
        claimed), ``leaves``, ``attempts``, ``cpu``, ``sampled`` (C,).
    """
    lo_s, hi_s, G = sampled_extremes(n, scheme, tables)
    poly = patch_polynomials(n, scheme)
    cells, _ = ring_cells(n, G)
    out = {"grid": G}
    for kind in kinds:
        t0 = time.process_time()
        samp = lo_s if kind == "min" else hi_s
        T, tree, leaves, used, scale, attempts = _certify_kind(poly, kind, n, samp, G, deltas, log)
        claim = (T[cells] > 0).all(axis=1)
        bound = np.full(len(cells), 0.0 if kind == "min" else 1.0)
        for c in np.flatnonzero(claim):
            bound[c] = proven_bound(kind, T[cells[c, 0]])  # one range per ring cell
        out[kind] = dict(bound=bound, range=np.where(T > 0, T, 0.0), tree=tree, delta=used, leaves=leaves,
                         scale=scale, attempts=attempts, cpu=time.process_time() - t0, sampled=samp)
    return out


def cell_datasets(n, scheme, result):
    """Datasets (full path -> (data, attributes)) of one valence from :func:`certify_cells`."""
    pb = f"{BOUNDS_GROUP}/valence_{n:02d}/{scheme}"
    pc = f"{PROOFS_GROUP}/valence_{n:02d}/{scheme}"
    G = result["grid"]
    cells, _ = ring_cells(n, G)
    d = {f"{pb}/grid": (np.int64(G), {"meaning": "theta cells 2 pi [m, m+1]/grid of the full circle"})}
    for kind, name, rname, claim in (("min", "lo", "lo_T", "D > 0 for t = r/(1-r) in [0, lo_T]"),
                                     ("max", "hi", "hi_S", "D < 0 for s = (1-r)/r in [0, hi_S]")):
        k = result[kind]
        margins = k["delta"][np.isfinite(k["delta"])]
        d[f"{pb}/{name}"] = (k["bound"], {
            "meaning": ("per ring cell: every r <= lo is elliptic at every theta of the cell (0: nothing claimed)"
                        if kind == "min" else
                        "per ring cell: every r >= hi is hyperbolic at every theta of the cell (1: nothing claimed)"),
            "cells_proven": int(margins.size), "cells": int(k["bound"].size),
            "margins_used": ", ".join(f"{m:g}: {int((margins == m).sum())} cells" for m in np.unique(margins))})
        d[f"{pc}/{rname}"] = (k["range"][cells[:, 0]], {
            "meaning": f"per ring cell, on each of its theta cells: {claim} (0: no claim)"})
        d[f"{pc}/{name}_scale"] = (np.float64(k["scale"]), {"meaning": "the tree's t-boxes are dyadic parts of "
                                                                       "[0, scale]"})
        d[f"{pc}/{name}_tree"] = (k["tree"], {
            "meaning": "bisection tree over the 12 root boxes (generator.certify.root_boxes), every theta cell "
                       "with its own range (generator.certify.test_boxes)",
            "leaves": int(k["leaves"]), "attempts": int(k["attempts"]), "cpu_seconds": round(float(k["cpu"]), 1)})
    return d


def _job(job):
    n, scheme, path, kinds = job
    from bclss_runtime.table_file import load_tables

    t0 = time.process_time()
    res = certify_cells(n, scheme, load_tables(path), kinds)
    parts = []
    for kind, name in (("min", "lo"), ("max", "hi")):
        if kind in res:
            k = res[kind]
            claim = np.isfinite(k["delta"])
            parts.append(f"{name}: {int(claim.sum())}/{claim.size} cells proven, {k['leaves']} boxes, "
                         f"{k['attempts']} attempt{'s' if k['attempts'] != 1 else ''}, {k['cpu']:.1f} s")
    return n, res, f"n = {n:2d} {scheme}: " + "; ".join(parts) + f" [{time.process_time() - t0:.1f} s]"


def certify_cell_datasets(valences, path, scheme="bclss", workers=1, log=print):
    """Cell certificates of the given valences (a process pool with ``workers`` > 1).

    The lower bounds are tried for every valence whose r_lo is not 0 everywhere, the upper
    ones where r_hi is not 1 everywhere (sampled: the table's ``r_min`` > 0, ``r_max`` < 1).
    """
    from bclss_runtime.table_file import load_tables

    tables = load_tables(path)
    jobs = []
    for n in valences:
        kinds = tuple(k for k, name, trivial in (("min", "r_min", 0.0), ("max", "r_max", 1.0))
                      if float(tables.get(n, scheme, name)) != trivial)
        if kinds:
            jobs.append((n, scheme, str(path), kinds))
    datasets = {}

    def collect(results):
        for n, res, line in results:  # in order, each as soon as it is done
            datasets.update(cell_datasets(n, scheme, _complete(res)))
            log(line)

    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            collect(ex.map(_job, jobs))
    else:
        collect(map(_job, jobs))
    return datasets


def _complete(res):
    """Give a valence without one of the kinds its trivial bounds (nothing claimed)."""
    C = next(res[k]["bound"].size for k in ("min", "max") if k in res)
    for kind, trivial in (("min", 0.0), ("max", 1.0)):
        if kind not in res:
            res[kind] = dict(bound=np.full(C, trivial), range=np.zeros(C), tree=np.zeros(0, np.uint8),
                             delta=np.full(C, np.nan), leaves=0, cpu=0.0, sampled=None, scale=1.0, attempts=0)
    return res


def verify_cell_certificates(tables, log=print, workers=1):
    """Re-prove every stored cell certificate (no search) and check the bounds.

    Parameters
    ----------
    tables : Tables
    log : callable
        Receives one line per valence.
    workers : int
        Processes (> 1: a pool over the valences, each worker opening ``tables.path``).

    Returns
    -------
    count : int
        Ring cells whose bounds were re-proven (lower and upper counted separately).

    Raises
    ------
    CertificateError
        The first claim that fails, named (valence, kind, cell).
    """
    keys = list(stored_items(tables, BOUNDS_GROUP))
    if workers > 1 and keys:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            results = list(ex.map(_verify_job, [(str(tables.path), k) for k in keys]))
    else:
        results = [_verify_valence(tables, *k) for k in keys]
    for _, line in results:
        log(line)
    return sum(c for c, _ in results)


def _verify_job(job):
    from bclss_runtime.table_file import load_tables

    path, key = job
    return _verify_valence(load_tables(path), *key)


def _verify_valence(tables, vkey, scheme):
    """(cells checked, summary line) of one valence; CertificateError at the first failure."""
    n = int(vkey.split("_")[1])
    pb, pc = f"{BOUNDS_GROUP}/{vkey}/{scheme}", f"{PROOFS_GROUP}/{vkey}/{scheme}"
    where = f"n = {n} {scheme} cells"
    t0 = time.process_time()
    G = int(tables.dataset(f"{pb}/grid"))
    cells, cell_of = ring_cells(n, G)
    theta = np.asarray(tables.get(n, scheme, "theta"))
    if theta.size != G:
        raise CertificateError(f"{where}: {G} cells, but the chart's theta grid has {theta.size} angles")
    poly = patch_polynomials(n, scheme)
    counts = []
    for kind, name, rname, sname in (("min", "lo", "lo_T", "r_lo"), ("max", "hi", "hi_S", "r_hi")):
        bound = np.asarray(tables.dataset(f"{pb}/{name}"), np.float64)
        for item in (rname, f"{name}_scale", f"{name}_tree"):
            if not tables.has_dataset(f"{pc}/{item}"):
                raise CertificateError(f"{where}: {pb}/{name} has no proof ({pc}/{item} is missing)")
        rng = np.asarray(tables.dataset(f"{pc}/{rname}"), np.float64)
        scale = float(tables.dataset(f"{pc}/{name}_scale"))
        tree = tables.dataset(f"{pc}/{name}_tree")
        claims = bound > 0 if kind == "min" else bound < 1
        if rng.shape != bound.shape:
            raise CertificateError(f"{where}: {rname} has {rng.size} entries, {name} {bound.size}")
        for c in np.flatnonzero(claims):
            if not rng[c] > 0:
                raise CertificateError(f"{where}: {name}[{c}] = {bound[c]!r} claims a bound without a range")
            proven = proven_bound(kind, rng[c])
            if (kind == "min" and bound[c] > proven) or (kind == "max" and bound[c] < proven):
                raise CertificateError(f"{where}: {name}[{c}] = {bound[c]!r} is not what its range "
                                       f"{rname} = {rng[c]!r} proves ({proven!r})")
        if (rng > 0).any():
            if not scale >= rng.max():
                raise CertificateError(f"{where}: {name}_scale = {scale!r} is below the largest range")
            ranges = np.where(rng > 0, rng, -1.0)[cell_of]
            check_leaves(poly, decode(tree, root_boxes()), kind, ranges, t_scale=scale)
        elif np.asarray(tree).size:
            raise CertificateError(f"{where}: {name}_tree has {np.asarray(tree).size} bytes but no range")
        samp = np.asarray(tables.get(n, scheme, sname), np.float64)
        ends = np.concatenate([samp[cells], samp[(cells + 1) % G]], axis=1)
        bad = (bound > ends.min(axis=1)) if kind == "min" else (bound < ends.max(axis=1))
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            raise CertificateError(f"{where}: the table's sampled {sname} contradicts the proven {name}[{c}] = "
                                   f"{bound[c]!r} (a sample of the cell lies {'below' if kind == 'min' else 'above'})")
        counts.append(int(claims.sum()))
    line = (f"{where}: {counts[0]} lower and {counts[1]} upper bounds of {len(cells)} cells verified "
            f"({time.process_time() - t0:.1f} s)")
    return sum(counts), line
