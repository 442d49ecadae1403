"""Arrays of closed float64 intervals with outward rounding (vectorised interval arithmetic).

Each operation computes its bounds in IEEE double round-to-nearest and then moves each
bound outwards by 2^-51 |x| + 2^-1073, at least one ulp (2^-51 |x| is two ulps of x's
binade or more, exactly computed; the absolute term covers subnormal results): the exact
result of an operation on any points of the operands lies within half an ulp of the
rounded bound, so the widened interval contains it. (numpy.nextafter does the same by
exactly one ulp at four times the cost; an overflow gives an infinite, still valid, bound.) Only +, -, * and sums are provided: the
curvature enclosures need nothing else. Inputs come from arb balls rounded outwards
(:func:`generator.enclosures.arb_to_interval`) or from exact floats.

Sums over an axis use numpy's summation with the classical bound
``|fl(sum) - sum| <= (k - 1) u sum |x_i|`` (u = 2^-53, any summation order), doubled, plus
``k`` times the smallest subnormal for underflow, then one ulp outwards.
"""

import numpy as np

__all__ = ["Intervals", "point", "hull_magnitude"]

_DOWN, _UP = -np.inf, np.inf
_TINY = np.nextafter(0.0, 1.0)


_REL = 2.0 ** -51
_ABS = 2.0 ** -1073


def _down(x):
    """A float below every real within half an ulp of x (x - 2^-51 |x| - 2^-1073, rounded)."""
    return x - (np.abs(x) * _REL + _ABS)


def _up(x):
    """A float above every real within half an ulp of x."""
    return x + (np.abs(x) * _REL + _ABS)


class Intervals:
    """An array of intervals [lo, hi] (float64, same shape).

    Parameters
    ----------
    lo, hi : array_like float64
        Bounds; ``lo <= hi`` is the caller's promise (not checked, for speed).
    """

    __slots__ = ("lo", "hi")
    __array_priority__ = 100  # numpy scalars on the left defer to these operators

    def __init__(self, lo, hi):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)

    @property
    def shape(self):
        return np.broadcast_shapes(self.lo.shape, self.hi.shape)

    def __getitem__(self, key):
        return Intervals(self.lo[key], self.hi[key])

    def __repr__(self):
        return f"Intervals(lo={self.lo!r}, hi={self.hi!r})"

    @staticmethod
    def _wrap(x):
        if isinstance(x, Intervals):
            return x
        x = np.asarray(x, dtype=np.float64)  # exact floats only (the caller's promise)
        return Intervals(x, x)

    def __add__(self, other):
        o = self._wrap(other)
        return Intervals(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other):
        o = self._wrap(other)
        return Intervals(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, other):
        return self._wrap(other) - self

    def __neg__(self):
        return Intervals(-self.hi, -self.lo)

    def __mul__(self, other):
        o = self._wrap(other)
        a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
        lo = np.minimum(np.minimum(a, b), np.minimum(c, d))
        hi = np.maximum(np.maximum(a, b), np.maximum(c, d))
        return Intervals(_down(lo), _up(hi))

    __rmul__ = __mul__

    def square(self):
        """Enclosure of x**2 (tighter than x * x: the same point twice)."""
        a, b = self.lo * self.lo, self.hi * self.hi
        hi = np.maximum(a, b)
        lo = np.where((self.lo <= 0) & (self.hi >= 0), 0.0, np.minimum(a, b))
        return Intervals(np.maximum(_down(lo), 0.0), _up(hi))

    def sum(self, axis):
        """Enclosure of the sum over ``axis`` (see the module notes for the error bound)."""
        k = self.lo.shape[axis]
        gamma = 2.0 * k * 2.0 ** -53
        lo = np.sum(self.lo, axis=axis)
        hi = np.sum(self.hi, axis=axis)
        elo = gamma * np.sum(np.abs(self.lo), axis=axis) + k * _TINY
        ehi = gamma * np.sum(np.abs(self.hi), axis=axis) + k * _TINY
        return Intervals(_down(_down(lo) - _up(elo)), _up(_up(hi) + _up(ehi)))

    def magnitude(self):
        """Upper bound of |x| over each interval (exact: max(|lo|, |hi|))."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def contains(self, x):
        """Whether the float values ``x`` lie in the intervals (elementwise bool)."""
        x = np.asarray(x, dtype=np.float64)
        return (self.lo <= x) & (x <= self.hi)


def point(x):
    """Degenerate intervals [x, x] of exact float64 values ``x``."""
    x = np.asarray(x, dtype=np.float64)
    return Intervals(x, x.copy())


def hull_magnitude(values):
    """Upper bound of |x| over several Intervals (elementwise maximum of magnitudes)."""
    out = None
    for v in values:
        m = v.magnitude()
        out = m if out is None else np.maximum(out, m)
    return out
