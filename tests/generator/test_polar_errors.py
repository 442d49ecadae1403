"""bclss_runtime.polar_errors against a 40-digit recomputation of (r, theta).

Independent truth: the exact chart coordinates of each input ring, computed in mpmath at
40 digits from the exact weights (generator.stencils), the exact left eigenvectors
(generator.eigenstructure, closed forms) and the input floats: d* = W* p or W* (B* p),
the normal, h, r and theta as docs/classification.md defines them. The runtime's r and
theta must lie within the bounds it states for every vertex of real meshes, and of the
same meshes moved far from the origin (where the error is large).
"""

from functools import lru_cache
from pathlib import Path

import mpmath
import numpy as np
import pytest

import bclss_runtime as br
from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.mesh import validated_rings
from bclss_runtime.polar_errors import B_ENTRY_ERROR, coefficient_error_factors, polar_error_bounds
from bclss_runtime.rings import closed_rings, modified_vertices
from generator.arithmetic import MP_DPS, mp_arithmetic
from generator.eigenstructure import eigenstructure
from generator.stencils import scheme_weights

DATA = Path(__file__).resolve().parent.parent / "data" / "pybullet"


@lru_cache(maxsize=None)
def _exact(n):
    w = scheme_weights(n, "bclss", mp_arithmetic(MP_DPS))
    return eigenstructure(n, "bclss").W, w.beta, w.spoke


def exact_polar(P, loop_spokes, level):
    """(r*, theta*) of one closed ring P (n+1, 3), 40 digits (mpf)."""
    n = P.shape[0] - 1
    W, beta, c = _exact(n)
    mpmath.mp.dps = MP_DPS
    X = [[mpmath.mpf(float(x)) for x in row] for row in P]
    if level:
        X1 = [[(1 - n * beta) * X[0][k] + beta * mpmath.fsum(X[i][k] for i in range(1, n + 1)) for k in range(3)]]
        for j in range(n):
            if loop_spokes[j]:  # Loop's edge rule on a spoke joining two modified vertices
                X1.append([mpmath.mpf(3) / 8 * (X[0][k] + X[1 + j][k])
                           + (X[1 + (j - 1) % n][k] + X[1 + (j + 1) % n][k]) / 8 for k in range(3)])
            else:
                X1.append([mpmath.mpf(3) / 8 * X[0][k] + mpmath.fsum(c[(i - j) % n] * X[1 + i][k] for i in range(n))
                           for k in range(3)])
        X = X1
    d = [[mpmath.fsum(W[i, j] * X[j][k] for j in range(n + 1)) for k in range(3)] for i in range(6)]
    a, b = d[1], d[2]
    cr = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    cn = mpmath.sqrt(mpmath.fsum(x * x for x in cr))
    h = [mpmath.fsum(d[i][k] * cr[k] / cn for k in range(3)) for i in (3, 4, 5)]
    if h[0] < 0:
        h = [-x for x in h]
    rho = mpmath.sqrt(h[1] ** 2 + h[2] ** 2)
    return rho / (rho + h[0]), mpmath.atan2(h[2], h[1]) % (2 * mpmath.pi)


def measured_over_bound(V, F, tables):
    """Per classified vertex: |r - r*| / r_err and angle(theta, theta*) / theta_err, with the
    bounds of each ring's own R, and with the classification's reported r_error, theta_error
    (R = the mesh's largest coordinate)."""
    cls = br.classify(V, F, tables=tables)
    _, topo = validated_rings(V, F)
    modified = modified_vertices(topo)
    out = []
    for n in np.unique(cls.valence):
        sel = np.flatnonzero((cls.valence == n) & np.isfinite(cls.r) & (cls.code < 3))
        if not sel.size:
            continue
        closed = closed_rings(topo, cls.vertex[sel], int(n))
        P = np.asarray(V, float)[closed]
        kappa = coefficient_error_factors(tables.get(int(n), "bclss", "W"), int(n))
        r_err, th_err, flipped = polar_error_bounds(cls.d[sel], cls.h[sel], cls.r[sel], np.abs(P).max(axis=(1, 2)),
                                                    cls.level[sel] == 1, kappa)
        for k, g in enumerate(sel):
            r, th = exact_polar(P[k], modified[closed[k, 1:]], cls.level[g])
            dr = abs(r - mpmath.mpf(float(cls.r[g])))
            dth = abs((mpmath.mpf(float(cls.theta[g])) - th + mpmath.pi) % (2 * mpmath.pi) - mpmath.pi)
            if flipped[k]:  # the exact point may be the opposite angle
                dth = min(dth, abs((mpmath.mpf(float(cls.theta[g])) + mpmath.pi - th + mpmath.pi)
                                   % (2 * mpmath.pi) - mpmath.pi))
            out.append((float(dr) / r_err[k], float(dth) / th_err[k], float(dr) / cls.r_error[g],
                        float(dth) / cls.theta_error[g]))
    return np.array(out)


def _meshes():
    V, F = bundled_mesh()
    yield "bunny", V, F
    yield "bunny far away", V + np.array([1e4, -2e4, 3e3]), F
    duck = br.read_mesh_file(DATA / "duck.obj", triangulate=True).mesh
    yield "duck", duck.V, duck.F


@pytest.mark.slow
@pytest.mark.parametrize("name,V,F", list(_meshes()), ids=lambda x: x if isinstance(x, str) else "")
def test_the_error_bounds_contain_the_exact_coordinates(name, V, F, shipped_tables):
    got = measured_over_bound(V, F, shipped_tables)
    assert len(got) > 200
    # measured (per-ring R): |r - r*| is at most 0.0015 (bunny), 0.0015 (far away), 0.012 (duck)
    # of r_err, the angle at most 0.0004 / 0.00045 / 0.0056 of theta_err
    assert got[:, 0].max() <= 1 and got[:, 1].max() <= 1, name
    assert got[:, 0].max() > 1e-4, name  # and not vacuous: within four orders of the truth
    # the classification's own bounds, where the tables hold cell bounds (not the duck's n = 28, 29);
    # measured 0.00092 / 0.0015 / 0.0093 of r_error, 0.00028 / 0.00045 / 0.0032 of theta_error
    shown = np.isfinite(got[:, 2])
    assert shown.sum() > 200 and got[shown, 2].max() <= 1 and got[shown, 3].max() <= 1, name


def test_first_step_weights_are_within_the_stated_entry_error():
    """B_ENTRY_ERROR bounds the float first-step operator's entries against 40-digit weights."""
    from bclss_runtime.eigencoefficients import _first_step_matrices

    worst = 0.0
    for n in [5, 7, 8, 9, 12, 17, 18, 24, 31, 64]:
        Bb, Bl = _first_step_matrices(n)
        _, beta, c = _exact(n)
        exact_b = [[1 - n * beta] + [beta] * n] + [[mpmath.mpf(3) / 8] + [c[(i - j) % n] for i in range(n)]
                                                  for j in range(n)]
        exact_l0 = [1 - n * beta] + [beta] * n
        for row, ex in zip(Bb, exact_b):
            worst = max(worst, max(abs(float(x - e)) for x, e in zip(row, ex)))
        worst = max(worst, max(abs(float(x - e)) for x, e in zip(Bl[0], exact_l0)))
    assert worst <= B_ENTRY_ERROR  # measured 1.6e-16; the bound is 3.6e-15
    assert worst > B_ENTRY_ERROR / 64  # and not loose by more than a factor 64 (measured 22)


def _runtime_polar(P, level, R):
    """(r, theta, r_err, theta_err, flipped) of one closed ring by the runtime's own steps."""
    from bclss_runtime.eigencoefficients import (first_step_rings, oriented_normal_components, polar_coordinates,
                                                 ring_coefficients)

    n = P.shape[0] - 1
    W = np.asarray(br.load_tables().get(n, "bclss", "W"), np.float64)
    X = first_step_rings(P[None], np.zeros((1, n), bool)) if level else P[None]
    d = ring_coefficients(X, W)
    _, h, degenerate, flat = oriented_normal_components(d, X, W)
    r, theta = polar_coordinates(h)
    r_err, th_err, flipped = polar_error_bounds(d, h, r, R, np.array([bool(level)]),
                                                coefficient_error_factors(W, n))
    ok = not (degenerate[0] or flat[0]) and np.isfinite(r_err[0])
    return (r[0], theta[0], r_err[0], th_err[0], flipped[0]) if ok else None


def _fans(kind, count=40, seed=3):
    """Closed rings (n+1, 3) of valences 5..12: wavy fans (psi4, psi5 content), scaled by 1e-200
    or 1e200 (the rescaled path), or with h3 within rounding of 0 (the undecided orientation)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.choice([5, 7, 8, 9, 12]))
        phi = 2 * np.pi * np.arange(1, n + 1) / n + rng.uniform(-0.2, 0.2, n)
        P = np.zeros((n + 1, 3))
        P[1:, 0], P[1:, 1] = np.cos(phi), np.sin(phi)
        P[1:, 2] = rng.uniform(0.05, 0.3) * np.cos(2 * phi + rng.uniform(0, 6.3))
        P[0, 2] = rng.uniform(-0.3, 0.3)
        if kind == "h3 ~ 0":  # the centre where h3 = 0 (d1, d2 do not depend on it), within rounding
            W = np.asarray(br.load_tables().get(n, "bclss", "W"), np.float64)
            P[0, 2] = 0.0
            d = W[:6] @ P
            nu = np.cross(d[1], d[2])
            nu /= np.linalg.norm(nu)
            P[0, 2] = -(d[3] @ nu) / (W[3, 0] * nu[2]) * (1 + rng.normal(scale=1e-15))
        scale = {"tiny": 1e-200, "huge": 1e200}.get(kind, 1.0)
        yield n, P * scale, np.abs(P * scale).max()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["tiny", "huge", "h3 ~ 0"])
def test_the_error_bounds_hold_on_rescaled_and_undecided_rings(kind):
    """The rescaled path (R outside [2^-200, 2^200]) and the flipped orientation, against 40 digits."""
    worst, flips = [0.0, 0.0], 0
    for n, P, R in _fans(kind):
        for level in (0, 1):
            got = _runtime_polar(P, level, R)
            if got is None:
                continue
            r, theta, r_err, th_err, flipped = got
            rs, ts = exact_polar(P, np.zeros(n, bool), level)
            dr = abs(rs - mpmath.mpf(float(r)))
            dth = abs((mpmath.mpf(float(theta)) - ts + mpmath.pi) % (2 * mpmath.pi) - mpmath.pi)
            if flipped:  # the exact point may be the opposite angle (docs/classification.md)
                flips += 1
                dth = min(dth, abs((mpmath.mpf(float(theta)) + 2 * mpmath.pi - ts) % (2 * mpmath.pi) - mpmath.pi))
            worst = [max(worst[0], float(dr) / r_err), max(worst[1], float(dth) / th_err)]
    assert worst[0] <= 1 and worst[1] <= 1, (kind, worst)
    assert worst[0] > 1e-6, (kind, worst)  # not vacuous
    if kind == "h3 ~ 0":
        assert flips > 10, flips


def test_nothing_is_claimed_where_products_may_be_subnormal(bunny):
    """Below R = 2^-960 the rounding model does not cover subnormal products: r_err = inf and
    nothing is certified; at 2^-900 the bunny is certified as at scale 1."""
    V, F = bunny
    tiny = br.classify(V * 2.0**-1000, F)
    assert np.isin(tiny.code, (0, 2)).sum() > 200
    assert not tiny.certified.any() and np.isinf(tiny.r_error[np.isfinite(tiny.r)]).all()
    small = br.classify(V * 2.0**-900, F)
    assert small.certified.sum() == br.classify(V, F).certified.sum() > 200
