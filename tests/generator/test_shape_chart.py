"""Central-surface curvature, shape charts, bounds (SPEC section 5) and Table 1."""

import numpy as np
import pytest

from generator.eigenfunctions import ring_evaluator
from generator.shape_chart import (
    ELLIPTIC,
    brute_force_chart,
    HYPERBOLIC,
    curvature_form,
    first_nonpositive,
    last_nonnegative,
    polar_coefficients,
    ring_samples,
    theta_grid,
    valence_chart,
)
from generator.table1 import PAPER_TABLE1, table1_from_scratch
from tests.conftest import FULL


def test_quadratic_roots_against_brute_force():
    rng = np.random.default_rng(0)
    D0, D1, D2 = rng.normal(size=(3, 2000))
    r = np.linspace(0, 1, 200001)
    lo, hi = first_nonpositive(D0, D1, D2), last_nonnegative(D0, D1, D2)
    for i in range(0, 2000, 37):
        D = D0[i] + D1[i] * r + D2[i] * r * r
        nonpos, nonneg = r[D <= 0], r[D >= 0]
        assert abs(lo[i] - (nonpos[0] if nonpos.size else 1.0)) < 1e-5
        assert abs(hi[i] - (nonneg[-1] if nonneg.size else 0.0)) < 1e-5


@pytest.mark.parametrize("n", [5, 8, 13])
def test_sign_of_D_matches_finite_difference_gauss_curvature(n):
    ev = ring_evaluator(n, "bclss")
    rng = np.random.default_rng(n)
    h = 1e-3
    checked = 0
    for _ in range(60):
        t = rng.integers(12)
        kind = ev.tris[t][0]
        u, v = rng.dirichlet([2, 2, 2])[:2] * 0.8 + 0.066
        x1, x2 = (u, v) if kind == "up" else (1 - u, 1 - v)
        c = rng.normal(size=3)
        Q, _ = curvature_form(ev.evaluate([t], [x1], [x2]))
        D = c @ Q[0] @ c

        def x(a, b):  # the central surface from values only
            val = ev.evaluate([t], [a], [b])[0, 0]
            return np.array([val[1], val[2], c @ val[3:6]])

        xs = (x(x1 + h, x2) - x(x1 - h, x2)) / (2 * h)
        xt = (x(x1, x2 + h) - x(x1, x2 - h)) / (2 * h)
        xss = (x(x1 + h, x2) - 2 * x(x1, x2) + x(x1 - h, x2)) / h**2
        xtt = (x(x1, x2 + h) - 2 * x(x1, x2) + x(x1, x2 - h)) / h**2
        xst = (x(x1 + h, x2 + h) - x(x1 + h, x2 - h) - x(x1 - h, x2 + h) + x(x1 - h, x2 - h)) / (4 * h * h)
        N = np.cross(xs, xt)
        N /= np.linalg.norm(N)
        E, F, G = xs @ xs, xs @ xt, xt @ xt
        K = ((xss @ N) * (xtt @ N) - (xst @ N) ** 2) / (E * G - F * F)
        scale = np.linalg.norm(Q[0]) * (c @ c)
        if abs(D) > 1e-4 * scale:
            assert np.sign(K) == np.sign(D)
            checked += 1
    assert checked > 40


@pytest.mark.parametrize("n", [5, 7, 10])
def test_one_segment_equals_all_segments(n):
    theta = theta_grid(n, 360)
    c = valence_chart(n, "bclss", k=8, n_theta=360, polish=False, chart=False, refine=False)
    lo_all, hi_all = np.ones_like(theta), np.zeros_like(theta)
    for sector in range(n):
        _, _, _, d = ring_samples(n, "bclss", 8, sector)
        Q, _ = curvature_form(d)
        D0, D1, D2 = polar_coefficients(Q, theta)
        lo_all = np.minimum(lo_all, first_nonpositive(D0, D1, D2).min(axis=0))
        hi_all = np.maximum(hi_all, last_nonnegative(D0, D1, D2).max(axis=0))
    assert np.abs(lo_all - c.r_lo).max() < 1e-10
    assert np.abs(hi_all - c.r_hi).max() < 1e-10
    # segment 0 alone is not the ring's boundary (SPEC section 5)
    _, _, _, d = ring_samples(n, "bclss", 8, 0)
    Q, _ = curvature_form(d)
    lo0 = first_nonpositive(*polar_coefficients(Q, theta)).min(axis=0)
    assert np.abs(lo0 - c.r_lo).max() > 1e-3
    # and r_min / r_max are the same from one segment over the full circle
    assert abs(lo0.min() - c.r_lo.min()) < 1e-12


def test_table1_from_scratch():
    rows = table1_from_scratch()
    assert [r.n for r in rows] == list(PAPER_TABLE1)
    for r in rows:
        # the paper rounded values read off sampled charts to 0.001 (SPEC section 5);
        # measured: largest |difference| 0.00094 (r_max, n = 5)
        assert abs(r.d_min) <= 0.001 and abs(r.d_max) <= 0.001, r


@pytest.mark.parametrize("n", [7, 12])
def test_polished_bounds_converged(n):
    a = valence_chart(n, "bclss", k=12, chart=False)
    b = valence_chart(n, "bclss", k=20, chart=False)
    # measured: r_min differs by 1.7e-14 (n = 12), r_max by 0 (the polish converges to the same point)
    assert abs(a.r_min - b.r_min) < 1e-13 and abs(a.r_max - b.r_max) < 1e-13
    assert a.r_min <= a.grid_r_min + 1e-15 and a.r_max >= a.grid_r_max - 1e-15


EXHAUSTIVE = [5] + list(range(7, 65)) if FULL else [5, 7, 14, 19, 25, 41, 64]


@pytest.mark.exhaustive
@pytest.mark.parametrize("n", EXHAUSTIVE)
@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_shipped_chart_structure(shipped_tables, n, scheme):
    g = lambda name: shipped_tables.get(n, scheme, name)
    chart, r, th = g("chart"), g("chart_r"), g("chart_theta")
    r_lo, r_hi = g("r_lo")[::2], g("r_hi")[::2]
    # the chart agrees with the boundaries wherever they decide
    assert np.all(chart[r[:, None] < r_lo[None, :]] == ELLIPTIC)
    assert np.all(chart[r[:, None] > r_hi[None, :]] == HYPERBOLIC)
    if g("rows_monotone"):
        between = (r[:, None] > r_lo[None, :]) & (r[:, None] < r_hi[None, :])
        assert np.all(chart[between] == 1)
    # even in theta and periodic with 2 pi/n (odd n) or 4 pi/n (even n)
    T = th.size
    period = T // n if n % 2 else 2 * T // n
    assert np.array_equal(chart, np.roll(chart, period, axis=1))
    assert np.array_equal(chart[:, 1:], chart[:, :0:-1])
    assert float(g("r_min")) == pytest.approx(g("r_lo").min(), abs=2e-5)
    assert float(g("r_max")) == pytest.approx(g("r_hi").max(), abs=2e-5)
    assert g("characteristic_map_regular") == 1
    if scheme == "bclss" and n <= 14:
        for f in ("psi3_elliptic", "psi45_hyperbolic", "rows_monotone", "elliptic_everywhere", "hyperbolic_everywhere"):
            assert g(f) == 1, f
    if not g("elliptic_everywhere"):
        assert float(g("r_min")) == 0.0
    if not g("hyperbolic_everywhere"):
        assert float(g("r_max")) == 1.0
    assert float(g("r_min").item()) <= float(g("r_max").item()) or not g("rows_monotone")


def test_shipped_bounds_match_table1(shipped_tables):
    for n, (lo, hi) in PAPER_TABLE1.items():
        # within the paper's rounding to 0.001; measured 0.00094 (r_max, n = 5)
        assert abs(float(shipped_tables.get(n, "bclss", "r_min")) - lo) <= 0.001
        assert abs(float(shipped_tables.get(n, "bclss", "r_max")) - hi) <= 0.001
        attrs = shipped_tables.attributes(f"bclss/valence_{n:02d}/bclss/r_min")
        # measured: at most 2.8e-14 (r_min, n = 7) and 6.8e-14 (r_max, n = 5)
        assert attrs["r_min_convergence"] < 3e-13 and attrs["r_max_convergence"] < 3e-13


def test_shipped_box_spline_table(shipped_tables):
    from generator.box_spline import box_spline_coefficients_float

    assert np.array_equal(shipped_tables.dataset("bclss/box_spline/coefficients"), box_spline_coefficients_float())


@pytest.mark.parametrize("n", [7, 19, 30])
def test_chart_equals_brute_force_on_all_segments(n):
    """The interval-counting chart equals point-by-point evaluation on every segment."""
    c = valence_chart(n, "bclss", k=6, n_theta=96 * n, n_r=64, polish=False, refine=False)
    cols = np.arange(0, c.chart_theta.size, max(1, c.chart_theta.size // 40))
    want = brute_force_chart(n, "bclss", 6, c.chart_r, c.chart_theta[cols])
    assert np.array_equal(c.chart[:, cols], want)


@pytest.mark.parametrize("n", [5, 7, 14, 40, 64])
def test_characteristic_map_regular_recomputed(shipped_tables, n):
    """The stored flag ``characteristic_map_regular`` recomputed independently: the
    Jacobian of Psi = (psi1, psi2) by central differences of its *values* has one sign at
    random points of all 12 triangles of a segment (the other segments are Psi turned by
    2 pi j/n, same sign), and the generator's analytic Jacobian agrees with it."""
    ev = ring_evaluator(n, "bclss")
    rng = np.random.default_rng(n)
    h = 1e-5
    fd, exact = [], []
    for t, (kind, _, _) in enumerate(ev.tris):
        uv = rng.dirichlet([1.5, 1.5, 1.5], 40)[:, :2] * 0.96 + 0.01
        x1, x2 = (uv[:, 0], uv[:, 1]) if kind == "up" else (1 - uv[:, 0], 1 - uv[:, 1])
        tt = np.full(x1.size, t)

        def psi(a, b):
            val = ev.evaluate(tt, a, b)[0]
            return val[:, 1], val[:, 2]

        (s1a, s2a), (s1b, s2b) = psi(x1 + h, x2), psi(x1 - h, x2)
        (t1a, t2a), (t1b, t2b) = psi(x1, x2 + h), psi(x1, x2 - h)
        fd.append(((s1a - s1b) * (t2a - t2b) - (s2a - s2b) * (t1a - t1b)) / (4 * h * h))
        exact.append(curvature_form(ev.evaluate(tt, x1, x2))[1])
    fd, exact = np.concatenate(fd), np.concatenate(exact)
    regular = bool((fd > 0).all() or (fd < 0).all())
    assert regular == bool(shipped_tables.get(n, "bclss", "characteristic_map_regular"))
    assert regular and np.abs(fd).min() > 0.5 * np.abs(fd).max()  # measured ratio >= 0.61
    # central differences err by O(h^2) + rounding/h^2: measured 4.1e-10 relative (n = 40)
    np.testing.assert_allclose(exact, fd, rtol=2e-9, atol=0)


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 7, 14])
def test_bounds_converged_beyond_both_stored_resolutions(shipped_tables, n):
    """The stored ``r_*_convergence`` attributes (16 vs 24 samples per edge) say r_min /
    r_max are converged; recomputed at 32 samples per edge they agree with the stored
    values to the same order (measured 4.4e-14 (r_max, n = 5), 7.6e-14 (r_min, n = 14))."""
    fine = valence_chart(n, "bclss", k=32, chart=False)
    attrs = shipped_tables.attributes(f"bclss/valence_{n:02d}/bclss/r_min")
    for name, value in (("r_min", fine.r_min), ("r_max", fine.r_max)):
        stored = float(shipped_tables.get(n, "bclss", name))
        assert abs(value - stored) < 3e-13, (name, value - stored)
        assert attrs[f"{name}_convergence"] < 3e-13


OFFSETS = (0.0, 0.25, 0.5, 0.75)


@pytest.fixture(scope="module")
def offset_boundaries():
    """r_lo, r_hi of valences 7 and 14 recomputed by the generator's own method (16 samples
    per edge, refined around the attaining samples) on the stored theta grid shifted by a
    fraction f of its step, i.e. at the angles between the stored grid points."""
    import generator.shape_chart as sc

    grid = sc.theta_grid
    out = {}
    try:
        for n in (7, 14):
            step = 2 * np.pi / grid(n).size
            for f in OFFSETS:
                sc.theta_grid = lambda n_, approx=1440, f=f: grid(n_, approx) + f * step
                c = sc.valence_chart(n, "bclss", k=16, chart=False, polish=False)
                out[n, f] = (c.theta, c.r_lo, c.r_hi)
    finally:
        sc.theta_grid = grid
    return out


def _interpolation_errors(shipped_tables, offset_boundaries, n, f):
    theta = shipped_tables.get(n, "bclss", "theta")
    at, lo, hi = offset_boundaries[n, f]
    errs = {}
    for side, exact in (("lo", lo), ("hi", hi)):
        stored = shipped_tables.get(n, "bclss", f"r_{side}")
        errs[side] = np.abs(np.interp(at, theta, stored, period=2 * np.pi) - exact).max()
    return errs


# measured max over f = 1/4, 1/2, 3/4 (the error is largest at the quarter points)
MEASURED_INTERPOLATION_ERROR = {(7, "lo"): 1.9e-6, (7, "hi"): 9.7e-8, (14, "lo"): 2.1e-7, (14, "hi"): 1.2e-6}


@pytest.mark.slow
@pytest.mark.parametrize("n", [7, 14])
def test_stored_boundaries_interpolate_within_the_stated_error(shipped_tables, offset_boundaries, n):
    """Linear interpolation of the stored r_lo / r_hi errs between the grid angles by at most
    the stated ``interpolation_error`` (dataset attribute) and the root maximum, and by at
    most a few times the error measured today."""
    for side in ("lo", "hi"):
        zero = _interpolation_errors(shipped_tables, offset_boundaries, n, 0.0)[side]
        assert zero == 0.0, (n, side, zero)  # the recomputation reproduces the stored values
    worst = {side: max(_interpolation_errors(shipped_tables, offset_boundaries, n, f)[side] for f in OFFSETS[1:])
             for side in ("lo", "hi")}
    for side, err in worst.items():
        stated = shipped_tables.attributes(f"bclss/valence_{n:02d}/bclss/r_{side}")["interpolation_error"]
        # the generator interpolates as (1 - f) a + f b, np.interp otherwise: the same error
        # to rounding (measured 1.1e-16)
        assert err <= stated + 5e-16, (n, side, err, stated)
        assert err <= shipped_tables.attrs[f"max_r_{side}_interpolation_error"] + 5e-16
        assert err <= 4 * MEASURED_INTERPOLATION_ERROR[n, side], (n, side, err)


@pytest.mark.slow
@pytest.mark.parametrize("n", [7, 14])
def test_stated_interpolation_error_is_the_worst_between_grid_angles(shipped_tables, offset_boundaries, n):
    """tables/SCHEMA.md: ``interpolation_error`` is linear interpolation against the boundary
    recomputed (same samples, same refinement) at a quarter, half and three quarters of a
    grid step, the worst of the three. Recomputed here the same way, it must agree to within
    the stated sampling error (the stored figure once measured the refinement instead)."""
    worst = {side: max(_interpolation_errors(shipped_tables, offset_boundaries, n, f)[side] for f in OFFSETS[1:])
             for side in ("lo", "hi")}
    for side, err in worst.items():
        attrs = shipped_tables.attributes(f"bclss/valence_{n:02d}/bclss/r_{side}")
        stated, sampling = attrs["interpolation_error"], attrs["sampling_error"]
        assert abs(stated - err) <= sampling + 1e-9, (
            f"valence {n} r_{side}: stated interpolation_error {stated:.3g}, but linear interpolation "
            f"of the stored values errs by {err:.3g} between the grid angles (sampling error {sampling:.2g})")


def _counted_cover(D0, D1, D2, n_r, positive_leading):
    """Reference: the per-cell counts of the sign sets by one closed interval per root pair,
    accumulated with np.add.at (the chart's former implementation); True where count > 0."""
    from generator.shape_chart import _roots

    D0, D1, D2 = np.broadcast_arrays(D0, D1, D2)
    if not positive_leading:
        D0, D1, D2 = -D0, -D1, -D2
    r1, r2 = _roots(D0, D1, D2)
    real = np.isfinite(r1) | np.isfinite(r2)
    a = np.where(real, np.fmin(r1, r2), np.nan)
    b = np.where(real, np.fmax(r1, r2), np.nan)
    up = D2 >= 0
    S, T = D1.shape
    count = np.zeros((T, n_r + 1), dtype=np.int64)
    for lo, hi in ((np.where(up, a, -np.inf), np.where(up, b, np.where(real, a, np.inf))),
                   (np.where(up, np.nan, np.where(real, b, np.nan)), np.where(up, np.nan, np.inf))):
        lo_c, hi_c = np.clip(lo, -1, 2), np.clip(hi, -1, 2)
        valid = ~(np.isnan(lo_c) | np.isnan(hi_c))
        i0 = np.clip(np.where(valid, np.ceil(lo_c * n_r - 0.5), 0), 0, n_r).astype(np.int64)
        i1 = np.clip(np.where(valid, np.floor(hi_c * n_r - 0.5), -1), -1, n_r - 1).astype(np.int64)
        ok = valid & (i0 <= i1)
        col = np.broadcast_to(np.arange(T), (S, T))
        np.add.at(count, (col[ok], i0[ok]), 1)
        np.add.at(count, (col[ok], i1[ok] + 1), -1)
    return np.cumsum(count[:, :n_r], axis=1) > 0


@pytest.mark.parametrize("seed", range(5))
def test_sign_set_cover_against_counting_and_direct_signs(seed):
    from generator.shape_chart import _sign_set_cover

    rng = np.random.default_rng(seed)
    S, T, n_r = 700, 40, 64
    D0 = 0.3 * rng.normal(size=(S, 1))
    D1, D2 = rng.normal(size=(S, T)), rng.normal(size=(S, T))
    D2[rng.random((S, T)) < 0.05] = 0.0  # linear cases
    D0[:20] = 0.0  # D vanishes at r = 0
    r = (np.arange(n_r) + 0.5) / n_r
    nonpos, nonneg = _sign_set_cover(D0, D1, D2, n_r, chunk=128)
    assert np.array_equal(nonpos, _counted_cover(D0, D1, D2, n_r, True))
    assert np.array_equal(nonneg, _counted_cover(D0, D1, D2, n_r, False))
    # independent truth: the sign of D at the cell centres, wherever no sample is within
    # rounding of a root there (measured: the smallest |D| at a centre is 7e-8 .. 9e-7 for
    # these seeds, so every cell is compared)
    D = D0[:, :, None] + D1[:, :, None] * r + D2[:, :, None] * r * r  # (S, T, n_r)
    clear = np.abs(D).min(axis=0) > 1e-12
    assert clear.mean() > 0.99
    assert np.array_equal(nonpos[clear], (D <= 0).any(axis=0)[clear])
    assert np.array_equal(nonneg[clear], (D >= 0).any(axis=0)[clear])


def test_first_extreme_is_row_major_first_occurrence():
    from generator.shape_chart import _first_extreme

    rng = np.random.default_rng(1)
    for _ in range(200):
        full = rng.integers(0, 4, size=(rng.integers(1, 9), rng.integers(1, 9))).astype(float)
        for reduce, arg, pick in ((np.min, np.argmin, full.argmin), (np.max, np.argmax, full.argmax)):
            vals = reduce(full, axis=0)
            got = _first_extreme(vals, arg(full, axis=0), reduce)
            assert got == np.unravel_index(pick(), full.shape)


@pytest.mark.parametrize("n", [7, 19])  # all flags 1 at n = 7; psi45_hyperbolic = 0 at n = 19
def test_flags_and_polish_starts_equal_the_full_array_definitions(n):
    """valence_chart's flags and unpolished bounds, from bounds instead of full arrays, equal
    their definitions on the (samples, theta) arrays."""
    c = valence_chart(n, "bclss", k=8, n_theta=360, polish=False, chart=False, refine=False)
    _, _, _, d = ring_samples(n, "bclss", 8)
    Q, _ = curvature_form(d)
    D0, D1, D2 = polar_coefficients(Q, c.theta)
    one = D0 + D1 + D2
    assert c.flags["psi3_elliptic"] == int(np.all(D0 > 0))
    assert c.flags["psi45_hyperbolic"] == int(np.all(one < 0))
    assert c.flags["rows_monotone"] == int(np.all((D0 > 0) & (one < 0)))
    assert c.grid_r_min == first_nonpositive(D0, D1, D2).min()
    assert c.grid_r_max == last_nonnegative(D0, D1, D2).max()


def test_ring_boundaries_from_segment_zero_equal_all_segments():
    """ring_boundaries (segment 0 and the ring's symmetry) = the extremes over all n segments,
    and valence_chart returns them in a ValenceChart."""
    from generator.shape_chart import ValenceChart, ring_boundaries

    n = 7
    theta = theta_grid(n, 360)
    _, _, _, d = ring_samples(n, "bclss", 8, 0)
    lo, hi = ring_boundaries(n, curvature_form(d)[0], theta)
    lo_all, hi_all = np.ones_like(theta), np.zeros_like(theta)
    for sector in range(n):
        Q, _ = curvature_form(ring_samples(n, "bclss", 8, sector)[3])
        D = polar_coefficients(Q, theta)
        lo_all = np.minimum(lo_all, first_nonpositive(*D).min(axis=0))
        hi_all = np.maximum(hi_all, last_nonnegative(*D).max(axis=0))
    # measured: 7.3e-15 (the sectors' samples round differently)
    np.testing.assert_allclose(lo, lo_all, rtol=0, atol=3e-14)
    np.testing.assert_allclose(hi, hi_all, rtol=0, atol=3e-14)
    c = valence_chart(n, "bclss", k=8, n_theta=360, polish=False, chart=False, refine=False)
    assert isinstance(c, ValenceChart)
    np.testing.assert_allclose(c.r_lo, lo, rtol=0, atol=1e-15)  # measured 0
