"""bclss_runtime.correction: correct_mesh dispatches to the two correctors with the options
each takes (and refuses the other's), and the report / predicted limit move it derives,
checked against the limit points measured on the meshes themselves."""

import json

import numpy as np
import pytest

from bclss_runtime.correction import LARGE_MOVE, correct_mesh, relative_limit_move, report
from bclss_runtime.errors import ParameterError
from bclss_runtime.limit import limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import correct_symmetric


def _same_result(a, b):
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.vertex, b.vertex)
    assert a.level == b.level and a.summary() == b.summary()


def test_symmetric_dispatch(bunny, tables):
    V, F = bunny
    _same_result(correct_mesh(V, F, method="symmetric", tables=tables, a=None, b=2, eps=1e-3, target="elliptic"),
                 correct_symmetric(V, F, b=2, eps=1e-3, target="elliptic", tables=tables))


def test_optimize_dispatch_maps_a_class_target_to_which(bunny, tables):
    V, F = bunny
    _same_result(correct_mesh(V, F, tables=tables, target="hyperbolic", isolation_steps=2),
                 correct_optimize(V, F, which="hyperbolic", isolation_steps=2, tables=tables))
    _same_result(correct_mesh(V, F, tables=tables, target="paper"), correct_optimize(V, F, target="paper", tables=tables))


@pytest.mark.parametrize("method, options, message", [
    ("optimize", {"eps": 1e-3}, "eps applies to method 'symmetric' only"),
    ("optimize", {"a": 1}, "a applies to method 'symmetric' only"),
    ("symmetric", {"isolation_steps": 1}, "isolation_steps applies to method 'optimize' only"),
    ("smooth", {}, "method"),
])
def test_options_of_the_other_method_are_refused(bunny, method, options, message):
    with pytest.raises(ParameterError, match=message):
        correct_mesh(*bunny, method=method, **options)


def _measured_move(res, V, F):
    """Largest move of the old vertices' limit points, over the bounding-box diagonal."""
    before = limit_positions(*subdivide(V, F, res.level))[: len(V)]
    after = limit_positions(res.V, res.F)[: len(V)]
    return np.linalg.norm(after - before, axis=1).max() / np.linalg.norm(V.max(axis=0) - V.min(axis=0))


def test_predicted_limit_move_bounds_the_measured_one(bunny, tables):
    V, F = bunny
    sym = correct_mesh(V, F, method="symmetric", tables=tables)
    pred, meas = relative_limit_move(sym, V), _measured_move(sym, V, F)
    # the README: 0.0011 of the diagonal; measured: the bound is attained (1.1e-3 both, to 8e-18)
    assert 0 < meas <= pred * (1 + 1e-12) and pred < LARGE_MOVE and pred - meas < 1e-12 * pred
    opt = correct_mesh(V, F, tables=tables)
    assert relative_limit_move(opt, V) == 0.0 and opt.exact.all()
    assert _measured_move(opt, V, F) < 4e-16  # exact solves keep d0: measured 8.8e-17


def test_report_is_json_and_says_what_the_result_holds(bunny, tables):
    V, F = bunny
    for method in ("symmetric", "optimize"):
        res = correct_mesh(V, F, method=method, tables=tables)
        rep = json.loads(json.dumps(report(res, V)))
        assert rep["method"] == method and rep["level"] == res.level
        assert rep["corrected"] == res.vertex.tolist() and (rep["vertices"], rep["faces"]) == (len(res.V), len(res.F))
        assert [u["vertex"] for u in rep["uncorrectable"]] == [int(v) for v in res.uncorrectable]
        assert rep["max_relative_limit_move"] == relative_limit_move(res, V) and rep["summary"] == res.summary()
