"""Eigenstructure of A (SPEC section 3) against identities and independent closed forms."""

import numpy as np
import pytest
import sympy as sp

from generator.eigenstructure import SYMBOLS, closed_forms, fourier_block, index0_block
from generator.local_net import subdivision_matrix_sympy, two_ring_matrix

VALENCES = [3, 4, 5, 7, 8, 13, 27, 64]


def _table(tables, n, scheme):
    g = lambda name: tables.get(n, scheme, name)
    return g


def test_blocks_have_the_predicted_spectrum():
    c, C, s, nb = SYMBOLS
    lam = sp.Symbol("L")
    assert sp.expand(fourier_block().charpoly(lam).as_expr()
                     - (lam - s) * (lam - sp.Rational(1, 16)) * (lam - sp.Rational(1, 8))) == 0
    mu0 = sp.Rational(5, 8) - nb
    assert sp.expand(index0_block().charpoly(lam).as_expr()
                     - (lam - 1) * (lam - mu0) * (lam - sp.Rational(1, 16)) * (lam - sp.Rational(1, 8))) == 0


def test_closed_forms_equal_spec_transcription():
    c, C, s, nb = SYMBOLS
    f = closed_forms()
    R = sp.Rational
    x_spec = (R(5, 8) + c / 8 + R(3, 64) * (1 + c) / (s - R(1, 8))) / (s - R(1, 16))
    y_spec = R(3, 4) * C / (s - R(1, 8))
    # SPEC's x uses (1 + c) = 2 C^2: substitute c = 2 C^2 - 1 in both
    assert sp.simplify((f["x"] - x_spec).subs(c, 2 * C**2 - 1)) == 0
    assert sp.simplify(f["y"] - y_spec) == 0
    mu = R(5, 8) - nb
    a = -8 * nb / 3
    y0 = (R(3, 4) - nb / 3) / (mu - R(1, 8))
    x0 = (R(5, 8) + (a + 2 + 2 * y0) / 16) / (mu - R(1, 16))
    assert sp.simplify(f["a"] - a) == 0
    assert sp.simplify(f["y0"] - y0) == 0
    assert sp.simplify(f["x0"] - x0) == 0


@pytest.mark.parametrize("n", VALENCES)
@pytest.mark.parametrize("scheme", ["loop", "bclss"])
def test_eigen_identities(shipped_tables, n, scheme):
    g = _table(shipped_tables, n, scheme)
    A = two_ring_matrix(n, scheme)
    V, L, lam = g("right_eigenvectors"), g("left_eigenvectors"), g("leading_eigenvalues")
    assert np.abs(A @ V - V * lam).max() < 1e-13
    assert np.abs(L @ A - lam[:, None] * L).max() < 1e-13
    assert np.abs(L @ V - np.eye(len(lam))).max() < 1e-13
    assert np.all(L[:, n + 1:] == 0)
    assert np.abs(A.sum(1) - 1).max() < 1e-15
    # Loop's limit stencil
    lamn = 3 / 8 + np.cos(2 * np.pi / n) / 4
    beta = (5 / 8 - lamn**2) / n
    kappa = 1 / (3 / (8 * beta) + n)
    assert np.allclose(L[0, : n + 1], [1 - n * kappa] + [kappa] * n, rtol=0, atol=1e-15)
    # normalisation: ||Abar v_i / lambda_i|| = 1, v0 = 1
    ring = g("right_eigenvectors_ring")
    assert np.all(V[:, 0] == 1)
    assert np.allclose(np.linalg.norm(ring[:, 1:], axis=0), 1, atol=1e-14)
    if n >= 5:
        assert V[0, 3] < 0 and np.all(V[1 : n + 1, 3] > 0)
    W, Wp = g("W"), g("W_pinv")
    assert np.abs(Wp - np.linalg.pinv(W)).max() < 1e-12
    assert np.abs(W @ Wp - np.eye(W.shape[0])).max() < 1e-13


@pytest.mark.parametrize("n", [5, 7, 8, 9, 10, 12, 16, 33, 64])
def test_loop_spectrum_closed_forms(n):
    A = two_ring_matrix(n, "loop")
    ev = np.sort(np.linalg.eigvals(A).real)
    lamn = 3 / 8 + np.cos(2 * np.pi / n) / 4
    beta = (5 / 8 - lamn**2) / n
    want = [1, 5 / 8 - n * beta] + [1 / 8] * n + [1 / 16] * n
    want += [3 / 8 + np.cos(2 * np.pi * k / n) / 4 for k in range(1, n)]
    # measured 4.3e-15 (n = 64): A is diagonalisable, so the repeated eigenvalues 1/8 and
    # 1/16 come out to rounding (a defective one would err by ~sqrt(eps) = 1e-8)
    assert np.allclose(ev, np.sort(want), rtol=0, atol=2e-14)


@pytest.mark.parametrize("n", [5] + list(range(7, 65)))
def test_bclss_spectrum(shipped_tables, n):
    ev = shipped_tables.get(n, "bclss", "eigenvalues")
    lam = 3 / 8 + np.cos(2 * np.pi / n) / 4
    assert ev[0] == 1
    assert np.allclose(ev[1:3], lam, rtol=0, atol=1e-15)
    assert np.allclose(ev[3:6], lam**2, rtol=0, atol=1e-15)
    assert np.all(ev[6:] < lam**2 - 1e-3)
    # a plain numeric eigvals of A agrees with the symbolic eigenvalues
    num = np.sort(np.linalg.eigvals(two_ring_matrix(n, "bclss")).real)[::-1]
    assert np.allclose(num, ev, rtol=0, atol=1e-14)  # measured 2.0e-15 over n = 5, 7..64


def _spec_vectors_exact(n, scheme):
    """v1..v5 from SPEC's closed forms, in sympy, normalised with the sympy Abar."""
    R = sp.Rational
    lam = R(3, 8) + sp.cos(2 * sp.pi / n) / 4
    beta = (R(5, 8) - lam**2) / n
    sig = {1: lam, 2: lam**2 if scheme == "bclss" else R(3, 8) + sp.cos(4 * sp.pi / n) / 4}
    phi = [2 * sp.pi * (s + 1) / n for s in range(n)]
    vecs = []
    for k, trig in ((1, sp.cos), (1, sp.sin), (0, None), (2, sp.cos), (2, sp.sin)):
        if k == 0:
            mu = R(5, 8) - n * beta
            a = -8 * n * beta / 3
            y0 = (R(3, 4) - n * beta / 3) / (mu - R(1, 8))
            x0 = (R(5, 8) + (a + 2 + 2 * y0) / 16) / (mu - R(1, 16))
            v, ev = [a] + [1] * n + [x0] * n + [y0] * n, mu
        else:
            s_, c = sig[k], sp.cos(2 * sp.pi * k / n)
            x = (R(5, 8) + c / 8 + R(3, 64) * (1 + c) / (s_ - R(1, 8))) / (s_ - R(1, 16))
            y = R(3, 4) * sp.cos(sp.pi * k / n) / (s_ - R(1, 8))
            v = [0] + [trig(k * t) for t in phi] + [x * trig(k * t) for t in phi]
            v += [y * trig(k * (t + sp.pi / n)) for t in phi]
            ev = s_
        vecs.append(([sp.N(e, 50) for e in v], sp.N(ev, 50)))
    Ab = subdivision_matrix_sympy(n, scheme, 3).evalf(50)  # exact entries, evaluated at 50 digits
    out = []
    for v, ev in vecs:
        ext = (Ab * sp.Matrix(v)) / ev
        norm = sp.sqrt(sum(e**2 for e in ext))
        out.append([e / norm for e in v])
    return out


@pytest.mark.parametrize("n,scheme", [(5, "bclss"), (7, "bclss"), (8, "loop"), (11, "bclss")])
def test_float_tables_match_40_digit_symbolic(shipped_tables, n, scheme):
    V = shipped_tables.get(n, scheme, "right_eigenvectors")
    exact = _spec_vectors_exact(n, scheme)
    for i, col in enumerate(exact, start=1):
        ref = np.array([float(e) for e in col])
        scale = np.abs(ref).max()
        assert np.abs(V[:, i] - ref).max() <= 1e-14 * scale


def test_eigenstructure_record_of_one_valence(shipped_tables):
    """The Eigenstructure of valence 7 (Loop): lambda = 3/8 + cos(2 pi/7)/4 (Loop's subdominant
    eigenvalue, closed form), and its float rows are the shipped W."""
    from generator.eigen_tables import to_float
    from generator.eigenstructure import Eigenstructure, eigenstructure

    es = eigenstructure(7, "loop")
    assert isinstance(es, Eigenstructure) and (es.n, es.scheme) == (7, "loop")
    lam = 3 / 8 + np.cos(2 * np.pi / 7) / 4
    # measured: 0 (the 40-digit value rounds to the float closed form)
    np.testing.assert_allclose(to_float(es.leading)[1:3], [lam, lam], rtol=3e-16)
    np.testing.assert_allclose(to_float(es.leading), shipped_tables.get(7, "loop", "leading_eigenvalues"), rtol=0, atol=0)
