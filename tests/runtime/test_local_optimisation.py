"""Local optimisation: invariants of SPEC section 8, targets, overlapping 1-rings."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.chart_bounds import chart_bounds
from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC, classify
from bclss_runtime.eigencoefficients import oriented_normal_components, ring_coefficients
from bclss_runtime.local_optimisation import correct_optimize, ring_displacement
from bclss_runtime.optimisation_targets import min_norm_targets, normal_metric, paper_targets
from bclss_runtime.subdivision import subdivide



@pytest.fixture(scope="module")
def bunny2():
    return subdivide(*bundled_mesh(), 2)  # extraordinary 1-rings disjoint: all isolated


def test_metric_is_diagonal(tables):
    for n in (5, 7, 9, 14, 40):
        P = tables.get(n, "bclss", "W_pinv")[:, 3:6]
        G = P.T @ P
        np.testing.assert_allclose(G, np.diag([G[0, 0], G[1, 1], G[1, 1]]), atol=1e-14 * G.max())


def _check_invariants(res, tables, V_in):
    b, a = res.before, res.after
    rb, ra = b.of(res.vertex), a.of(res.vertex)
    scale = np.abs(b.d[rb, :3]).max()
    np.testing.assert_allclose(a.d[ra, :3], b.d[rb, :3], rtol=0, atol=1e-12 * scale)
    assert not (a.code[ra] == HYBRID).any()
    np.testing.assert_array_equal(a.code[ra], res.target)
    # other classified vertices keep their class
    other = np.setdiff1d(b.vertex, res.vertex)
    np.testing.assert_array_equal(a.code[a.of(other)], b.code[b.of(other)])


def test_optimize_bunny_invariants_and_norms(bunny2, tables):
    V, F = bunny2
    V0 = V.copy()
    res = {}
    for key, kw in (("min", dict(target="min_norm")),
                    ("paper", dict(target="paper")),
                    ("raw", dict(target="paper", improve=False))):
        res[key] = correct_optimize(V, F, tables=tables, **kw)
        np.testing.assert_array_equal(V, V0)
        assert res[key].level == 0 and res[key].exact.all() and res[key].success.all()
        assert (res[key].cluster == -1).all()
        _check_invariants(res[key], tables, V)
    assert res["min"].vertex.size > 0
    np.testing.assert_array_equal(res["min"].vertex, res["raw"].vertex)
    tol = 1e-12
    assert (res["min"].ring_change <= res["raw"].ring_change * (1 + tol)).all()
    assert (res["paper"].ring_change <= res["raw"].ring_change * (1 + tol)).all()
    assert (res["min"].ring_change <= res["paper"].ring_change * (1 + 1e-9)).all()
    # the move is normal only: p' - p = P (h' - h) nrm^T
    r = res["min"]
    diff = r.V - V
    rb = r.before.of(r.vertex)
    for i, v in enumerate(r.vertex[:5]):
        assert np.allclose(np.cross(diff[v], r.before.normal[rb[i]]), 0, atol=1e-14)


def test_targets_on_the_margin_boundary(tables):
    n = 7
    b = chart_bounds(tables, n)
    g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
    rng = np.random.default_rng(3)
    th = rng.uniform(0, 2 * np.pi, 200)
    r = rng.uniform(b.r_lo_at(th) + 1e-3, b.r_hi_at(th) - 1e-3)
    h = np.stack([1 - r, r * np.cos(th), r * np.sin(th)], axis=1)
    hm, cm = min_norm_targets(h, th, b, g3, g4, margin=0.02)
    hp, cp = paper_targets(h, th, b, g3, g4, margin=0.02, improve=False)
    G = np.array([g3, g4, g4])
    dm = np.sqrt(((hm - h) ** 2 * G).sum(1))
    dp = np.sqrt(((hp - h) ** 2 * G).sum(1))
    assert (dm <= dp * (1 + 1e-12)).all()
    hm_o = hm * np.sign(hm[:, :1])
    rr = np.hypot(hm_o[:, 1], hm_o[:, 2]) / (np.hypot(hm_o[:, 1], hm_o[:, 2]) + hm_o[:, 0])
    tt = np.mod(np.arctan2(hm_o[:, 2], hm_o[:, 1]), 2 * np.pi)
    ell = cm == ELLIPTIC
    # measured: 1.1e-16 (2 ulp of r ~ 0.4) for both; 1e-15 leaves room for other libms
    np.testing.assert_allclose(rr[ell], b.r_lo_at(tt[ell]) - 0.02, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rr[~ell], b.r_hi_at(tt[~ell]) + 0.02, rtol=0, atol=1e-15)
    # t* of the improvement lies strictly between 1 and 1/alpha_T (SPEC section 8)
    hi, _ = paper_targets(h, th, b, g3, g4, margin=0.02, improve=True)
    t = hi[:, 1] / hp[:, 1]
    alpha = hp[:, 0] / h[:, 0]
    assert ((t - 1) * (1 / alpha - t) > 0).all()


@settings(max_examples=60, deadline=None)
@given(n=st.sampled_from([5, 7, 9, 12]), seed=st.integers(0, 2**31),
       tang=st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_tangential_changes_never_reduce_the_change(tables, n, seed, tang):
    rng = np.random.default_rng(seed)
    W = tables.get(n, "bclss", "W")
    Wp = tables.get(n, "bclss", "W_pinv")
    P = rng.normal(size=(1, n + 1, 3))
    d = ring_coefficients(P, W)
    nrm, h, deg, _ = oriented_normal_components(d, P, W)
    if deg[0]:
        return
    kappa = rng.normal(size=3)
    dd = np.zeros((1, 6, 3))
    dd[0, 3:6] = kappa[:, None] * nrm[0][None, :]
    base = np.linalg.norm(ring_displacement(Wp, dd))
    t1, t2 = d[0, 1], d[0, 2]
    dt = dd.copy()
    dt[0, 3:6] += np.outer(tang[:3], t1) + np.outer(tang[3:], t2)
    assert np.linalg.norm(ring_displacement(Wp, dt)) >= base * (1 - 1e-12)
    # and p' solves W p' = d'
    # measured: at most 5.7e-14 over 1200 draws of P ~ N(0, 1) (n = 5, 7, 9, 12)
    np.testing.assert_allclose(W @ (P[0] + ring_displacement(Wp, dd)[0]), d[0] + dd[0], rtol=0, atol=2e-13)


def _fan(center, n, radius, first_angle):
    ang = first_angle + 2 * np.pi * np.arange(n) / n
    return center + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _overlap_net(nA, nB, shared):
    """Two interior vertices A (valence nA) and B (nB) whose 1-rings share `shared`
    (1 or 2) vertices; every other vertex is on the boundary (not BCLSS-modified)."""
    if shared == 1:
        A, B = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
        ra = _fan(A, nA, 1.0, 0.0)  # ra[0] = S at the origin
        rb = _fan(B, nB, 1.0, np.pi)  # rb[0] = S
        pts = [A, B, ra[0]] + list(ra[1:]) + list(rb[1:])
        ia = [2] + list(range(3, 3 + nA - 1))
        ib = [2] + list(range(3 + nA - 1, 3 + nA - 1 + nB - 1))
        faces = [[0, ia[j], ia[(j + 1) % nA]] for j in range(nA)]
        faces += [[1, ib[j], ib[(j + 1) % nB]] for j in range(nB)]
        faces += [[2, ib[-1], ia[1]], [2, ia[-1], ib[1]]]  # S becomes interior, valence 6
    else:
        half = np.pi / nA
        A = np.array([-np.cos(half), 0.0])
        ra = _fan(A, nA, 1.0, -half)  # ra[0] = S2 (below), ra[1] = S1 (above)
        hb = np.pi / nB
        B = np.array([np.sin(half) / np.tan(hb), 0.0])
        rB = np.sin(half) / np.sin(hb)
        rb = _fan(B, nB, rB, np.pi - hb)  # rb[0] = S1, rb[1] = S2
        pts = [A, B, ra[0], ra[1]] + list(ra[2:]) + list(rb[2:])
        ia = [2, 3] + list(range(4, 4 + nA - 2))
        ib = [3, 2] + list(range(4 + nA - 2, 4 + nA - 2 + nB - 2))
        faces = [[0, ia[j], ia[(j + 1) % nA]] for j in range(nA)]
        faces += [[1, ib[j], ib[(j + 1) % nB]] for j in range(nB)]
    P = np.array(pts)
    x, y = P[:, 0], P[:, 1]
    V = np.stack([x, y, 0.15 * x * x + 0.25 * x * y - 0.1 * y * y + 0.05 * x**3], axis=1)
    return V, np.array(faces)


def _make_hybrid(V, F, tables):
    """Set the heights of A (0) and B (1) so that both sit mid-way in the hybrid band."""
    V = V.copy()
    for it in range(3):
        for v in (0, 1):
            c = classify(V, F, tables)
            row = c.of([v])[0]
            n = int(c.valence[row])
            b = chart_bounds(tables, n)
            rt = 0.5 * (b.r_lo_at(c.theta[row:row + 1]) + b.r_hi_at(c.theta[row:row + 1]))[0]
            rho = np.hypot(c.h[row, 1], c.h[row, 2])
            W = tables.get(n, "bclss", "W")
            want = rho * (1 - rt) / rt  # target h3; d3 = W[3] p, p0 weight W[3, 0]
            V[v] += (want - c.h[row, 0]) / (W[3, 0] * c.normal[row, 2]) * np.array([0, 0, 1.0])
    return V


def _ring_from_faces(F, v):
    """Counter-clockwise 1-ring of interior vertex v, chained from its faces (some start)."""
    nxt = {}
    for f in F[(F == v).any(axis=1)]:
        k = int(np.flatnonzero(f == v)[0])
        nxt[int(f[(k + 1) % 3])] = int(f[(k + 2) % 3])
    ring = [next(iter(nxt))]
    while len(ring) < len(nxt):
        ring.append(nxt[ring[-1]])
    return np.array(ring)


def _closed_ring_as_classified(V, F, tables, cls, v):
    """[v, p_1..p_n] starting at the neighbour for which W p equals the classified d."""
    ring = _ring_from_faces(F, v)
    W = tables.get(ring.size, "bclss", "W")
    d = cls.d[cls.of([v])[0]]
    for s in range(ring.size):
        closed = np.concatenate([[v], np.roll(ring, -s)])
        if np.allclose(W @ V[closed], d, rtol=0, atol=1e-13 * np.abs(d).max()):
            return closed
    raise AssertionError(f"no cyclic start of vertex {v}'s ring reproduces its coefficients")


def _joint_min_norm(V, F, tables, res):
    """The joint solve of SPEC section 8, assembled here from W and the faces.

    Unknowns: the union of the corrected vertices' closed 1-rings (one per vertex, shared
    or not); rows: all 6 rows of W_n per corrected vertex (no other BCLSS vertex touches
    the rings of these nets), right side 0 on d0..d2 and (h' - h) nrm on d3..d5. If the
    stacked matrix has not full row rank (rank tolerance 1e-10 of the largest singular
    value, the module's), the d0 rows are dropped; then numpy's least-squares minimum-norm
    solution. Returns (columns, dp, dropped, exact).
    """
    b = res.before
    rings = [_closed_ring_as_classified(V, F, tables, b, v) for v in res.vertex]
    cols = np.unique(np.concatenate(rings))
    J = np.zeros((6 * len(rings), cols.size))
    rhs = np.zeros((6 * len(rings), 3))
    for i, closed in enumerate(rings):
        J[6 * i:6 * i + 6, np.searchsorted(cols, closed)] = tables.get(closed.size - 1, "bclss", "W")
        normal = b.normal[b.of([res.vertex[i]])[0]]
        rhs[6 * i + 3:6 * i + 6] = (res.h_target[i] - res.h[i])[:, None] * normal[None, :]
    s = np.linalg.svd(J, compute_uv=False)
    dropped = (s > 1e-10 * s[0]).sum() < J.shape[0]
    keep = np.arange(J.shape[0]) % 6 != 0 if dropped else np.ones(J.shape[0], bool)
    dp = np.linalg.lstsq(J[keep], rhs[keep], rcond=1e-10)[0]
    exact = np.linalg.norm(J[keep] @ dp - rhs[keep]) <= 1e-9 * np.linalg.norm(rhs[keep])
    return cols, dp, dropped, exact


@pytest.mark.parametrize("nA,nB,shared", [(5, 7, 1), (5, 5, 1), (5, 5, 2), (7, 8, 2)])
def test_overlapping_rings_single_consistent_solution(tables, nA, nB, shared):
    """isolation_steps=0 (the paper's setting): the joint solve equals numpy's
    least-squares minimum-norm solution of the system assembled independently."""
    V, F = _overlap_net(nA, nB, shared)
    V = _make_hybrid(V, F, tables)
    c = classify(V, F, tables)
    assert (c.code[c.of([0, 1])] == HYBRID).all() and (c.level[c.of([0, 1])] == 0).all()
    res = correct_optimize(V, F, tables=tables, isolation_steps=0)
    assert res.level == 0
    np.testing.assert_array_equal(res.vertex, [0, 1])
    assert (res.cluster >= 0).all() and res.cluster[0] == res.cluster[1]
    assert res.success.all()
    cols, dp, dropped, exact = _joint_min_norm(V, F, tables, res)
    # (5, 5, 1): 11 unknowns < 12 rows, d0 rows dropped, exact; (5, 5, 2): 10 rows, 10
    # unknowns, yet singular (beyond the paper: SPEC allows at most min(n1, n2) - 5 shared
    # vertices), so least squares; the others: full rank, exact with d0
    assert (dropped, exact) == {(5, 7, 1): (False, True), (5, 5, 1): (True, True),
                                (5, 5, 2): (True, False), (7, 8, 2): (False, True)}[(nA, nB, shared)]
    np.testing.assert_array_equal(res.dropped_d0, [dropped, dropped])
    np.testing.assert_array_equal(res.exact, [exact, exact])
    others = np.setdiff1d(np.arange(V.shape[0]), cols)
    np.testing.assert_array_equal(res.V[others], V[others])
    scale = np.abs(dp).max()
    # measured: agrees to 9.9e-15 * scale (5-5-1)
    np.testing.assert_allclose(res.V[cols] - V[cols], dp, rtol=0, atol=5e-14 * scale)
    # one position per shared vertex, and it moved
    shared_ids = [2] if shared == 1 else [2, 3]
    assert (np.linalg.norm(res.V[shared_ids] - V[shared_ids], axis=1) > 1e-3 * scale).all()
    a = res.after
    ra, rb = a.of([0, 1]), res.before.of([0, 1])
    np.testing.assert_array_equal(a.code[ra], res.target)
    if exact:  # d1, d2 kept, and d0 unless its rows were dropped; measured 2.8e-16 and 3.7e-16 (h)
        kept = [1, 2] if dropped else [0, 1, 2]
        dscale = np.abs(res.before.d[rb, :3]).max()
        np.testing.assert_allclose(a.d[ra][:, kept], res.before.d[rb][:, kept], rtol=0, atol=1e-15 * dscale)
        np.testing.assert_allclose(a.h[ra], res.h_target, rtol=0, atol=1.5e-15 * np.abs(res.h_target).max())


def _assert_d012_kept(res):
    """d0, d1, d2 of every classified extraordinary vertex unchanged to 1e-12 relative."""
    b, a = res.before, res.after
    np.testing.assert_array_equal(a.vertex, b.vertex)
    ok = np.isfinite(b.d).all(axis=(1, 2))
    scale = np.abs(b.d[ok, :3]).max(axis=(1, 2))
    err = np.abs(a.d[ok, :3] - b.d[ok, :3]).max(axis=(1, 2))
    assert (err <= 1e-12 * scale).all(), err.max()


@pytest.mark.parametrize("nA,nB,shared", [(5, 7, 1), (5, 5, 1), (5, 5, 2), (7, 8, 2)])
def test_overlapping_rings_default_is_exact(tables, nA, nB, shared):
    """Default isolation "auto": level 0 where the joint system holds with its d0 rows
    (5-7 sharing one vertex, 7-8 sharing two), else isolation, and d0..d2 stay."""
    V, F = _overlap_net(nA, nB, shared)
    V = _make_hybrid(V, F, tables)
    res = correct_optimize(V, F, tables=tables)
    if (nA, nB, shared) in ((5, 7, 1), (7, 8, 2)):
        assert res.level == 0 and (res.cluster >= 0).all()
    else:
        assert res.level >= 1
    assert res.exact.all() and not res.dropped_d0.any() and res.success.all()
    _assert_d012_kept(res)


def test_bunny_default_keeps_d012(tables):
    """Issue 5: after correct_optimize with default arguments, d0, d1, d2 of every
    extraordinary vertex of the bundled mesh are unchanged to 1e-12 relative."""
    V, F = bundled_mesh()
    res = correct_optimize(V, F, tables=tables)
    assert res.vertex.size > 0
    assert res.exact.all() and not res.dropped_d0.any() and res.success.all()
    _assert_d012_kept(res)
    # the level is the smallest that is exact: 0 is ruled out (adjacent modified vertices),
    # one step is not exact (test_one_step_exact_flags_match_the_corrected_mesh), so 2
    assert res.level == 2 and res.F.shape[0] == 16 * F.shape[0]


def test_after_equals_reclassification(tables):
    """The partial re-classification of `after` equals classify of the corrected mesh."""
    V, F = bundled_mesh()
    for steps in ("auto", 1):
        res = correct_optimize(V, F, tables=tables, isolation_steps=steps)
        full = classify(res.V, res.F, tables)
        np.testing.assert_array_equal(full.vertex, res.after.vertex)
        np.testing.assert_array_equal(full.code, res.after.code)
        np.testing.assert_allclose(full.d, res.after.d, rtol=0, atol=1e-14 * np.nanmax(np.abs(full.d)))


def test_one_step_exact_flags_match_the_corrected_mesh(tables):
    """isolation_steps=1 on the bunny: every one of the 20 hybrid vertices, judged by
    classifying the corrected mesh afresh, reaches its target class; a vertex reported
    exact keeps d1, d2 and reaches h' exactly, and every cluster reported inexact really
    misses a constraint (so "auto" must go on to level 2)."""
    V, F = bundled_mesh()
    res = correct_optimize(V, F, tables=tables, isolation_steps=1)
    assert res.level == 1 and res.vertex.size == 20 and res.success.all()
    full = classify(res.V, res.F, tables)
    rb, ra = res.before.of(res.vertex), full.of(res.vertex)
    np.testing.assert_array_equal(full.code[ra], res.target)
    scale = np.abs(res.before.d[rb, :3]).max(axis=(1, 2))
    miss = np.maximum(np.abs(full.d[ra, 1:3] - res.before.d[rb, 1:3]).max(axis=(1, 2)) / scale,
                      np.abs(full.h[ra] - res.h_target).max(axis=1) / np.abs(res.h_target).max(axis=1))
    assert res.exact.sum() == 2  # measured: 2 of 20 (both solved alone)
    assert (miss[res.exact] <= 3e-14).all(), miss[res.exact]  # measured 1.5e-15, 7.4e-15
    for cl in np.unique(res.cluster[~res.exact]):
        # measured: the least-missing inexact cluster misses by 7.1e-4; 1e-9 is the
        # module's own exactness threshold on the residual
        assert miss[res.cluster == cl].max() > 1e-9, (cl, miss[res.cluster == cl])


def test_isolation_steps_zero_refused_when_modified_vertices_are_adjacent(tables):
    """On the bunny two BCLSS-modified vertices are adjacent: their coefficients are exact
    only on the level-1 rings, which a level-0 solve cannot move consistently (it used to
    report 20 corrected with 1 non-hybrid afterwards). isolation_steps=0 is refused,
    naming the first adjacent pair; the default still works."""
    from bclss_runtime.rings import modified_vertices
    from bclss_runtime.errors import ParameterError
    from bclss_runtime.mesh import mesh_connectivity

    V, F = bundled_mesh("bunny")
    conn = mesh_connectivity(V, F)
    mod = modified_vertices(conn)
    E = np.asarray(conn.edges)
    a, b = E[mod[E[:, 0]] & mod[E[:, 1]]][0]
    with pytest.raises(ParameterError, match=rf"isolation_steps=0.* vertices {a} and {b} "):
        correct_optimize(V, F, tables=tables, isolation_steps=0)
    assert b in conn.ring[conn.ring_offsets[a]:conn.ring_offsets[a + 1]]


@pytest.mark.parametrize("kw,name", [
    (dict(which="bogus"), "which"), (dict(which=None), "which"),
    (dict(margin=-0.5), "margin"), (dict(margin=float("nan")), "margin"),
    (dict(margin=np.inf), "margin"), (dict(margin="0.1"), "margin"), (dict(margin=True), "margin"),
    (dict(isolation_steps=4), "isolation_steps"), (dict(isolation_steps=-1), "isolation_steps"),
    (dict(isolation_steps="two"), "isolation_steps"), (dict(isolation_steps=1.0), "isolation_steps"),
    (dict(target="nearest"), "target"), (dict(bounds="exact"), "bounds"),
])
def test_bad_parameters_raise_parameter_error(bunny2, tables, kw, name):
    from bclss_runtime.errors import ParameterError

    V, F = bunny2
    with pytest.raises(ParameterError, match=name):
        correct_optimize(V, F, tables=tables, **kw)


def test_isolation_steps_three_is_accepted(tables):
    V, F = bundled_mesh("bunny")
    res = correct_optimize(V, F, tables=tables, isolation_steps=3)
    assert res.level == 3 and res.F.shape[0] == 64 * F.shape[0] and res.success.all()


def test_paper_targets_chart_free(tables):
    """use_chart=False: the un-improved target (alpha_T h3, h4, h5) sits at r_min - margin
    or r_max + margin; the improvement scales it by t* in (1, 1/alpha_T), keeping r."""
    n = 8
    b = chart_bounds(tables, n)
    g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
    rng = np.random.default_rng(5)
    th = rng.uniform(0, 2 * np.pi, 200)
    r = rng.uniform(b.r_min + 1e-3, b.r_max - 1e-3, th.size)
    h = np.stack([1 - r, r * np.cos(th), r * np.sin(th)], axis=1)
    raw, code = paper_targets(h, th, b, g3, g4, margin=0.02, improve=False, use_chart=False)
    np.testing.assert_array_equal(raw[:, 1:], h[:, 1:])
    rho = np.hypot(raw[:, 1], raw[:, 2])
    r_raw = rho / (rho + raw[:, 0])
    want = np.where(code == ELLIPTIC, b.r_min - 0.02, b.r_max + 0.02)
    np.testing.assert_allclose(r_raw, want, rtol=0, atol=5e-16)  # measured 1.1e-16
    assert {ELLIPTIC, HYPERBOLIC} == set(code.tolist())
    imp, code2 = paper_targets(h, th, b, g3, g4, margin=0.02, improve=True, use_chart=False)
    np.testing.assert_array_equal(code2, code)
    t = imp / raw
    np.testing.assert_allclose(t, t[:, :1] * np.ones(3), rtol=1e-15, atol=0)  # one factor per row
    alpha = raw[:, 0] / h[:, 0]
    assert ((t[:, 0] - 1) * (1 / alpha - t[:, 0]) > 0).all()


def test_optimize_paper_targets_with_chart_free_bounds(bunny2, tables):
    """target="paper", bounds="chart_free" on the isolated bunny: every corrected vertex,
    classified afresh, sits at r_min - margin / r_max + margin, theta kept; the
    improvement never costs more than the raw target."""
    from bclss_runtime.chart_bounds import chart_bounds as bounds_of

    V, F = bunny2
    res = correct_optimize(V, F, tables=tables, target="paper", bounds="chart_free")
    raw = correct_optimize(V, F, tables=tables, target="paper", bounds="chart_free", improve=False)
    for r in (res, raw):
        assert r.level == 0 and r.vertex.size == 20 and r.exact.all() and r.uncorrectable.size == 0
        full = classify(r.V, r.F, tables)
        ra, rb = full.of(r.vertex), r.before.of(r.vertex)
        np.testing.assert_array_equal(full.code[ra], r.target)
        want = np.array([bounds_of(tables, int(n)).r_min - 0.02 if t == ELLIPTIC else bounds_of(tables, int(n)).r_max + 0.02
                         for n, t in zip(r.valence, r.target)])
        np.testing.assert_allclose(full.r[ra], want, rtol=0, atol=2e-13)  # measured 5.1e-14
        np.testing.assert_allclose(full.theta[ra], r.before.theta[rb], rtol=0, atol=4e-13)  # measured 9.1e-14
    np.testing.assert_array_equal(res.target, raw.target)
    assert (res.ring_change <= raw.ring_change * (1 + 1e-12)).all()


def test_uncorrectable_large_valence_is_reported():
    """Valence 32 (no reachable class at any theta): the hybrid apex and bottom of a
    saddle-shaped cone are reported uncorrectable by id; nothing moves."""
    from .synthetic_meshes import saddle_cone

    V, F = saddle_cone(32)
    for target in ("min_norm", "paper"):
        res = correct_optimize(V, F, target=target)
        np.testing.assert_array_equal(res.before.vertex[res.before.code == HYBRID], [0, 33])
        np.testing.assert_array_equal(res.uncorrectable, [0, 33])
        assert res.vertex.size == 0 and res.level == 0
        np.testing.assert_array_equal(res.V, V)
