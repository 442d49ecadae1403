"""bclss_runtime.evaluation: the evaluation reproduces the outputs of the evaluation before it.

``tests/data/evaluate_reference.npz`` holds ``evaluate``'s outputs at 10,000 fixed points of the
bunny as written by the runtime before the speed-up of issue 16 (commit 40fb97a, by
``tests/data/make_evaluate_reference.py``); the exactness itself is tested in
test_evaluation.py (against deep subdivision, the limit stencil, finite differences) and the
rounding in test_evaluation_accuracy.py (against a high-precision evaluation). The code has
changed since: it sums the monomials in another order, finds the child face of a point from its
lattice triangle, forms regular pieces from their nets' differences and eigen pieces in the
vertex's frame. The stored values have rounding errors of their own, measured against the
high-precision evaluation (all 10,000 points, both schemes, relative): first derivatives and
normals 4.5e-14, second derivatives 2.8e-12, K 5.0e-10 and H 8.7e-11 away from corners (K is
small next to the principal curvatures at some points: relative to (k1^2 + k2^2) / 2 the K
error is 7.2e-12), while the current outputs are within 3.3e-15, 3.2e-13, 6.7e-11 and 7.0e-12
of it (K: 1.4e-13 of (k1^2 + k2^2) / 2). So results agree to the stored values' rounding, not bit for bit:

* points 400.. (random): every output to the stored values' rounding (tolerances below, per
  point, relative);
* points 300..399 (within 2^-40 .. 2^-10 of a corner, deep spline rings): positions, derivatives
  and normals to rounding; K and H are not compared: the stored values are rounding noise there
  (off by up to 2.3e-2 relative: the cancellation the eigen frame removes);
* points 0..299 (on edges and corners): they lie on the boundary of two child faces, and the
  routing may take the other one (a different polynomial piece at a different level): values
  agree to the rounding of both pieces.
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
# per-point relative tolerances, a few times the largest difference measured over both schemes
# (which is the stored values' own error, see above)
POSITION_TOL = 1e-15  # measured 8.3e-16 (loop)
DERIVATIVE_TOL = 1.5e-13  # du, dv, normal; measured 4.8e-14 (bclss du)
SECOND_DERIVATIVE_TOL = 1.2e-11  # duu, duv, dvv; measured 4.0e-12 (bclss dvv)
EDGE_DERIVATIVE_TOL = 5e-12  # measured 1.5e-12 (bclss duu)
CURVATURE_TOL = {"gauss_curvature": 1.5e-9, "mean_curvature": 3e-10}  # measured 5.1e-10, 8.7e-11 (bclss)
EDGE_CURVATURE_TOL = 1e-10  # measured 2.4e-11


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
            tol = SECOND_DERIVATIVE_TOL if name in ("duu", "duv", "dvv") else DERIVATIVE_TOL
            assert rel[DEEP].max() < tol and rel[INNER].max() < tol, name
            assert rel[EDGE].max() < EDGE_DERIVATIVE_TOL, name
        else:
            assert rel[INNER].max() < CURVATURE_TOL[name], name
            assert rel[EDGE].max() < EDGE_CURVATURE_TOL, name
    level = reference[f"{scheme}_level"]
    assert np.array_equal(e.level[300:], level[300:])


def test_reference_points_cover_every_route(reference):
    """The stored points reach every isolation level and the extraordinary vertices themselves."""
    assert set(np.unique(reference["bclss_level"]).tolist()) == {0, 1, 2, 3}
    assert set(np.unique(reference["loop_level"]).tolist()) == {0, 1}
    assert np.isnan(reference["bclss_du"]).any() and np.isnan(reference["loop_du"]).any()
