"""bclss_runtime.batch_commands: ``bclss batch`` flags to the task's keyword arguments."""

import pytest

from bclss_runtime.batch_commands import batch_options
from bclss_runtime.cli import build_parser
from bclss_runtime.errors import ParameterError


def _options(*flags):
    return batch_options(build_parser().parse_args(["batch", "m.obj", "-o", "out", *flags]))


def test_correct_flags_become_correct_mesh_arguments():
    assert _options() == {"method": "optimize", "target": None, "bounds": None, "margin": None, "a": None,
                          "b": None, "eps": None, "isolation_steps": None, "max_faces": None}
    got = _options("--method", "symmetric", "-a", "1", "-b", "2", "--eps", "0.001", "--target", "elliptic",
                   "--bounds", "chart_free", "--margin", "0.05", "--max-faces", "1000")
    assert got == {"method": "symmetric", "target": "elliptic", "bounds": "chart_free", "margin": 0.05, "a": 1,
                   "b": 2, "eps": 0.001, "isolation_steps": None, "max_faces": 1000}
    assert _options("--isolation-steps", "auto")["isolation_steps"] == "auto"
    assert _options("--task", "classify", "--scheme", "loop") == {"scheme": "loop"}


@pytest.mark.parametrize("flags, message", [
    (["--task", "classify", "--margin", "0.1"], "--margin applies to --task correct only"),
    (["--scheme", "loop"], "--scheme applies to --task classify only"),
    (["-a", "1"], "-a applies to --method symmetric only"),
    (["--method", "symmetric", "--isolation-steps", "1"], "--isolation-steps applies to --method optimize only"),
])
def test_flags_of_the_other_task_or_method_are_refused(flags, message):
    with pytest.raises(ParameterError, match=message):
        _options(*flags)
