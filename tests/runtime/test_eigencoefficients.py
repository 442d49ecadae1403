"""Eigencoefficients d = W p, the exact level-1 rings, normal components, polar coordinates."""

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.eigencoefficients import (
    ROUNDING,
    first_step_rings,
    oriented_normal_components,
    polar_coordinates,
    ring_coefficients,
)
from bclss_runtime.rings import ring_groups
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.subdivision import subdivide


def test_W_is_biorthogonal_to_the_right_eigenvectors(tables):
    for n in (5, 7, 12, 33):
        W = tables.get(n, "bclss", "W")
        v = tables.get(n, "bclss", "right_eigenvectors")[: n + 1]
        np.testing.assert_allclose(W @ v, np.eye(6), atol=1e-12)


def test_first_step_rings_equal_subdivision():
    """The level-1 closed 1-ring from the level-0 one (Loop spokes between modified
    vertices included) equals one BCLSS step of the whole mesh, to rounding."""
    V, F = bundled_mesh()
    conn = mesh_connectivity(V, F)
    V1, F1 = subdivide(V, F, 1)
    assert any(g.loop_spokes.any() for g in ring_groups(conn).values())  # adjacent ones exist
    for n, g in ring_groups(conn).items():
        if n < 5 or n == 6:  # unmodified vertices' spokes may follow a neighbour's rule
            continue
        P1 = first_step_rings(V[g.closed_rings()], g.loop_spokes)
        # subdivide numbers the midpoint of level-0 edge e as n0 + e: same ring order
        off = conn.ring_offsets[g.vertex][:, None] + np.arange(n)
        ref = V1[conn.n_vertices + conn.ring_edges[off]]
        np.testing.assert_allclose(P1[:, 0], V1[g.vertex], rtol=0, atol=1e-14)
        np.testing.assert_allclose(P1[:, 1:], ref, rtol=0, atol=1e-14)


def _planar_ring(n, f, start=0, reverse=False):
    phi = 2 * np.pi * (np.arange(n) + 1) / n
    x, y = np.cos(phi), np.sin(phi)
    P = np.zeros((n + 1, 3))
    P[1:, 0], P[1:, 1], P[1:, 2] = x, y, f(x, y)
    order = np.roll(np.arange(n), -start)
    if reverse:
        order = order[::-1]
    P[1:] = P[1:][order]
    return P


@pytest.mark.parametrize("n", [5, 7, 8, 11])
def test_polar_coordinates_invariant_under_relabelling(tables, n):
    """Any cyclic start and either orientation give the same r and the same theta in the
    chart's fundamental domain (SPEC section 5: period 2 pi/n or 4 pi/n, even)."""
    from bclss_runtime.chart_bounds import ChartBounds

    cb = ChartBounds(n, 0.3, 0.5, np.linspace(0, 2 * np.pi, 8, endpoint=False), np.zeros(8), np.ones(8))
    W = tables.get(n, "bclss", "W")
    f = lambda x, y: 0.3 * x * x + 0.2 * x * y - 0.1 * y * y + 0.05 * x**3  # noqa: E731
    seen = []
    for start in range(n):
        for rev in (False, True):
            P = _planar_ring(n, f, start, rev)[None]
            d = ring_coefficients(P, W)
            nrm, h, deg, flat = oriented_normal_components(d, P, W)
            r, th = polar_coordinates(h)
            assert not deg[0] and not flat[0] and h[0, 0] >= 0
            seen.append((r[0], cb.reduce_theta(th)[0]))
    seen = np.array(seen)
    # measured: r 1.1e-16 (1 ulp), reduced theta 5.6e-16 (n = 8)
    np.testing.assert_allclose(seen[:, 0], seen[0, 0], rtol=0, atol=5e-16)
    np.testing.assert_allclose(seen[:, 1], seen[0, 1], rtol=0, atol=3e-15)


def test_orientation_flip_and_flat_and_degenerate(tables):
    n = 7
    W = tables.get(n, "bclss", "W")
    P = _planar_ring(n, lambda x, y: 0.2 * x * x + 0.1 * y * y)[None]
    d = ring_coefficients(P, W)
    _, h, _, _ = oriented_normal_components(d, P, W)
    Pm = P.copy()
    Pm[..., 2] *= -1  # mirror: d3 flips relative to d1 x d2 -> normal flips, h3 stays >= 0
    dm = ring_coefficients(Pm, W)
    _, hm, _, _ = oriented_normal_components(dm, Pm, W)
    assert h[0, 0] > 0 and hm[0, 0] > 0
    np.testing.assert_allclose(np.abs(hm), np.abs(h), rtol=1e-12)
    Pf = _planar_ring(n, lambda x, y: 0 * x)[None]
    assert oriented_normal_components(ring_coefficients(Pf, W), Pf, W)[3][0]
    Pd = P.copy()
    Pd[0, 1:, 1] = 0.0  # collapse onto a line: tangent plane undefined
    assert oriented_normal_components(ring_coefficients(Pd, W), Pd, W)[2][0]


def test_d_scales_under_subdivision_where_exact(tables):
    """Where exact, w_i p evolves as lambda_i d_i (SPEC section 6)."""
    V, F = bundled_mesh()
    V1, F1 = subdivide(V, F, 1)
    V2, F2 = subdivide(V1, F1, 1)
    for n, g in ring_groups(mesh_connectivity(V1, F1)).items():
        if n in (3, 4, 6) or n > 64:
            continue
        W = tables.get(n, "bclss", "W")
        lam = tables.get(n, "bclss", "leading_eigenvalues")
        d1 = ring_coefficients(V1[g.closed_rings()], W)
        g2 = ring_groups(mesh_connectivity(V2, F2))[n]
        pos = np.searchsorted(g2.vertex, g.vertex)
        d2 = ring_coefficients(V2[g2.closed_rings()[pos]], W)
        # rings may start at different neighbours: compare rotation-invariant quantities
        for i in (0, 3):
            np.testing.assert_allclose(d2[:, i], lam[i] * d1[:, i], atol=1e-13)
        for a, b in ((1, 2), (4, 5)):
            np.testing.assert_allclose(np.linalg.norm(d2[:, [a, b]], axis=(1, 2)),
                                       lam[a] * np.linalg.norm(d1[:, [a, b]], axis=(1, 2)), atol=1e-13)


def _rings_at_level(P, level, scheme, rng):
    if level == 0:
        return P
    return first_step_rings(P, rng.random((P.shape[0], P.shape[1] - 1)) < 0.5, scheme)


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_collapsed_ring_is_degenerate_wherever_it_lies(tables, scheme):
    """A 1-ring on one point has d1 = .. = d5 = 0 exactly; in floating point they are the
    rounding noise of W p (the rows of W sum to 0 only to ~1e-14). Degenerate at every
    position and valence, level 0 and level 1, and that noise is within the documented
    floor nu_i = ROUNDING (n+1) |W_i|_1 R."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for n in range(5, 65):
        W = tables.get(n, scheme, "W")
        c = rng.uniform(-1, 1, (100, 1, 3)) * 10.0 ** rng.uniform(-3, 8, (100, 1, 1))
        for level in (0, 1):
            P = _rings_at_level(np.repeat(c, n + 1, axis=1), level, scheme, rng)
            d = ring_coefficients(P, W)
            nrm, h, deg, flat = oriented_normal_components(d, P, W)
            assert deg.all() and not flat.any() and np.isnan(nrm).all()
            R = np.abs(P[:, 0]).max(axis=1) + np.abs(P[:, 1:] - P[:, :1]).max(axis=(1, 2))
            nu = ROUNDING * (n + 1) * np.abs(W[1:6]).sum(axis=1) * R[:, None]
            worst = max(worst, float((np.abs(d[:, 1:6]).max(axis=2) / nu).max()))
    # measured: the noise reaches 0.025 (level 0) and 0.055 (level 1) of the floor
    assert worst < 0.2


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_planar_ring_is_flat_wherever_it_lies(tables, scheme):
    """A ring in a plane (the normal of d1 x d2 well defined) has h = 0 exactly: flat at
    shifts up to 1e6 ring radii, where h's rounding noise is far above FLAT_RTOL s."""
    rng = np.random.default_rng(1)
    for n in (5, 7, 12, 33, 64):
        W = tables.get(n, scheme, "W")
        P = _planar_ring(n, lambda x, y: 0 * x)
        P[:, :2] += rng.uniform(-0.2, 0.2, (n + 1, 2))
        for shift in (0.0, 1e2, 1e4, 1e6):
            Q = _rings_at_level((P + shift * rng.uniform(-1, 1, 3))[None], 1, scheme, rng)
            _, _, deg, flat = oriented_normal_components(ring_coefficients(Q, W), Q, W)
            assert flat[0] and not deg[0], (n, shift)


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_curved_ring_far_away_keeps_its_class_data(tables, scheme):
    """The floor is far below real coefficients: a curved ring of radius 1e-6 moved 1 away
    keeps r and theta to the digits the moved coordinates still hold."""
    for n in (5, 7, 12, 33, 64):
        W = tables.get(n, scheme, "W")
        P = _planar_ring(n, lambda x, y: 0.3 * x * x + 0.2 * x * y - 0.1 * y * y + 0.05 * x**3)[None] * 1e-6
        d = ring_coefficients(P, W)
        _, h, deg, flat = oriented_normal_components(d, P, W)
        Q = P + np.array([1.0, -0.75, 0.5])
        _, hq, degq, flatq = oriented_normal_components(ring_coefficients(Q, W), Q, W)
        assert not (deg | flat | degq | flatq).any()
        r, th = polar_coordinates(h)
        rq, thq = polar_coordinates(hq)
        # measured: r and theta move by up to 1.9e-10 (6 digits of the shape left)
        np.testing.assert_allclose(rq, r, rtol=0, atol=1e-9)
        np.testing.assert_allclose(thq, th, rtol=0, atol=1e-9)


@pytest.mark.parametrize("k", [-1000, -300, -7, 9, 300, 1000])
def test_floor_scales_exactly(tables, k):
    """Powers of two are exact and the floor scales with the ring: the same flags and the
    same bits of normal and h (times 2**k, where that is not subnormal) for collapsed,
    planar and curved rings."""
    rng = np.random.default_rng(2)
    for n in (5, 8, 64):
        W = tables.get(n, "bclss", "W")
        curved = _planar_ring(n, lambda x, y: 0.3 * x * x - 0.1 * y * y)
        planar = _planar_ring(n, lambda x, y: 0 * x) + [3.0, 1.0, 0.0]
        collapsed = np.repeat([[[66.0, 34.0, 79.0]]], n + 1, axis=1)[0]
        P = _rings_at_level(np.stack([curved, planar, collapsed]), 1, "bclss", rng)
        ref = oriented_normal_components(ring_coefficients(P, W), P, W)
        Pk = np.ldexp(P, k)
        got = oriented_normal_components(ring_coefficients(Pk, W), Pk, W)
        np.testing.assert_array_equal(ref[2], [False, False, True])
        np.testing.assert_array_equal(ref[3], [False, True, False])
        for i in (0, 2, 3):  # normal, degenerate, flat
            np.testing.assert_array_equal(got[i], ref[i])
        normal = np.abs(np.ldexp(ref[1], k)) >= np.finfo(float).tiny  # h at 2**k not subnormal
        np.testing.assert_array_equal(got[1][normal], np.ldexp(ref[1], k)[normal])
