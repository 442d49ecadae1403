"""Exact eigenstructure of the 2-ring subdivision matrix A by Fourier blocks.

SPEC section 3. A commutes with the rotation of the sector index, so the discrete
Fourier transform splits it into one 4x4 block (index 0: p0 and the means of the p, q,
r orbits) and one 3x3 block per index k != 0. The blocks are derived *once*, in
symbols (c = cos(2 pi k/n), C = cos(pi k/n), sigma = eigenvalue of the spoke rule at
index k, nb = n beta); their eigenvectors are closed forms in those symbols, which are
then evaluated per valence at 40 digits and rounded once to float64. There is never a
symbolic (or numeric) eigenproblem of the full matrix.

Fourier block of index k != 0, acting on (P, Q, R) with p_j = P w^j, q_j = Q w^j,
r_j = R w^(j + 1/2), w = exp(2 pi i k/n) (r_j sits half a sector further)::

    [ sigma       0     0   ]
    [ 5/8 + c/8   1/16  C/8 ]
    [ 3C/4        0     1/8 ]

Index 0, on (p0, P, Q, R) (ring means)::

    [ 1 - nb  nb   0     0   ]
    [ 3/8     5/8  0     0   ]
    [ 1/16    3/4  1/16  1/8 ]
    [ 1/8     3/4  0     1/8 ]
"""

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, List

import mpmath
import sympy as sp

from .arithmetic import MP_DPS, mp_arithmetic
from .local_net import net_size, subdivision_rows
from .stencils import scheme_weights

__all__ = [
    "SYMBOLS",
    "fourier_block",
    "index0_block",
    "closed_forms",
    "Eigenstructure",
    "eigenstructure",
    "LEADING_MODES",
]

SYMBOLS = sp.symbols("c C sigma nb", real=True)
c_, C_, s_, nb_ = SYMBOLS

LEADING_MODES = ("v0", "v1", "v2", "v3", "v4", "v5")
"""v0: all ones (1); v1, v2: index 1 cos/sin (lambda); v3: index 0 (mu);
v4, v5: index 2 cos/sin (sigma_2: mu for the BCLSS)."""


def fourier_block():
    """The 3x3 Fourier block of index k != 0 in the symbols (c, C, sigma)."""
    R = sp.Rational
    return sp.Matrix(
        [
            [s_, 0, 0],
            [R(5, 8) + c_ / 8, R(1, 16), C_ / 8],
            [R(3, 4) * C_, 0, R(1, 8)],
        ]
    )


def index0_block():
    """The 4x4 Fourier block of index 0 in the symbol nb = n beta."""
    R = sp.Rational
    return sp.Matrix(
        [
            [1 - nb_, nb_, 0, 0],
            [R(3, 8), R(5, 8), 0, 0],
            [R(1, 16), R(3, 4), R(1, 16), R(1, 8)],
            [R(1, 8), R(3, 4), 0, R(1, 8)],
        ]
    )


@lru_cache(maxsize=1)
def closed_forms():
    """Closed forms of the leading eigenvectors, derived once for all n.

    Returns
    -------
    forms : dict of sympy expressions
        ``x``, ``y``: q and r amplitudes of the sigma-eigenvector (P = 1) of the index-k
        block, in (c, C, sigma); ``a``, ``x0``, ``y0``: p0, q and r entries of the
        index-0 eigenvector of mu0 = 5/8 - nb (P = 1), in nb; ``mu0``.

    Notes
    -----
    Solved from (B - sigma I) v = 0 with the P entry fixed to 1 (SPEC section 3 lists
    the same forms; the tests compare both).
    """
    x, y, a = sp.symbols("x y a")
    B = fourier_block()
    sol = sp.solve(list((B - s_ * sp.eye(3)) * sp.Matrix([1, x, y]))[1:], [x, y], dict=True)[0]
    B0 = index0_block()
    mu0 = sp.Rational(5, 8) - nb_
    v0 = sp.Matrix([a, 1, x, y])
    eqs = list((B0 - mu0 * sp.eye(4)) * v0)
    sol0 = sp.solve([eqs[1], eqs[2], eqs[3]], [a, x, y], dict=True)[0]
    forms = {
        "x": sp.simplify(sol[x]),
        "y": sp.simplify(sol[y]),
        "a": sp.simplify(sol0[a]),
        "x0": sp.simplify(sol0[x]),
        "y0": sp.simplify(sol0[y]),
        "mu0": mu0,
    }
    residual = sp.simplify(eqs[0].subs(sol0))
    if residual != 0:  # the p0 row must hold too: mu0 is an eigenvalue
        raise ArithmeticError(f"index-0 block: mu0 is not an eigenvalue ({residual})")
    return forms


@lru_cache(maxsize=1)
def _mp_forms():
    f = closed_forms()
    kxy = sp.lambdify((c_, C_, s_), (f["x"], f["y"]), modules="mpmath")
    k0 = sp.lambdify((nb_,), (f["a"], f["x0"], f["y0"]), modules="mpmath")
    return kxy, k0


@dataclass
class Eigenstructure:
    """Eigenstructure of A for one valence and scheme, in mpmath (40 digits).

    Attributes
    ----------
    n : int
    scheme : str
    eigenvalues : list of mpf, (3n+1,)
        All eigenvalues, descending.
    fourier_index : list of int, (3n+1,)
        Fourier index of each eigenvalue (0..n/2; the +-k pair share k).
    leading : list of mpf
        lambda_0..lambda_{m-1} of the stored modes.
    right : mpmath.matrix, (3n+1, m)
        v0..v_{m-1} as columns on the 2-ring (m = 6, or 3 for n = 3, 4).
    right_ring : mpmath.matrix, (6n+1, m)
        Abar v_i / lambda_i: the eigenvectors of the spline-ring matrix M.
    left : mpmath.matrix, (m, 3n+1)
        w0..w_{m-1} as rows (zero on ring 2), w_i v_j = delta_ij.
    """

    n: int
    scheme: str
    eigenvalues: List[Any]
    fourier_index: List[int]
    leading: List[Any]
    right: Any
    right_ring: Any
    left: Any

    @property
    def W(self):
        """The (m, n+1) 1-ring part of the left eigenvectors (SPEC section 6)."""
        return self.left[:, : self.n + 1]

    def W_pinv(self):
        """Moore-Penrose inverse of W, (n+1, m): W^T (W W^T)^-1 (W has full row rank)."""
        W = self.W
        return W.T * mpmath.inverse(W * W.T)


def _apply(rows, vec):
    return [mpmath.fsum(wgt * vec[c] for c, wgt in row.items()) for row in rows]


def eigenstructure(n, scheme):
    """Spectrum and leading eigenvectors of A at valence n (SPEC section 3).

    Parameters
    ----------
    n : int
        Valence, >= 3. For n = 3, 4 only v0, v1, v2 are stored (the index-2 pair does
        not exist; at n = 3 the index-0 mu is defective).
    scheme : {"loop", "bclss"}

    Returns
    -------
    Eigenstructure

    Notes
    -----
    Normalisation (SPEC section 3, reproduces the paper's Table 1): for i = 1..5 the
    (6n+1)-vector Abar v_i / lambda_i has Euclidean norm 1; v0 is all ones. Sign: the
    ring-1 amplitude of v1, v2, v4, v5 is positive, v3 has p0 entry < 0 and ring 1 > 0.
    Entry 1 + s (s = 0..n-1) of ring 1 is SPEC's p_{s+1} at angle phi_{s+1} =
    2 pi (s+1)/n; r_{s+1} sits at phi_{s+1} + pi/n.
    """
    ar = mp_arithmetic(MP_DPS)
    w = scheme_weights(n, scheme, ar)
    kxy, k0 = _mp_forms()
    eig = [(mpmath.mpf(1), 0), (ar.rational(5, 8) - n * w.beta, 0)]
    eig += [(ar.rational(1, 8), 0), (ar.rational(1, 16), 0)]
    for k in range(1, n):
        kk = min(k, n - k)
        eig += [(w.sigma[k], kk), (ar.rational(1, 8), kk), (ar.rational(1, 16), kk)]
    eig.sort(key=lambda t: (-t[0], t[1]))

    size2 = net_size(n, 2)
    ang = [2 * mpmath.pi * (s + 1) / n for s in range(n)]
    cols = [[mpmath.mpf(1)] * size2]
    lams = [mpmath.mpf(1)]
    amps = [None]

    def fourier_pair(k):
        sig = w.sigma[k]
        x, y = kxy(ar.cos_pi(2 * k, n), ar.cos_pi(k, n), sig)
        out = []
        for trig in (mpmath.cos, mpmath.sin):
            v = [mpmath.mpf(0)]
            v += [trig(k * t) for t in ang]
            v += [x * trig(k * t) for t in ang]
            v += [y * trig(k * (t + mpmath.pi / n)) for t in ang]
            out.append(v)
        return sig, out

    sig1, (v1, v2) = fourier_pair(1)
    cols += [v1, v2]
    lams += [sig1, sig1]
    if n >= 5:
        mu0 = ar.rational(5, 8) - n * w.beta
        a, x0, y0 = k0(n * w.beta)
        cols.append([a] + [mpmath.mpf(1)] * n + [x0] * n + [y0] * n)
        lams.append(mu0)
        sig2, (v4, v5) = fourier_pair(2)
        cols += [v4, v5]
        lams += [sig2, sig2]

    rows3 = subdivision_rows(n, scheme, 3, ar)
    m = len(cols)
    right = mpmath.zeros(size2, m)
    right_ring = mpmath.zeros(net_size(n, 3), m)
    amps = []  # ring-1 amplitude of the normalised v_i (it is 1 before scaling)
    for i, (v, lam) in enumerate(zip(cols, lams)):
        ext = [e / lam for e in _apply(rows3, v)]
        scale = mpmath.mpf(1) if i == 0 else 1 / mpmath.sqrt(mpmath.fsum(e * e for e in ext))
        amps.append(scale)
        for r, e in enumerate(v):
            right[r, i] = e * scale
        for r, e in enumerate(ext):
            right_ring[r, i] = e * scale

    left = mpmath.zeros(m, size2)
    left[0, 0] = 1 - n * w.kappa
    for s in range(n):
        left[0, 1 + s] = w.kappa
    for i in range(1, m):
        if i == 3:  # index 0 (mu): c3 (1, -1/n, ..., -1/n), c3 = -1/gamma
            gamma = amps[3] - right[0, 3]  # mean of v3 on ring 1 minus v3(p0)
            left[3, 0] = -1 / gamma
            for s in range(n):
                left[3, 1 + s] = 1 / (gamma * n)
        else:  # cos / sin member: (0, 2/(n a_i) trig(k phi_s))
            k = 1 if i in (1, 2) else 2
            trig = mpmath.cos if i in (1, 4) else mpmath.sin
            for s in range(n):
                left[i, 1 + s] = 2 / (n * amps[i]) * trig(k * ang[s])
    return Eigenstructure(
        n=n,
        scheme=scheme,
        eigenvalues=[e for e, _ in eig],
        fourier_index=[k for _, k in eig],
        leading=lams,
        right=right,
        right_ring=right_ring,
        left=left,
    )

