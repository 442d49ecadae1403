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
