"""S_{a,b}: only d0/d3 change, measured limit displacement = SPEC formula, below eps."""

import numpy as np
import pytest

from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC, classify
from bclss_runtime.eigencoefficients import ring_coefficients
from bclss_runtime.rings import ring_groups
from bclss_runtime.errors import BclssError, MeshError, ParameterError
from bclss_runtime.limit import limit_positions
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import apply_correction_stencil, correct_symmetric, total_scale_factor



def _plain(V, F, a, b):
    """The plain BCLSS to the level of S_{a,b}: correct_symmetric numbers its output as
    subdivide does (one refinement carried down all levels)."""
    return subdivide(V, F, 1 + a + max(b, 1) - 1)


@pytest.mark.parametrize("a,b", [(0, 1), (1, 2), (0, 3)])
def test_limit_displacement_matches_telescoping_formula(bunny, tables, a, b):
    V, F = bunny
    V0 = V.copy()
    res = correct_symmetric(V, F, a=a, b=b, tables=tables)
    np.testing.assert_array_equal(V, V0)  # input untouched
    assert res.vertex.size > 0 and res.level == a + b
    Vp, Fp = _plain(V, F, a, b)
    np.testing.assert_array_equal(res.F, Fp)
    moved = limit_positions(res.V, res.F) - limit_positions(Vp, Fp)
    size = np.ptp(V, axis=0).max()
    np.testing.assert_allclose(moved[res.vertex], res.limit_displacement, rtol=0, atol=1e-12 * size)
    np.testing.assert_allclose(np.linalg.norm(moved[res.vertex], axis=1), res.displacement_bound, atol=1e-12 * size)
    after = classify(res.V, res.F, tables)
    rows = after.of(res.vertex)
    assert not (after.code[rows] == HYBRID).any()
    np.testing.assert_array_equal(after.code[rows], res.target)
    assert (res.alpha_T[res.target == ELLIPTIC] > 1).all()
    assert (res.alpha_T[res.target == HYPERBOLIC] < 1).all()


def test_eps_chooses_smallest_delay(bunny, tables):
    V, F = bunny
    r0 = correct_symmetric(V, F, a=0, b=1, tables=tables)
    eps = 0.3 * r0.displacement_bound.max()
    res = correct_symmetric(V, F, eps=eps, b=1, tables=tables)
    assert res.a >= 1 and res.displacement_bound.max() < eps
    worse = correct_symmetric(V, F, a=res.a - 1, b=1, tables=tables)
    assert worse.displacement_bound.max() >= eps
    Vp, Fp = _plain(V, F, res.a, 1)
    moved = limit_positions(res.V, res.F) - limit_positions(Vp, Fp)
    assert np.linalg.norm(moved[res.vertex], axis=1).max() < eps
    with pytest.raises(BclssError):
        correct_symmetric(V, F, a=0, eps=eps, tables=tables)


def test_stencil_changes_only_d0_and_d3(bunny, tables):
    V, F = bunny
    V1, F1 = subdivide(V, F, 1)
    c = classify(V1, F1, tables)
    rows = np.flatnonzero(c.valence >= 5)
    verts = c.vertex[rows]
    alpha = np.random.default_rng(0).uniform(0.5, 2.0, verts.size)
    V2, delta = apply_correction_stencil(V1, F1, verts, alpha)
    changed = np.flatnonzero((V2 != V1).any(axis=1))
    assert set(changed) <= set(verts)
    groups = ring_groups(mesh_connectivity(V1, F1))
    for n, g in groups.items():
        if n < 5 or n == 6:
            continue
        W = tables.get(n, "bclss", "W")
        d1 = ring_coefficients(V1[g.closed_rings()], W)
        d2 = ring_coefficients(V2[g.closed_rings()], W)
        scale = np.abs(d1).max()
        np.testing.assert_allclose(d2[:, [1, 2, 4, 5]], d1[:, [1, 2, 4, 5]], rtol=0, atol=1e-12 * scale)
        a = alpha[np.searchsorted(verts, g.vertex)]
        np.testing.assert_allclose(d2[:, 3], a[:, None] * d1[:, 3], rtol=1e-12, atol=1e-12 * scale)
        assert (np.abs(d2[:, 0] - d1[:, 0]).max(axis=1) > 0).any()


def test_b_zero_is_plain_bclss(bunny, tables):
    V, F = bunny
    res = correct_symmetric(V, F, a=0, b=0, tables=tables)
    Vp, Fp = subdivide(V, F, 1)
    np.testing.assert_array_equal(res.V, Vp)


def test_stencil_rejects_out_of_range_and_boundary_vertices(bunny):
    from bclss_runtime.mesh import remove_unreferenced_vertices

    V, F = bunny
    n = V.shape[0]
    for bad in (n, n + 5, -1):
        with pytest.raises(MeshError, match=rf"vertex {bad} is out of range"):
            apply_correction_stencil(V, F, [0, bad], [1.0, 1.0])
    V2, F2, _ = remove_unreferenced_vertices(V, F[10:])
    conn = mesh_connectivity(V2, F2)
    b = int(np.flatnonzero(conn.is_boundary_vertex)[0])
    inner = int(np.flatnonzero(~conn.is_boundary_vertex)[0])
    with pytest.raises(MeshError, match=rf"vertex {b} is a boundary vertex"):
        apply_correction_stencil(V2, F2, [inner, b], [0.5, 0.5])


@pytest.mark.parametrize("kw,name", [
    (dict(eps="1"), "eps"), (dict(eps=-1.0), "eps"), (dict(eps=np.nan), "eps"), (dict(eps=True), "eps"),
    (dict(a=-1), "a must"), (dict(a=1.5), "a must"), (dict(b=-1), "b must"), (dict(b="2"), "b must"),
    (dict(bounds="exact"), "bounds"), (dict(target="bogus"), "target"), (dict(target=None), "target"),
    (dict(margin=-0.5), "margin"), (dict(margin="0.02"), "margin"),
])
def test_bad_parameters_raise_parameter_error(bunny, tables, kw, name):
    V, F = bunny
    with pytest.raises(ParameterError, match=name):
        correct_symmetric(V, F, tables=tables, **kw)


def test_total_scale_factor_bad_parameters(tables):
    from bclss_runtime.chart_bounds import chart_bounds

    b = chart_bounds(tables, 7)
    h, th = np.array([[1.0, 0.5, 0.0]]), np.zeros(1)
    for kw, name in ((dict(target="bogus"), "target"), (dict(margin=-0.1), "margin"),
                     (dict(margin="x"), "margin")):
        with pytest.raises(ParameterError, match=name):
            total_scale_factor(h, th, b, **kw)


def _target_r(tables, valence, target, theta, bounds, margin=0.02):
    """The r each corrected vertex must land on (module docstring of symmetric_correction)."""
    from bclss_runtime.chart_bounds import chart_bounds

    out = np.empty(theta.size)
    for i, (n, t) in enumerate(zip(valence, target)):
        b = chart_bounds(tables, int(n))
        if bounds == "chart":
            out[i] = b.r_lo_at(theta[i:i + 1])[0] - margin if t == ELLIPTIC else b.r_hi_at(theta[i:i + 1])[0] + margin
        else:
            out[i] = b.r_min - margin if t == ELLIPTIC else b.r_max + margin
    return out


@pytest.fixture(scope="module")
def forced(bunny, tables):
    V, F = bunny
    return {(t, b): correct_symmetric(V, F, target=t, bounds=b, tables=tables)
            for t in ("nearest", "elliptic", "hyperbolic") for b in ("chart", "chart_free")}


@pytest.mark.parametrize("target", ["nearest", "elliptic", "hyperbolic"])
@pytest.mark.parametrize("bounds", ["chart", "chart_free"])
def test_targets_and_chart_free_bounds(forced, tables, target, bounds):
    """Every hybrid vertex of the level-1 bunny is corrected to the class asked for, and a
    fresh classification of the result finds it exactly at r_lo(theta) - margin /
    r_hi(theta) + margin (r_min - margin / r_max + margin for "chart_free"), theta kept."""
    res = forced[(target, bounds)]
    cls = res.classification
    np.testing.assert_array_equal(res.vertex, cls.vertex[cls.code == HYBRID])
    assert res.vertex.size == 20 and res.uncorrectable.size == 0
    if target != "nearest":
        assert (res.target == (ELLIPTIC if target == "elliptic" else HYPERBOLIC)).all()
    after = classify(res.V, res.F, tables)
    ra, rb = after.of(res.vertex), cls.of(res.vertex)
    np.testing.assert_array_equal(after.code[ra], res.target)
    want = _target_r(tables, res.valence, res.target, cls.theta[rb], bounds)
    np.testing.assert_allclose(after.r[ra], want, rtol=0, atol=4e-14)  # measured 9.3e-15
    np.testing.assert_allclose(after.theta[ra], cls.theta[rb], rtol=0, atol=1e-15)  # measured 0


def test_chart_free_bounds_move_further(forced):
    """r_min <= r_lo(theta) and r_max >= r_hi(theta): the chart-free targets need a larger
    factor towards elliptic and a smaller one towards hyperbolic, vertex by vertex."""
    for target, sign in (("elliptic", 1), ("hyperbolic", -1)):
        chart, free = forced[(target, "chart")], forced[(target, "chart_free")]
        np.testing.assert_array_equal(chart.vertex, free.vertex)
        assert (sign * (free.alpha_T - chart.alpha_T) >= 0).all()
        assert (sign * (free.alpha_T - chart.alpha_T) > 0).any()
        assert ((chart.alpha_T > 1) if sign > 0 else (chart.alpha_T < 1)).all()


def test_total_scale_factor_chart_free(tables):
    """use_chart=False: r' = rho/(rho + alpha_T h3) lands on r_min - margin or r_max + margin,
    the nearer of the two in |log alpha_T|; unreachable (h3 = 0) is NaN / -1."""
    from bclss_runtime.chart_bounds import chart_bounds

    b = chart_bounds(tables, 9)
    rng = np.random.default_rng(4)
    r = rng.uniform(b.r_min + 1e-3, b.r_max - 1e-3, 300)
    th = rng.uniform(0, 2 * np.pi, r.size)
    h = np.stack([1 - r, r * np.cos(th), r * np.sin(th)], axis=1) * rng.uniform(0.1, 10, (r.size, 1))
    h[0, 0] = 0.0
    alpha, code = total_scale_factor(h, th, b, margin=0.01, use_chart=False)
    assert np.isnan(alpha[0]) and code[0] == -1
    rho = np.hypot(h[1:, 1], h[1:, 2])
    r_new = rho / (rho + alpha[1:] * h[1:, 0])
    want = np.where(code[1:] == ELLIPTIC, b.r_min - 0.01, b.r_max + 0.01)
    np.testing.assert_allclose(r_new, want, rtol=0, atol=5e-16)  # measured 1.1e-16 (1 ulp)
    other = np.where(code[1:] == ELLIPTIC, b.r_max + 0.01, b.r_min - 0.01)
    alpha_other = rho * (1 - other) / (other * h[1:, 0])
    assert (np.abs(np.log(alpha[1:])) <= np.abs(np.log(alpha_other))).all()
    assert {ELLIPTIC, HYPERBOLIC} == set(code[1:].tolist())


def test_uncorrectable_large_valence_is_reported():
    """Valence 32 (r_lo = 0, r_hi = 1 for every theta, the stored chart hybrid everywhere):
    both hybrid vertices of a saddle-shaped cone are reported uncorrectable by id, and the
    result is the plain BCLSS step."""
    from .synthetic_meshes import saddle_cone

    V, F = saddle_cone(32)
    res = correct_symmetric(V, F)
    cls = res.classification
    np.testing.assert_array_equal(cls.vertex[cls.code == HYBRID], [0, 33])
    assert (cls.decided_by[cls.of([0, 33])] == 3).all()  # by the sampled chart
    np.testing.assert_array_equal(res.uncorrectable, [0, 33])
    assert res.vertex.size == 0
    np.testing.assert_array_equal(res.V, subdivide(V, F, 1)[0])
