"""S_{a,b}: only d0/d3 change, measured limit displacement = SPEC formula, below eps."""

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC, classify
from bclss_runtime.eigencoefficients import ring_coefficients
from bclss_runtime.rings import ring_groups
from bclss_runtime.errors import BclssError, MeshError, ParameterError
from bclss_runtime.limit import limit_positions
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import apply_correction_stencil, correct_symmetric, total_scale_factor

from .synthetic_tables import chart_tables


@pytest.fixture(scope="module")
def tables():
    return chart_tables()


@pytest.fixture(scope="module")
def bunny():
    return bundled_mesh()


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
