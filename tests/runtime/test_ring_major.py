"""The fast classification path equals the per-ring functions bit for bit.

classify_topology gathers rings ring-major and multiplies whole blocks of them at once
(:mod:`bclss_runtime.eigencoefficients`, ring-major section), and interpolates both chart
boundaries with one interval search (:meth:`ChartBounds.boundaries_at`). The references
are the per-ring functions the runtime used before (first_step_rings, ring_coefficients,
oriented_normal_components: one np.matmul per ring) and np.interp; equality is bitwise
(``view(int64)``), including signed zeros, on random rings of mixed magnitudes, flat and
degenerate ones, and in both the merged and the ring-by-ring regime.
"""

import numpy as np
import pytest

from bclss_runtime import eigencoefficients as ec


def bits(a):
    return np.ascontiguousarray(a).view(np.int64)


def _rings(rng, G, n):
    P = rng.standard_normal((G, n + 1, 3)) * np.exp2(rng.integers(-60, 60, (G, 1, 1)))
    P[::17] = P[::17, :1]  # all points equal: degenerate
    P[1::19, 1:] = P[1::19, :1] + rng.standard_normal((P[1::19].shape[0], n, 3)) * [1, 1, 0]
    P[2::23, :, 2] = -0.0  # flat rings with signed zeros
    P[3::29] = np.round(P[3::29])  # small integers: many exact zeros in the products
    return P


@pytest.mark.parametrize("n", [5, 7, 8, 11, 14, 15, 20])
@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_ring_major_pipeline_is_bit_identical(tables, n, scheme):
    if n not in tables.valences(scheme):
        pytest.skip("valence not tabled")
    rng = np.random.default_rng(n)
    W = np.asarray(tables.get(n, scheme, "W"), dtype=np.float64)
    B = ec.block_size(W)
    for G in (1, 37, 3 * B + 5, 3 * B + B // 2):  # ring by ring, merged blocks + rest
        P = _rings(rng, G, n)
        loop_spokes = rng.random((G, n)) < 0.4
        X = np.ascontiguousarray(P.transpose(1, 0, 2))
        ref1 = ec.first_step_rings(P, loop_spokes, scheme)
        got1 = ec.ring_major_first_step(X, np.ascontiguousarray(loop_spokes.T), scheme)
        assert np.array_equal(bits(ref1), bits(got1.transpose(1, 0, 2)))
        d_ref = ec.ring_coefficients(ref1, W)
        d = ec.ring_major_coefficients(got1, W)
        assert np.array_equal(bits(d_ref), bits(d))
        with np.errstate(all="ignore"):
            ref = ec.oriented_normal_components(d_ref, ref1, W)
            got = ec.ring_major_normal_components(d, got1, W, np.linalg.norm(W[3:6], 2))
        for a, b in zip(ref, got):
            assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))
    assert ref[2].any() and ref[3].any()  # the degenerate and flat cases occurred


def test_merged_products_only_where_they_agree():
    """The probe's decision holds on other data: where it allows merged products (of the
    matrix itself or, for an odd number of rows, with a zero row appended) they give the
    per-ring bits, for whole blocks, a zero-padded rest and a group smaller than a block."""
    rng = np.random.default_rng(11)
    merged = padded = 0
    for n in range(3, 22):
        for A in (*ec._first_step_matrices(n), ec._first_step_matrices(n)[1][1:]):
            A = np.ascontiguousarray(A)
            plan = ec._merge_plan(A)
            if plan is None:
                continue
            merged += 1
            padded += plan[0].shape[0] > A.shape[0]
            B = ec.block_size(A)
            for G in (2 * B, 2 * B + B // 2, B // 2):
                P = _rings(rng, G, n)
                X = np.ascontiguousarray(P.transpose(1, 0, 2))
                Y = ec.ring_major_matmul(A, X)
                assert Y.shape == (A.shape[0], G, 3)
                assert np.array_equal(bits(np.matmul(A, P)), bits(Y.transpose(1, 0, 2)))
    if not merged:
        pytest.skip("this BLAS gives no merged product the per-ring bits")
    # measured here (OpenBLAS, numpy 2.4): all 57 matrices merged, 22 of them with a zero row


def test_chart_boundaries_at_equal_np_interp(tables):
    rng = np.random.default_rng(5)
    checked = 0
    for scheme in ("bclss", "loop"):
        for n in tables.valences(scheme):
            try:
                b = tables.chart_bounds(n, scheme)
            except Exception:  # valences without charts
                continue
            grid = np.asarray(b.theta)
            theta = np.concatenate([rng.uniform(-20, 20, 20000), grid, np.nextafter(grid, 9),
                                    np.nextafter(grid, -9), [0.0, -0.0, np.pi, b.period / 2]])
            lo, hi = b.boundaries_at(theta)
            assert np.array_equal(bits(lo), bits(b.r_lo_at(theta)))
            assert np.array_equal(bits(hi), bits(b.r_hi_at(theta)))
            checked += 1
    assert checked > 10
    lo, hi = b.boundaries_at(np.array([np.nan, 0.5]))  # NaN: np.interp's answer
    assert np.isnan(lo[0]) and lo[1] == b.r_lo_at([0.5])[0]
