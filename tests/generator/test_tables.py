"""The table file: reproducibility, the writer, the CLI's refusal of bad input."""

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from bclss_runtime.errors import TableError, TableVersionError, UnsupportedValenceError
from bclss_runtime.table_file import default_table_path, load_tables
from generator.cli import main as tables_main


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("regen") / "t.h5"
    assert tables_main(["generate", "--valence", "5-8", "-o", str(out), "--quiet"]) == 0
    return load_tables(out)


def test_regenerate_subset_matches_shipped(regenerated, shipped_tables):
    names = [k for k in regenerated.data if k.startswith("bclss/valence_")]
    assert len(names) > 100
    for name in names:
        a, b = regenerated.data[name], shipped_tables.data[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        # measured: bit-identical (same code, same libraries, deterministic); a regeneration
        # that differs in any bit is a change of the generator or of its libraries
        assert np.array_equal(a, b), name
        assert regenerated.dataset_attrs[name] == shipped_tables.dataset_attrs[name], name


def test_root_metadata(shipped_tables):
    a = shipped_tables.attrs
    assert a["format"] == "bclss-tables" and a["format_version"] == 1
    assert a["command"].startswith("bclss-tables generate")
    assert "sympy" in a["library_versions"] and len(a["content_digest"]) == 64
    assert shipped_tables.valences("bclss") == list(range(3, 65))
    for name, attrs in shipped_tables.dataset_attrs.items():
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


def test_truncated_file_rejected(tmp_path):
    src = default_table_path()
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(src.read_bytes()[: os.path.getsize(src) // 2])
    with pytest.raises(TableError, match="truncated.h5"):
        load_tables(bad)


def test_tampered_file_rejected(tmp_path):
    bad = tmp_path / "tampered.h5"
    shutil.copy(default_table_path(), bad)
    with h5py.File(bad, "r+") as f:
        d = f["bclss/valence_07/bclss/W"]
        w = d[()]
        w[3, 0] *= 1 + 1e-12
        d[...] = w
    with pytest.raises(TableError, match="tampered.h5.*digest"):
        load_tables(bad)


def test_wrong_format_and_version(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(TableError, match="other.h5"):
        load_tables(other)
    newer = tmp_path / "newer.h5"
    shutil.copy(default_table_path(), newer)
    with h5py.File(newer, "r+") as f:
        f.attrs["format_version"] = np.int64(99)
    with pytest.raises(TableVersionError, match="newer.h5.*99"):
        load_tables(newer)
    with pytest.raises(TableError, match="missing.h5"):
        load_tables(tmp_path / "missing.h5")
    noth5 = tmp_path / "plain.h5"
    noth5.write_text("not hdf5")
    with pytest.raises(TableError, match="plain.h5"):
        load_tables(noth5)


def test_missing_valence(shipped_tables):
    with pytest.raises(UnsupportedValenceError, match="65.*3-64"):
        shipped_tables.get(65, "bclss", "W")
    with pytest.raises(KeyError):  # also a KeyError
        shipped_tables.get(2, "bclss", "W")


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
        table_writer.write_tables(out, {"bclss/x": (np.zeros(3), {"meaning": "x"})}, "cmd")
    assert out.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [out]  # no temporary left behind


def test_missing_dataset_of_a_present_valence(shipped_tables):
    # n = 3 has no chart (index-2 pair missing): a TableError naming the file and dataset
    with pytest.raises(TableError, match=r"valence 3 \(bclss\) has no dataset 'r_min'"):
        shipped_tables.get(3, "bclss", "r_min")


def test_bclss_info_rejects_a_bad_table_file(tmp_path, capsys):
    from bclss_runtime.cli import main as bclss_main

    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert bclss_main(["info", "--tables", str(bad)]) == 2
    assert "bad.h5" in capsys.readouterr().err
