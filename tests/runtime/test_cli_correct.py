"""bclss classify / correct / figure / demo."""

import json

import numpy as np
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
    assert main(["demo", "-o", str(tmp_path), "--levels", "1"]) == 0
    text = capsys.readouterr().out
    assert "hybrid vertices before:" in text and "after optimize: 0" in text
    assert (tmp_path / "bunny_curvature.png").stat().st_size > 1000
    assert (tmp_path / "bunny_symmetric.obj").exists() and (tmp_path / "bunny_optimize.obj").exists()
