"""Certified classes: the elliptic / hyperbolic vertices that the proven cell bounds cover.

:attr:`bclss_runtime.classification.Classification.certified` (and ``r_error``,
``theta_error``) come from here, on first access, computed from the classification's own arrays:
rigorous error bounds of each vertex's (r, theta) (:mod:`bclss_runtime.polar_errors`) and
the proven per-cell bounds of its valence (:mod:`bclss_runtime.cell_bounds`). Computing
them only when asked keeps :func:`~bclss_runtime.classification.classify` as fast as
without them.
"""

import numpy as np

from .cell_bounds import certify_rows
from .polar_errors import polar_error_bounds

__all__ = ["certify_classes", "merged_proof"]

_CHUNK = 8192  # rows per batch: bounds the copies and temporaries


def certify_classes(valence, level, d, h, r, theta, proof):
    """Where an elliptic or a hyperbolic class is proven, and the error bounds of (r, theta).

    Parameters
    ----------
    valence, level : (k,) int arrays
        Per row of a classification (``level`` 1: the level-1 ring was used).
    d : (k, 6, 3) float64 array
    h : (k, 3) float64 array
    r, theta : (k,) float64 arrays
    proof : tuple or None
        (dict valence -> :class:`~bclss_runtime.cell_bounds.CellBounds`, R) with R a bound
        on every coordinate of every ring: the mesh's largest |coordinate| (one number per
        call, looser where rings lie much nearer the origin than the mesh's extent); None:
        the tables hold no cell bounds for any listed valence.

    Returns
    -------
    elliptic, hyperbolic : (k,) bool arrays
        Every (r, theta) within the error bounds lies in the proven elliptic (hyperbolic)
        region of the cells it meets (the caller compares with the row's class).
    r_error, theta_error : (k,) float64 arrays
        Bounds on |r - r*| and on the angle between theta and theta*; NaN for rows of
        valences without cell bounds and for rows without (r, theta).
    """
    k = len(r)
    elliptic = np.zeros(k, bool)
    hyperbolic = np.zeros(k, bool)
    r_error = np.full(k, np.nan)
    theta_error = np.full(k, np.nan)
    if proof is None or not proof[0]:
        return elliptic, hyperbolic, r_error, theta_error
    bounds, R = proof
    ns = sorted(bounds)
    rows = np.flatnonzero(np.isin(valence, ns) & np.isfinite(r))
    cells = [bounds[n] for n in ns]
    factors = np.stack([c.factors for c in cells])  # (valences, 2, 2)
    which = np.searchsorted(ns, valence[rows])
    for a in range(0, rows.size, _CHUNK):
        sub, j = rows[a:a + _CHUNK], which[a:a + _CHUNK]
        rr = r[sub]
        r_err, th_err, flipped = polar_error_bounds(d[sub], h[sub], rr, R, level[sub] == 1, factors[j])
        elliptic[sub], hyperbolic[sub] = certify_rows(cells, j, rr, theta[sub], r_err, th_err, flipped)
        r_error[sub] = r_err
        theta_error[sub] = th_err
    return elliptic, hyperbolic, r_error, theta_error


def merged_proof(a, b):
    """The ``proof`` of a classification whose rows come from two (``a``, ``b``; either None):
    the cell bounds of both and the larger R, which bounds the rings of both."""
    proofs = [p for p in (a, b) if p is not None]
    if not proofs:
        return None
    return {k: v for p in proofs for k, v in p[0].items()}, max(p[1] for p in proofs)
