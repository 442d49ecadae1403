"""Forward-mode derivatives over interval arrays or arb balls, for the box enclosures.

:class:`Dual` carries a value and its first partials, :class:`Dual2` also the second
partials in (u, v, theta); :mod:`generator.curvature_enclosure` builds the curvature forms
from them. A partial that is None is exactly zero (skipped in the arithmetic).
"""

from .interval_arrays import Intervals

__all__ = ["Dual", "Dual2"]


class Dual:
    """A value with partial derivatives (forward mode), over Intervals or arb.

    ``d`` is a tuple of partials (None = exactly zero).
    """

    __slots__ = ("v", "d")

    def __init__(self, v, d):
        self.v = v
        self.d = tuple(d)

    def __add__(self, o):
        if not isinstance(o, Dual):
            return Dual(self.v + o, self.d)
        return Dual(self.v + o.v, tuple(_add(a, b) for a, b in zip(self.d, o.d)))

    def __sub__(self, o):
        if not isinstance(o, Dual):
            return Dual(self.v - o, self.d)
        return Dual(self.v - o.v, tuple(_sub(a, b) for a, b in zip(self.d, o.d)))

    def __neg__(self):
        return Dual(-self.v, tuple(None if a is None else -a for a in self.d))

    def __mul__(self, o):
        if not isinstance(o, Dual):
            return Dual(self.v * o, tuple(None if a is None else a * o for a in self.d))
        return Dual(self.v * o.v, tuple(_add(None if a is None else a * o.v, None if b is None else self.v * b)
                                        for a, b in zip(self.d, o.d)))

    __rmul__ = __mul__

    def square(self):
        v2 = self.v * 2
        return Dual(_square(self.v), tuple(None if a is None else a * v2 for a in self.d))


class Dual2:
    """A value with gradient and Hessian in (u, v, theta), over Intervals.

    ``g``: 3 partials, ``H``: dict (j, k), j <= k, of second partials (None = zero).
    """

    __slots__ = ("v", "g", "H")

    def __init__(self, v, g, H):
        self.v, self.g, self.H = v, tuple(g), dict(H)

    def __add__(self, o):
        return Dual2(self.v + o.v, tuple(_add(a, b) for a, b in zip(self.g, o.g)),
                     {k: _add(self.H.get(k), o.H.get(k)) for k in _HK})

    def __sub__(self, o):
        return Dual2(self.v - o.v, tuple(_sub(a, b) for a, b in zip(self.g, o.g)),
                     {k: _sub(self.H.get(k), o.H.get(k)) for k in _HK})

    def __mul__(self, o):
        if not isinstance(o, Dual2):  # a constant (float or Intervals)
            return Dual2(self.v * o, tuple(_mul(a, o) for a in self.g), {k: _mul(h, o) for k, h in self.H.items()})
        g = tuple(_add(_mul(a, o.v), _mul(b, self.v)) for a, b in zip(self.g, o.g))
        H = {}
        for j, k in _HK:
            h = _add(_mul(self.H.get((j, k)), o.v), _mul(o.H.get((j, k)), self.v))
            h = _add(h, _mul(self.g[j], o.g[k]))
            h = _add(h, _mul(self.g[k], o.g[j]))
            H[(j, k)] = h
        return Dual2(self.v * o.v, g, H)

    __rmul__ = __mul__

    def square(self):
        return self * self


_HK = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _mul(a, b):
    return None if a is None or b is None else a * b


def _add(a, b):
    return b if a is None else a if b is None else a + b


def _sub(a, b):
    return (None if b is None else -b) if a is None else a if b is None else a - b


def _square(x):
    return x.square() if isinstance(x, (Intervals, Dual)) else x * x
