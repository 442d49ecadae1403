"""classify: bounds vs chart, invariances, unsupported cases, brute-force curvature sign."""

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.chart_bounds import chart_bounds, has_chart
from bclss_runtime.classification import (
    ELLIPTIC,
    HYBRID,
    HYPERBOLIC,
    UNSUPPORTED,
    classify,
    classify_polar,
    classify_topology,
)
from bclss_runtime.errors import MeshError, ParameterError
from bclss_runtime.limit import gauss_curvature, limit_positions
from bclss_runtime.mesh import mesh_connectivity, remove_unreferenced_vertices
from bclss_runtime.subdivision import subdivide

from .synthetic_meshes import icosphere
from .synthetic_tables import chart_free_tables, chart_tables


@pytest.fixture(scope="module")
def tables():
    return chart_tables()


@pytest.fixture(scope="module")
def bunny():
    return bundled_mesh()


def _stable_chart_class(tables, n, r, theta):
    """Class of the stored chart at the cell nearest to (r, theta), read directly from the
    datasets ``chart``, ``chart_r``, ``chart_theta`` (no ChartBounds lookup, no symmetry
    reduction: chart_theta covers [0, 2 pi)); -1 where the cell or one of its eight
    neighbours has another class (within one cell width of a class change)."""
    chart = np.asarray(tables.get(n, "bclss", "chart"), dtype=np.int64)
    cr = np.asarray(tables.get(n, "bclss", "chart_r"))
    ct = np.asarray(tables.get(n, "bclss", "chart_theta"))
    i = np.argmin(np.abs(r[:, None] - cr[None, :]), axis=1)
    dt = np.abs(np.mod(np.mod(theta, 2 * np.pi)[:, None] - ct[None, :] + np.pi, 2 * np.pi) - np.pi)
    j = np.argmin(dt, axis=1)
    R, T = chart.shape
    cls = chart[i, j]
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            ii = np.clip(i + di, 0, R - 1)
            cls = np.where(chart[ii, (j + dj) % T] == cls, cls, -1)
    return cls


def test_bounds_decide_as_the_stored_chart(tables):
    """Where the chart-free bounds decide, the class is the stored chart's class at the
    cell containing (r, theta). The chart is the generator's independent result (interval
    counting of the curvature sign D at every cell), not derived from r_min / r_max."""
    rng = np.random.default_rng(0)
    checked, seen = 0, set()
    for n in tables.valences("bclss"):
        if not (has_chart(tables, n) and tables.has(n, "bclss", "chart")):
            continue
        b = chart_bounds(tables, n)
        r = np.concatenate([rng.uniform(0, 1, 2000), rng.uniform(0, b.r_min, 1000),
                            rng.uniform(b.r_max, 1, 1000)])
        th = rng.uniform(0, 2 * np.pi, r.size)
        code, _, by = classify_polar(r, th, b)
        decided = by == 1
        assert decided[(r < b.r_min) | (r > b.r_max)].all()
        ref = _stable_chart_class(tables, n, r, th)
        use = decided & (ref >= 0)
        assert use.sum() >= 0.9 * decided.sum()  # only cells at a class change are skipped
        np.testing.assert_array_equal(code[use], ref[use], err_msg=f"valence {n}")
        seen |= set(ref[use].tolist())
        checked += int(use.sum())
    assert checked > 0 and seen == {ELLIPTIC, HYPERBOLIC}


def test_bunny_classes_and_reporting(bunny, tables):
    V, F = bunny
    c = classify(V, F, tables)
    conn = mesh_connectivity(V, F)
    expected = np.flatnonzero(conn.valence != 6)
    np.testing.assert_array_equal(c.vertex, expected)  # nothing silently skipped
    assert (c.code[c.valence < 5] == UNSUPPORTED).all()
    assert all("valence" in s for s in c.note[c.valence < 5])
    sup = c.valence >= 5
    assert np.isin(c.code[sup], (ELLIPTIC, HYBRID, HYPERBOLIC)).all()
    assert np.isfinite(c.d[sup]).all() and np.isfinite(c.r[sup]).all()
    assert (c.level[sup] == (~c.exact_at_level0[sup]).astype(int)).all()
    assert c.counts()["hybrid"] > 0
    regular = int(np.flatnonzero(conn.valence == 6)[0])
    with pytest.raises(MeshError, match=rf"vertex {regular} is regular or absent: not classified"):
        c.of([regular])


def test_boundary_and_untabled_are_unsupported(bunny, tables):
    V, F = bunny
    V2, F2, _ = remove_unreferenced_vertices(V, F[10:])
    c = classify(V2, F2, tables)
    conn = mesh_connectivity(V2, F2)
    bd = conn.is_boundary_vertex[c.vertex]
    assert bd.any() and (c.code[bd] == UNSUPPORTED).all()
    assert all(s == "boundary vertex" for s in c.note[bd])


def test_tables_without_charts_report_every_vertex_unsupported(bunny, tables):
    """Tables as ``generate --no-charts`` writes them: every non-regular vertex is still
    listed, as unsupported, with the reason (no chart) for the valences >= 5."""
    V, F = bunny
    with_charts = classify(V, F, tables)
    cp = classify(V, F, chart_free_tables())
    np.testing.assert_array_equal(cp.vertex, with_charts.vertex)
    assert (cp.code == UNSUPPORTED).all()
    big = cp.valence >= 5
    assert big.sum() == 263  # 299 extraordinary, 36 of valence 3 or 4
    for n, note in zip(cp.valence[big], cp.note[big]):
        assert note == f"valence {n}: tables have no shape chart", note
    assert np.isnan(cp.r).all() and np.isnan(cp.d).all()
    np.testing.assert_array_equal(cp.note[~big], with_charts.note[~big])


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_invariant_under_rigid_motion_scaling_relabelling(bunny, tables):
    V, F = bunny
    base = classify(V, F, tables)
    R = _rotation(1)
    c = classify(2.5 * V @ R.T + np.array([1.0, -3.0, 0.5]), F, tables)
    np.testing.assert_array_equal(c.code, base.code)
    np.testing.assert_allclose(c.r, base.r, rtol=0, atol=2e-12)  # measured 4.5e-13
    rng = np.random.default_rng(2)
    perm = rng.permutation(V.shape[0])  # new vertex i is old perm[i]
    inv = np.argsort(perm)
    Fp = inv[F][rng.permutation(F.shape[0])]
    Fp = np.roll(Fp, 1, axis=1)  # another cyclic corner start, same orientation
    cp = classify(V[perm], Fp, tables)
    rows = cp.of(inv[base.vertex])
    np.testing.assert_array_equal(cp.code[rows], base.code)
    np.testing.assert_allclose(cp.r[rows], base.r, rtol=0, atol=3e-13)  # measured 7.5e-14
    cf = classify(V, F[:, ::-1], tables)  # flipped orientation
    np.testing.assert_array_equal(cf.code, base.code)


def _k_ring_faces(conn, v, k):
    verts = {int(v)}
    for _ in range(k):
        verts |= {int(u) for w in list(verts) for u in conn.one_ring(w)}
    F = np.asarray(conn.faces)
    return F[np.isin(F, list(verts)).all(axis=1)]


def _brute_force_sign(V, F, v, levels=6, rings=4):
    """Subdivide a k-ring patch many levels and read the sign of the discrete Gauss
    curvature of the limit surface at level-`levels` vertices 2..4 rings from v."""
    conn = mesh_connectivity(V, F)
    Fp = _k_ring_faces(conn, v, rings)
    used = np.unique(Fp)
    new = np.full(V.shape[0], -1)
    new[used] = np.arange(used.size)
    Vs, Fs = V[used], new[Fp]
    Vk, Fk = subdivide(Vs, Fs, levels)
    L = limit_positions(Vk, Fk)
    K = gauss_curvature(L, Fk)
    ck = mesh_connectivity(Vk, Fk)
    c = int(new[v])
    dist = {c: 0}
    frontier = [c]
    for d in range(1, 5):
        nxt = []
        for w in frontier:
            for u in ck.one_ring(w):
                if int(u) not in dist:
                    dist[int(u)] = d
                    nxt.append(int(u))
        frontier = nxt
    sample = np.array([u for u, d in dist.items() if 2 <= d <= 4])
    return K[sample]


def test_bunny_against_brute_force_curvature_sign(bunny, tables):
    V, F = bunny
    c = classify(V, F, tables)
    picks = []
    for code in (ELLIPTIC, HYPERBOLIC):
        rows = np.flatnonzero((c.code == code) & (c.margin > 0.06) & (c.decided_by == 1))
        picks += [(r, code) for r in rows[:2]]
    rows = np.flatnonzero((c.code == HYBRID) & (c.margin > 0.01))
    picks += [(r, HYBRID) for r in rows[:1]]
    assert len(picks) >= 4
    for row, code in picks:
        K = _brute_force_sign(V, F, c.vertex[row])
        if code == ELLIPTIC:
            assert (K > 0).all(), (c.vertex[row], K.min())
        elif code == HYPERBOLIC:
            assert (K < 0).all(), (c.vertex[row], K.max())
        else:
            assert (K > 0).any() and (K < 0).any()


def test_near_boundary_covers_the_shipped_boundary_accuracy():
    from bclss_runtime import load_tables
    from bclss_runtime.classification import NEAR_BOUNDARY

    a = load_tables().attrs
    for side in ("lo", "hi"):
        err = a[f"max_r_{side}_interpolation_error"] + a[f"max_r_{side}_sampling_error"]
        assert 0 < err <= NEAR_BOUNDARY


def test_of_on_an_empty_classification(tables):
    V, F = icosphere(1)  # every vertex of valence 5 or 6; keep none of them
    conn = mesh_connectivity(V, F)
    c = classify_topology(V, conn, tables, vertices=np.zeros(0, np.int64))
    assert len(c) == 0
    assert c.of([]).shape == (0,)
    with pytest.raises(MeshError, match="vertex 3 is regular or absent"):
        c.of([3])


def test_classify_topology_checks_the_vertex_subset(bunny, tables):
    V, F = bunny
    conn = mesh_connectivity(V, F)
    full = classify(V, F, tables)
    sub = full.vertex[[2, 5, 9]]
    part = classify_topology(np.asarray(V, dtype=np.float64), conn, tables, vertices=sub)
    np.testing.assert_array_equal(part.code, full.code[[2, 5, 9]])
    for bad, what in ((sub[::-1], "ascending"), (sub[[0, 0, 1]], "ascending"),
                      (np.array([0, V.shape[0]]), "out of range"), (np.array([-1, 0]), "out of range"),
                      (sub.astype(float), "vertex ids"), (sub[None, :], "vertex ids")):
        with pytest.raises(ParameterError, match=what):
            classify_topology(V, conn, tables, vertices=bad)


def test_bad_scheme_is_a_parameter_error(bunny, tables):
    V, F = bunny
    with pytest.raises(ParameterError, match="scheme"):
        classify(V, F, tables, scheme="catmull")


def test_docstring_examples():
    """The examples in the module's docstrings run (the bunny's 20 hybrid vertices)."""
    import doctest

    import bclss_runtime.classification as module

    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
