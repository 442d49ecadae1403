"""parameters: one check per value, the output-size guard, tables given as paths."""

import numpy as np
import pytest

from bclss_runtime.errors import ParameterError
from bclss_runtime.parameters import (
    MAX_FACES,
    argparse_type,
    check_choice,
    check_int,
    check_margin,
    check_output_size,
    check_positive,
    resolve_tables,
)


def tetra():
    V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return V, F


@pytest.mark.parametrize("value", [True, 1.5, "2", -1, None])
def test_check_int_refuses(value):
    with pytest.raises(ParameterError, match="levels must be an integer >= 0"):
        check_int(value, "levels", 0)


def test_checks_accept_and_name_the_parameter():
    assert check_int(np.int32(3), "a", 0) == 3 and isinstance(check_int(np.int32(3), "a"), int)
    assert check_margin(0) == 0.0
    with pytest.raises(ParameterError, match="margin"):
        check_margin(float("inf"))
    with pytest.raises(ParameterError, match="eps must be a positive finite number, got 0"):
        check_positive(0, "eps")
    with pytest.raises(ParameterError, match="target must be one of 'nearest', 'elliptic', 'hyperbolic', got 'x'"):
        check_choice("x", "target", ("nearest", "elliptic", "hyperbolic"))


def test_argparse_type_reports_the_check_message():
    import argparse

    conv = argparse_type(check_int, "--levels", 0)
    assert conv("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="--levels must be an integer >= 0, got -2"):
        conv("-2")
    with pytest.raises(argparse.ArgumentTypeError, match="not a number"):
        conv("three")


def test_size_guard_names_estimate_and_limit():
    assert check_output_size(902, 8) == 902 * 4**8  # the bunny at 8 levels, 59 M faces: allowed
    with pytest.raises(ParameterError) as e:
        check_output_size(902, 9)
    msg = str(e.value)
    assert f"{902 * 4**9:,} faces" in msg and f"{MAX_FACES:,}" in msg and "max_faces" in msg
    assert check_output_size(902, 9, max_faces=10**9) == 902 * 4**9


def test_subdivide_refuses_before_allocating():
    import tracemalloc

    from bclss_runtime.subdivision import subdivide

    V, F = tetra()
    tracemalloc.start()
    with pytest.raises(ParameterError, match=f"would make {4 * 4**100:,} faces"):
        subdivide(V, F, levels=100)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 10**6  # nothing of the output was allocated
    with pytest.raises(ParameterError, match="above the limit of 63 faces"):
        subdivide(V, F, levels=2, max_faces=63)
    assert subdivide(V, F, levels=2, max_faces=64)[1].shape == (64, 3)


def test_corrections_refuse_huge_outputs():
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.local_optimisation import correct_optimize
    from bclss_runtime.symmetric_correction import correct_symmetric

    V, F = bundled_mesh()
    with pytest.raises(ParameterError, match=r"S_\(a=9,b=1\) \(1 \+ a \+ max\(b, 1\) - 1 steps\) to 10 levels"):
        correct_symmetric(V, F, a=9)
    with pytest.raises(ParameterError, match="with b = 12 .* to 12 levels"):
        correct_symmetric(V, F, b=12)
    with pytest.raises(ParameterError, match="isolation to 2 levels"):
        correct_optimize(V, F, max_faces=1000)


def test_tables_as_path_or_wrong_type():
    from bclss_runtime.classification import classify
    from bclss_runtime.table_file import default_table_path

    V, F = tetra()
    t = resolve_tables(str(default_table_path()))
    assert 7 in t.valences("bclss")
    assert len(classify(V, F, tables=default_table_path())) == 4  # a path is simply loaded
    with pytest.raises(ParameterError, match="tables must be a Tables object .* got int"):
        classify(V, F, tables=123)
