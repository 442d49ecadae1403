"""bclss_runtime.chart_bounds: the chart data of one valence, its symmetry reduction and
interpolation, against the stored datasets and np.interp."""

import numpy as np
import pytest

from bclss_runtime.chart_bounds import ChartBounds, chart_bounds, has_chart

from .synthetic_tables import chart_free_tables


@pytest.mark.parametrize("n", [5, 7, 8, 19, 33])
def test_chart_bounds_hold_the_stored_datasets(tables, n):
    cb = chart_bounds(tables, n)
    assert isinstance(cb, ChartBounds) and cb.n == n and has_chart(tables, n)
    assert cb.r_min == float(tables.get(n, "bclss", "r_min")) and cb.r_max == float(tables.get(n, "bclss", "r_max"))
    np.testing.assert_array_equal(cb.r_lo, tables.get(n, "bclss", "r_lo"))
    np.testing.assert_array_equal(cb.theta, tables.get(n, "bclss", "theta"))
    assert cb.period == pytest.approx((2 if n % 2 else 4) * np.pi / n, rel=1e-15)


def test_chart_free_tables_have_no_chart():
    assert not has_chart(chart_free_tables(), 7)


@pytest.mark.parametrize("n", [5, 8, 12])
def test_reduction_is_invariant_under_the_ring_symmetries(tables, n):
    """Shifting theta by a period or negating it (the ring chart is periodic and even) gives
    the same reduced angle, in [0, period/2], and the same interpolated boundaries."""
    cb = chart_bounds(tables, n)
    p = cb.period
    th = np.random.default_rng(3).uniform(0, 2 * np.pi, 200)
    red = cb.reduce_theta(th)
    assert (red >= 0).all() and (red <= p / 2 + 1e-15).all()
    for moved in (th + p, th - 3 * p, -th, 2 * np.pi - th):
        # measured: 8.9e-16 (the shift rounds)
        np.testing.assert_allclose(cb.reduce_theta(moved), red, rtol=0, atol=2e-15)
    t_signed, s = cb.reduce_theta_signed(th)
    np.testing.assert_array_equal(t_signed, red)
    k = (t_signed - s * th) / p
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)  # theta_r = s theta + k period


@pytest.mark.parametrize("n", [5, 7, 14])
def test_interpolation_is_np_interp_on_the_reduced_angle(tables, n):
    cb = chart_bounds(tables, n)
    th = np.random.default_rng(4).uniform(0, 2 * np.pi, 300)
    red = cb.reduce_theta(th)
    lo, hi = cb.boundaries_at(th)
    np.testing.assert_array_equal(lo, cb.r_lo_at(th))
    np.testing.assert_array_equal(hi, cb.r_hi_at(th))
    x = np.concatenate([cb.theta, cb.theta[:1] + 2 * np.pi])
    for got, y in ((lo, cb.r_lo), (hi, cb.r_hi)):
        want = np.interp(red, x, np.concatenate([y, y[:1]]))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)  # measured 0
    assert (cb.r_min <= lo + 1e-15).all() and (hi <= cb.r_max + 1e-15).all()
