"""Closed-form stencil weights of Loop's scheme and of the BCLSS, in float64.

These are the rules of docs/stencils.md as functions of the valence, valid for any
valence (300 included), not only tabled ones. The generator builds the same weights
symbolically (``generator.stencils``); tests compare the two.
"""

import numpy as np

__all__ = [
    "loop_beta",
    "loop_kappa",
    "subdominant_eigenvalue",
    "is_bclss_modified",
    "bclss_spoke_weights",
]


def loop_beta(n):
    """Loop's (1987) vertex weight beta_n.

    Parameters
    ----------
    n : int or (k,) int array
        Valence(s), n >= 3.

    Returns
    -------
    beta : float or (k,) float64 array
        ``(5/8 - (3/8 + cos(2 pi/n)/4)**2) / n``; ``beta_6 = 1/16``.

    Notes
    -----
    docs/stencils.md. The new vertex point is ``(1 - n beta) p + beta * sum(neighbours)``.
    """
    n = np.asarray(n, dtype=np.float64)
    lam = subdominant_eigenvalue(n)
    return (0.625 - lam * lam) / n


def loop_kappa(n):
    """Weight of each 1-ring neighbour in Loop's limit-position stencil.

    Parameters
    ----------
    n : int or (k,) int array
        Valence(s).

    Returns
    -------
    kappa : float or (k,) float64 array
        ``1 / (3 / (8 beta_n) + n)``; the limit point is
        ``(1 - n kappa) p + kappa * sum(neighbours)``.

    Notes
    -----
    docs/eigenstructure.md (left eigenvector w0). The BCLSS keeps Loop's index-0 block, so it
    shares this stencil.
    """
    n_arr = np.asarray(n, dtype=np.float64)
    return 1.0 / (3.0 / (8.0 * loop_beta(n_arr)) + n_arr)


def subdominant_eigenvalue(n):
    """lambda_n = 3/8 + cos(2 pi/n)/4, the subdominant eigenvalue of Loop and BCLSS."""
    n = np.asarray(n, dtype=np.float64)
    return 0.375 + 0.25 * np.cos(2.0 * np.pi / n)


def is_bclss_modified(n):
    """True where the BCLSS replaces Loop's spoke rule: valence n >= 5 and n != 6."""
    n = np.asarray(n)
    return (n >= 5) & (n != 6)


def bclss_spoke_weights(n):
    """Ring weights c_0..c_{n-1} of the BCLSS spoke edge rule.

    Parameters
    ----------
    n : int
        Valence, n >= 5 and n != 6.

    Returns
    -------
    c : (n,) float64 array
        ``c[m] = (5/8 + 2 lambda cos(phi_m) + 2 mu cos(2 phi_m)) / n`` with
        ``phi_m = 2 pi m / n``, ``mu = lambda**2``. The new point on spoke j is
        ``e_j = 3/8 p0 + sum_i c[(i - j) mod n] p_i``; ``sum(c) = 5/8``.

    Notes
    -----
    docs/stencils.md: the Fourier symbol of ``c`` is sigma_0 = 5/8, sigma_{+-1} = lambda,
    sigma_{+-2} = lambda**2, sigma_k = 0 otherwise.
    """
    n = int(n)
    lam = float(subdominant_eigenvalue(n))
    phi = 2.0 * np.pi * np.arange(n) / n
    return (0.625 + 2.0 * lam * np.cos(phi) + 2.0 * lam * lam * np.cos(2.0 * phi)) / n
