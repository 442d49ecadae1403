"""Eigencoefficients d = W p, the exact level-1 rings, normal components, polar coordinates."""

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.eigencoefficients import (
    first_step_rings,
    oriented_normal_components,
    polar_coordinates,
    ring_coefficients,
)
from bclss_runtime.rings import ring_groups
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.subdivision import subdivide
from bclss_runtime.table_file import load_tables


@pytest.fixture(scope="module")
def tables():
    return load_tables()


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
