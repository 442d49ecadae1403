"""bclss classify / correct / figure / demo."""

import json

import pytest

import bclss_runtime.table_file as table_file
from bclss_runtime.cli import main
from bclss_runtime.bundled import data_path
from bclss_runtime.mesh_io import read_mesh

from .synthetic_tables import chart_tables


@pytest.fixture
def charted(monkeypatch):
    tables = chart_tables()
    monkeypatch.setattr(table_file, "load_tables", lambda path=None: tables)
    return tables


def test_classify_json(charted, capsys):
    assert main(["classify", str(data_path("bunny.obj")), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["counts"]["hybrid"] > 0
    assert len(out["vertices"]) == sum(out["counts"].values())
    assert {"vertex", "valence", "class", "r", "theta", "margin", "note"} <= set(out["vertices"][0])


def test_classify_table(charted, capsys):
    assert main(["classify", str(data_path("bunny.obj"))]) == 0
    assert "counts:" in capsys.readouterr().out


# symmetric S_{0,1}: one step; optimize: two isolation steps (default "auto": on the
# bunny one step leaves overlapping systems that cannot keep d0..d2 exactly)
@pytest.mark.parametrize("method,steps", [("symmetric", 1), ("optimize", 2)])
def test_correct_writes_mesh(charted, tmp_path, capsys, method, steps):
    out = tmp_path / f"c_{method}.obj"
    assert main(["correct", str(data_path("bunny.obj")), "-o", str(out), "--method", method]) == 0
    V, F = read_mesh(out)
    assert F.shape[0] == 4**steps * 902
    assert method in capsys.readouterr().out


def test_correct_bad_input(tmp_path, capsys):
    assert main(["correct", str(tmp_path / "missing.obj"), "-o", str(tmp_path / "x.obj")]) == 2
    assert "error" in capsys.readouterr().err


def test_demo_and_figure(charted, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert main(["demo", "-o", str(tmp_path), "--levels", "1"]) == 0
    text = capsys.readouterr().out
    assert "hybrid vertices before:" in text and "after optimize: 0" in text
    assert (tmp_path / "bunny_curvature.png").stat().st_size > 1000
    assert (tmp_path / "bunny_symmetric.obj").exists() and (tmp_path / "bunny_optimize.obj").exists()


@pytest.mark.parametrize("argv", [
    ["figure", "MESH", "-o", "OUT/f.png", "--levels", "-1"],
    ["demo", "-o", "OUT", "--levels", "-2"],
    ["figure", "MESH", "-o", "OUT/f.png", "--levels", "two"],
])
def test_figure_and_demo_reject_bad_levels(tmp_path, capsys, argv):
    argv = [a.replace("MESH", str(data_path("bunny.obj"))).replace("OUT", str(tmp_path)) for a in argv]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--levels" in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing was written


def test_correct_optimize_rejects_eps(charted, tmp_path, capsys):
    out = tmp_path / "c.obj"
    assert main(["correct", str(data_path("bunny.obj")), "-o", str(out), "--method", "optimize",
                 "--eps", "1e-3"]) == 2
    assert "--eps applies to --method symmetric only" in capsys.readouterr().err
    assert not out.exists()
    # the library entry point refuses it as well, instead of ignoring eps
    from bclss_runtime.correction import correct_mesh
    from bclss_runtime.errors import ParameterError

    V, F = read_mesh(data_path("bunny.obj"))
    with pytest.raises(ParameterError, match="eps"):
        correct_mesh(V, F, method="optimize", eps=1e-3, tables=charted)


def test_correct_mesh_rejects_unknown_method():
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.correction import correct_mesh
    from bclss_runtime.errors import ParameterError

    V, F = bundled_mesh("bunny")
    with pytest.raises(ParameterError, match="bogus"):
        correct_mesh(V, F, method="bogus")
