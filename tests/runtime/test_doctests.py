"""Every docstring example of bclss_runtime runs, one test per docstring.

Collected here rather than with ``--doctest-modules`` so that the examples run with the
suite's own options and an example that reads a bundled mesh (meshio, the ``io`` extra)
is skipped, not failed, on a minimal install.
"""

import doctest
import importlib
import pkgutil

import pytest

import bclss_runtime


def _examples():
    finder = doctest.DocTestFinder(exclude_empty=True)
    out = []
    for info in sorted(pkgutil.iter_modules(bclss_runtime.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"bclss_runtime.{info.name}")
        for test in finder.find(module):
            if test.examples and test.name.startswith(module.__name__):
                out.append(pytest.param(test, id=test.name))
    return out


EXAMPLES = _examples()


def test_examples_were_found():
    """The modules whose docstrings carry examples (a guard against collecting none)."""
    modules = {p.values[0].name.split(".")[1] for p in EXAMPLES}
    assert {"box_spline", "classification", "limit", "mesh", "subdivision"} <= modules


@pytest.mark.parametrize("test", EXAMPLES)
def test_docstring_example(test):
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    failures = []
    runner.run(test, out=failures.append)
    result = runner.summarize(verbose=False)
    assert result.attempted == len(test.examples)
    assert result.failed == 0, "".join(failures)
