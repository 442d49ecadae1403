"""classify: bounds vs chart, invariances, unsupported cases, brute-force curvature sign."""

import numpy as np
import pytest

from bclss_runtime.chart_bounds import chart_bounds, has_chart
from bclss_runtime.classification import (
    DEGENERATE,
    ELLIPTIC,
    FLAT,
    HYBRID,
    HYPERBOLIC,
    UNSUPPORTED,
    classify,
    classify_polar,
    classify_topology,
)
from bclss_runtime.errors import MeshError, ParameterError, TableError
from bclss_runtime.limit import gauss_curvature, limit_positions
from bclss_runtime.mesh import mesh_connectivity, remove_unreferenced_vertices
from bclss_runtime.subdivision import subdivide

from .synthetic_meshes import icosphere
from .synthetic_tables import chart_free_tables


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
    with pytest.raises(TableError, match="has no shape charts"):  # refused unless asked for
        classify(V, F, chart_free_tables())
    cp = classify(V, F, chart_free_tables(), require_charts=False)
    np.testing.assert_array_equal(cp.vertex, with_charts.vertex)
    assert (cp.code == UNSUPPORTED).all()
    big = cp.valence >= 5
    assert big.sum() == 263  # 299 extraordinary, 36 of valence 3 or 4
    for n, note in zip(cp.valence[big], cp.note[big]):
        assert note == f"valence {n}: tables have no shape chart", note
    # eigencoefficients only: the same d, h, r, theta as with charts, no class
    for name in ("d", "h", "normal", "r", "theta"):
        np.testing.assert_array_equal(getattr(cp, name), getattr(with_charts, name), err_msg=name)
    assert np.isfinite(cp.d[big]).all() and np.isnan(cp.d[~big]).all()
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


def test_polar_without_the_chart_free_bounds(tables):
    """use_bounds=False decides with r_lo / r_hi (and the chart) alone: the same classes and
    margins as the default, never "chart-free bounds", and the stored chart's class
    wherever that is stable (the generator's independent result)."""
    rng = np.random.default_rng(7)
    for n in (5, 7, 12, 19, 30):
        b = chart_bounds(tables, n)
        r = rng.uniform(0, 1, 3000)
        th = rng.uniform(0, 2 * np.pi, r.size)
        code, margin, by = classify_polar(r, th, b, use_bounds=False)
        code1, margin1, by1 = classify_polar(r, th, b)
        np.testing.assert_array_equal(code, code1)
        np.testing.assert_array_equal(margin, margin1)
        assert not (by == 1).any() and (by1 == 1).any() == (b.r_min > 0 or b.r_max < 1)
        np.testing.assert_array_equal(by[by1 != 1], by1[by1 != 1])
        assert set(by.tolist()) <= {2, 3}
        ref = _stable_chart_class(tables, n, r, th)
        use = ref >= 0
        assert use.sum() > 0.8 * r.size
        np.testing.assert_array_equal(code[use], ref[use], err_msg=f"valence {n}")


@pytest.mark.parametrize("side,delta", [("lo", 1e-5), ("lo", -1e-5), ("lo", 4.9e-5), ("lo", 5.1e-5), ("lo", 0.05),
                                        ("hi", 1e-5), ("hi", -2e-5), ("hi", 5.1e-5)])
def test_near_boundary(tables, side, delta):
    """A valence-7 vertex placed at r = r_lo(theta) - delta (or r_hi(theta) + delta) by
    moving it along its normal (only d0 and d3 change): margin |delta|, and near_boundary
    exactly when |delta| < NEAR_BOUNDARY = 5e-5."""
    from bclss_runtime.classification import NEAR_BOUNDARY

    from .synthetic_meshes import sector_net

    V, F, _ = sector_net(7, 2)
    c = classify(V, F, tables)
    row = c.of([0])[0]
    b = chart_bounds(tables, 7)
    th = c.theta[row:row + 1]
    r_t = (b.r_lo_at(th)[0] - delta) if side == "lo" else (b.r_hi_at(th)[0] + delta)
    rho = np.hypot(c.h[row, 1], c.h[row, 2])
    W = tables.get(7, "bclss", "W")
    assert np.all(W[[1, 2, 4, 5], 0] == 0)  # the centre weighs only in d0 and d3
    V = V.copy()
    V[0] += (rho * (1 - r_t) / r_t - c.h[row, 0]) / W[3, 0] * c.normal[row]
    c = classify(V, F, tables)
    row = c.of([0])[0]
    assert abs(c.r[row] - r_t) < 1e-15 and abs(c.theta[row] - th[0]) < 1e-15  # measured 2.2e-16, 0
    want = ELLIPTIC if (side == "lo" and delta > 0) else HYPERBOLIC if side == "hi" and delta > 0 else HYBRID
    assert c.code[row] == want
    assert abs(c.margin[row] - abs(delta)) < 1e-15  # measured 2.1e-16
    assert c.near_boundary[row] == (abs(delta) < NEAR_BOUNDARY)
    others = np.arange(len(c)) != row
    assert not c.near_boundary[others].any()  # unsupported rows: margin NaN


def test_loop_scheme(bunny, tables):
    """scheme="loop": Loop's tables and rules. Every supported vertex uses its level-0 ring
    (Loop has no modified spokes); d0 is Loop's limit point and d1 x d2 the limit normal,
    both computed independently by bclss_runtime.limit; classes from Loop's charts."""
    V, F = bunny
    c = classify(V, F, tables, scheme="loop")
    cb = classify(V, F, tables)
    np.testing.assert_array_equal(c.vertex, cb.vertex)
    sup = c.code != UNSUPPORTED
    np.testing.assert_array_equal(sup, cb.code != UNSUPPORTED)
    assert (c.level[sup] == 0).all() and c.exact_at_level0[sup].all()
    v = c.vertex[sup]
    from bclss_runtime.limit import limit_normals

    L = limit_positions(V, F, "loop")
    np.testing.assert_allclose(c.d[sup, 0], L[v], rtol=0, atol=1e-15 * np.abs(V).max())  # measured 3.3e-16
    N = limit_normals(V, F, "loop")
    cos = np.abs(np.einsum("ij,ij->i", c.normal[sup], N[v]))
    np.testing.assert_allclose(cos, 1, rtol=0, atol=2e-15)  # measured 4.4e-16
    for n in np.unique(c.valence[sup]):
        rows = np.flatnonzero(sup & (c.valence == n))
        code, margin, _ = classify_polar(c.r[rows], c.theta[rows], chart_bounds(tables, int(n), "loop"))
        np.testing.assert_array_equal(c.code[rows], code)
    assert not np.array_equal(c.h[sup], cb.h[sup])  # Loop's W differs from the BCLSS's


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_collapsed_and_flattened_rings_get_no_curved_class(tables, scheme):
    """A 1-ring collapsed onto one point has no tangent plane wherever it lies (it was
    flat at (1, 2, 3) and elliptic / hyperbolic at (66, 34, 79): h = 6e-13 of rounding
    noise decided); a flattened mesh has no curved vertex at any shift."""
    V, F = icosphere(0)
    V = V * 100
    ring = np.unique(F[(F == 0).any(axis=1)])
    for offset in ([0.0, 0, 0], [1.0, 2, 3], [66.0, 34, 79], [-3e5, 1e5, 7e4]):
        W = V.copy()
        W[ring] = offset
        c = classify(W, F, tables=tables, scheme=scheme)
        assert c.code[0] == DEGENERATE and c.vertex[0] == 0, offset
    Vf, Ff = icosphere(2)
    rng = np.random.default_rng(5)
    Vf = Vf + 0.05 * rng.uniform(-1, 1, Vf.shape)
    Vf[:, 2] = 0.0  # overlapping faces, still a valid mesh
    for shift in (0.0, 10.0, 1e4):
        c = classify(Vf + [shift, -shift, 0.0], Ff, tables=tables, scheme=scheme)
        assert c.vertex.size and np.isin(c.code[c.valence != 6], (FLAT, DEGENERATE, UNSUPPORTED)).all(), shift


def test_classification_record_fields(bunny, tables):
    """classify returns a Classification whose arrays all have one entry per reported vertex,
    and whose counts() add up to that number (the bunny: 299 non-regular vertices)."""
    from bclss_runtime.classification import Classification

    c = classify(*bunny, tables=tables)
    assert isinstance(c, Classification) and len(c) == 299
    for name in ("vertex", "valence", "boundary", "level", "exact_at_level0", "r", "theta", "code", "margin",
                 "decided_by", "note"):
        assert len(getattr(c, name)) == 299, name
    assert c.d.shape == (299, 6, 3) and c.normal.shape == (299, 3) and c.h.shape == (299, 3)
    assert sum(c.counts().values()) == 299
    valence = np.bincount(bunny[1].ravel(), minlength=len(bunny[0]))
    np.testing.assert_array_equal(c.valence, valence[c.vertex])  # independent: faces per vertex (closed mesh)


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_rings_from_the_walked_fans_classify_as_the_csr_rings(bunny, tables, scheme):
    """classify(V, F) on the numpy path reads the rings straight from the walked fans
    (corner_fans.FanRings); the reference takes them from the checked path's CSR rings.
    Same result bit for bit, on the bunny, a shuffled bunny and a hull with holes (boundary
    vertices, rings of every size)."""
    from scipy.spatial import ConvexHull

    from bclss_runtime import connectivity, corner_fans

    rng = np.random.default_rng(8)
    P = rng.normal(size=(30000, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    H = ConvexHull(P).simplices.astype(np.int64)
    flip = np.einsum("ij,ij->i", np.cross(P[H[:, 1]] - P[H[:, 0]], P[H[:, 2]] - P[H[:, 0]]), P[H[:, 0]]) < 0
    H[flip] = H[flip][:, ::-1]
    V, F = bunny
    perm = rng.permutation(V.shape[0])
    cases = [(V, F), (V[perm], np.argsort(perm)[F]),
             remove_unreferenced_vertices(P, H[P[H].mean(axis=1)[:, 2] < 0.8])[:2]]
    for V, F in cases:
        fans = corner_fans.fan_rings(F, V.shape[0])
        assert fans is not None
        got = classify_topology(V, fans, tables, scheme)
        ref = classify_topology(V, connectivity.checked_build(F, V.shape[0], rings_only=True), tables, scheme)
        names = [k for k in ref.__dataclass_fields__ if k != "_proof"] + ["certified", "r_error", "theta_error"]
        for name in names:
            a, b = getattr(got, name), getattr(ref, name)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            if a.dtype == object:
                assert a.tolist() == b.tolist(), name
            else:
                assert a.tobytes() == b.tobytes(), name
        assert fans._ring is None  # no CSR rings were written
