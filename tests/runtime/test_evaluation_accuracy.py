"""Rounding of exact evaluation against a high-precision evaluation of the same expansion.

Independent truth: ``evaluation_truth`` evaluates the box splines and the eigen expansion with
mpmath at 40 + m digits, in world coordinates, from the same float64 inputs; it shares only the
discrete choices (which face, which net) with the runtime. So these tests measure what float64
costs. Before the eigen frame (evaluation_kernels), K and H within 2^-m of an extraordinary
vertex were off by about 2^m x 1e-16 relative (2 % at 2^-40 measured on the bunny, rounding
noise from about 2^-50 on, and NaN beyond about 2^-300 at valence 3); regular faces' second
derivatives were off by up to 1.9e-12 relative (their nets were summed as positions, not as
differences).
"""

from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.evaluation import evaluate
from bclss_runtime.table_file import load_tables

from .evaluation_truth import curvature_errors, relative_errors, truth
from .synthetic_meshes import sector_net


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_bunny_points_of_every_route(scheme):
    """The reference points of test_evaluation_reference (edges and corners, 100 within
    2^-40 .. 2^-10 of a face corner, random): every output to a few ulps of its size."""
    data = np.load(Path(__file__).resolve().parent.parent / "data" / "evaluate_reference.npz")
    sel = np.r_[0:300:3, 300:400, 400:10_000:20]
    f, u, v = data["face"][sel], data["u"][sel], data["v"][sel]
    V, F = bundled_mesh("bunny")
    e = evaluate(V, F, f, u, v, scheme=scheme)
    tr = truth(V, F, f, u, v, scheme, load_tables())
    err = relative_errors(e, tr)
    # measured (both schemes, these 680 points): position 2.1e-16, du/dv 2.4e-15, second
    # derivatives 9.8e-14, normal 1.4e-15 (absolute), K and H (curvature_errors) 4.0e-14, 2.5e-14;
    # within 2^-10 of a corner K and H relative to themselves 6.6e-13, 3.6e-13
    assert np.nanmax(err["position"]) < 1e-15
    assert max(np.nanmax(err["du"]), np.nanmax(err["dv"])) < 1e-14
    assert max(np.nanmax(err[k]) for k in ("duu", "duv", "dvv")) < 4e-13
    assert np.nanmax(err["normal"]) < 5e-15
    dK, dH = curvature_errors(e, tr)
    assert np.nanmax(dK) < 2e-13 and np.nanmax(dH) < 1e-13
    # the 100 points near a corner (100..199 here): K and H relative to themselves as well
    near = slice(100, 200)
    assert np.nanmax(err["gauss_curvature"][near]) < 3e-12 and np.nanmax(err["mean_curvature"][near]) < 1.5e-12


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
@pytest.mark.parametrize("n", [3, 4, 5, 7, 12, 64])
def test_curvature_up_to_the_vertex(scheme, n):
    """Along two rays into a valence-n vertex, at distances 2^-m for m up to 899 (nearer is the
    vertex itself): K and H to a few 1e-13 of their size (k1^2 + k2^2) / 2 at every m, whatever
    that size (the BCLSS keeps them bounded, Loop's grow like (sigma_2 / lambda^2)^m at n >= 7,
    both grow at n = 3); where the true value exceeds the float range (K at n = 3 beyond about
    m = 520), the infinity of its sign."""
    V, F, _ = sector_net(n, 3)
    m = np.array([0, 3, 10, 25, 40, 60, 100, 300, 600, 899])
    a = np.concatenate([0.3 * 2.0**-m, 0.6 * 2.0**-m])
    b = np.concatenate([0.45 * 2.0**-m, 0.1 * 2.0**-m])
    e = evaluate(V, F, 0, a, b, scheme=scheme)
    tr = truth(V, F, np.zeros(a.size, dtype=np.int64), a, b, scheme, load_tables())
    err = relative_errors(e, tr)
    dK, dH = curvature_errors(e, tr)
    # measured over both schemes and all six valences: K 2.0e-13, H 1.5e-13 (curvature_errors),
    # normal 3.4e-16 (absolute), position 2.1e-15, du / dv 1.3e-15
    assert np.nanmax(dK) < 6e-13, dK
    assert np.nanmax(dH) < 5e-13, dH
    assert np.nanmax(err["normal"]) < 2e-15
    assert np.nanmax(err["position"]) < 6e-15
    assert max(np.nanmax(err["du"]), np.nanmax(err["dv"])) < 5e-15
