"""arb enclosures of the eigenfunctions against independent computations.

Independent truth: (1) the generator's 40-digit mpmath eigenvectors and subdivision
(another library, the same closed forms); (2) sympy: the exact eigenvectors (closed forms
in sympy's cos), the exact subdivision matrix, the exact rational box-spline basis,
evaluated at rational sample points to 40 digits.
"""

import numpy as np
import pytest
import sympy as sp

from generator.curvature_enclosure import box_geometry, e_forms, mode_derivatives
from generator.eigenfunctions import refined_ring_net, ring_triangles
from generator.enclosures import DERIVS, evaluate_point_arb, patch_polynomials, ring_modes
from generator.interval_arrays import point


@pytest.mark.parametrize("n,scheme", [(5, "bclss"), (7, "loop"), (12, "bclss")])
def test_ring_modes_contain_the_40_digit_values(n, scheme):
    U, lam = ring_modes(n, scheme)
    ref, _ = refined_ring_net(n, scheme)  # float64 of the 40-digit values
    got = np.array([[float(b.mid()) for b in col] for col in U]).T
    assert np.abs(got - ref[:, 1:6]).max() < 1e-15  # measured 1.1e-16 (float64 rounding of ref)
    assert max(float(b.rad()) for col in U for b in col) < 1e-50


def _sympy_modes(n, scheme):
    """Exact psi1..psi5 nets on rings 0..5 of the next level, evaluated to 40 digits."""
    from generator.eigenstructure import closed_forms
    from generator.local_net import subdivision_matrix_sympy
    from generator.stencils import scheme_weights
    from generator.arithmetic import SYMPY

    f = closed_forms()
    c_, C_, s_, nb_ = sp.symbols("c C sigma nb", real=True)
    w = scheme_weights(n, scheme, SYMPY)
    cols, lams = [], []
    for k in (1, 2):
        sig = w.sigma[k]
        x = f["x"].subs({c_: sp.cos(2 * sp.pi * k / n), C_: sp.cos(sp.pi * k / n), s_: sig})
        y = f["y"].subs({C_: sp.cos(sp.pi * k / n), s_: sig})
        for trig in (sp.cos, sp.sin):
            v = [0] + [trig(2 * sp.pi * k * (j + 1) / n) for j in range(n)]
            v += [x * trig(2 * sp.pi * k * (j + 1) / n) for j in range(n)]
            v += [y * trig(sp.pi * k * (2 * (j + 1) + 1) / n) for j in range(n)]
            cols.append(v)
            lams.append(sig)
    nb = n * w.beta
    a, x0, y0 = (f[key].subs({nb_: nb}) for key in ("a", "x0", "y0"))
    cols.insert(2, [a] + [1] * n + [x0] * n + [y0] * n)
    lams.insert(2, sp.Rational(5, 8) - nb)
    Abar = subdivision_matrix_sympy(n, scheme, 3, 2).evalf(45)
    S5 = subdivision_matrix_sympy(n, scheme, 5, 3).evalf(45)
    out = []
    for v, lam in zip(cols, lams):
        ext = (Abar * sp.Matrix([sp.N(e, 45) for e in v])) / sp.N(lam, 45)
        ext = ext / sp.sqrt(sum(e * e for e in ext))
        out.append(S5 * ext)
    return out


def test_exact_sympy_values_at_rational_points_lie_in_the_enclosures():
    n, scheme = 5, "bclss"
    modes = _sympy_modes(n, scheme)
    poly = patch_polynomials(n, scheme)
    tris, nets = ring_triangles(n, 0)
    from generator.box_spline import basis_polynomials

    u_, v_ = sp.symbols("u v")
    basis = basis_polynomials(u_, v_)
    for t, (uq, vq) in [(0, (sp.Rational(1, 3), sp.Rational(1, 5))), (9, (sp.Rational(2, 7), sp.Rational(3, 11)))]:
        # a dyadic box of the collapsed square containing the point
        sq, tq = uq, vq / (1 - uq)
        L = 6
        i_s, i_t = int(sq * 2 ** L), int(tq * 2 ** L)
        u, v, *_ = box_geometry(np.array([L]), np.array([i_s]), np.array([L]), np.array([i_t]))
        enc = mode_derivatives(poly.coeffs, np.array([t]), u, v, 4)
        ball = evaluate_point_arb(poly, t, float(uq), float(vq))  # float point: compared loosely below
        for i in range(5):
            vals = [modes[i][int(j)] for j in nets[t]]
            p = sum(vals[k] * basis[k] for k in range(12))
            for d, (du, dv) in enumerate(DERIVS[:10]):
                exact = sp.N(sp.diff(p, u_, du, v_, dv).subs({u_: uq, v_: vq}), 40)
                assert enc.lo[0, i, d] <= float(exact) <= enc.hi[0, i, d]
                assert abs(float(ball[i][(du, dv)].mid()) - float(exact)) < 1e-12  # float point vs rational


def test_D_enclosure_matches_the_float_curvature_form():
    """D from the enclosures at points equals generator.shape_chart's c^T Q c (float64)."""
    from generator.eigenfunctions import ring_evaluator
    from generator.shape_chart import curvature_form

    n = 7
    poly = patch_polynomials(n, "bclss")
    ev = ring_evaluator(n, "bclss")
    rng = np.random.default_rng(3)
    tri = rng.integers(0, 12, 40)
    u, v = rng.random(40) * 0.5, rng.random(40) * 0.5
    vals = mode_derivatives(poly.coeffs, tri, point(u), point(v), 2)
    down = np.array([ev.tris[t][0] == "down" for t in tri])
    Q, _ = curvature_form(ev.evaluate(tri, np.where(down, 1 - u, u), np.where(down, 1 - v, v)))
    r, th = rng.random(40), rng.random(40) * 2 * np.pi
    c = np.stack([1 - r, r * np.cos(th), r * np.sin(th)], 1)
    ref = np.einsum("ki,kij,kj->k", c, Q, c)
    P = [{k: vals[:, i, j] for j, k in enumerate(DERIVS[:6])} for i in range(5)]
    Z = {k: P[2][k] * point(c[:, 0]) + P[3][k] * point(c[:, 1]) + P[4][k] * point(c[:, 2]) for k in P[0]}
    e, _ = e_forms(P[0], P[1], Z)
    D = e[0] * e[2] - e[1].square()
    scale = np.abs(ref).max()
    assert np.abs(0.5 * (D.lo + D.hi) - ref).max() < 1e-12 * scale  # measured 6e-15 relative
