"""Datasets of the chart part of the tables, per valence and scheme.

SPEC section 5; layout in tables/SCHEMA.md. Two sample resolutions give the
convergence evidence stored with the bounds.
"""

import numpy as np

from .box_spline import MONOMIALS, OFFSETS, box_spline_coefficients_float
from .shape_chart import valence_chart

__all__ = ["CHART_VALENCES", "K_MAIN", "K_CHECK", "chart_datasets", "box_spline_datasets"]

K_MAIN = 16
"""Samples per triangle edge for the stored chart and boundaries."""
K_CHECK = 24
"""Second, finer resolution for the convergence evidence of r_min / r_max / r_lo / r_hi."""


def CHART_VALENCES(valences):
    """The valences of a list that get charts: 5 and >= 7 (n = 3, 4 unsupported, 6 regular)."""
    return [n for n in valences if n == 5 or n >= 7]


def box_spline_datasets():
    """The 12-point box-spline basis (SPEC section 4), shared by all valences."""
    return {
        "bclss/box_spline/coefficients": (
            box_spline_coefficients_float(),
            {"rows": "basis function k for control point OFFSETS[k]", "columns": "MONOMIALS order",
             "meaning": "b_k(u,v) = sum_m C[k,m] u^i v^j on the up triangle (0,0),(1,0),(0,1)"},
        ),
        "bclss/box_spline/offsets": (OFFSETS.astype(np.int64), {"meaning": "lattice offsets (a, b) of the 12-point net"}),
        "bclss/box_spline/monomials": (MONOMIALS.astype(np.int64), {"meaning": "exponents (i, j) of u^i v^j"}),
    }


def chart_datasets(n, scheme):
    """Chart, boundaries, bounds and their evidence for one valence.

    Returns
    -------
    datasets : dict of str -> (array, attrs)
        Relative names; see tables/SCHEMA.md.
    evidence : dict
        Convergence figures (also stored as attributes).
    """
    c = valence_chart(n, scheme, k=K_MAIN)
    f = valence_chart(n, scheme, k=K_CHECK, chart=False)
    h = c.theta[1] - c.theta[0]
    # the boundaries between the grid angles (a quarter, half and three quarters of a step),
    # computed exactly as the stored ones (same samples, same refinement) on the shifted
    # grid, against linear interpolation of the stored values there; the worst of the three
    interp_lo = interp_hi = 0.0
    for frac in (0.25, 0.5, 0.75):
        between = valence_chart(n, scheme, k=K_MAIN, chart=False, polish=False, theta_offset=frac * h)
        lin_lo = (1 - frac) * c.r_lo + frac * np.roll(c.r_lo, -1)
        lin_hi = (1 - frac) * c.r_hi + frac * np.roll(c.r_hi, -1)
        interp_lo = max(interp_lo, np.abs(lin_lo - between.r_lo).max())
        interp_hi = max(interp_hi, np.abs(lin_hi - between.r_hi).max())
    ev = {
        "r_min_convergence": abs(c.r_min - f.r_min),
        "r_max_convergence": abs(c.r_max - f.r_max),
        "r_lo_sampling_error": float(np.abs(c.r_lo - f.r_lo).max()),  # same theta grid
        "r_hi_sampling_error": float(np.abs(c.r_hi - f.r_hi).max()),
        "r_lo_interpolation_error": float(interp_lo),
        "r_hi_interpolation_error": float(interp_hi),
        "r_min_unpolished": c.grid_r_min,
        "r_max_unpolished": c.grid_r_max,
        "r_min_fine": f.r_min,
        "r_max_fine": f.r_max,
        "samples_per_triangle_edge": K_MAIN,
        "check_samples_per_triangle_edge": K_CHECK,
    }
    at = "(triangle 0..11, x1, x2, theta, s, t): s, t level-(m+1) lattice coordinates of sector 0"
    d = {
        "r_min": (np.float64(c.r_min), {"meaning": "min over theta of r_lo: r < r_min is elliptic (0: no elliptic guarantee)", **ev}),
        "r_max": (np.float64(c.r_max), {"meaning": "max over theta of r_hi: r > r_max is hyperbolic (1: no hyperbolic guarantee)", **ev}),
        "r_min_at": (c.r_min_at, {"meaning": "where r_min is attained " + at}),
        "r_max_at": (c.r_max_at, {"meaning": "where r_max is attained " + at}),
        "theta": (c.theta, {"meaning": "uniform grid on [0, 2 pi), size a multiple of 2n/gcd(n,2)"}),
        "r_lo": (c.r_lo, {"meaning": "r_lo(theta) = sup r with all r' < r elliptic (whole ring)",
                          "interpolation": "linear, periodic", "interpolation_error": interp_lo,
                          "sampling_error": ev["r_lo_sampling_error"]}),
        "r_hi": (c.r_hi, {"meaning": "r_hi(theta) = inf r with all r' > r hyperbolic (whole ring)",
                          "interpolation": "linear, periodic", "interpolation_error": interp_hi,
                          "sampling_error": ev["r_hi_sampling_error"]}),
        "chart": (c.chart, {"rows": "chart_r", "columns": "chart_theta",
                            "codes": "0 hyperbolic, 1 hybrid, 2 elliptic (paper's chi = 0, 1/2, 1)"}),
        "chart_r": (c.chart_r, {"meaning": "r of the chart rows (cell centres)"}),
        "chart_theta": (c.chart_theta, {"meaning": "theta of the chart columns (every second theta)"}),
    }
    for name, value in c.flags.items():
        d[name] = (np.uint8(value), {"meaning": _FLAG_MEANING[name]})
    return d, ev


_FLAG_MEANING = {
    "characteristic_map_regular": "Jacobian of Psi has one sign at every sample",
    "psi3_elliptic": "D > 0 at r = 0 (pure psi3) at every sample",
    "psi45_hyperbolic": "D < 0 at r = 1 (every pure psi4/psi5 combination) at every sample",
    "rows_monotone": "every chart row runs elliptic -> hybrid -> hyperbolic (one sign change per sample)",
    "elliptic_everywhere": "r_lo(theta) > 0 for every theta",
    "hyperbolic_everywhere": "r_hi(theta) < 1 for every theta",
}
