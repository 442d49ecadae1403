"""Bad arguments (other than the mesh) and the size guard of refinement.

Every argument value is either documented as valid (then the call must return the result
of the canonical value: ``levels=np.int8(1)`` is ``levels=1``, a table *path* is the
tables loaded from it), or it must raise a typed error whose message names the parameter
or shows the bad value. Values in between (``levels=1.0``) may do either.

The size guard: a refinement whose output would have ~1e9 faces or more (the bunny at 10
levels: 945 M faces, 22 GB of faces alone) must raise ParameterError naming the
estimate and the limit before allocating; the children here may add only 1 GiB.
"""

import math
import re

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.classification import classify
from bclss_runtime.limit import limit_normals, limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.mesh_io import read_mesh, write_mesh
from bclss_runtime.subdivision import subdivide, subdivision_matrix
from bclss_runtime.symmetric_correction import apply_correction_stencil, correct_symmetric
from bclss_runtime.table_file import default_table_path, load_tables

from . import meshes as M
from .invariants import defect, expect_ok, expect_typed_error, names_word, record_correct
from .isolation import run_isolated, shipped_tables
from .strategies import budget, valid_meshes

pytestmark = pytest.mark.fuzz

JUNK = [None, True, False, -1, 0, 1, 2, 3, 1.5, 2.0, -0.5, float("nan"), float("inf"), -float("inf"), "x", "",
        "1", b"bclss", [1], (1,), {}, object(), np.float64(1.0), np.int8(1), np.int64(2), np.uint8(0),
        np.array([1, 2]), np.array(1), 2**70, -(2**70), 1j, 1e-300, 0.02, 1e-3]


class _Odd:
    def __repr__(self):
        return "<odd object>"


def _integral(v):
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _real(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


IMPOSSIBLE = 40
"""A refinement count from which the output (4**40 times the faces) cannot exist."""


def _levels(v):
    if _integral(v) and 0 <= v <= 2:
        return "valid", int(v)
    if _integral(v) and 2 < v < IMPOSSIBLE:
        return "either", None  # valid, but may be refused by the size guard
    if isinstance(v, (float, np.floating)) and v in (0.0, 1.0, 2.0):
        return "either", int(v)
    return "error", None


def _choice(*choices):
    def rule(v):
        if isinstance(v, str) and v in choices:
            return "valid", v
        return "error", None
    return rule


def _margin(v):
    if _real(v) and 0 <= v < math.inf:
        return "valid", float(v)
    return "error", None


def _eps(v):
    if v is None:
        return "valid", None
    if _real(v) and 0 < v < math.inf:
        return "either", v  # small eps may need too many delay steps: a typed BclssError
    return "error", None


def _a(v):
    if v is None or (_integral(v) and 0 <= v <= 1):
        return "valid", v if v is None else int(v)
    return "either" if _integral(v) and 1 < v < IMPOSSIBLE else "error", None


def _b(v):
    if _integral(v) and 0 <= v <= 2:
        return "valid", int(v)
    return "either" if _integral(v) and 2 < v < IMPOSSIBLE else "error", None


def _steps(v):
    if v is None or (isinstance(v, str) and v == "auto"):
        return "valid", "auto"
    if _integral(v) and 1 <= v <= 3:
        return "valid", int(v)
    if _integral(v) and v == 0:
        return "either", 0  # refused where two modified vertices are adjacent
    return "error", None


def _improve(v):
    if isinstance(v, (bool, np.bool_)):
        return "valid", bool(v)
    return "either", None


def _tables(v):
    if v is None:
        return "valid", None
    return "error", None


PARAMS = [  # (function name, parameter, rule, extra keyword arguments)
    ("subdivide", "levels", _levels), ("subdivide", "scheme", _choice("bclss", "loop")),
    ("subdivision_matrix", "scheme", _choice("bclss", "loop")),
    ("limit_positions", "scheme", _choice("bclss", "loop")), ("limit_normals", "scheme", _choice("bclss", "loop")),
    ("classify", "scheme", _choice("bclss", "loop")), ("classify", "tables", _tables),
    ("correct_symmetric", "a", _a), ("correct_symmetric", "b", _b), ("correct_symmetric", "eps", _eps),
    ("correct_symmetric", "target", _choice("nearest", "elliptic", "hyperbolic")),
    ("correct_symmetric", "margin", _margin), ("correct_symmetric", "bounds", _choice("chart", "chart_free")),
    ("correct_symmetric", "tables", _tables),
    ("correct_optimize", "target", _choice("min_norm", "paper")), ("correct_optimize", "margin", _margin),
    ("correct_optimize", "which", _choice("nearest", "elliptic", "hyperbolic")),
    ("correct_optimize", "improve", _improve), ("correct_optimize", "bounds", _choice("chart", "chart_free")),
    ("correct_optimize", "isolation_steps", _steps), ("correct_optimize", "tables", _tables),
]
FUNCS = {"subdivide": subdivide, "subdivision_matrix": subdivision_matrix, "limit_positions": limit_positions,
         "limit_normals": limit_normals, "classify": classify, "correct_symmetric": correct_symmetric,
         "correct_optimize": correct_optimize}
USES_TABLES = {"classify", "correct_symmetric", "correct_optimize"}


def fingerprint(result):
    """Comparable arrays of any public result."""
    if isinstance(result, tuple) and not hasattr(result, "_fields"):
        return tuple(fingerprint(r) for r in result)
    if hasattr(result, "tocsr"):
        S = result.tocsr()
        return (S.shape, S.indptr.copy(), S.indices.copy(), S.data.copy())
    for attrs in (("V", "F", "vertex", "level"), ("vertex", "code", "r")):
        if all(hasattr(result, a) for a in attrs):
            return tuple(np.asarray(getattr(result, a)) for a in attrs)
    return result


def _equal(a, b):
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return a == b


SMALL = valid_meshes(families=("icosphere", "bipyramid", "torus", "fan_disc"), allow_union=False)


def names_parameter(message, param, value):
    """The message names the parameter (``levels``; a one-letter one as ``a =``, ``a must``,
    ``'a'``) or shows the bad value (a repr of 3 characters or more)."""
    if len(param) == 1:
        named = re.search(rf"(?<![\w])['`]?{param}['`]?\s*(=|must|is|:|\(|should)", message) is not None
    else:
        named = names_word(message, param)
    shown = len(repr(value)) >= 3 and repr(value) in message
    return named or shown


def _judgement(rule, value):
    if isinstance(value, np.ndarray) and value.ndim == 0:  # a 0-d array may pass as its scalar
        kind, canonical = rule(value.item())
        return ("either", canonical) if kind == "valid" else (kind, None)
    return rule(value)


@pytest.mark.parametrize("func,param,rule", PARAMS, ids=[f"{f}-{p}" for f, p, _ in PARAMS])
@budget(6, 40)
@given(case=SMALL, value=st.sampled_from(JUNK + [_Odd()]))
def test_argument(func, param, rule, case, value):
    assume(not (param == "tables" and value is None))  # the default: loading it per case is slow
    kind, canonical = _judgement(rule, value)
    fn = FUNCS[func]
    base = {"tables": shipped_tables()} if func in USES_TABLES and param != "tables" else {}
    where = f"{func}(V, F, {param}={value!r}) on {case.name}"
    out = run_isolated(fn, case.V, case.F, reduce=fingerprint, timeout=30, **base, **{param: value})
    if kind == "error" or (kind == "either" and out.kind == "error"):
        expect_typed_error(out, where, key=f"argument-{func}-{param}",
                           culprit=lambda msg: names_parameter(msg, param, value),
                           culprit_text=f"the parameter {param!r}")
        return
    got = expect_ok(out, where, key=f"argument-{func}-{param}")
    if canonical is not None or kind == "valid":
        want = expect_ok(run_isolated(fn, case.V, case.F, reduce=fingerprint, **base, **{param: canonical}),
                         f"{func}(V, F, {param}={canonical!r}) on {case.name}", key=f"{func}-valid")
        if not _equal(got, want):
            defect(f"argument-{func}-{param}", f"{where}: result differs from {param}={canonical!r}")
    record_correct()


@pytest.mark.parametrize("func,form", [("classify", "str"), ("correct_symmetric", "Path"), ("correct_optimize", "str")])
def test_tables_given_as_a_path(func, form):
    """A path of a table file is simply loaded (same result as the loaded tables)."""
    V, F = M.bipyramid(7)
    path = default_table_path() if form == "Path" else str(default_table_path())
    where = f"{func}(V, F, tables={form}({str(path)!r})) on bipyramid(7)"
    got = expect_ok(run_isolated(FUNCS[func], V, F, tables=path, reduce=fingerprint), where,
                    key="tables-path")
    want = expect_ok(run_isolated(FUNCS[func], V, F, tables=shipped_tables(), reduce=fingerprint),
                     f"{func}(V, F) on bipyramid(7)", key=f"{func}-valid")
    if not _equal(got, want):
        defect("tables-path", f"{where}: result differs from tables=load_tables()")
    record_correct()


@pytest.mark.parametrize("value", [123, 1.5, object(), [], {}, b"\xff\xfe", True],
                         ids=["int", "float", "object", "list", "dict", "bad-bytes", "bool"])
@pytest.mark.parametrize("func", ["load_tables", "read_mesh", "write_mesh", "bundled_mesh"])
def test_path_arguments(func, value):
    """Not a path: a typed error naming the argument or the value."""
    V, F = M.tetrahedron()
    call = {"load_tables": lambda: load_tables(value), "read_mesh": lambda: read_mesh(value),
            "write_mesh": lambda: write_mesh(value, V, F), "bundled_mesh": lambda: bundled_mesh(value)}[func]
    where = f"{func}({value!r})"
    expect_typed_error(run_isolated(call), where, key=f"path-argument-{func}",
                       culprit=lambda msg: repr(value) in msg or str(value) in msg or type(value).__name__ in msg
                       or names_word(msg, "path", "name"), culprit_text="the argument")


# ---------------------------------------------------------------- size guard

HUGE_FACES = 9e8
"""Output faces at and above which a refinement must be refused (the bunny at 10 levels)."""


def _names_estimate_and_limit(message, param):
    numbers = re.findall(r"\d[\d,_]*(?:\.\d+)?(?:[eE][+-]?\d+)?", message)
    return names_parameter(message, param, object()) and len(set(numbers)) >= 2


def _expect_size_guard(out, where, param):
    if out.kind == "error" and not out.typed and "MemoryError" in out.exc_mro:
        defect("size-guard", f"{where}: allocated until {out.exc_type} ({out.message}); wanted ParameterError "
               "naming the estimate and the limit, raised before allocating")
    expect_typed_error(out, where, key="size-guard", error_names=("ParameterError",),
                       culprit=lambda msg: _names_estimate_and_limit(msg, param),
                       culprit_text=f"{param!r}, the estimated size and the limit")


@budget(6, 30)
@given(case=SMALL, extra=st.one_of(st.integers(0, 3), st.integers(4, 200)), scheme=st.sampled_from(("bclss", "loop")))
@example(case=None, extra=100, scheme="bclss")
def test_subdivide_size_guard(case, extra, scheme):
    V, F = bundled_mesh() if case is None else (case.V, case.F)
    name = "the bunny" if case is None else case.name
    levels = max(0, math.ceil(math.log(HUGE_FACES / len(F), 4))) + (extra if case is not None else 90)
    where = f"subdivide(V, F, levels={levels}, scheme={scheme!r}) on {name} ({len(F)} faces -> {len(F) * 4.0**levels:.3g})"
    _expect_size_guard(run_isolated(subdivide, V, F, levels=levels, scheme=scheme, timeout=60), where, "levels")


@pytest.mark.parametrize("a,b", [(9, 1), (0, 12), (20, 1), (5, 5), (2**40, 1), (0, 2**40)])
def test_correct_symmetric_size_guard(a, b):
    V, F = bundled_mesh()
    where = f"correct_symmetric(bunny, a={a}, b={b}) ({len(F)} faces x 4^{a + max(b, 1)})"
    out = run_isolated(correct_symmetric, V, F, a=a, b=b, tables=shipped_tables(), timeout=60)
    _expect_size_guard(out, where, "a" if a >= b else "b")


STENCIL_CASES = [("vertices", "far"), ("vertices", "negative"), ("vertices", "boundary"), ("vertices", "fraction"),
                 ("vertices", "text"), ("vertices", "none"), ("vertices", "2-D"), ("alpha", "wrong length"),
                 ("alpha", "text"), ("alpha", "none"), ("alpha", "NaN")]


@pytest.mark.parametrize("param,bad", STENCIL_CASES, ids=[f"{p}-{b}" for p, b in STENCIL_CASES])
def test_apply_correction_stencil_arguments(param, bad):
    V, F = M.grid(3, 3)
    inner = int(np.flatnonzero(~M.boundary_vertices(F, len(V)))[0])
    edge = int(np.flatnonzero(M.boundary_vertices(F, len(V)))[0])
    vertices, alpha = [inner], [0.5]
    value = {"far": [10**6], "negative": [-1], "boundary": [edge], "fraction": [inner + 0.5], "text": ["a"],
             "none": None, "2-D": [[inner]], "wrong length": [0.5, 0.5], "NaN": [float("nan")]}[bad]
    if param == "vertices":
        vertices = value
    else:
        alpha = value
    where = f"apply_correction_stencil(grid(3, 3), vertices={vertices!r}, alpha={alpha!r})"
    out = run_isolated(apply_correction_stencil, V, F, vertices, alpha)
    if bad in ("2-D", "NaN") and out.kind == "ok":  # debatable inputs: a result is acceptable
        record_correct()
        return
    culprit = {"far": "1000000", "negative": "-1", "boundary": str(edge)}.get(bad)
    expect_typed_error(out, where, key=f"stencil-argument-{param}",
                       culprit=lambda m: names_word(m, param) or (culprit is not None and culprit in m),
                       culprit_text=f"{param!r}" + (f" or vertex {culprit}" if culprit else ""))
