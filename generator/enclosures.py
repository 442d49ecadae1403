"""Rigorous enclosures of the eigenfunctions on the spline ring (arb balls).

Everything the shape charts are built from, enclosed with rigorous error bounds:

- cos(pi p / q) and the weights of both schemes as arb balls (python-flint), so the
  BCLSS spoke rule, Loop's beta, the eigenvalues lambda, mu and the closed-form
  eigenvectors of :mod:`generator.eigenstructure` (evaluated from the same sympy closed
  forms, never from a numeric eigenproblem) carry proven radii;
- the rational box-spline coefficients of :mod:`generator.box_spline` (exact fmpq);
- the exact spline ring: one more subdivision step (rings 0..3 -> rings 0..5 of the next
  level) and the 12 box-spline patches per sector of
  :func:`generator.eigenfunctions.ring_triangles`;
- per patch and mode psi1..psi5 the quartic polynomial in the patch's own coordinates
  (u, v) and its derivatives of order <= 4, as ball coefficients and as outward-rounded
  float64 intervals (:class:`PatchPolynomials`), from which
  :mod:`generator.curvature_enclosure` encloses the curvature form Q, D and the Jacobian
  of the characteristic map over boxes.

Coordinates. For an up patch (u, v) = (x1, x2), for a down patch (u, v) = (1 - x1,
1 - x2) (:mod:`bclss_runtime.box_spline`); the point reflection has determinant +1, so
the Jacobian of (psi1, psi2) and the curvature sign D are the same in (u, v) as in the
lattice coordinates of :mod:`generator.shape_chart`.

Choice of library (``benchmarks/bench_certify.py``, CPU time on a loaded shared machine):
one box evaluation of D at the centre with its gradient over the box (the mean-value
test, a few thousand scalar operations) took 1.1 ms in python-flint's arb balls and
9.8 ms in mpmath's ``iv`` intervals (pure Python), while the full box test of
:mod:`generator.certify` (second-order Taylor form at two t-ends, natural and
theta-free tests: about three times the work) took 0.075 ms per box in the vectorised
float64 interval arrays of :mod:`generator.interval_arrays` over a batch of 4096 boxes
(0.024 ms with BLAS on one thread and the Taylor form in four variables added, 2026-12-24).
arb is therefore used for everything computed once (constants, eigenvectors, patch
coefficients) and for the witnesses, where its arbitrary precision and proven radii
matter; the branch and bound evaluates batches of boxes in outward-rounded float64
interval arrays whose inputs are these arb enclosures rounded outwards. mpmath's ``iv``
offers nothing arb does not, at nine times the cost.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp
from flint import arb, ctx, fmpq

from bclss_runtime.box_spline import MONOMIALS

from .arithmetic import Arithmetic
from .box_spline import box_spline_coefficients
from .eigenfunctions import ring_triangles
from .eigenstructure import SYMBOLS, closed_forms
from .interval_arrays import Intervals
from .local_net import net_size, subdivision_rows
from .stencils import scheme_weights

__all__ = [
    "ARB_PREC",
    "arb_arithmetic",
    "DERIVS",
    "ring_modes",
    "PatchPolynomials",
    "patch_polynomials",
    "arb_to_interval",
    "evaluate_point_arb",
]

ARB_PREC = 200
"""Working precision (bits) of the ball computations."""

#: Derivative multi-indices (order in u, order in v) stored per polynomial, in this order.
DERIVS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3),
          (4, 0), (3, 1), (2, 2), (1, 3), (0, 4))
DERIV_INDEX = {d: i for i, d in enumerate(DERIVS)}
_MONO = [tuple(int(e) for e in m) for m in MONOMIALS]
_MONO_INDEX = {m: i for i, m in enumerate(_MONO)}


def _q(p, q):
    return arb(fmpq(int(p), int(q)))


def arb_arithmetic():
    """The :class:`generator.arithmetic.Arithmetic` of arb balls (sets ``flint.ctx.prec``)."""
    ctx.prec = ARB_PREC
    return Arithmetic(
        f"arb{ARB_PREC}",
        _q,
        lambda p, q: _q(p, q).cos_pi(),
        lambda p, q: _q(p, q).sin_pi(),
        lambda x: x.sqrt(),
    )


def _eval_sympy(expr, env):
    """A rational sympy expression evaluated on arb balls (symbols from ``env``)."""
    if expr.is_Symbol:
        return env[expr]
    if expr.is_Rational:
        return _q(expr.p, expr.q)
    if expr.is_Add:
        out = _q(0, 1)
        for a in expr.args:
            out = out + _eval_sympy(a, env)
        return out
    if expr.is_Mul:
        out = _q(1, 1)
        for a in expr.args:
            out = out * _eval_sympy(a, env)
        return out
    if expr.is_Pow and expr.exp.is_Integer:
        base = _eval_sympy(expr.base, env)
        e = int(expr.exp)
        out = _q(1, 1)
        for _ in range(abs(e)):
            out = out * base
        return out if e >= 0 else 1 / out
    raise TypeError(f"not a rational expression: {expr}")


def _apply(rows, vec):
    out = []
    for row in rows:
        acc = _q(0, 1)
        for c, w in row.items():
            acc = acc + w * vec[c]
        out.append(acc)
    return out


@lru_cache(maxsize=128)
def ring_modes(n, scheme):
    """Balls of psi1..psi5's nets on the level-(m+1) rings 0..5.

    Parameters
    ----------
    n : int
        Valence, 5 or >= 7.
    scheme : {"bclss", "loop"}

    Returns
    -------
    U : list of 5 lists of arb, each of length 15n+1
        Mode i+1's values on rings 0..5 of the next level (vector order of
        :mod:`generator.local_net`), from the normalised spline-ring eigenvectors
        ``Abar v_i / lambda_i`` (Euclidean norm 1, the convention of tables/SCHEMA.md).
    lam : list of 5 arb
        Their eigenvalues.

    Notes
    -----
    The same closed forms and conventions as :func:`generator.eigenstructure.eigenstructure`
    (signs: positive ring-1 amplitude, v3 with negative p0 entry), with every number a
    ball: cos(2 pi k/n) by arb's ``cos_pi`` of an exact rational.
    """
    ar = arb_arithmetic()
    w = scheme_weights(n, scheme, ar)
    f = closed_forms()
    c_, C_, s_, nb_ = SYMBOLS
    lams = []

    def pair(k):
        sig = w.sigma[k]
        env = {c_: ar.cos_pi(2 * k, n), C_: ar.cos_pi(k, n), s_: sig}
        x, y = _eval_sympy(f["x"], env), _eval_sympy(f["y"], env)
        out = []
        for trig in (ar.cos_pi, ar.sin_pi):
            v = [_q(0, 1)]
            v += [trig(2 * k * (s + 1), n) for s in range(n)]
            v += [x * trig(2 * k * (s + 1), n) for s in range(n)]
            v += [y * trig(k * (2 * (s + 1) + 1), n) for s in range(n)]
            out.append(v)
        return sig, out

    sig1, (v1, v2) = pair(1)
    nb = n * w.beta
    env0 = {nb_: nb}
    a, x0, y0 = (_eval_sympy(f[key], env0) for key in ("a", "x0", "y0"))
    v3 = [a] + [_q(1, 1)] * n + [x0] * n + [y0] * n
    mu0 = _q(5, 8) - nb
    sig2, (v4, v5) = pair(2)
    rows3 = subdivision_rows(n, scheme, 3, ar)
    rows5 = subdivision_rows(n, scheme, 5, ar)
    U = []
    for v, lam in zip((v1, v2, v3, v4, v5), (sig1, sig1, mu0, sig2, sig2)):
        ext = [e / lam for e in _apply(rows3, v)]
        norm = _q(0, 1)
        for e in ext:
            norm = norm + e * e
        scale = 1 / norm.sqrt()
        ring = [e * scale for e in ext]
        if len(ring) != net_size(n, 3):
            raise AssertionError("spline-ring net has the wrong size")
        U.append(_apply(rows5, ring))
        lams.append(lam)
    return U, lams


def _derivative(coeffs, du, dv):
    """Coefficients (15 balls) of d^(du+dv)/du^du dv^dv of a polynomial in MONOMIALS order."""
    out = [_q(0, 1)] * len(_MONO)
    for m, (i, j) in enumerate(_MONO):
        if i < du or j < dv:
            continue
        factor = 1
        for k in range(du):
            factor *= i - k
        for k in range(dv):
            factor *= j - k
        out[_MONO_INDEX[(i - du, j - dv)]] = coeffs[m] * factor
    return out


def arb_to_interval(balls):
    """Outward-rounded float64 bounds of a sequence of arb balls.

    Returns
    -------
    lo, hi : (k,) float64
        ``lo[i] <= every point of balls[i] <= hi[i]`` (float() rounds to nearest, then one
        ulp outwards).
    """
    lo = np.array([float(b.lower()) for b in balls], dtype=np.float64)
    hi = np.array([float(b.upper()) for b in balls], dtype=np.float64)
    return np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)


@dataclass
class PatchPolynomials:
    """The 12 patch polynomials of psi1..psi5 (one sector) and their derivatives.

    Attributes
    ----------
    n : int
    scheme : str
    balls : list
        ``balls[t][i][d]``: 15 arb coefficients (MONOMIALS order) of derivative DERIVS[d]
        of mode psi_{i+1} on patch t, in the patch's (u, v).
    coeffs : Intervals, shape (12, 5, 15, 15)
        The same, outward-rounded to float64 intervals.
    tris : list of (kind, X, Y)
        The patches (:func:`generator.eigenfunctions.ring_triangles`).
    """

    n: int
    scheme: str
    balls: list
    coeffs: Intervals
    tris: list


@lru_cache(maxsize=128)
def patch_polynomials(n, scheme):
    """:class:`PatchPolynomials` of valence ``n`` and ``scheme`` (cached).

    Raises
    ------
    ValueError
        ``n`` is not a chart valence (5 or >= 7).
    """
    if n < 5 or n == 6:
        raise ValueError(f"valence {n} has no shape chart (5 or >= 7 only)")
    U, _ = ring_modes(n, scheme)
    tris, nets = ring_triangles(n, 0)
    Cq = box_spline_coefficients()
    C = [[_q(sp.Rational(Cq[k, m]).p, sp.Rational(Cq[k, m]).q) for m in range(15)] for k in range(12)]
    balls = []
    for t in range(len(tris)):
        per_mode = []
        for i in range(5):
            vals = [U[i][int(j)] for j in nets[t]]
            base = []
            for m in range(15):
                acc = _q(0, 1)
                for k in range(12):
                    acc = acc + vals[k] * C[k][m]
                base.append(acc)
            per_mode.append([_derivative(base, du, dv) for du, dv in DERIVS])
        balls.append(per_mode)
    flat = [b for t in balls for i in t for d in i for b in d]
    lo, hi = arb_to_interval(flat)
    shape = (len(tris), 5, len(DERIVS), 15)
    return PatchPolynomials(n, scheme, balls, Intervals(lo.reshape(shape), hi.reshape(shape)), tris)


def evaluate_point_arb(poly, tri, u, v):
    """Derivatives of psi1..psi5 at one point of one patch, as arb balls.

    Parameters
    ----------
    poly : PatchPolynomials
    tri : int
    u, v : float or arb
        The point in the patch's (u, v) (floats are exact dyadic rationals).

    Returns
    -------
    d : list of 5 dicts
        ``d[i][(du, dv)]``: the ball of that derivative of psi_{i+1}.
    """
    ctx.prec = ARB_PREC
    u, v = arb(u), arb(v)
    pu = [arb(1)]
    pv = [arb(1)]
    for _ in range(4):
        pu.append(pu[-1] * u)
        pv.append(pv[-1] * v)
    mono = [pu[i] * pv[j] for i, j in _MONO]
    out = []
    for i in range(5):
        dd = {}
        for d, key in enumerate(DERIVS):
            acc = arb(0)
            for m in range(15):
                acc = acc + poly.balls[tri][i][d][m] * mono[m]
            dd[key] = acc
        out.append(dd)
    return out
