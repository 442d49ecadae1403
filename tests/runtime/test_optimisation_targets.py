"""bclss_runtime.optimisation_targets: the metric G = P^T P and the min-norm targets of the
bunny's hybrid vertices, against a brute-force search over the chart (docs/corrections.md)."""

import numpy as np
import pytest

from bclss_runtime.chart_bounds import chart_bounds
from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC, classify
from bclss_runtime.eigencoefficients import polar_coordinates
from bclss_runtime.optimisation_targets import min_norm_targets, normal_metric, paper_targets

MARGIN = 0.02


@pytest.mark.parametrize("n", [5, 7, 12, 40])
def test_normal_metric_is_diagonal(tables, n):
    """G = P^T P with P = W^+[:, 3:6] is diag(g3, g4, g4) (the ring's symmetry)."""
    P = np.asarray(tables.get(n, "bclss", "W_pinv"))[:, 3:6]
    G = P.T @ P
    g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
    # measured: off-diagonal and G11 - G22 within 2.2e-16 of g4 (n <= 40)
    np.testing.assert_allclose(G, np.diag([g3, g4, g4]), rtol=0, atol=1e-15 * g4)


def _hybrids(bunny, tables):
    c = classify(*bunny, tables=tables)
    return [(int(n), c.h[c.code == HYBRID][c.valence[c.code == HYBRID] == n],
             c.theta[c.code == HYBRID][c.valence[c.code == HYBRID] == n])
            for n in np.unique(c.valence[c.code == HYBRID])]


def _brute_force(h, bounds, g3, g4, which):
    """Least G-distance from h to the rays through the allowed region's boundary curves
    r = r_lo(theta') - margin and r = r_hi(theta') + margin, sampled at 2**17 angles (h is
    hybrid, outside the region: its nearest allowed point lies on a boundary)."""
    T = np.linspace(0, 2 * np.pi, 2**17, endpoint=False)
    R = []
    if which in ("nearest", "elliptic"):
        R.append(bounds.r_lo_at(T) - MARGIN)
    if which in ("nearest", "hyperbolic"):
        R.append(bounds.r_hi_at(T) + MARGIN)
    R = np.concatenate(R)
    T = np.tile(T, len(R) // len(T))
    keep = (R >= 0) & (R <= 1)
    R, T = R[keep], T[keep]
    c = np.stack([1 - R, R * np.cos(T), R * np.sin(T)], axis=1)
    w = np.array([g3, g4, g4])
    ch, cc, hh = (c * h * w).sum(axis=1), (c * c * w).sum(axis=1), float((h * h * w).sum())
    d2 = np.where(ch > 0, hh - ch**2 / cc, hh)  # best positive multiple t = ch / cc
    return float(np.sqrt(max(d2.min(), 0.0)))


@pytest.mark.parametrize("which", ["nearest", "elliptic", "hyperbolic"])
def test_min_norm_targets_are_the_nearest_allowed_points(bunny, tables, which):
    for n, h, theta in _hybrids(bunny, tables):
        bounds = chart_bounds(tables, n)
        g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
        ht, code = min_norm_targets(h, theta, bounds, g3, g4, MARGIN, which)
        w = np.array([g3, g4, g4])
        for k in range(len(h)):
            if code[k] < 0:
                continue
            r, t = polar_coordinates(ht[k : k + 1])
            if code[k] == ELLIPTIC:
                assert which != "hyperbolic" and r[0] <= bounds.r_lo_at(t)[0] - MARGIN + 1e-9
            else:
                assert code[k] == HYPERBOLIC and which != "elliptic" and r[0] >= bounds.r_hi_at(t)[0] + MARGIN - 1e-9
            got = float(np.sqrt(((ht[k] - h[k]) ** 2 * w).sum()))
            ref = _brute_force(h[k], bounds, g3, g4, which)
            # measured over the bunny's 20 hybrids and the three regions: the targets are
            # up to 1.4e-6 (relative) farther than the least distance sampled at 2**17 angles,
            # never nearer by more than that sampling allows
            assert abs(got - ref) <= 5e-6 * ref, (n, k, got, ref)


def test_paper_targets_keep_h4_h5_and_leave_the_hybrid_region(bunny, tables):
    """The paper's h' = t (alpha h3, h4, h5): the angle theta is kept; the class is reached."""
    for n, h, theta in _hybrids(bunny, tables)[:3]:
        bounds = chart_bounds(tables, n)
        g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
        ht, code = paper_targets(h, theta, bounds, g3, g4, MARGIN, "nearest")
        ok = code >= 0
        r, t = polar_coordinates(ht[ok])
        np.testing.assert_allclose(np.mod(t - theta[ok] + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-12)
        lo, hi = bounds.boundaries_at(t)
        assert ((r < lo - MARGIN + 1e-9) | (r > hi + MARGIN - 1e-9)).all()
