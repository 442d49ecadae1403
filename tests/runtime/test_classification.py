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
)
from bclss_runtime.limit import gauss_curvature, limit_positions
from bclss_runtime.mesh import mesh_connectivity, remove_unreferenced_vertices
from bclss_runtime.subdivision import subdivide

from .synthetic_tables import chart_tables, has_shipped_chart


@pytest.fixture(scope="module")
def tables():
    return chart_tables()


@pytest.fixture(scope="module")
def bunny():
    return bundled_mesh()


def test_bounds_and_chart_agree_where_bounds_decide(tables):
    rng = np.random.default_rng(0)
    for n in tables.valences("bclss"):
        if not has_chart(tables, n):
            continue
        b = chart_bounds(tables, n)
        r = rng.uniform(0, 1, 4000)
        th = rng.uniform(0, 2 * np.pi, 4000)
        c1, _, by = classify_polar(r, th, b, use_bounds=True)
        c2, _, _ = classify_polar(r, th, b, use_bounds=False)
        decided = by == 1
        assert ((r < b.r_min) | (r > b.r_max))[decided].all()
        np.testing.assert_array_equal(c1[r < b.r_min], ELLIPTIC)
        np.testing.assert_array_equal(c1[r > b.r_max], HYPERBOLIC)
        np.testing.assert_array_equal(c1, c2)
        assert b.r_min <= b.r_lo.min() + 1e-12 and b.r_max >= b.r_hi.max() - 1e-12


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
    with pytest.raises(Exception):
        c.of([int(np.flatnonzero(conn.valence == 6)[0])])


def test_boundary_and_untabled_are_unsupported(bunny, tables):
    V, F = bunny
    V2, F2, _ = remove_unreferenced_vertices(V, F[10:])
    c = classify(V2, F2, tables)
    conn = mesh_connectivity(V2, F2)
    bd = conn.is_boundary_vertex[c.vertex]
    assert bd.any() and (c.code[bd] == UNSUPPORTED).all()
    assert all(s == "boundary vertex" for s in c.note[bd])
    # shipped tables without charts: valences are reported, not dropped
    from bclss_runtime.table_file import load_tables

    plain = load_tables()
    if not has_shipped_chart(plain):
        cp = classify(V, F, plain)
        assert (cp.code == UNSUPPORTED).all() and len(cp) == len(classify(V, F, tables))


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_invariant_under_rigid_motion_scaling_relabelling(bunny, tables):
    V, F = bunny
    base = classify(V, F, tables)
    R = _rotation(1)
    c = classify(2.5 * V @ R.T + np.array([1.0, -3.0, 0.5]), F, tables)
    np.testing.assert_array_equal(c.code, base.code)
    np.testing.assert_allclose(c.r, base.r, atol=1e-9)
    rng = np.random.default_rng(2)
    perm = rng.permutation(V.shape[0])  # new vertex i is old perm[i]
    inv = np.argsort(perm)
    Fp = inv[F][rng.permutation(F.shape[0])]
    Fp = np.roll(Fp, 1, axis=1)  # another cyclic corner start, same orientation
    cp = classify(V[perm], Fp, tables)
    rows = cp.of(inv[base.vertex])
    np.testing.assert_array_equal(cp.code[rows], base.code)
    np.testing.assert_allclose(cp.r[rows], base.r, atol=1e-12)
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
    if has_shipped_chart():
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
