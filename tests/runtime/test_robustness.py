"""Faults the fuzzing run found, each fixed: scale, tables without charts, the Mesh object,
valences the tables cannot correct."""

import numpy as np
import pytest

from bclss_runtime.classification import CLASS_NAMES, classify
from bclss_runtime.errors import MeshError, ParameterError, TableError
from bclss_runtime.limit import limit_normals
from bclss_runtime.mesh import Mesh


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e-100, 1e-77, 1e77, 1e100, 1e200, 1e300])
def test_classes_and_normals_at_every_scale(bunny, scale):
    V, F = bunny
    ref = classify(V, F)
    got = classify(V * scale, F)
    np.testing.assert_array_equal(got.code, ref.code)  # before the fix: all flat / degenerate
    # V * scale rounds each coordinate; r and theta follow to the cancellation in h
    # (measured, worst over these scales: 1.2e-13 in r, 3.0e-12 in theta; the same as a
    # 1-ulp perturbation of V at scale 1 gives: the conditioning of h, not the scale)
    np.testing.assert_allclose(got.r, ref.r, rtol=0, atol=3e-13)
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=8e-12)
    N = limit_normals(V * scale, F)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, rtol=0, atol=4e-16)  # measured 2.2e-16
    np.testing.assert_allclose(N, limit_normals(V, F), rtol=0, atol=2.5e-14)  # measured 1.0e-14


def test_scaling_by_a_power_of_two_is_exact(bunny):
    V, F = bunny
    for s in (2.0**-900, 2.0**900):
        a, b = classify(V * s, F), classify(V, F)
        np.testing.assert_array_equal(a.h, b.h * s)
        np.testing.assert_array_equal(a.normal, b.normal)


def _without_charts():
    from bclss_runtime.table_file import Tables, load_tables

    base = load_tables()
    chart = {"r_min", "r_max", "r_min_at", "r_max_at", "theta", "r_lo", "r_hi", "chart", "chart_r",
             "chart_theta", "characteristic_map_regular", "psi3_elliptic", "psi45_hyperbolic", "rows_monotone",
             "elliptic_everywhere", "hyperbolic_everywhere"}
    data = {k: v for k, v in base.read_all().items() if k.rsplit("/", 1)[-1] not in chart}
    attrs = {k: v for k, v in base.read_all_attributes().items() if k in data}
    return Tables.from_datasets(data, dict(base.attrs), attrs, "nocharts.h5")


def test_tables_without_charts_are_refused(bunny):
    from bclss_runtime.local_optimisation import correct_optimize
    from bclss_runtime.symmetric_correction import correct_symmetric

    V, F = bunny
    t = _without_charts()
    assert not t.has_charts("bclss")
    for f in (classify, correct_symmetric, correct_optimize):
        with pytest.raises(TableError, match="nocharts.h5 has no shape charts .*--no-charts.*bclss-tables generate"):
            f(V, F, tables=t)
    c = classify(V, F, tables=t, require_charts=False)  # eigencoefficients only, when asked for
    assert set(c.names) == {"unsupported"}
    ref = classify(V, F)
    np.testing.assert_array_equal(c.h, ref.h)


def test_mesh_object(bunny):
    V, F = bunny
    m = Mesh(V, F)
    assert (m.n_vertices, m.n_faces) == (453, 902)
    assert not m.V.flags.writeable and not m.F.flags.writeable
    with pytest.raises(AttributeError):
        m.V = V
    with pytest.raises(ParameterError, match="either a Mesh or the arrays"):
        classify(m, F)
    with pytest.raises(MeshError, match="F: the faces are missing"):
        classify(V)
    np.testing.assert_array_equal(classify(m).code, classify(V, F).code)
    m2 = m.with_positions(V * 2)
    assert m2.connectivity is m.connectivity
    bad = V.copy()
    bad[7, 1] = np.nan
    with pytest.raises(MeshError, match="vertex 7") as e:
        m.with_positions(bad)
    assert e.value.vertex == 7


def uv_sphere(nu=32, nv=16):
    """A UV sphere: two poles of valence ``nu``, the rest regular."""
    th = np.linspace(0, np.pi, nv + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    P = np.concatenate([[[0, 0, 1]], np.stack([np.outer(np.sin(th), np.cos(ph)).ravel(),
                                                np.outer(np.sin(th), np.sin(ph)).ravel(),
                                                np.repeat(np.cos(th), nu)], 1), [[0, 0, -1]]])
    k = np.arange(nu)

    def ring(r, k):
        return 1 + r * nu + k % nu

    F = [np.stack([np.zeros(nu, int), ring(0, k), ring(0, k + 1)], 1)]
    for r in range(nv - 2):
        a, b, c, d = ring(r, k), ring(r, k + 1), ring(r + 1, k), ring(r + 1, k + 1)
        F += [np.stack([a, c, d], 1), np.stack([a, d, b], 1)]
    F.append(np.stack([np.full(nu, len(P) - 1), ring(nv - 2, k + 1), ring(nv - 2, k)], 1))
    return P, np.concatenate(F)


def test_uv_sphere_poles_are_uncorrectable_with_the_reason():
    from bclss_runtime.correction import correct_mesh, report

    V, F = uv_sphere(32)
    c = classify(V, F)
    poles = np.array([0, len(V) - 1])
    np.testing.assert_array_equal(c.vertex[c.code == CLASS_NAMES.index("hybrid")], poles)
    for method in ("symmetric", "optimize"):
        res = correct_mesh(V, F, method=method)
        np.testing.assert_array_equal(res.uncorrectable, poles)
        assert res.vertex.size == 0
        for reason in res.uncorrectable_reason:
            assert reason.startswith("valence 32")
            assert "n >= 25: r_min = 0 and r_max = 1" in reason
        rep = report(res, V)
        assert [u["vertex"] for u in rep["uncorrectable"]] == poles.tolist()
