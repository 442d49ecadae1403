"""The table file as the generator writes it: reproducibility, the writer, the CLI's refusal
of bad input. The reader's own tests are in tests/runtime/test_table_file.py."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from bclss_runtime.errors import TableError
from bclss_runtime.table_file import load_tables
from generator.cli import main as tables_main


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("regen") / "t.h5"
    assert tables_main(["generate", "--valence", "5-8", "-o", str(out), "--quiet"]) == 0
    return load_tables(out)


def test_regenerate_subset_matches_shipped(regenerated, shipped_tables):
    data, attrs = regenerated.read_all(), regenerated.read_all_attributes()
    shipped, shipped_attrs = shipped_tables.read_all(), shipped_tables.read_all_attributes()
    names = [k for k in data if k.startswith("bclss/valence_")]
    assert len(names) > 100
    polished = ("r_min", "r_max")  # SLSQP's last bits (measured: up to 1.3e-13 between this
    # 4-valence run in a fresh process and the full run that wrote the file; where the
    # extreme is attained, r_*_at, may land on the mirror-twin point, an equal extreme)
    for name in names:
        a, b = data[name], shipped[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        leaf = name.rsplit("/", 1)[-1]
        if leaf in polished:
            np.testing.assert_allclose(a, b, rtol=0, atol=3e-13, err_msg=name)
        elif leaf not in ("r_min_at", "r_max_at"):
            # everything else bit-identical: a difference is a change of the generator or
            # of its libraries
            assert np.array_equal(a, b), name
        assert attrs[name].keys() == shipped_attrs[name].keys(), name
        for k, v in attrs[name].items():
            w = shipped_attrs[name][k]
            if isinstance(v, float) and k.startswith(("r_m", "max_")):  # figures from the polish
                assert abs(v - w) <= 3e-13 + 1e-9 * abs(w), (name, k, v, w)
            else:
                assert np.array_equal(v, w), (name, k, v, w)


def test_regenerated_file_is_read_lazily_and_has_charts(regenerated):
    assert regenerated.valences("bclss") == regenerated.valences("loop") == [5, 6, 7, 8]
    assert regenerated.chart_valences("bclss") == [5, 7, 8]  # n = 6 is regular: no chart
    assert regenerated.has_charts("bclss") and regenerated.has_charts("loop")
    assert "bclss/box_spline" in regenerated.groups()


def test_no_charts_file_has_no_charts(tmp_path):
    out = tmp_path / "nc.h5"
    assert tables_main(["generate", "--valence", "5", "--no-charts", "-o", str(out), "--quiet"]) == 0
    t = load_tables(out)
    assert t.valences("bclss") == [5] and t.get(5, "bclss", "W").shape == (6, 6)
    assert not t.has_charts("bclss") and not t.has_charts("loop") and t.chart_valences() == []
    assert t.groups() == ["bclss/valence_05/bclss", "bclss/valence_05/loop"]  # no box-spline group
    with pytest.raises(TableError, match="has no dataset 'r_min'"):
        t.chart_bounds(5)


def test_root_metadata(shipped_tables):
    a = shipped_tables.attrs
    assert a["format"] == "bclss-tables" and a["format_version"] == 2
    assert a["command"].startswith("bclss-tables generate")
    assert "sympy" in a["library_versions"] and len(a["content_digest"]) == 64
    assert shipped_tables.valences("bclss") == list(range(3, 65))
    for name, attrs in shipped_tables.read_all_attributes().items():
        assert attrs, f"dataset {name} has no attributes saying what it holds"


@pytest.mark.parametrize("bad", ["2", "abc", "9-5", "1-4", "5-", "600"])
def test_generate_rejects_bad_valence_and_leaves_file(tmp_path, bad, capsys):
    out = tmp_path / "t.h5"
    out.write_bytes(b"keep me")
    assert tables_main(["generate", "--valence", bad, "-o", str(out), "--quiet"]) == 2
    assert out.read_bytes() == b"keep me"
    assert "--valence" in capsys.readouterr().err


@pytest.mark.parametrize("target", ["afile/x.h5", "out.txt", "."])
def test_generate_rejects_unwritable_output_before_work(tmp_path, target, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file, not a folder")
    import generator.build_tables as bt

    monkeypatch.setattr(bt, "build_datasets", lambda *a, **k: pytest.fail("computed before checking the output"))
    assert tables_main(["generate", "--valence", "5", "-o", target, "--quiet"]) == 2
    assert capsys.readouterr().err.startswith("bclss-tables: error:")


def test_generate_cli_exit_code_in_subprocess(tmp_path):
    r = subprocess.run([sys.executable, "-m", "generator.cli", "generate", "--valence", "abc",
                        "-o", str(tmp_path / "x.h5")], capture_output=True, text=True)
    assert r.returncode == 2 and "abc" in r.stderr and not (tmp_path / "x.h5").exists()


def _box_spline(offsets=None):
    from generator.chart_tables import box_spline_datasets

    d = box_spline_datasets()
    if offsets is not None:
        d["bclss/box_spline/offsets"] = (offsets, d["bclss/box_spline/offsets"][1])
    return d


def test_writer_is_atomic(tmp_path, monkeypatch):
    from generator import table_writer

    out = tmp_path / "t.h5"
    out.write_bytes(b"old")

    class Boom(Exception):
        pass

    def explode(*a, **k):
        raise Boom()

    monkeypatch.setattr(table_writer.h5py.File, "create_dataset", explode)
    with pytest.raises(Boom):
        table_writer.write_tables(out, _box_spline(), "cmd")
    assert out.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [out]  # no temporary left behind


def test_writer_writes_the_group_index(tmp_path):
    from generator.table_writer import write_tables

    out = tmp_path / "t.h5"
    root = write_tables(out, _box_spline(), "cmd")
    with h5py.File(out, "r") as f:
        text = f["contents"][()].decode()
        assert f.attrs["content_digest"] == root and f.attrs["format_version"] == 2
    index = json.loads(text)
    assert list(index) == ["bclss/box_spline"]
    assert index["bclss/box_spline"]["datasets"] == ["coefficients", "monomials", "offsets"]
    t = load_tables(out)
    assert t.dataset("bclss/box_spline/offsets").shape == (12, 2)


@pytest.mark.parametrize("datasets, match", [
    ({"bclss/x": (np.zeros(3), {})}, "bclss/x.*no table group"),
    ({"bclss/valence_07/W": (np.zeros(3), {})}, "no table group"),
])
def test_writer_refuses_datasets_outside_the_groups(tmp_path, datasets, match):
    from generator.table_writer import write_tables

    with pytest.raises(ValueError, match=match):
        write_tables(tmp_path / "t.h5", datasets, "cmd")
    assert list(tmp_path.iterdir()) == []


def test_writer_refuses_what_the_reader_would_reject(tmp_path):
    from generator.table_writer import write_tables

    out = tmp_path / "t.h5"
    out.write_bytes(b"old")
    with pytest.raises(TableError, match="bclss/box_spline/offsets has shape"):
        write_tables(out, _box_spline(offsets=np.zeros((11, 2), np.int64)), "cmd")
    assert out.read_bytes() == b"old" and list(tmp_path.iterdir()) == [out]
