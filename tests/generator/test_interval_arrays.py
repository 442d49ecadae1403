"""Outward-rounded interval arrays against exact rational arithmetic (fractions)."""

from fractions import Fraction

import numpy as np

from generator.interval_arrays import Intervals, point


def _exact(x):
    return [Fraction(float(v)) for v in np.ravel(x)]


def test_products_and_sums_contain_the_exact_rational_results():
    rng = np.random.default_rng(7)
    a = rng.standard_normal(400) * 10.0 ** rng.integers(-30, 30, 400)
    b = rng.standard_normal(400) * 10.0 ** rng.integers(-30, 30, 400)
    A, B = point(a), point(b)
    for iv, op in ((A * B, lambda x, y: x * y), (A + B, lambda x, y: x + y), (A - B, lambda x, y: x - y)):
        for x, y, lo, hi in zip(_exact(a), _exact(b), _exact(iv.lo), _exact(iv.hi)):
            assert lo <= op(x, y) <= hi
    # sum over an axis of 15 terms of mixed sign and size (cancellation)
    m = rng.standard_normal((50, 15)) * 10.0 ** rng.integers(-8, 8, (50, 15))
    s = point(m).sum(axis=1)
    for row, lo, hi in zip(m, s.lo, s.hi):
        exact = sum(Fraction(float(v)) for v in row)
        assert Fraction(float(lo)) <= exact <= Fraction(float(hi))


def test_interval_product_covers_every_corner_and_square_is_nonnegative():
    x = Intervals(np.array([-2.0, 0.5, -3.0]), np.array([1.0, 2.0, -1.0]))
    y = Intervals(np.array([-1.0, -4.0, 2.0]), np.array([3.0, 1.0, 5.0]))
    p = x * y
    for k in range(3):
        corners = [a * b for a in (x.lo[k], x.hi[k]) for b in (y.lo[k], y.hi[k])]
        assert p.lo[k] <= min(corners) and p.hi[k] >= max(corners)
    sq = x.square()
    assert sq.lo[0] == 0.0 and sq.hi[0] >= 4.0 and sq.lo[2] <= 1.0 <= sq.lo[2] + 1e-15 and sq.hi[2] >= 9.0
