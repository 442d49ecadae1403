"""bclss classify / correct / figure / figure3 / demo: options reach the library, reports say what
the library returns, outputs are re-checked independently, errors are named."""

import json

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh, data_path
from bclss_runtime.classification import CLASS_NAMES, HYBRID, classify
from bclss_runtime.cli import main
from bclss_runtime.mesh_io import read_mesh

BUNNY = str(data_path("bunny.obj"))


def test_classify_json_equals_the_library(capsys):
    assert main(["classify", BUNNY, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cls = classify(*bundled_mesh())
    assert out["counts"] == cls.counts() and out["counts"]["hybrid"] == 20
    rows = out["vertices"]
    assert [r["vertex"] for r in rows] == cls.vertex.tolist()
    assert [r["class"] for r in rows] == [CLASS_NAMES[c] for c in cls.code]
    ok = np.isfinite(cls.r)
    np.testing.assert_array_equal(np.array([r["r"] for r in rows], dtype=float)[ok], cls.r[ok])
    np.testing.assert_array_equal(np.array([r["theta"] for r in rows], dtype=float)[ok], cls.theta[ok])  # radians
    np.testing.assert_array_equal(np.array([r["d"] for r in rows], dtype=float)[ok], cls.d[ok])
    assert [r["near_boundary"] for r in rows] == cls.near_boundary.tolist()
    assert out["near_boundary"] == int(cls.near_boundary.sum())
    assert [r["certified"] for r in rows] == cls.certified.tolist() and out["certified"] == int(cls.certified.sum())
    err = np.array([np.nan if r["r_error"] is None else r["r_error"] for r in rows])
    np.testing.assert_array_equal(err, cls.r_error)  # None where the tables hold no cell bounds


def test_classify_table_has_header_units_and_summary(capsys):
    assert main(["classify", BUNNY]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("# ") and "theta = atan2(h5, h4) in degrees" in lines[0]
    cls = classify(*bundled_mesh())
    body = lines[2:-1]
    assert len(body) == len(cls)
    first = body[0].split()
    assert int(first[0]) == cls.vertex[0] and first[2] == CLASS_NAMES[cls.code[0]]
    assert float(first[4]) == pytest.approx(np.degrees(cls.theta[0]), abs=5e-5)  # printed to 4 decimals
    decided = int(np.isin(cls.code, (0, 2)).sum())  # hyperbolic, elliptic
    assert lines[-1].startswith("summary: " + ", ".join(f"{k} {v}" for k, v in cls.counts().items())
                                + f"; near a boundary {int(cls.near_boundary.sum())}"
                                + f"; certified {int(cls.certified.sum())} of {decided} elliptic or hyperbolic")
    marked = [ln for ln in body if ln.split()[5].endswith("*")]
    assert len(marked) == int(cls.near_boundary.sum())
    certified = [ln for ln in body if ln.split()[7] == "yes"]  # the cert column
    assert len(certified) == int(cls.certified.sum())


@pytest.mark.parametrize("method,level", [("symmetric", 1), ("optimize", 2)])
def test_correct_writes_a_mesh_without_hybrid_vertices(tmp_path, capsys, method, level):
    out = tmp_path / f"c_{method}.obj"
    assert main(["correct", BUNNY, "-o", str(out), "--method", method, "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    V, F = read_mesh(out)
    assert F.shape[0] == 4**level * 902 and rep["level"] == level and rep["faces"] == F.shape[0]
    after = classify(V, F)  # independent re-classification of the written mesh
    assert int((after.code == HYBRID).sum()) == 0
    fixed = np.isin(after.vertex, rep["corrected"])
    assert rep["certified_after"] == int(after.certified[fixed].sum()) > 0  # bunny: all of them
    assert sorted(rep["corrected"]) == sorted(classify(*bundled_mesh()).vertex[
        classify(*bundled_mesh()).code == HYBRID].tolist())
    assert rep["uncorrectable"] == []


def test_correct_parameters_reach_correct_symmetric(tmp_path, capsys, monkeypatch):
    import bclss_runtime.symmetric_correction as sc

    seen = {}
    real = sc.correct_symmetric

    def spy(*args, **kw):
        seen.update(kw)
        return real(*args, **kw)

    monkeypatch.setattr(sc, "correct_symmetric", spy)
    out = tmp_path / "c.ply"
    assert main(["correct", BUNNY, "-o", str(out), "--method", "symmetric", "-a", "1", "-b", "2",
                 "--target", "elliptic", "--bounds", "chart_free", "--margin", "0.05", "--json"]) == 0
    assert {k: seen[k] for k in ("a", "b", "target", "bounds", "margin")} == dict(
        a=1, b=2, target="elliptic", bounds="chart_free", margin=0.05)
    rep = json.loads(capsys.readouterr().out)
    assert (rep["a"], rep["b"], rep["level"]) == (1, 2, 3)


def test_correct_reports_uncorrectable_ids_and_reasons(tmp_path, capsys):
    from .test_robustness import uv_sphere
    from bclss_runtime.mesh_io import write_mesh

    V, F = uv_sphere(32)
    src = tmp_path / "uv.obj"
    write_mesh(src, V, F)
    assert main(["correct", str(src), "-o", str(tmp_path / "o.obj"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert [u["vertex"] for u in rep["uncorrectable"]] == [0, len(V) - 1]
    assert all("valence 32" in u["reason"] and "n >= 25" in u["reason"] for u in rep["uncorrectable"])


def test_large_move_warning_suggests_eps(tmp_path, capsys):
    teddy = data_path("bunny.obj").parent.parent.parent / "tests" / "data" / "pybullet" / "teddy2_VHACD_CHs.obj"
    if not teddy.exists():
        pytest.skip("test data not in this checkout")
    assert main(["correct", str(teddy), "--drop-unreferenced", "-o", str(tmp_path / "t.obj"),
                 "--method", "symmetric"]) == 0
    err = capsys.readouterr().err
    assert "dropped 15 unreferenced vertices; vertex ids are renumbered" in err
    assert "bclss: warning: a limit point moves by 0.274 of the bounding-box diagonal" in err and "--eps" in err


@pytest.mark.parametrize("argv,message", [
    (["correct", BUNNY, "-o", "OUT/x.obj", "--method", "optimize", "--eps", "1e-3"],
     "--eps applies to --method symmetric only"),
    (["correct", BUNNY, "-o", "OUT/x.obj", "--method", "optimize", "-b", "2"], "-b applies to --method symmetric"),
    (["correct", BUNNY, "-o", "OUT/x.obj", "--method", "symmetric", "--isolation-steps", "1"],
     "--isolation-steps applies to --method optimize only"),
    (["correct", BUNNY, "-o", "OUT/none/x.obj"], "cannot write: directory"),
    (["correct", BUNNY, "-o", "OUT/x.xyz"], "unknown extension '.xyz'"),
    (["correct", "OUT/missing.obj", "-o", "OUT/x.obj"], "missing.obj: no such file"),
    (["figure", BUNNY, "-o", "OUT/f.jpg"], "unknown extension '.jpg' (supported: .png)"),
    (["figure", BUNNY, "-o", "OUT/sub.png"], "sub.png: cannot write: it is a directory, not a regular file"),
    (["demo", "-o", "OUT/file.txt"], "exists and is not a directory"),
    (["subdivide", BUNNY, "-o", "OUT/x.obj", "--levels", "9"], "above the limit of 67,108,864 faces"),
])
def test_errors_name_the_culprit_before_any_work(tmp_path, capsys, argv, message):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "sub.png").mkdir()
    argv = [a.replace("OUT", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "sub.png"]  # nothing written


def test_demo_figure_and_figure3(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert main(["demo", "-o", str(tmp_path), "--levels", "1"]) == 0
    text = capsys.readouterr().out
    assert text.count("hybrid vertices 20 -> 0") == 2
    for name in ("bunny_curvature.png", "bunny_symmetric.obj", "bunny_optimize.obj"):
        assert (tmp_path / name).stat().st_size > 1000
    assert main(["figure3", "-o", str(tmp_path / "f3.png"), "--levels", "2"]) == 0
    assert "hybrid / hybrid ->" in capsys.readouterr().out


def test_version(capsys):
    from bclss_runtime import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"bclss {__version__}"


def test_max_faces_isolation_steps_and_scheme_options(tmp_path, capsys):
    out = tmp_path / "s.obj"
    assert main(["subdivide", BUNNY, "-o", str(out), "--levels", "2", "--max-faces", "14431"]) == 2
    assert "would make 14,432 faces" in capsys.readouterr().err and not out.exists()
    assert main(["subdivide", BUNNY, "-o", str(out), "--levels", "2", "--max-faces", "14432"]) == 0
    assert read_mesh(out)[1].shape == (14432, 3)
    capsys.readouterr()
    assert main(["correct", BUNNY, "-o", str(tmp_path / "c.obj"), "--isolation-steps", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["level"] == 1 and read_mesh(tmp_path / "c.obj")[1].shape == (4 * 902, 3)
    assert main(["classify", BUNNY, "--scheme", "loop", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["vertices"]
    ref = classify(*bundled_mesh(), scheme="loop")
    assert [r["class"] for r in rows] == [CLASS_NAMES[c] for c in ref.code]


def test_figure_view_changes_the_whole_model_panel(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.image as mpimg

    a, a2, b = tmp_path / "a.png", tmp_path / "a2.png", tmp_path / "b.png"
    for path, view in ((a, []), (a2, ["--view", "0,0"]), (b, ["--view", "90,20"])):
        assert main(["figure", BUNNY, "-o", str(path), "--levels", "1", "--vertex", "15", *view]) == 0
    ia, ia2, ib = mpimg.imread(a), mpimg.imread(a2), mpimg.imread(b)
    assert np.array_equal(ia, ia2)  # the default view is azimuth 0, elevation 0
    top = slice(0, ia.shape[0] // 2)  # the whole-model row: another view, other pixels
    changed = (np.abs(ia[top] - ib[top]) > 0.05).any(axis=2)
    assert changed.sum() > 2000, changed.sum()
