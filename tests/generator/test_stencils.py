"""generator.stencils: Loop's and the BCLSS weights, against Loop's closed forms."""

import pytest
import sympy as sp

from generator.arithmetic import SYMPY
from generator.stencils import SCHEMES, SchemeWeights, is_modified, scheme_weights


@pytest.mark.parametrize("n", [3, 5, 6, 7, 12])
def test_loop_weights_are_loops_closed_forms(n):
    w = scheme_weights(n, "loop", SYMPY)
    assert isinstance(w, SchemeWeights) and (w.n, w.scheme) == (n, "loop")
    lam = sp.Rational(3, 8) + sp.cos(2 * sp.pi / n) / 4  # Loop (1987): beta = (5/8 - lambda^2)/n
    assert sp.simplify(w.beta - (sp.Rational(5, 8) - lam**2) / n) == 0
    assert sp.simplify(w.kappa - 1 / (3 / (8 * w.beta) + n)) == 0
    # the spoke rule 3/8 p0 + 3/8 p_j + 1/8 (p_{j-1} + p_{j+1}) on the ring
    assert w.spoke[0] == sp.Rational(3, 8) and w.spoke[1] == w.spoke[-1] == sp.Rational(1, 8)
    assert all(c == 0 for c in w.spoke[2:-1])


def test_which_valences_the_bclss_modifies():
    assert set(SCHEMES) == {"loop", "bclss"}
    assert [n for n in range(3, 13) if is_modified(n, "bclss")] == [5, 7, 8, 9, 10, 11, 12]
    assert not any(is_modified(n, "loop") for n in range(3, 13))
    for n in (3, 4, 6):  # unmodified valences: the BCLSS weights are Loop's
        a, b = scheme_weights(n, "bclss", SYMPY), scheme_weights(n, "loop", SYMPY)
        assert [sp.simplify(x - y) for x, y in zip(a.spoke, b.spoke)] == [0] * n
    w = scheme_weights(7, "bclss", SYMPY)
    assert abs(sp.N(sum(w.spoke) - sp.Rational(5, 8), 50)) < 1e-45  # affine: 3/8 + sum c = 1
