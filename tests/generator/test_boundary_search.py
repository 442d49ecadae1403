"""Per-angle and per-group extremes by bounds in theta, against the full (samples, theta) arrays."""

import numpy as np
import pytest

from generator.boundary_search import BlockBounds, column_extremes
from generator.shape_chart import (
    curvature_form,
    first_nonpositive,
    last_nonnegative,
    polar_coefficients,
    ring_samples,
    theta_grid,
)


def _full(Q, theta):
    """The arrays the bounds avoid forming: r_lo, r_hi and D(1), each (P, T)."""
    D0, D1, D2 = polar_coefficients(Q, theta)
    return first_nonpositive(D0, D1, D2), last_nonnegative(D0, D1, D2), D0 + D1 + D2


def _random_forms(rng, P):
    """Symmetric forms of mixed signs, with exact ties and the degenerate r_lo = 0 / r_hi = 1 cases."""
    M = rng.normal(size=(P, 3, 3))
    Q = 0.5 * (M + M.transpose(0, 2, 1))
    Q[: P // 2, 0, 0] = np.abs(Q[: P // 2, 0, 0]) + 0.5  # mostly D0 > 0, as on the ring
    Q[P // 2: P // 2 + 5, 0, 0] = -0.1  # D0 <= 0: r_lo = 0 at every angle (ties)
    Q[10:20] = Q[0:10]  # exact duplicates: the first index must win
    return Q


@pytest.mark.parametrize("n, scheme", [(5, "bclss"), (9, "loop"), (24, "bclss"), (40, "loop")])
def test_column_extremes_equal_full_arrays_on_the_ring(n, scheme):
    Q, _ = curvature_form(ring_samples(n, scheme, 8)[3])
    theta = theta_grid(n, 720)
    assert theta.size % 8 == 0  # no matrix-product tail columns: bitwise comparison (see below)
    h = theta[1] - theta[0]
    for th in (theta, theta + h / 2):
        lo, hi, _ = _full(Q, th)
        lo_min, lo_arg, hi_max, hi_arg = column_extremes(Q, th)
        assert np.array_equal(lo_min, lo.min(axis=0)) and np.array_equal(lo_arg, lo.argmin(axis=0))
        assert np.array_equal(hi_max, hi.max(axis=0)) and np.array_equal(hi_arg, hi.argmax(axis=0))


@pytest.mark.parametrize("n", [7, 19])
def test_column_extremes_on_grids_with_a_product_tail(n):
    """T % 8 != 0: BLAS computes the last T % 8 columns of the full product with another kernel,
    so there the values may differ in the last bit (measured: 1 ulp) and argmins between
    samples equal to that level may swap."""
    Q, _ = curvature_form(ring_samples(n, "bclss", 8)[3])
    theta = theta_grid(n, 1440)
    assert theta.size % 8 != 0
    lo, hi, _ = _full(Q, theta)
    lo_min, lo_arg, hi_max, hi_arg = column_extremes(Q, theta)
    body = theta.size - theta.size % 8
    assert np.array_equal(lo_min[:body], lo.min(axis=0)[:body]) and np.array_equal(lo_arg[:body], lo.argmin(axis=0)[:body])
    assert np.array_equal(hi_max[:body], hi.max(axis=0)[:body]) and np.array_equal(hi_arg[:body], hi.argmax(axis=0)[:body])
    cols = np.arange(theta.size)
    assert np.abs(lo_min - lo.min(axis=0)).max() < 1e-15 and np.abs(lo[lo_arg, cols] - lo.min(axis=0)).max() < 1e-15
    assert np.abs(hi_max - hi.max(axis=0)).max() < 1e-15 and np.abs(hi[hi_arg, cols] - hi.max(axis=0)).max() < 1e-15


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("block", [2, 7, 24])
def test_enclosures_hold_and_extremes_match_on_random_forms(seed, block):
    rng = np.random.default_rng(seed)
    Q = _random_forms(rng, 400)
    theta = 0.3 + 2 * np.pi * np.arange(96) / 96  # offset grid; 96 % 8 == 0
    lo, hi, one = _full(Q, theta)
    b = BlockBounds(Q, theta, block)
    for i, (j0, j1) in enumerate(zip(b.starts, b.ends)):
        # the enclosures contain every exact value of their block
        assert np.all(b.lo_lower[:, i] <= lo[:, j0:j1].min(axis=1))
        assert np.all(b.lo_upper[:, i] >= lo[:, j0:j1].max(axis=1))
        assert np.all(b.hi_lower[:, i] <= hi[:, j0:j1].min(axis=1))
        assert np.all(b.hi_upper[:, i] >= hi[:, j0:j1].max(axis=1))
        assert np.all(b.one_upper[:, i] >= one[:, j0:j1].max(axis=1))
    assert np.array_equal(b.ends - b.starts >= 2, np.ones(b.starts.size, bool))
    lo_min, lo_arg, hi_max, hi_arg = b.columns()
    assert np.array_equal(lo_min, lo.min(axis=0)) and np.array_equal(lo_arg, lo.argmin(axis=0))
    assert np.array_equal(hi_max, hi.max(axis=0)) and np.array_equal(hi_arg, hi.argmax(axis=0))
    assert b.all_negative_at_one() == bool(np.all(one < 0))


@pytest.mark.parametrize("seed", range(3))
def test_group_extremes_match_full_arrays(seed):
    rng = np.random.default_rng(10 + seed)
    Q = _random_forms(rng, 300)
    theta = 2 * np.pi * np.arange(120) / 120
    group = rng.integers(0, 12, size=len(Q))
    group[:12] = np.arange(12)  # every group non-empty
    lo, hi, _ = _full(Q, theta)
    b = BlockBounds(Q, theta)
    for kind, vals, sign in (("lo", lo, 1.0), ("hi", hi, -1.0)):
        value, sample, angle = b.groups(group, kind)
        flat = sign * vals
        per_sample = flat.min(axis=1)
        for g in range(12):
            idx = np.flatnonzero(group == g)
            s = idx[per_sample[idx].argmin()]  # what valence_chart did with the full arrays
            assert sample[g] == s and angle[g] == flat[s].argmin() and value[g] == vals[s, flat[s].argmin()]


def test_all_negative_at_one_detects_a_single_violation():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(200, 3, 3))
    Q = 0.5 * (M + M.transpose(0, 2, 1))
    # D(1, theta) = q11 c^2 + 2 q12 c s + q22 s^2: negative definite lower block everywhere
    Q[:, 1:, 1:] = -np.eye(2) - 0.1 * np.abs(Q[:, 1:, 1:])
    Q[:, 1, 2] = Q[:, 2, 1] = 0.0
    theta = 2 * np.pi * np.arange(64) / 64
    assert BlockBounds(Q, theta).all_negative_at_one()
    Q[137, 1, 1] = 1e-3  # D(1, 0) = q11 > 0 at one sample and the angles near 0 only
    assert not BlockBounds(Q, theta).all_negative_at_one()
    assert np.sum(_full(Q, theta)[2] >= 0) < 10


def test_bounds_reject_a_single_angle():
    with pytest.raises(ValueError, match="at least two angles"):
        BlockBounds(np.eye(3)[None], np.array([0.0]))


def test_polar_basis_factors_the_polar_coefficients():
    """A1 @ B1 = D1 and A2 @ B2 = D2 of polar_coefficients (to rounding)."""
    from generator.boundary_search import polar_basis

    _, _, _, d = ring_samples(7, "bclss", 6, 0)
    Q, _ = curvature_form(d)
    theta = theta_grid(7, 96)
    _, D1, D2 = polar_coefficients(Q, theta)
    A1, B1, A2, B2 = polar_basis(Q, theta)
    # measured: 0 (the same products); a few ulps leave room for another BLAS
    np.testing.assert_allclose(A1 @ B1, D1, rtol=0, atol=1e-15 * np.abs(D1).max())
    np.testing.assert_allclose(A2 @ B2, D2, rtol=0, atol=1e-15 * np.abs(D2).max())
