"""Stencil weights of Loop's scheme and of the BCLSS in any :class:`Arithmetic`.

SPEC section 2. The runtime has the float64 twins in :mod:`bclss_runtime.stencils`.
"""

from dataclasses import dataclass
from typing import Any, Tuple

from .arithmetic import Arithmetic

__all__ = ["SCHEMES", "SchemeWeights", "scheme_weights", "is_modified"]

SCHEMES = ("loop", "bclss")


def is_modified(n, scheme):
    """True when ``scheme`` replaces Loop's spoke rule at valence ``n`` (BCLSS, n >= 5, n != 6)."""
    if scheme not in SCHEMES:
        raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")
    return scheme == "bclss" and n >= 5 and n != 6


@dataclass(frozen=True)
class SchemeWeights:
    """All weights of one scheme at one valence.

    Attributes
    ----------
    n : int
    scheme : str
    lam : number
        lambda = 3/8 + cos(2 pi/n)/4.
    beta : number
        Loop's vertex weight (both schemes).
    kappa : number
        Neighbour weight of the limit stencil, 1/(3/(8 beta) + n).
    spoke : tuple of n numbers
        c_0..c_{n-1}: spoke edge point e_j = 3/8 p0 + sum_i c_{(i-j) mod n} p_i.
    sigma : tuple of n numbers
        Eigenvalue of the spoke rule for Fourier index k = 0..n-1.
    """

    n: int
    scheme: str
    lam: Any
    beta: Any
    kappa: Any
    spoke: Tuple[Any, ...]
    sigma: Tuple[Any, ...]


def scheme_weights(n, scheme, ar: Arithmetic):
    """Weights of ``scheme`` at valence ``n`` in arithmetic ``ar``.

    Parameters
    ----------
    n : int
        Valence, n >= 3.
    scheme : {"loop", "bclss"}
    ar : Arithmetic

    Returns
    -------
    SchemeWeights

    Notes
    -----
    SPEC section 2. Loop: beta_n = (5/8 - lambda^2)/n, spoke ring weights 3/8 (m = 0),
    1/8 (m = +-1). BCLSS (n >= 5, n != 6): c_m = (5/8 + 2 lambda cos(phi_m)
    + 2 mu cos(2 phi_m))/n with mu = lambda^2, i.e. sigma = (5/8, lambda, mu, 0, ..., 0,
    mu, lambda).
    """
    if n < 3:
        raise ValueError(f"valence must be >= 3, got {n}")
    R = ar.rational
    lam = R(3, 8) + ar.cos_pi(2, n) / 4
    beta = (R(5, 8) - lam * lam) / n
    kappa = 1 / (R(3, 8) / beta + n)
    if is_modified(n, scheme):
        mu = lam * lam
        spoke = tuple(
            (R(5, 8) + 2 * lam * ar.cos_pi(2 * m, n) + 2 * mu * ar.cos_pi(4 * m, n)) / n
            for m in range(n)
        )
        sigma = tuple(
            R(5, 8) if k == 0 else lam if k in (1, n - 1) else mu if k in (2, n - 2) else R(0, 1)
            for k in range(n)
        )
    else:
        spoke = tuple(
            R(3, 8) if m == 0 else R(1, 8) if m in (1, n - 1) else R(0, 1) for m in range(n)
        )
        sigma = tuple(R(3, 8) + ar.cos_pi(2 * k, n) / 4 for k in range(n))
    return SchemeWeights(n, scheme, lam, beta, kappa, spoke, sigma)
