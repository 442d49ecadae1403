"""bclss_runtime.errors: the typed error hierarchy, and the missing-optional-package error."""

import sys

import pytest

from bclss_runtime import errors
from bclss_runtime.errors import (
    BclssError,
    MeshError,
    OptionalDependencyError,
    ParameterError,
    TableError,
    TableVersionError,
    UnsupportedValenceError,
    UsageError,
    require,
)


def test_every_error_is_a_bclss_error_and_the_builtin_it_stands_for():
    for cls, builtin in ((MeshError, ValueError), (ParameterError, ValueError), (TableError, ValueError),
                         (TableVersionError, TableError), (UnsupportedValenceError, KeyError),
                         (OptionalDependencyError, ImportError), (UsageError, ValueError)):
        assert issubclass(cls, BclssError) and issubclass(cls, builtin)
    assert str(UnsupportedValenceError("valence 99: no tables")) == "valence 99: no tables"  # not KeyError's quotes
    e = MeshError("face 3 is degenerate", face=3)
    assert e.face == 3 and e.vertex is None and "face 3" in str(e)


def test_require_names_the_extra_to_install(monkeypatch):
    assert require("json", "x", "parsing") is sys.modules["json"]
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(OptionalDependencyError, match=r"drawing figures needs matplotlib, which is not installed: "
                                                      r"pip install 'bclss\[figures\]'"):
        require("matplotlib", "figures", "drawing figures")


def test_a_figure_without_matplotlib_is_an_optional_dependency_error(monkeypatch, tmp_path):
    """The library's own figure entry point, not just require: a typed error, no file."""
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.curvature_figure import correction_figure
    from bclss_runtime.mesh import Mesh

    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(OptionalDependencyError, match=r"bclss\[figures\]"):
        correction_figure(Mesh(*bundled_mesh()), {}, tmp_path / "f.png", levels=1)
    assert not (tmp_path / "f.png").exists()
    assert errors.OptionalDependencyError is OptionalDependencyError
