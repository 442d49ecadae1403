"""Number systems in which the generator evaluates its closed forms.

The same stencil and eigenvector formulas are evaluated either exactly (sympy) for
the symbolic matrices and the tests, or in mpmath at 40 significant digits for the
tables (then rounded once to float64). An :class:`Arithmetic` bundles the few
primitives the formulas need.
"""

from dataclasses import dataclass
from typing import Any, Callable

import mpmath
import sympy as sp

__all__ = ["Arithmetic", "SYMPY", "mp_arithmetic", "MP_DPS"]

MP_DPS = 40
"""Significant decimal digits of the mpmath evaluation behind the float tables."""


@dataclass(frozen=True)
class Arithmetic:
    """Primitives of one number system.

    Attributes
    ----------
    name : str
    rational : callable (p, q) -> number
        The exact rational p/q.
    cos_pi : callable (p, q) -> number
        cos(pi * p / q).
    sin_pi : callable (p, q) -> number
        sin(pi * p / q).
    sqrt : callable (x) -> number
    """

    name: str
    rational: Callable[[int, int], Any]
    cos_pi: Callable[[int, int], Any]
    sin_pi: Callable[[int, int], Any]
    sqrt: Callable[[Any], Any]


SYMPY = Arithmetic(
    "sympy",
    lambda p, q: sp.Rational(p, q),
    lambda p, q: sp.cos(sp.pi * sp.Rational(p, q)),
    lambda p, q: sp.sin(sp.pi * sp.Rational(p, q)),
    sp.sqrt,
)


def mp_arithmetic(dps=MP_DPS):
    """mpmath arithmetic at ``dps`` significant digits (sets ``mpmath.mp.dps``)."""
    mpmath.mp.dps = dps
    return Arithmetic(
        f"mpmath{dps}",
        lambda p, q: mpmath.mpf(p) / q,
        lambda p, q: mpmath.cospi(mpmath.mpf(p) / q),
        lambda p, q: mpmath.sinpi(mpmath.mpf(p) / q),
        mpmath.sqrt,
    )
