"""Enclosures of r_min and r_max: a witness point on one side, a box proof on the other.

:func:`certify_bound` takes the table's value and its attaining point, finds the nearest
float r with the witness sign there (:func:`witness`, D evaluated in arb balls by
:func:`d_at_arb`), and proves the other end a width w away by the branch and bound of
:func:`generator.certify.prove` (docs/certified_bounds.md).
"""

from dataclasses import dataclass

import numpy as np
from flint import arb, ctx

from .certify import ProofResult, prove
from .curvature_enclosure import e_forms
from .enclosures import ARB_PREC, evaluate_point_arb, patch_polynomials

__all__ = ["d_at_arb", "witness", "proven_bound", "certify_bound", "BoundCertificate"]


def d_at_arb(poly, tri, u, v, theta, r):
    """D at one point, angle and r, as an arb ball (c = (1 - r, r cos theta, r sin theta)).

    ``u``, ``v``, ``theta``, ``r`` are floats (exact binary values).
    """
    ctx.prec = ARB_PREC
    d = evaluate_point_arb(poly, tri, u, v)
    th, rr = arb(theta), arb(r)
    c = (1 - rr, rr * th.cos(), rr * th.sin())
    Z = {k: c[0] * d[2][k] + c[1] * d[3][k] + c[2] * d[4][k] for k in d[0]}
    e, _ = e_forms(d[0], d[1], Z)
    return e[0] * e[2] - e[1] * e[1]


def witness(poly, tri, u, v, theta, r0, kind, max_tries=60):
    """The nearest float r beyond ``r0`` with the witness sign, proven in arb.

    kind "min": smallest tried r >= r0 with D(r) < 0 (so r_min <= r); kind "max":
    largest tried r <= r0 with D(r) > 0 (so r_max >= r). Steps double from 1e-16.

    Returns
    -------
    r : float or None
    ball : arb
        D at r (None when no step up to ``max_tries`` doublings gives the sign).
    """
    step = 1e-16
    for _ in range(max_tries):
        r = r0 + step if kind == "min" else r0 - step
        D = d_at_arb(poly, tri, u, v, theta, r)
        if (kind == "min" and D < 0) or (kind == "max" and D > 0):
            return float(r), D
        step *= 2
    return None, None


def proven_bound(kind, rng):
    """The bound a range proves, rounded outwards: lower bound of T/(1+T) (kind "min"),
    upper bound of 1/(1+S) ("max"), in arb balls."""
    ctx.prec = ARB_PREC
    x = arb(float(rng))
    if kind == "min":
        return float(np.nextafter(float((x / (1 + x)).lower()), -np.inf))
    return float(np.nextafter(float((1 / (1 + x)).upper()), np.inf))


@dataclass
class BoundCertificate:
    """Certified enclosure of one bound (r_min or r_max) of one valence and scheme."""

    n: int
    scheme: str
    kind: str  # "min" or "max"
    lower: float
    upper: float
    T: float  # t (kind min) or s (kind max) range of the proof
    witness: tuple  # (patch, u, v, theta, r)
    proof: ProofResult
    shipped: float


def _uv(poly, at):
    t, x1, x2 = int(at[0]), float(at[1]), float(at[2])
    if poly.tris[t][0] == "down":
        return t, 1.0 - x1, 1.0 - x2
    return t, x1, x2


def certify_bound(n, scheme, kind, shipped, at, widths=(4e-9, 4e-8, 4e-7, 4e-6), **kw):
    """Enclose r_min (kind "min") or r_max ("max") of valence ``n``.

    Parameters
    ----------
    shipped : float
        The table's value; ``at`` its attaining point (tri, x1, x2, theta, s, t).
    widths : sequence of float
        Target enclosure widths tried in turn until the proof succeeds.

    Returns
    -------
    BoundCertificate or None
        None when no witness or no proof was found (with the last failure printed
        by the caller from the returned attempts).
    """
    poly = patch_polynomials(n, scheme)
    tri, u, v = _uv(poly, at)
    theta = float(at[3])
    r_w, _ = witness(poly, tri, u, v, theta, shipped, kind)
    if r_w is None:
        raise ArithmeticError(f"n = {n} {scheme}: no witness near the shipped r_{kind} = {shipped!r}")
    last = None
    for w in widths:
        if kind == "min":
            r_b = r_w - w
            T = float(r_b / (1 - r_b))
            res = prove(poly, "min", T, **kw)
            if res.ok:
                return BoundCertificate(n, scheme, kind, proven_bound("min", T), r_w, T, (tri, u, v, theta, r_w),
                                        res, shipped)
        else:
            r_b = r_w + w
            S = float((1 - r_b) / r_b)
            res = prove(poly, "max", S, **kw)
            if res.ok:
                return BoundCertificate(n, scheme, kind, r_w, proven_bound("max", S), S, (tri, u, v, theta, r_w),
                                        res, shipped)
        last = res
    raise ArithmeticError(f"n = {n} {scheme}: no proof of r_{kind} for widths {widths}: {last.failure}")
