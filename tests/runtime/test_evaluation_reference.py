"""bclss_runtime.evaluation: the fast evaluation reproduces the outputs of the evaluation before it.

``tests/data/evaluate_reference.npz`` holds ``evaluate``'s outputs at 10,000 fixed points of the
bunny as written by the runtime before the speed-up of issue 16 (commit 40fb97a, by
``tests/data/make_evaluate_reference.py``); the exactness itself is tested in
test_evaluation.py (against deep subdivision, the limit stencil, finite differences). The new
code sums the monomials in another order and finds the child face of a point from its lattice
triangle instead of child by child, so results agree to rounding, not bit for bit:

* points 400.. (random): every output to rounding (tolerances below, per point, relative);
* points 300..399 (within 2^-40 .. 2^-10 of a corner, deep spline rings): positions, derivatives
  and normals to rounding; K and H are not compared: there E G - F^2 is ~ |x_u x x_v|^2 and
  both versions' curvatures are rounding noise of that cancellation (they differ by 2e-2
  relative);
* points 0..299 (on edges and corners): they lie on the boundary of two child faces, and the
  new routing may take the other one (a different polynomial piece at a different level):
  values agree to the rounding of both pieces.
"""

from pathlib import Path

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.evaluation import evaluate

DATA = Path(__file__).resolve().parent.parent / "data" / "evaluate_reference.npz"
VECTORS = ("position", "du", "dv", "duu", "duv", "dvv", "normal")
SCALARS = ("gauss_curvature", "mean_curvature")
EDGE, DEEP, INNER = slice(0, 300), slice(300, 400), slice(400, None)
# per-point relative tolerances, a few times the largest error measured over both schemes
POSITION_TOL = 1e-15  # measured 6.7e-16 (3 ulp)
DERIVATIVE_TOL = 3e-14  # du .. dvv, normal; measured 1.1e-14 (loop duu)
EDGE_DERIVATIVE_TOL = 5e-12  # measured 1.5e-12 (bclss duu)
CURVATURE_TOL = 2e-11  # measured 5.7e-13 (K), 5.2e-12 (H)
EDGE_CURVATURE_TOL = 1e-10  # measured 2.6e-11


@pytest.fixture(scope="module")
def reference():
    return dict(np.load(DATA))


def _relative(a, b):
    """Per point max |a - b| / max |b| over the coordinates (rows of (k, 3), or (k,))."""
    a, b = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T
    return np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_outputs_equal_the_stored_ones_to_rounding(reference, scheme):
    V, F = bundled_mesh("bunny")
    e = evaluate(V, F, reference["face"], reference["u"], reference["v"], derivatives=2, scheme=scheme)
    for name in VECTORS + SCALARS:
        got, want = np.asarray(getattr(e, name)), reference[f"{scheme}_{name}"]
        assert got.shape == want.shape, name
        assert np.array_equal(np.isnan(got), np.isnan(want)), name  # the points at a vertex
        ok = ~np.isnan(want) if want.ndim == 1 else ~np.isnan(want).any(axis=1)
        rel = np.zeros(got.shape[0])
        rel[ok] = _relative(got[ok], want[ok])
        if name == "position":
            assert rel.max() < POSITION_TOL, name
        elif name in VECTORS:
            assert rel[DEEP].max() < DERIVATIVE_TOL and rel[INNER].max() < DERIVATIVE_TOL, name
            assert rel[EDGE].max() < EDGE_DERIVATIVE_TOL, name
        else:
            assert rel[INNER].max() < CURVATURE_TOL, name
            assert rel[EDGE].max() < EDGE_CURVATURE_TOL, name
    level = reference[f"{scheme}_level"]
    assert np.array_equal(e.level[300:], level[300:])


def test_reference_points_cover_every_route(reference):
    """The stored points reach every isolation level and the extraordinary vertices themselves."""
    assert set(np.unique(reference["bclss_level"]).tolist()) == {0, 1, 2, 3}
    assert set(np.unique(reference["loop_level"]).tolist()) == {0, 1}
    assert np.isnan(reference["bclss_du"]).any() and np.isnan(reference["loop_du"]).any()
