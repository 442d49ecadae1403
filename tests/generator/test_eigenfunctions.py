"""Eigenfunctions on the spline ring (SPEC section 4): exact evaluation and its checks."""

import numpy as np
import pytest

from bclss_runtime.box_spline import evaluate_basis
from generator.box_spline import box_spline_coefficients_float
from generator.eigenfunctions import naive_ring_triangles, refined_ring_net, ring_evaluator
from generator.eigen_tables import to_float
from generator.eigenstructure import eigenstructure
from generator.local_net import canonical, neighbours, point_index

VALENCES = [5, 7, 11]


def _locate(ev, P):
    for t, (kind, X, Y) in enumerate(ev.tris):
        x1, x2 = P[0] - X, P[1] - Y
        e = 1e-12
        if kind == "up" and x1 >= -e and x2 >= -e and x1 + x2 <= 1 + e:
            return t, x1, x2
        if kind == "down" and x1 <= 1 + e and x2 <= 1 + e and x1 + x2 >= 1 - e:
            return t, x1, x2
    raise ValueError(P)


@pytest.mark.parametrize("n", VALENCES)
@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_scaling_relation(n, scheme):
    # psi_i(inner boundary point P) = lambda_i psi_i(2P): level-(m+1) coords X+Y = 2 vs 4
    ev = ring_evaluator(n, scheme)
    rng = np.random.default_rng(n)
    for _ in range(20):
        a = rng.uniform(0, 2)
        P = (a, 2 - a)
        t, x1, x2 = _locate(ev, P)
        t2, y1, y2 = _locate(ev, (2 * P[0], 2 * P[1]))
        inner = ev.evaluate([t], [x1], [x2])[0, 0]
        outer = ev.evaluate([t2], [y1], [y2])[0, 0]
        assert np.abs(inner - ev.eigenvalues * outer).max() < 1e-13


@pytest.mark.parametrize("n", VALENCES)
def test_patch_vertex_values_equal_regular_limit_stencil(n):
    ev = ring_evaluator(n, "bclss")
    U, _ = refined_ring_net(n, "bclss")
    for k in (2, 3, 4):
        for b in range(k + 1):
            P = (k - b, b)
            t, x1, x2 = _locate(ev, P)
            val = ev.evaluate([t], [x1], [x2])[0, 0]
            p = canonical(n, *P, 0)
            nb = [point_index(n, *q) for q in neighbours(n, p)]
            limit = 0.5 * U[point_index(n, *p)] + U[nb].sum(axis=0) / 12
            assert np.abs(val - limit).max() < 1e-14


@pytest.mark.parametrize("n", VALENCES)
def test_c2_across_sector_ray(n):
    # sector-0 coordinates (a, b) near ray 1 are (a + b, -a) in sector 1
    e0, e1 = ring_evaluator(n, "bclss", 0), ring_evaluator(n, "bclss", 1)
    for y in np.linspace(2.05, 3.95, 9):
        t0, a0, b0 = _locate(e0, (1e-15, y))
        t1, a1, b1 = _locate(e1, (y, 1e-15))
        f0 = e0.evaluate([t0], [0.0], [b0])[:, 0]
        f1 = e1.evaluate([t1], [a1], [0.0])[:, 0]
        v, A, B, AA, AB, BB = f1
        want = np.array([v, A - B, A, AA - 2 * AB + BB, AA - AB, AA])
        assert np.abs(f0 - want).max() < 1e-13


@pytest.mark.parametrize("n", VALENCES)
def test_naive_evaluation_is_wrong_only_for_the_modified_modes(n):
    """The trap: the ring-1 triangles of the BCLSS are not box-spline patches of their nets.

    Naive = box-spline patches of the level-m rings 0..3 on the 3 triangles of a sector;
    exact = one more step, 12 patches. Compared in level-m coordinates (derivatives of
    the exact evaluation times 2 per order). psi1..psi3 agree; for psi4, psi5 the values
    differ by ~1e-4 and the second derivatives, which decide the curvature, by 3e-3..3e-2.
    """
    C = box_spline_coefficients_float()
    g = np.linspace(0, 1, 11)
    pts = [(a, b) for a in g for b in g if a + b <= 1 + 1e-12]
    for scheme in ("bclss", "loop"):
        ev = ring_evaluator(n, scheme)
        ring = to_float(eigenstructure(n, scheme).right_ring)
        tris, nets = naive_ring_triangles(n)
        dval, dsec = np.zeros(6), np.zeros(6)
        for (kind, X, Y), net in zip(tris, nets):
            u, v = np.array(pts).T
            naive = np.einsum("rkj,jm->rkm", evaluate_basis(C, u, v), ring[net])
            x1, x2 = (u, v) if kind == "up" else (1 - u, 1 - v)
            if kind == "down":
                naive[1:3] *= -1
            exact = np.stack([ev.evaluate(*[[z] for z in _locate(ev, (2 * (X + a), 2 * (Y + b)))])[:, 0]
                              for a, b in zip(x1, x2)], axis=1)
            exact[1:3] *= 2
            exact[3:] *= 4
            dval = np.maximum(dval, np.abs(naive[0] - exact[0]).max(axis=0))
            dsec = np.maximum(dsec, np.abs(naive[3:] - exact[3:]).max(axis=(0, 1)))
        assert dval[:4].max() < 1e-13 and dsec[:4].max() < 1e-12, (scheme, dval, dsec)
        if scheme == "loop":
            assert dval[4:].max() < 1e-13 and dsec[4:].max() < 1e-12
        else:
            assert np.all(dval[4:] > 5e-5), dval
            assert np.all((dsec[4:] > 2e-3) & (dsec[4:] < 5e-2)), dsec


@pytest.mark.parametrize("n", VALENCES + [19])
def test_characteristic_map_regular_and_injective(n):
    ev = ring_evaluator(n, "bclss")
    from generator.shape_chart import ring_samples

    tri, x1, x2, d = ring_samples(n, "bclss", 12)
    J = d[1, :, 1] * d[2, :, 2] - d[1, :, 2] * d[2, :, 1]
    assert np.all(J > 0)
    # boundary curves (inner X+Y=2, outer X+Y=4) of sector 0 wind by exactly 2 pi/n,
    # monotonically: with J > 0 the annulus maps one-to-one (degree-1 covering)
    for s in (2, 4):
        pts = [_locate(ev, (s - b, b)) for b in np.linspace(0, s, 400)]
        vals = np.array([ev.evaluate([t], [a], [b])[0, 0] for t, a, b in pts])
        ang = np.unwrap(np.arctan2(vals[:, 2], vals[:, 1]))
        assert np.all(np.diff(ang) > 0)
        assert abs((ang[-1] - ang[0]) - 2 * np.pi / n) < 1e-12


def test_ring_triangles_and_sample_points():
    """12 box-spline triangles per sector, each with a 12-point net; the sample grid of a
    triangle is the (k+1)(k+2)/2 points (i/k, j/k), i + j <= k."""
    from generator.eigenfunctions import ring_triangles, sample_points

    tris, nets = ring_triangles(5)
    assert len(tris) == 12 and nets.shape == (12, 12)
    assert {t[0] for t in tris} == {"up", "down"}
    for k in (1, 4, 7):
        uv = sample_points(k)
        assert uv.shape == ((k + 1) * (k + 2) // 2, 2) and uv.dtype == np.float64
        ij = np.rint(uv * k).astype(int)
        assert np.array_equal(ij / k, uv) and (ij.sum(axis=1) <= k).all() and len({tuple(r) for r in ij}) == len(ij)


def test_ring_evaluator_is_a_ring_evaluator_for_its_valence():
    from generator.eigenfunctions import RingEvaluator

    ev = ring_evaluator(7, "loop")
    assert isinstance(ev, RingEvaluator) and (ev.n, ev.scheme) == (7, "loop")
    es = eigenstructure(7, "loop")
    np.testing.assert_array_equal(ev.eigenvalues, to_float(es.leading))
