"""The corrections on random valid meshes, checked against what they promise.

``correct_symmetric``: the level and size of the result, the documented steps (plain
BCLSS where nothing is corrected; the stencil ``alpha p0 + (1 - alpha) mean(ring)`` at
the corrected vertices, with rings from our own topology), the corrected vertices end
in their target class (classified afresh), and the predicted limit-point displacement is
the one ``limit_positions`` measures. ``correct_optimize``: size, the fresh
classification agrees with ``after``, success means not hybrid, and exact solves keep
the limit points and normals of the extraordinary vertices.
"""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from bclss_runtime.classification import HYBRID, classify
from bclss_runtime.limit import limit_normals, limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import apply_correction_stencil, correct_symmetric

from . import meshes as M
from .invariants import defect, expect_ok, record_correct
from .isolation import run_isolated, shipped_tables
from .strategies import FUZZ, valid_meshes

pytestmark = pytest.mark.fuzz

# meshes with interior extraordinary vertices; small enough for 1 + a + b levels
WITH_EV = valid_meshes(families=("icosphere", "torus", "bipyramid", "fan_disc", "octahedron", "bunny", "bunny"),
                       allow_union=False, noise=0.3)


def _ring_mean(V, F, verts):
    nb = M.neighbours(F)
    return np.array([V[sorted(nb[v])].mean(axis=0) for v in verts]).reshape(-1, 3)


@FUZZ
@given(case=WITH_EV, a=st.integers(0, 1), b=st.integers(0, 2), target=st.sampled_from(("nearest", "elliptic", "hyperbolic")),
       bounds=st.sampled_from(("chart", "chart_free")), margin=st.sampled_from((0.0, 0.005, 0.02, 0.05)))
def test_correct_symmetric(case, a, b, target, bounds, margin):
    T = shipped_tables()
    where = (f"correct_symmetric(V, F, a={a}, b={b}, target={target!r}, bounds={bounds!r}, margin={margin}) "
             f"on {case.name}")
    res = expect_ok(run_isolated(correct_symmetric, case.V, case.F, a=a, b=b, target=target, bounds=bounds,
                                 margin=margin, tables=T), where, key="correct-symmetric-valid")
    level = 1 + a + max(b, 1) - 1
    if res.level != level or res.F.shape != (len(case.F) * 4**level, 3):
        defect("correct-symmetric-size", f"{where}: level {res.level}, {res.F.shape[0]} faces; wanted level {level}, "
               f"{len(case.F) * 4**level} faces")
    V1, F1 = subdivide(case.V, case.F, 1)
    cls = classify(V1, F1, tables=T)
    hyb = set(cls.vertex[cls.code == HYBRID].tolist())
    got = set(res.vertex.tolist()) | set(res.uncorrectable.tolist())
    if got != hyb or set(res.vertex.tolist()) & set(res.uncorrectable.tolist()):
        defect("correct-symmetric-vertices", f"{where}: corrected {sorted(res.vertex.tolist())[:6]} + uncorrectable "
               f"{sorted(res.uncorrectable.tolist())[:6]}; the level-1 hybrid vertices are {sorted(hyb)[:6]}")
    # correct_symmetric numbers its output as subdivide(V, F, level) does (one refinement
    # carried down all levels), so the plain BCLSS to the same level is the reference
    plain, Fp = (V1, F1) if a == 0 else subdivide(case.V, case.F, 1 + a)
    if b <= 1:  # one application (or none): plain BCLSS except the stencil at the corrected vertices
        other = np.ones(len(plain), bool)
        other[res.vertex] = False
        scale = max(1.0, np.abs(plain).max())
        want = plain.copy()
        if b == 1 and res.vertex.size:
            mean = _ring_mean(plain, Fp, res.vertex)
            want[res.vertex] = res.alpha[:, None] * plain[res.vertex] + (1 - res.alpha[:, None]) * mean
        err = np.abs(res.V - want).max()
        if not np.array_equal(res.F, Fp) or err > 2e-15 * scale:  # measured: <= 2.0e-16 relative
            defect("correct-symmetric-steps", f"{where}: differs from S_(a,b) done by hand (plain BCLSS, then "
                   f"alpha p0 + (1 - alpha) mean(ring)) by {err:.3g}")
    if res.vertex.size and b >= 1:
        after = classify(res.V, res.F, tables=T)
        rows = np.searchsorted(after.vertex, res.vertex)
        codes = after.code[rows]
        if margin >= 0.005 and not np.array_equal(codes, res.target):
            bad = np.flatnonzero(codes != res.target)
            defect("correct-symmetric-target", f"{where}: vertices {res.vertex[bad][:5].tolist()} are "
                   f"{[str(after.names[r]) for r in rows[bad][:5]]} after the correction; their target was "
                   f"{res.target[bad][:5].tolist()} (0 hyperbolic, 2 elliptic)")
        moved = limit_positions(res.V, res.F)[res.vertex] - limit_positions(V1, F1)[res.vertex]
        err = np.abs(moved - res.limit_displacement).max()
        if err > 5e-15 * max(1.0, np.abs(moved).max(), np.abs(case.V).max()):  # measured: <= 4.7e-16
            defect("correct-symmetric-displacement", f"{where}: limit points move by {np.abs(moved).max():.3g}, "
                   f"predicted limit_displacement differs by {err:.3g}")
    record_correct()


@FUZZ
@given(case=WITH_EV, steps=st.sampled_from(("auto", 1, 2)), target=st.sampled_from(("min_norm", "paper")),
       which=st.sampled_from(("nearest", "elliptic", "hyperbolic")))
def test_correct_optimize(case, steps, target, which):
    T = shipped_tables()
    where = f"correct_optimize(V, F, isolation_steps={steps!r}, target={target!r}, which={which!r}) on {case.name}"
    res = expect_ok(run_isolated(correct_optimize, case.V, case.F, isolation_steps=steps, target=target, which=which,
                                 tables=T), where, key="correct-optimize-valid")
    if (steps != "auto" and res.level != steps) or res.F.shape != (len(case.F) * 4**res.level, 3):
        defect("correct-optimize-size", f"{where}: level {res.level}, {res.F.shape[0]} faces")
    Vw, Fw = (case.V, case.F) if res.level == 0 else subdivide(case.V, case.F, res.level)
    if not np.array_equal(res.F, Fw):
        defect("correct-optimize-faces", f"{where}: faces differ from subdivide(V, F, {res.level})")
    fresh = classify(res.V, res.F, tables=T)
    rows = np.searchsorted(fresh.vertex, res.vertex)
    after_rows = np.searchsorted(res.after.vertex, res.vertex)
    if res.vertex.size and not np.array_equal(fresh.code[rows], res.after.code[after_rows]):
        defect("correct-optimize-after", f"{where}: classify() of the result disagrees with result.after")
    if (fresh.code[rows][res.success] == HYBRID).any():
        defect("correct-optimize-success", f"{where}: vertices marked success are still hybrid")
    ev = M.bclss_modified(case.F, len(case.V))
    exact_all = res.vertex.size and res.exact.all() and not res.dropped_d0.any()
    if exact_all:
        scale = max(1.0, np.abs(case.V).max())
        L0, L1 = limit_positions(Vw, Fw)[: len(case.V)][ev], limit_positions(res.V, res.F)[: len(case.V)][ev]
        N0, N1 = limit_normals(Vw, Fw)[: len(case.V)][ev], limit_normals(res.V, res.F)[: len(case.V)][ev]
        errs = np.abs(L0 - L1).max() / scale, np.nanmax(np.abs(N0 - N1)) if ev.any() else 0.0
        # measured: limit points <= 4.9e-16 relative, normals <= 1.1e-12 (README: 1e-15 on the bunny)
        if errs[0] > 5e-15 or errs[1] > 1e-11:
            defect("correct-optimize-exact", f"{where}: exact solves moved the limit points of the extraordinary "
                   f"vertices by {errs[0]:.3g} (relative) and their normals by {errs[1]:.3g}")
    record_correct()


@FUZZ
@given(case=valid_meshes(allow_union=False), data=st.data())
def test_apply_correction_stencil(case, data):
    interior = np.flatnonzero(~M.boundary_vertices(case.F, len(case.V)))
    assume(interior.size)
    verts = np.array(sorted(data.draw(st.sets(st.sampled_from(interior.tolist()), min_size=1, max_size=8))))
    alpha = np.array(data.draw(st.lists(st.floats(0.05, 2.0), min_size=len(verts), max_size=len(verts))))
    where = f"apply_correction_stencil(V, F, {verts.tolist()}, alpha) on {case.name}"
    Vn, delta = expect_ok(run_isolated(apply_correction_stencil, case.V, case.F, verts, alpha), where,
                          key="stencil-valid")
    mean = _ring_mean(case.V, case.F, verts)
    want = case.V.copy()
    want[verts] = alpha[:, None] * case.V[verts] + (1 - alpha[:, None]) * mean
    scale = max(1.0, np.abs(case.V).max())
    tol = 2e-15 * scale  # measured: <= 3.1e-16 relative
    if np.abs(Vn - want).max() > tol or np.abs(delta - (case.V[verts] - mean)).max() > tol:
        defect("stencil-value", f"{where}: differs from alpha p0 + (1 - alpha) mean(ring) by "
               f"{np.abs(Vn - want).max():.3g}")
    record_correct()
