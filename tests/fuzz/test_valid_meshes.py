"""Valid meshes of every kind, dtype and layout through the public functions.

Each call runs in a forked child (``isolation.run_isolated``: timeout, memory cap, inputs
checked unchanged). The results are checked against independent truth: a Loop step
written from the README's rules (``meshes.reference_loop_step``), face / vertex counts
from the Euler formula, the limit-point and limit-normal invariance under subdivision,
the geometry of convex shapes, set-based topology for classification.
"""

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from bclss_runtime.classification import DEGENERATE, ELLIPTIC, FLAT, HYBRID, HYPERBOLIC, UNSUPPORTED, classify
from bclss_runtime.limit import gauss_curvature, limit_normals, limit_positions
from bclss_runtime.mesh import coerce_mesh, mesh_connectivity, remove_unreferenced_vertices, validate_mesh, validated_rings
from bclss_runtime.subdivision import subdivide, subdivision_matrix

from . import meshes as M
from .invariants import defect, expect_ok, record_correct
from .isolation import run_isolated, shipped_tables
from .strategies import FUZZ, MeshCase, array_layouts, valid_meshes

pytestmark = pytest.mark.fuzz

SCHEMES = ("bclss", "loop")


def _counts(n, F, levels):
    """(vertices, faces) after ``levels`` steps: n + E per step, E' = 2E + 3m, m' = 4m."""
    E, m = len(M.unique_edges(F)), len(F)
    for _ in range(levels):
        n, E, m = n + E, 2 * E + 3 * m, 4 * m
    return n, m


def _is_oriented_manifold_faces(F, n):
    """Every directed edge at most once, indices in range (independent check)."""
    F = np.asarray(F)
    if F.min() < 0 or F.max() >= n:
        return False
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return len(np.unique(half, axis=0)) == len(half)


@FUZZ
@given(case=valid_meshes(allow_degenerate=True), data=st.data(), levels=st.integers(0, 2),
       scheme=st.sampled_from(SCHEMES))
def test_subdivide(case, data, levels, scheme):
    Vx, Fx, Vr, Fr, layout = data.draw(array_layouts(case.V, case.F))
    where = f"subdivide({layout}, levels={levels}, scheme={scheme!r}) on {case.name}"
    V1, F1 = expect_ok(run_isolated(subdivide, Vx, Fx, levels=levels, scheme=scheme), where, key="subdivide-valid")
    n1, m1 = _counts(len(Vr), Fr, levels)
    if V1.shape != (n1, 3) or F1.shape != (m1, 3) or V1.dtype != np.float64 or F1.dtype != np.int64:
        defect("subdivide-shape", f"{where}: got V {V1.shape} {V1.dtype}, F {F1.shape} {F1.dtype}; "
               f"wanted ({n1}, 3) float64 and ({m1}, 3) int64 (faces x4 per level)")
    if not _is_oriented_manifold_faces(F1, n1):
        defect("subdivide-topology", f"{where}: output faces out of range or a directed edge repeats")
    if levels == 0 and not (np.array_equal(V1, Vr) and np.array_equal(F1, Fr)):
        defect("subdivide-level0", f"{where}: levels=0 did not return the input values")
    if levels >= 1:
        R1, RF1, edges = M.reference_loop_step(Vr, Fr)
        first = expect_ok(run_isolated(subdivide, Vr, Fr, levels=1, scheme=scheme), where, key="subdivide-valid")
        rows = np.ones(len(R1), bool)
        if scheme == "bclss":  # only the spoke edges of modified vertices differ from Loop
            mod = M.bclss_modified(Fr, len(Vr))
            rows[len(Vr):] = mod[edges[:, 0]] ^ mod[edges[:, 1]]
            rows[len(Vr):] = ~rows[len(Vr):]
        scale = max(1.0, np.abs(Vr).max())
        err = np.abs(first[0][rows] - R1[rows]).max()
        # measured: <= 1.5e-15 relative over 150 full-size cases (summation order)
        if not np.array_equal(first[1], RF1) or err > 1e-14 * scale:
            defect("subdivide-rules", f"{where}: first level differs from Loop's rules (README) by {err:.3g} "
                   f"(faces equal: {np.array_equal(first[1], RF1)})")
        if levels == 1 and not (np.array_equal(V1, first[0]) and np.array_equal(F1, first[1])):
            defect("subdivide-layout", f"{where}: result differs from the same numbers as C float64/int64 arrays")
    record_correct()


@FUZZ
@given(case=valid_meshes(), data=st.data(), scheme=st.sampled_from(SCHEMES))
def test_subdivision_matrix(case, data, scheme):
    Vx, Fx, Vr, Fr, layout = data.draw(array_layouts(case.V, case.F))
    where = f"subdivision_matrix({layout}, scheme={scheme!r}) on {case.name}"
    S, F1 = expect_ok(run_isolated(subdivision_matrix, Vx, Fx, scheme=scheme), where, key="matrix-valid")
    n, E = len(Vr), len(M.unique_edges(Fr))
    if S.shape != (n + E, n):
        defect("matrix-shape", f"{where}: S has shape {S.shape}, wanted ({n + E}, {n})")
    rowsum = np.asarray(S.sum(axis=1)).ravel()
    if np.abs(rowsum - 1).max() > 2e-15:  # measured: <= 4.4e-16 (weights summing to 1 in float64)
        defect("matrix-rows", f"{where}: a row sums to {rowsum[np.argmax(np.abs(rowsum - 1))]!r}, wanted 1")
    V1, G1 = expect_ok(run_isolated(subdivide, Vr, Fr, levels=1, scheme=scheme), where, key="subdivide-valid")
    if not (np.array_equal(S @ Vr, V1) and np.array_equal(F1, G1)):
        defect("matrix-vs-subdivide", f"{where}: S @ V differs from subdivide(V, F)[0] by "
               f"{np.abs(S @ Vr - V1).max():.3g} (documented: exactly equal); faces equal: {np.array_equal(F1, G1)}")
    record_correct()


def _limit_invariance(fn, case, scheme, interior_only):
    """fn on the mesh and on its first subdivision agree at the old vertices."""
    V, F = case.V, case.F
    where = f"{fn.__name__}(V, F, scheme={scheme!r}) on {case.name}"
    L0 = expect_ok(run_isolated(fn, V, F, scheme=scheme), where, key=f"{fn.__name__}-valid")
    V1, F1 = expect_ok(run_isolated(subdivide, V, F, levels=1, scheme=scheme), where, key="subdivide-valid")
    L1 = expect_ok(run_isolated(fn, V1, F1, scheme=scheme), where + " after one step", key=f"{fn.__name__}-valid")
    if L0.shape != (len(V), 3) or L0.dtype != np.float64:
        defect(f"{fn.__name__}-shape", f"{where}: shape {L0.shape} {L0.dtype}, wanted ({len(V)}, 3) float64")
    rows = ~M.boundary_vertices(F, len(V)) if interior_only else np.ones(len(V), bool)
    return where, L0, L1[: len(V)], rows


@FUZZ
@given(case=valid_meshes(), scheme=st.sampled_from(SCHEMES))
def test_limit_positions(case, scheme):
    where, L0, L1, rows = _limit_invariance(limit_positions, case, scheme, interior_only=False)
    scale = max(1.0, np.abs(case.V).max())
    err = np.abs(L0 - L1).max()
    if not err <= 1e-14 * scale:  # measured: <= 1.8e-15 relative
        defect("limit-positions-invariance", f"{where}: limit points move by {err:.3g} after one subdivision step "
               "(a vertex's limit point is that of its subdivided mesh)")
    if scheme == "loop":  # the documented stencils, written out
        n = len(case.V)
        nb, bv = M.neighbours(case.F), M.boundary_vertices(case.F, n)
        bnb = {}
        for a, b in M.boundary_edges(case.F):
            bnb.setdefault(a, []).append(b)
            bnb.setdefault(b, []).append(a)
        ref = np.empty((n, 3))
        for v in range(n):
            if bv[v]:
                ref[v] = 2 / 3 * case.V[v] + (case.V[bnb[v][0]] + case.V[bnb[v][1]]) / 6
            else:
                k = len(nb[v])
                kappa = 1 / (3 / (8 * M.loop_beta(k)) + k)
                ref[v] = (1 - k * kappa) * case.V[v] + kappa * case.V[sorted(nb[v])].sum(axis=0)
        if np.abs(ref - L0).max() > 1e-14 * scale:  # measured: <= 1.0e-15 relative
            defect("limit-positions-stencil",
                   f"{where}: differs from the documented stencil by {np.abs(ref - L0).max():.3g}")
    record_correct()


def _collapsed_tetrahedron():
    V, F = M.tetrahedron()
    V[3] = V[1]  # a planar net: the limit surface lies in the plane of vertices 0, 1, 2
    n = np.cross(V[1] - V[0], V[2] - V[0])
    return MeshCase(V, F, "tetrahedron with vertex 3 moved onto vertex 1", True, generic=False,
                    plane_normal=n / np.linalg.norm(n))


@FUZZ
@given(case=valid_meshes(allow_degenerate=True, allow_planar=True), scheme=st.sampled_from(SCHEMES))
@example(case=_collapsed_tetrahedron(), scheme="loop")
def test_limit_normals(case, scheme):
    where, N0, N1, interior = _limit_invariance(limit_normals, case, scheme, interior_only=True)
    finite = np.isfinite(N0).all(axis=1)
    if (np.isnan(N0).any(axis=1) != ~finite).any() or np.isinf(N0).any():
        defect("limit-normals-values", f"{where}: a row is partly NaN or infinite (rows are unit vectors or NaN)")
    length = np.linalg.norm(N0[finite], axis=1)
    if finite.any() and np.abs(length - 1).max() > 1e-15:  # measured: <= 2.2e-16
        defect("limit-normals-unit", f"{where}: |N| - 1 up to {np.abs(length - 1).max():.3g}")
    if case.generic and not finite.all():
        defect("limit-normals-nan", f"{where}: NaN at vertices {np.flatnonzero(~finite)[:5].tolist()} of a mesh "
               "without folds or zero-area faces (documented: only where the limit surface is degenerate)")
    if case.plane_normal is not None and finite.any():
        off = np.abs(np.abs(N0[finite] @ case.plane_normal) - 1)
        # measured: <= 3e-16 where the tangents do not vanish; a tangent that vanishes up to
        # rounding gives an arbitrary direction (O(1) off), which must be NaN instead
        if off.max() > 1e-9:
            v = int(np.flatnonzero(finite)[np.argmax(off)])
            defect("limit-normals-planar", f"{where}: the control net is planar, but the normal of vertex {v} "
                   f"is {N0[v].round(4).tolist()}, {np.degrees(np.arccos(1 - off.max())):.3g} degrees off the "
                   "plane's normal; wanted +-the plane normal or NaN (documented: NaN where the tangents vanish)")
    if case.convex:
        L = expect_ok(run_isolated(limit_positions, case.V, case.F, scheme=scheme), where, key="limit_positions-valid")
        out = np.einsum("ij,ij->i", N0, L - case.centre)
        if not (out[finite] > 0).all():
            defect("limit-normals-orientation", f"{where}: normals point inward on a convex closed mesh at vertices "
                   f"{np.flatnonzero(finite & ~(out > 0))[:5].tolist()}")
    # a planar net is checked against its plane above: flattening can make a ring's tangents
    # nearly parallel, where the normal is ill-conditioned (measured: 9.1e-7 after one step
    # on a flattened tube with zero-area faces, both rows within 1e-9 of the plane normal)
    both = finite & np.isfinite(N1).all(axis=1) & interior & (case.plane_normal is None)
    err = np.abs(N0[both] - N1[both]).max() if both.any() else 0.0
    if err > 1e-11:  # measured: <= 1.2e-12 (cancellation in the tangent stencils on folded rings)
        defect("limit-normals-invariance", f"{where}: interior limit normals change by {err:.3g} after one step")
    record_correct()


@FUZZ
@given(case=valid_meshes(allow_degenerate=True))
def test_gauss_curvature(case):
    where = f"gauss_curvature(V, F) on {case.name}"
    K = expect_ok(run_isolated(gauss_curvature, case.V, case.F), where, key="gauss-valid")
    bv = M.boundary_vertices(case.F, len(case.V))
    if K.shape != (len(case.V),) or not np.isnan(K[bv]).all():
        defect("gauss-boundary", f"{where}: shape {K.shape}; boundary values {K[bv][:5]} (documented: NaN)")
    if case.generic and not np.isfinite(K[~bv]).all():
        defect("gauss-interior", f"{where}: non-finite curvature at interior vertices "
               f"{np.flatnonzero(~bv & ~np.isfinite(K))[:5].tolist()} of a mesh without zero-area faces")
    record_correct()


def _check_classification(cls, V, F, where):
    """Independent checks of a Classification: who is listed and what they may be."""
    n = len(V)
    want = M.non_regular_vertices(F, n)
    if not np.array_equal(cls.vertex, want):
        defect("classify-listing", f"{where}: lists vertices {cls.vertex[:8].tolist()}..., wanted the non-regular "
               f"ones {want[:8].tolist()}... ({len(cls.vertex)} vs {len(want)})")
    val, bv = M.valences(F, n)[want], M.boundary_vertices(F, n)[want]
    if not (np.array_equal(cls.valence, val) and np.array_equal(cls.boundary, bv)):
        defect("classify-topology", f"{where}: valences / boundary flags differ from the mesh's")
    code = np.asarray(cls.code)
    must_unsupported = bv | (val < 5) | (val > 64)
    if (code[must_unsupported] != UNSUPPORTED).any():
        defect("classify-unsupported", f"{where}: boundary / valence 3, 4 / > 64 vertices not 'unsupported'")
    decided = ~must_unsupported
    if (code[decided] == UNSUPPORTED).any():
        defect("classify-missing", f"{where}: vertices {cls.vertex[decided & (code == UNSUPPORTED)][:5].tolist()} "
               "of valence 5..64 reported unsupported with the shipped tables")
    ok = np.isin(code, (HYPERBOLIC, HYBRID, ELLIPTIC, FLAT, DEGENERATE, UNSUPPORTED))
    if not ok.all() or sum(cls.counts().values()) != len(cls):
        defect("classify-codes", f"{where}: codes outside the classes, or counts() do not add up")
    fin = np.isfinite(cls.normal).all(axis=1)
    if fin.any() and np.abs(np.linalg.norm(cls.normal[fin], axis=1) - 1).max() > 1e-15:  # measured: <= 2.2e-16
        defect("classify-normal", f"{where}: normals not of unit length")
    needs_note = np.isin(code, (FLAT, DEGENERATE, UNSUPPORTED))
    if any(not str(t) for t in cls.note[needs_note]):
        defect("classify-note", f"{where}: an unsupported / flat / degenerate vertex without a note")


@FUZZ
@given(case=valid_meshes(allow_degenerate=True, allow_planar=True), data=st.data())
def test_classify(case, data):
    Vx, Fx, Vr, Fr, layout = data.draw(array_layouts(case.V, case.F))
    where = f"classify({layout}) on {case.name}"
    cls = expect_ok(run_isolated(classify, Vx, Fx, tables=shipped_tables()), where, key="classify-valid")
    _check_classification(cls, Vr, Fr, where)
    planar = case.plane_normal is not None and np.array_equal(Vr, case.V)  # float16 / int V leave the plane
    if planar and np.isin(cls.code, (HYPERBOLIC, HYBRID, ELLIPTIC)).any():
        bad = cls.vertex[np.isin(cls.code, (HYPERBOLIC, HYBRID, ELLIPTIC))][:5].tolist()
        defect("classify-planar", f"{where}: a planar net classified curved at vertices {bad}; wanted flat / degenerate")
    # relabel vertices, shuffle faces, rotate their corners: the same class per vertex
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    perm = rng.permutation(len(Vr))
    inv = np.argsort(perm)
    F2 = inv[Fr][rng.permutation(len(Fr))]
    F2 = np.take_along_axis(F2, (np.arange(3)[None] + rng.integers(0, 3, (len(F2), 1))) % 3, axis=1)
    c2 = expect_ok(run_isolated(classify, Vr[perm], F2, tables=shipped_tables()), where + " relabelled",
                   key="classify-valid")
    old = perm[c2.vertex]
    order = np.argsort(old)
    same = np.asarray(c2.code)[order] == np.asarray(cls.code)
    # rounding differs with the ring's start (r moves by <= 8.2e-12, measured over 150 full-size
    # cases): exempt decisions within 5e-11 of a chart boundary
    close = ~(np.abs(np.asarray(cls.margin)) > 5e-11) & np.isin(cls.code, (HYPERBOLIC, HYBRID, ELLIPTIC))
    if not np.array_equal(old[order], cls.vertex) or not (same | close).all():
        bad = cls.vertex[~(same | close)][:5].tolist()
        defect("classify-relabel", f"{where}: classes change when vertices are renumbered and faces reordered "
               f"(vertices {bad})")
    record_correct()


@FUZZ
@given(case=valid_meshes(), data=st.data())
def test_mesh_functions(case, data):
    Vx, Fx, Vr, Fr, layout = data.draw(array_layouts(case.V, case.F))
    for fn in (coerce_mesh, validate_mesh):
        where = f"{fn.__name__}({layout}) on {case.name}"
        V, F = expect_ok(run_isolated(fn, Vx, Fx), where, key=f"{fn.__name__}-valid")
        if not (V.dtype == np.float64 and F.dtype == np.int64 and V.flags.c_contiguous and F.flags.c_contiguous
                and np.array_equal(V, Vr) and np.array_equal(F, Fr)):
            defect(f"{fn.__name__}-value", f"{where}: not the float64 / int64 C copies of the input")
        record_correct()
    where = f"remove_unreferenced_vertices({layout}) on {case.name}"
    V, F, kept = expect_ok(run_isolated(remove_unreferenced_vertices, Vx, Fx), where, key="remove-unreferenced-valid")
    if not (np.array_equal(V, Vr) and np.array_equal(F, Fr) and np.array_equal(kept, np.arange(len(Vr)))):
        defect("remove-unreferenced-value", f"{where}: changed a mesh without unreferenced vertices")
    record_correct()
    for fn in (mesh_connectivity, validated_rings):
        expect_ok(run_isolated(fn, Vx, Fx, reduce=lambda r: None), f"{fn.__name__}({layout}) on {case.name}",
                  key=f"{fn.__name__}-valid")
        record_correct()
