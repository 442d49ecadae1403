"""bclss_runtime.stencils: Loop's weights at valences with known values, and the BCLSS
spoke rule through its Fourier symbol (docs/stencils.md), against the generator's
40-digit weights stored in the tables."""

import numpy as np
import pytest

from bclss_runtime.stencils import bclss_spoke_weights, is_bclss_modified, loop_beta, loop_kappa, subdominant_eigenvalue


def test_loop_weights_at_known_valences():
    assert loop_beta(6) == 1 / 16 and loop_beta(3) == 3 / 16  # Loop (1987)
    assert loop_kappa(6) == 1 / 12  # regular limit stencil 1/2 p + 1/12 sum
    assert subdominant_eigenvalue(6) == 0.5 and subdominant_eigenvalue(4) == 0.375
    n = np.arange(3, 40)
    np.testing.assert_array_equal(loop_beta(n), [loop_beta(int(k)) for k in n])  # vectorised = scalar
    assert (loop_kappa(n) > 0).all() and (1 - n * loop_kappa(n) > 0).all()  # a convex combination


def test_modified_valences():
    np.testing.assert_array_equal(is_bclss_modified(np.arange(3, 10)), [False, False, True, False, True, True, True])


@pytest.mark.parametrize("n", [5, 7, 8, 12, 33, 64])
def test_spoke_rule_symbol_and_the_stored_weights(tables, n):
    """sum_m c_m e^{-2 pi i k m/n} is 5/8, lambda, lambda^2 at k = 0, +-1, +-2 and 0 elsewhere
    (the rule keeps Loop's eigenvalues and drops the others); the stored 40-digit weights agree."""
    c = bclss_spoke_weights(n)
    lam = subdominant_eigenvalue(n)
    sym = np.fft.fft(c)
    want = np.zeros(n)
    want[0], want[[1, -1]], want[[2, -2]] = 0.625, lam, lam * lam
    # measured: 2.2e-16 (real part), 1.5e-16 (imaginary), 8.3e-17 (weights) at n <= 64
    np.testing.assert_allclose(sym.real, want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(sym.imag, 0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c, tables.get(n, "bclss", "spoke_weights"), rtol=0, atol=3e-16)
