"""Every finite scale gives the unscaled answer (coordinates times 1e-300 .. 1e300),
and a translation the untranslated one.

Scaling by a power of two is exact in floating point (as long as nothing over- or
underflows, which a correct implementation arranges), so at s = 2**k the classes must be
identical and the normals equal; at s = 10**k the results agree to rounding (classes
except within 5e-11 of a chart boundary). The unscaled call is the reference.
"""

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from bclss_runtime.classification import CLASS_NAMES, ELLIPTIC, FLAT, HYBRID, HYPERBOLIC, classify
from bclss_runtime.limit import gauss_curvature, limit_normals, limit_positions
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import correct_symmetric

from .invariants import defect, expect_ok, record_correct
from .isolation import run_isolated, shipped_tables
from . import meshes as M
from .strategies import FUZZ, MeshCase, decimal_scales, power_of_two_scales, valid_meshes

pytestmark = pytest.mark.fuzz

SCALES = st.one_of(power_of_two_scales(), decimal_scales())
SPHERE = MeshCase(*M.icosphere(1), "icosphere(1)", closed=True, generic=True, convex=True)
EXTREMES = [(1e100, "1e100"), (1e-100, "1e-100"), (2.0**300, "2**300"), (2.0**-300, "2**-300")]


def _extremes(test):
    """Explicit cases at the extremes (run in CI too, before the random ones)."""
    for scale in EXTREMES:
        test = example(case=SPHERE, scale=scale, scheme="bclss")(test)
    return test


def _summary(codes):
    return {CLASS_NAMES[c]: int(k) for c, k in enumerate(np.bincount(codes, minlength=len(CLASS_NAMES))) if k}


@FUZZ
@given(case=valid_meshes(), scale=SCALES, scheme=st.sampled_from(("bclss", "loop")))
@_extremes
def test_classify_any_scale(case, scale, scheme):
    s, label = scale
    where = f"classify(V * {label}, F, scheme={scheme!r}) on {case.name}"
    ref = expect_ok(run_isolated(classify, case.V, case.F, tables=shipped_tables(), scheme=scheme),
                    where + " (unscaled)", key="classify-valid")
    got = expect_ok(run_isolated(classify, case.V * s, case.F, tables=shipped_tables(), scheme=scheme),
                    where, key="classify-scale:error")
    same = np.asarray(got.code) == np.asarray(ref.code)
    if not label.startswith("2**"):
        decided = np.isin(ref.code, (HYPERBOLIC, HYBRID, ELLIPTIC))
        # rounding near a chart boundary: r moves by <= 5.7e-12 at 10**k (measured, |k| <= 60)
        same |= decided & ~(np.abs(np.asarray(ref.margin)) > 5e-11)
        same |= np.asarray(ref.code) == FLAT  # h = 0 exactly only without rounding
    if not same.all():
        bad = np.flatnonzero(~same)
        defect("classify-scale", f"{where}: {bad.size} of {len(ref)} classes change with the scale: "
               f"unscaled {_summary(ref.code[bad])}, scaled {_summary(got.code[bad])} "
               f"(first vertex {int(ref.vertex[bad[0]])}); wanted the unscaled classes at every finite scale")
    record_correct()


@FUZZ
@given(case=valid_meshes(), scale=SCALES, scheme=st.sampled_from(("bclss", "loop")))
@_extremes
def test_limit_normals_any_scale(case, scale, scheme):
    s, label = scale
    where = f"limit_normals(V * {label}, F, scheme={scheme!r}) on {case.name}"
    ref = expect_ok(run_isolated(limit_normals, case.V, case.F, scheme=scheme), where + " (unscaled)",
                    key="limit_normals-valid")
    got = expect_ok(run_isolated(limit_normals, case.V * s, case.F, scheme=scheme), where,
                    key="limit-normals-scale:error")
    fin = np.isfinite(ref).all(axis=1)
    gfin = np.isfinite(got).all(axis=1)
    length = np.linalg.norm(np.clip(got, -2.0, 2.0), axis=1)  # a unit normal is inside the clip
    if not np.array_equal(fin, gfin):
        defect("limit-normals-scale", f"{where}: NaN rows at {np.flatnonzero(fin != gfin)[:5].tolist()} differ "
               f"from the unscaled call ({int(fin.sum())} finite unscaled, {int(gfin.sum())} scaled)")
    if fin.any() and not np.abs(length[fin] - 1).max() <= 1e-15:  # measured unscaled: <= 2.2e-16
        worst = int(np.nanargmax(np.where(fin, np.abs(length - 1), -1)))
        defect("limit-normals-scale", f"{where}: normal of vertex {worst} has length {length[worst]!r} "
               f"(unscaled 1); wanted unit normals at every finite scale")
    err = np.abs(got[fin] - ref[fin]).max() if fin.any() else 0.0
    if err > 1e-10:  # measured: <= 1.2e-11 at 10**k, |k| <= 60 (cancellation on folded meshes)
        defect("limit-normals-scale", f"{where}: normals differ from the unscaled ones by {err:.3g}")
    record_correct()


def _relative_error(a, b):
    if np.size(b) == 0:
        return 0.0
    scale = max(np.abs(b).max(), np.finfo(float).tiny)
    return float(np.abs(a - b).max() / scale)


@FUZZ
@given(case=valid_meshes(), scale=SCALES, scheme=st.sampled_from(("bclss", "loop")))
def test_linear_maps_any_scale(case, scale, scheme):
    """subdivide and limit_positions are linear: f(s V) = s f(V)."""
    s, label = scale
    for fn, kw in ((subdivide, {"levels": 1}), (limit_positions, {})):
        where = f"{fn.__name__}(V * {label}, F, scheme={scheme!r}) on {case.name}"
        ref = expect_ok(run_isolated(fn, case.V, case.F, scheme=scheme, **kw), where + " (unscaled)",
                        key=f"{fn.__name__}-valid")
        got = expect_ok(run_isolated(fn, case.V * s, case.F, scheme=scheme, **kw), where, key=f"{fn.__name__}-scale")
        ref, got = (ref[0], got[0]) if isinstance(ref, tuple) else (ref, got)
        err = _relative_error(got / s, ref)
        if not err <= 2e-14:  # measured: 0 at 2**k (exact), <= 4.4e-15 at 10**k
            defect(f"{fn.__name__}-scale", f"{where}: f(sV)/s differs from f(V) by {err:.3g} (relative)")
        record_correct()


@FUZZ
@given(case=valid_meshes(), k=st.integers(-240, 240))
def test_gauss_curvature_scale(case, k):
    """K(s V) = K(V) / s**2 exactly for s = 2**k, while s**2 and 1/s**2 are representable."""
    s = 2.0**k
    where = f"gauss_curvature(V * 2**{k}, F) on {case.name}"
    ref = expect_ok(run_isolated(gauss_curvature, case.V, case.F), where + " (unscaled)", key="gauss-valid")
    got = expect_ok(run_isolated(gauss_curvature, case.V * s, case.F), where, key="gauss-scale")
    fin = np.isfinite(ref)
    # measured: 0 (exact) over 150 full-size cases
    if not np.array_equal(fin, np.isfinite(got)) or _relative_error(got[fin] * s * s, ref[fin]) > 1e-15:
        defect("gauss-scale", f"{where}: K(sV) s^2 differs from K(V) "
               f"(relative {_relative_error(got[fin] * s * s, ref[fin]):.3g})")
    record_correct()


def _bunny():
    from bclss_runtime.bundled import bundled_mesh

    return MeshCase(*bundled_mesh(), "bunny", closed=True, generic=False)


@FUZZ
@given(case=valid_meshes(families=("icosphere", "torus", "bipyramid", "fan_disc", "bunny"), allow_union=False),
       scale=power_of_two_scales())
@example(case=_bunny(), scale=(2.0**300, "2**300"))
@example(case=_bunny(), scale=(2.0**-300, "2**-300"))
def test_correct_symmetric_any_scale(case, scale):
    """The same vertices corrected, the corrected mesh scaled."""
    s, label = scale
    where = f"correct_symmetric(V * {label}, F) on {case.name}"
    ref = expect_ok(run_isolated(correct_symmetric, case.V, case.F, tables=shipped_tables()), where + " (unscaled)",
                    key="correct_symmetric-valid")
    got = expect_ok(run_isolated(correct_symmetric, case.V * s, case.F, tables=shipped_tables()), where,
                    key="correct-symmetric-scale:error")
    if not np.array_equal(got.vertex, ref.vertex) or not np.array_equal(got.uncorrectable, ref.uncorrectable):
        defect("correct-symmetric-scale", f"{where}: corrects vertices {got.vertex[:6].tolist()} "
               f"(uncorrectable {got.uncorrectable[:6].tolist()}); unscaled: {ref.vertex[:6].tolist()} "
               f"(uncorrectable {ref.uncorrectable[:6].tolist()})")
    if _relative_error(got.V / s, ref.V) > 2e-15:  # measured: <= 2.3e-16
        defect("correct-symmetric-scale", f"{where}: corrected mesh / s differs from the unscaled result by "
               f"{_relative_error(got.V / s, ref.V):.3g}")
    record_correct()


def _collapsed_ring(offset):
    """icosphere(0) x 100 with vertex 0 and its whole 1-ring moved onto one point."""
    V, F = M.icosphere(0)
    V = V * 100
    V[[0] + sorted(M.neighbours(F)[0])] = offset
    return MeshCase(V, F, f"icosphere(0) x 100, vertex 0 and its 1-ring moved onto {offset}", True, generic=False)


@FUZZ
@given(case=valid_meshes(allow_planar=True), shift=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
       scheme=st.sampled_from(("bclss", "loop")))
@example(case=_collapsed_ring([1.0, 2.0, 3.0]), shift=[65.0, 32.0, 76.0], scheme="bclss")
def test_classify_translation(case, shift, scheme):
    """Moving the mesh does not change its shape: the same classes (except within 1e-10 of a
    chart boundary: r moves by <= 2.1e-11 at shifts up to 100, measured over 400 cases)."""
    t = np.array(shift)
    where = f"classify(V + {t.tolist()}, F, scheme={scheme!r}) on {case.name}"
    ref = expect_ok(run_isolated(classify, case.V, case.F, tables=shipped_tables(), scheme=scheme),
                    where + " (unmoved)", key="classify-valid")
    got = expect_ok(run_isolated(classify, case.V + t, case.F, tables=shipped_tables(), scheme=scheme),
                    where, key="classify-translation:error")
    same = np.asarray(got.code) == np.asarray(ref.code)
    decided = np.isin(ref.code, (HYPERBOLIC, HYBRID, ELLIPTIC)) & np.isin(got.code, (HYPERBOLIC, HYBRID, ELLIPTIC))
    close = decided & ~(np.minimum(np.abs(ref.margin), np.abs(got.margin)) > 1e-10)
    if not (same | close).all():
        bad = np.flatnonzero(~(same | close))
        v = int(ref.vertex[bad[0]])
        defect("classify-translation", f"{where}: {bad.size} classes change when the mesh is moved: vertex {v} is "
               f"{ref.names[bad[0]]} (h = {ref.h[bad[0]]}) unmoved, {got.names[bad[0]]} (h = {got.h[bad[0]]}) moved")
    record_correct()
