"""The box enclosures of the certify search against the float curvature form.

Truth used: generator.shape_chart.curvature_form, the float64 3x3 matrix Q of D in
c = (c3, c4, c5) built from generator.eigenfunctions' ring evaluator (another code path
than the arb patch polynomials of the enclosures; the two agree to 6e-15 relative,
test_enclosures.test_D_enclosure_matches_the_float_curvature_form). D(alpha + t beta) is
(1, t cos, t sin) Q (1, t cos, t sin)^T and D(beta) for every theta is governed by
M = Q[1:, 1:]. Every lower bound must lie below every sampled value of its box; and the
forms are second order: halving a box shrinks the gap to the sampled minimum about
fourfold.
"""

import numpy as np
import pytest

from generator.certify import Boxes, _t_ends
from generator.curvature_enclosure import box_forms, definite_lower, taylor_lower_t
from generator.eigenfunctions import ring_evaluator
from generator.enclosures import patch_polynomials
from generator.shape_chart import curvature_form

SAMPLES = 400
REL = 1e-12  # float Q against the enclosures: measured 6e-15 relative


def _forms(poly, boxes):
    return box_forms(poly, boxes.tri, boxes.L[:, 0], boxes.i[:, 0], boxes.L[:, 1], boxes.i[:, 1],
                     boxes.L[:, 2], boxes.i[:, 2])


def _samples(n, scheme, tri, L, i, T, rng):
    """Q at random points of one box, with their theta and t (corners included)."""
    w = 2.0 ** -np.asarray(L, dtype=float)
    lo = np.asarray(i) * w
    x = lo + rng.random((SAMPLES, 4)) * w
    x[:4] = lo + np.array([[0, 0, 0, 0], [1, 1, 1, 1], [0, 1, 0, 1], [1, 0, 1, 0]]) * w
    u, v = x[:, 0], (1 - x[:, 0]) * x[:, 1]
    ev = ring_evaluator(n, scheme)
    down = ev.tris[tri][0] == "down"
    x1, x2 = (1 - u, 1 - v) if down else (u, v)
    Q, _ = curvature_form(ev.evaluate(np.full(SAMPLES, tri), x1, x2))
    return Q, 2 * np.pi * x[:, 2], T * x[:, 3]


def _box(tri, L, i):
    return Boxes(np.array([tri]), np.array([L], dtype=np.int64), np.array([i], dtype=np.int64))


CASES = [  # (n, scheme, kind, patch, levels, indices, T): boxes of the certify search
    (7, "bclss", "min", 1, [3, 3, 5, 2], [1, 2, 13, 3], 0.68),
    (12, "bclss", "max", 3, [4, 4, 6, 3], [6, 11, 23, 7], 0.78),
    (18, "bclss", "min", 4, [3, 2, 4, 1], [1, 3, 4, 1], 0.34),
    (40, "loop", "max", 6, [4, 5, 6, 0], [2, 14, 17, 0], 0.0),
]


@pytest.mark.parametrize("n,scheme,kind,tri,L,i,T", CASES)
def test_taylor_form_in_four_variables_lies_below_the_samples(n, scheme, kind, tri, L, i, T):
    rng = np.random.default_rng(n)
    poly = patch_polynomials(n, scheme)
    gaps = []
    for k in range(2):  # the box and its first eighth (every dimension halved)
        Lk, ik = [x + k for x in L], [2 * x for x in i]
        bx = _box(tri, Lk, ik)
        Tk = T
        t1, t2 = _t_ends(Tk, bx.L[:, 3], bx.i[:, 3])
        tc = 0.5 * t1 + 0.5 * t2
        ht = np.nextafter(np.maximum(tc - t1, t2 - tc), np.inf)
        swap = kind == "max"
        sign = -1.0 if swap else 1.0
        lower, terms = taylor_lower_t(_forms(poly, bx), tc, ht, sign, swap)
        Q, th, t = _samples(n, scheme, tri, Lk, ik, Tk, rng)
        c = np.stack([np.ones_like(t), t * np.cos(th), t * np.sin(th)], 1)
        if swap:  # D(beta + s alpha)
            c = np.stack([t, np.cos(th), np.sin(th)], 1)
        h = sign * np.einsum("ki,kij,kj->k", c, Q, c)
        scale = np.abs(Q).max()
        assert lower[0] <= h.min() + REL * scale
        assert terms.shape == (1, 4) and np.all(terms >= 0)
        gaps.append(h.min() - lower[0])
    # second order: the gap of the eighth is a quarter or less of the box's (measured 0.02-0.15;
    # a first-order form would give about a half)
    assert 0 < gaps[1] < 0.4 * gaps[0], gaps


@pytest.mark.parametrize("n,scheme,tri,L,i", [(9, "bclss", 2, [3, 3, 0, 0], [2, 5, 0, 0]),
                                              (40, "loop", 6, [4, 5, 0, 0], [2, 14, 0, 0]),
                                              (64, "loop", 3, [5, 4, 0, 0], [6, 10, 0, 0])])
def test_definite_form_lies_below_the_samples(n, scheme, tri, L, i):
    """-M11 and det M, M = Q[1:, 1:]: lower bounds below every sampled value, second order."""
    rng = np.random.default_rng(n)
    poly = patch_polynomials(n, scheme)
    gaps = []
    for k in range(2):  # the box and its first quarter (s and tau halved)
        Lk, ik = [L[0] + k, L[1] + k, 0, 0], [2 * i[0], 2 * i[1], 0, 0]
        m11, mdet, t11, tdet, c11, cdet = definite_lower(_forms(poly, _box(tri, Lk, ik)))
        Q, _, _ = _samples(n, scheme, tri, Lk, ik, 0.0, rng)
        M = Q[:, 1:, 1:]
        scale = np.abs(M).max()
        neg11 = -M[:, 0, 0]
        det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] ** 2
        assert m11[0] <= neg11.min() + REL * scale
        assert mdet[0] <= det.min() + REL * scale ** 2
        assert t11[0, 2] < 1e-300 and tdet[0, 2] < 1e-300  # nothing depends on theta (a few ulps of 0)
        gaps.append((neg11.min() - m11[0]) / scale)
    # measured 0.05-0.20 (a first-order form would give about a half)
    assert 0 < gaps[1] < 0.4 * gaps[0], gaps


def test_definite_form_refutes_where_some_theta_is_elliptic(shipped_tables):
    """n = 19 (BCLSS): the table's r_max = 1 witness has D > 0 at r = 1, so M is not negative
    definite at that point; a point box there has a negative upper bound of -M11 or det M."""
    n = 19
    at = np.asarray(shipped_tables.get(n, "bclss", "r_max_at"), dtype=float)
    from generator.bound_certificates import _uv

    poly = patch_polynomials(n, "bclss")
    tri, u, v = _uv(poly, at)
    L = 30  # a box of width 2^-30 about the witness point (s = u, tau = v / (1 - u))
    bx = _box(tri, [L, L, 0, 0], [int(u * 2 ** L), int(v / (1 - u) * 2 ** L), 0, 0])
    m11, mdet, _, _, c11, cdet = definite_lower(_forms(poly, bx))
    assert c11[0] < 0 or cdet[0] < 0
    assert not (m11[0] > 0 and mdet[0] > 0)


@pytest.mark.parametrize("L", [12, 16])
def test_square_frame_form_stays_inside_the_patch(L, shipped_tables):
    """Loop n = 12's r_max is attained on patch 5's edge u + v = 1, where -D grows toward the
    edge. At r = r_max + 1e-6, over boxes on that edge, the form in (s, tau) is positive (and
    below every sample), while the same form over the box's (u, v) rectangle, which reaches
    beyond the edge, is negative: what kept Loop's r_max from closing."""
    from generator.bound_certificates import _uv
    from generator.interval_arrays import point
    from generator.taylor_forms import _taylor2, taylor2_square

    n, scheme = 12, "loop"
    poly = patch_polynomials(n, scheme)
    at = np.asarray(shipped_tables.get(n, scheme, "r_max_at"), dtype=float)
    tri, u, v = _uv(poly, at)
    assert abs(u + v - 1) < 1e-12  # on the edge
    r = float(shipped_tables.get(n, scheme, "r_max")) + 1e-6
    S = (1 - r) / r
    i = [int(u * 2 ** L), 2 ** L - 1, int(at[3] / (2 * np.pi) * 2 ** L), 0]
    bx = _box(tri, [L, L, L, 0], i)
    f = _forms(poly, bx)
    s = point(np.array([S]))
    z = [y + x * s for x, y in zip(f.alpha, f.beta)]
    zc = [y + x * s for x, y in zip(f.alpha_c, f.beta_c)]
    h = (z[0] * z[2] - z[1] * z[1]) * -1.0
    hc = (zc[0] * zc[2] - zc[1] * zc[1]) * -1.0
    square, _ = taylor2_square(h, hc, f)
    rectangle, _ = _taylor2(h, hc, (f.hu, f.hv, f.hth))
    Q, th, _ = _samples(n, scheme, tri, [L, L, L, 0], i, 0.0, np.random.default_rng(L))
    c = np.stack([np.full_like(th, S), np.cos(th), np.sin(th)], 1)
    samples = -np.einsum("ki,kij,kj->k", c, Q, c)
    assert rectangle[0] < 0 < square[0] <= samples.min() + REL * np.abs(Q).max()
