"""generator.arithmetic: the exact (sympy) and the 40-digit (mpmath) number systems."""

import math

import mpmath
import sympy as sp

from generator.arithmetic import MP_DPS, SYMPY, Arithmetic, mp_arithmetic


def test_sympy_arithmetic_is_exact():
    assert isinstance(SYMPY, Arithmetic)
    assert SYMPY.rational(3, 8) == sp.Rational(3, 8)
    assert sp.simplify(SYMPY.cos_pi(2, 3) + sp.Rational(1, 2)) == 0  # cos(2 pi/3) = -1/2
    assert sp.simplify(SYMPY.sin_pi(1, 4) - sp.sqrt(2) / 2) == 0
    assert sp.simplify(SYMPY.sqrt(5) ** 2 - 5) == 0


def test_mp_arithmetic_carries_its_digits():
    ar = mp_arithmetic(50)
    assert isinstance(ar, Arithmetic) and mpmath.mp.dps == 50
    # cos(pi/5) = (1 + sqrt 5)/4, to 50 digits
    assert abs(ar.cos_pi(1, 5) - (1 + mpmath.sqrt(5)) / 4) < mpmath.mpf(10) ** -48
    assert abs(ar.sin_pi(1, 6) - mpmath.mpf(1) / 2) < mpmath.mpf(10) ** -48
    assert ar.rational(1, 3) * 3 == 1 and abs(float(ar.sqrt(2)) - math.sqrt(2)) < 1e-16
    mp_arithmetic(MP_DPS)
    assert mpmath.mp.dps == MP_DPS
