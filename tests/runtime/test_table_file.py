"""The table reader: lazy group reads, the cache, the digests, the schema checks, bad paths.

Needs numpy and h5py only (no sympy, no generator). Files are written here with h5py and
an independent implementation of the digests as tables/SCHEMA.md defines them, so the
reader's digests are checked against the document, not against themselves.
"""

import hashlib
import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

import bclss_runtime.table_hdf5 as table_hdf5
from bclss_runtime.errors import ParameterError, TableError, TableVersionError, UnsupportedValenceError
from bclss_runtime.table_file import Tables, default_table_path, load_tables

G7 = "bclss/valence_07/bclss"


# ---- files written by the test, digests as SCHEMA.md states them ----

def _group_digest(datasets):
    h = hashlib.sha256()
    for name in sorted(datasets):
        a = np.asarray(datasets[name])
        h.update(name.encode() + a.dtype.str.encode() + repr(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def _group(name):
    parts = name.split("/")
    return "/".join(parts[:3] if parts[1].startswith("valence_") else parts[:2])


def _contents(datasets):
    groups = {}
    for name in datasets:
        groups.setdefault(_group(name), {})[name] = datasets[name]
    index = {g: {"digest": _group_digest(d), "datasets": sorted(k[len(g) + 1:] for k in d)}
             for g, d in groups.items()}
    return json.dumps(index, sort_keys=True, separators=(",", ":"))


def write_file(path, datasets, version=2):
    text = _contents(datasets)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "bclss-tables"
        f.attrs["format_version"] = np.int64(version)
        f.attrs["content_digest"] = hashlib.sha256(text.encode()).hexdigest()
        f.attrs["command"] = "bclss-tables generate --valence 7"
        f.create_dataset("contents", data=text, dtype=h5py.string_dtype())
        for name, a in datasets.items():
            f.create_dataset(name, data=a)
    return path


@pytest.fixture(scope="module")
def valence7(shipped_tables):
    """Every dataset of valence 7 (BCLSS) of the shipped file, as writable copies."""
    return {k: np.array(shipped_tables.dataset(k)) for k in shipped_tables.dataset_names()
            if k.startswith(G7 + "/")}


@pytest.fixture
def shipped_copy(tmp_path):
    p = tmp_path / "copy.h5"
    shutil.copy(default_table_path(), p)
    return p


@pytest.fixture
def reads(monkeypatch):
    """The groups the reader reads from a file, in order."""
    seen = []
    real = table_hdf5.read_group

    def spy(path, group, names, root_digest):
        seen.append(group)
        return real(path, group, names, root_digest)

    monkeypatch.setattr(table_hdf5, "read_group", spy)
    return seen


def _rewrite_contents(path, edit, reseal):
    with h5py.File(path, "r+") as f:
        index = json.loads(f["contents"][()].decode())
        edit(index)
        text = json.dumps(index, sort_keys=True, separators=(",", ":"))
        del f["contents"]
        f.create_dataset("contents", data=text, dtype=h5py.string_dtype())
        if reseal:
            f.attrs["content_digest"] = hashlib.sha256(text.encode()).hexdigest()


# ---- the shipped file, against the document ----

def test_shipped_digests_follow_the_schema(shipped_tables):
    with h5py.File(default_table_path(), "r") as f:
        text = f["contents"][()].decode()
        assert hashlib.sha256(text.encode()).hexdigest() == f.attrs["content_digest"]
        stored = {}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                stored[name] = obj[()]

        f.visititems(visit)
    del stored["contents"]
    index = json.loads(text)
    for g in ("bclss/valence_03/loop", G7, "bclss/valence_64/bclss", "bclss/box_spline"):
        mine = {k: v for k, v in stored.items() if k.startswith(g + "/")}
        assert index[g]["digest"] == _group_digest(mine), g
        assert index[g]["datasets"] == sorted(k[len(g) + 1:] for k in mine)
    assert shipped_tables.dataset_names() == sorted(stored)
    # valences 3..64, two schemes, the box-spline basis, and the certificates when certified
    # (bclss-tables certify; certify-cells adds the two cell groups)
    assert len(index) == 2 * 62 + 1 + ("bclss/certificates" in index) + 2 * ("bclss/cell_bounds" in index)
    assert ("bclss/cell_bounds" in index) == ("bclss/cell_certificates" in index)


def test_shipped_valences_and_charts(shipped_tables):
    assert shipped_tables.valences("bclss") == shipped_tables.valences("loop") == list(range(3, 65))
    # SCHEMA: charts for n = 5 and 7..64 (n = 3, 4 lack the index-2 pair, n = 6 is regular)
    want = [5] + list(range(7, 65))
    assert shipped_tables.chart_valences("bclss") == shipped_tables.chart_valences("loop") == want
    assert shipped_tables.has_charts() and shipped_tables.has(7, "bclss", "r_lo")
    assert not shipped_tables.has(6, "bclss", "r_lo") and not shipped_tables.has(65, "bclss", "W")


def test_missing_valence(shipped_tables):
    with pytest.raises(UnsupportedValenceError, match="65.*3-64"):
        shipped_tables.get(65, "bclss", "W")
    with pytest.raises(KeyError):  # also a KeyError
        shipped_tables.get(2, "bclss", "W")


def test_missing_dataset_of_a_present_valence(shipped_tables):
    # n = 3 has no chart (index-2 pair missing): a TableError naming the file and dataset
    with pytest.raises(TableError, match=r"bclss_tables.h5: valence 3 \(bclss\) has no dataset 'r_min'"):
        shipped_tables.get(3, "bclss", "r_min")
    with pytest.raises(TableError, match="has no dataset 'bclss/box_spline/nothing'"):
        shipped_tables.dataset("bclss/box_spline/nothing")


# ---- laziness ----

def test_open_reads_no_group_and_a_group_once(shipped_copy, reads):
    t = load_tables(shipped_copy)
    t.summary(), t.valences("loop"), t.chart_valences(), t.has(9, "loop", "W"), t.dataset_names()
    assert reads == []
    W = t.get(7, "bclss", "W")
    assert reads == [G7]
    assert t.get(7, "bclss", "W_pinv").shape == (8, 6) and t.get(7, "bclss", "W") is W
    t.chart_bounds(7)
    assert reads == [G7]  # the same group, kept
    t.get(7, "loop", "W")
    assert reads == [G7, "bclss/valence_07/loop"]


def test_read_all_reads_every_group(shipped_copy, reads):
    t = load_tables(shipped_copy)
    data = t.read_all()
    certified = "bclss/certificates" in t.groups()  # bclss-tables certify adds one group
    cells = 2 * ("bclss/cell_bounds" in t.groups())  # certify-cells two
    assert sorted(data) == t.dataset_names() and len(reads) == len(t.groups()) == 125 + certified + cells
    with h5py.File(shipped_copy, "r") as f:
        assert np.array_equal(data["bclss/valence_40/loop/A/indices"], f["bclss/valence_40/loop/A/indices"][()])
        assert dict(f[G7 + "/W"].attrs)["rows"] == t.attributes(G7 + "/W")["rows"]


# ---- the cache ----

def test_cache_same_object_until_the_file_changes(shipped_copy, monkeypatch):
    t = load_tables(shipped_copy)
    assert load_tables(str(shipped_copy)) is t
    monkeypatch.chdir(shipped_copy.parent)
    assert load_tables("copy.h5") is t
    assert load_tables() is load_tables(default_table_path())
    st = os.stat(shipped_copy)
    os.utime(shipped_copy, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    t2 = load_tables(shipped_copy)
    assert t2 is not t and load_tables(shipped_copy) is t2
    shutil.copy(default_table_path(), shipped_copy.parent / "other.h5")
    os.replace(shipped_copy.parent / "other.h5", shipped_copy)
    assert load_tables(shipped_copy) is not t2


def test_object_opened_before_a_change_refuses_to_mix_files(shipped_copy):
    t = load_tables(shipped_copy)
    t.get(8, "bclss", "W")
    with h5py.File(shipped_copy, "r+") as f:
        f.attrs["content_digest"] = "0" * 64
    assert t.get(8, "bclss", "W").shape == (6, 9)  # already read: kept
    with pytest.raises(TableError, match="copy.h5 changed since it was opened"):
        t.get(7, "bclss", "W")


# ---- read-only ----

def test_arrays_handed_out_are_read_only(shipped_tables):
    W = shipped_tables.get(7, "bclss", "W")
    with pytest.raises(ValueError, match="read-only"):
        W[0, 0] = 1.0
    assert not shipped_tables.dataset(G7 + "/A/data").flags.writeable
    assert not shipped_tables.chart_bounds(7).r_lo.flags.writeable
    assert not shipped_tables.attrs["valences"].flags.writeable
    with pytest.raises(TypeError):
        shipped_tables.attrs["format"] = "x"
    assert shipped_tables.chart_bounds(7) is shipped_tables.chart_bounds(7)
    assert shipped_tables.chart_bounds(7).r_min == float(shipped_tables.get(7, "bclss", "r_min"))


# ---- digests ----

def test_tampered_dataset_is_caught_when_its_group_is_read(shipped_copy):
    with h5py.File(shipped_copy, "r+") as f:
        d = f[G7 + "/W"]
        w = d[()]
        w[3, 0] = np.nextafter(w[3, 0], np.inf)  # one ulp
        d[...] = w
    t = load_tables(shipped_copy)  # the header is intact
    assert t.get(7, "loop", "W").shape == (6, 8) and t.get(8, "bclss", "W").shape == (6, 9)
    with pytest.raises(TableError, match=f"copy.h5: group {G7}: content digest mismatch"):
        t.get(7, "bclss", "kappa")  # any dataset of the damaged group
    with pytest.raises(TableError, match="digest mismatch"):
        t.chart_bounds(7)


def test_forged_group_digest_is_caught_at_open(shipped_copy):
    def forge(index):
        index[G7]["digest"] = hashlib.sha256(b"forged").hexdigest()

    _rewrite_contents(shipped_copy, forge, reseal=False)
    with pytest.raises(TableError, match="copy.h5: root digest mismatch"):
        load_tables(shipped_copy)
    _rewrite_contents(shipped_copy, lambda index: None, reseal=True)  # a forger who re-seals the root
    t = load_tables(shipped_copy)
    with pytest.raises(TableError, match=f"group {G7}: content digest mismatch"):
        t.get(7, "bclss", "W")


def test_group_or_dataset_listed_but_missing(shipped_copy):
    with h5py.File(shipped_copy, "r+") as f:
        del f["bclss/valence_09/loop"]
        del f[G7 + "/r_lo"]
    t = load_tables(shipped_copy)
    with pytest.raises(TableError, match="group bclss/valence_09/loop, listed in /contents, is missing"):
        t.get(9, "loop", "W")
    with pytest.raises(TableError, match=f"dataset {G7}/r_lo, listed in /contents, is missing"):
        t.get(7, "bclss", "W")


# ---- schema checks ----

def _nan_in_W(d):
    d[G7 + "/W"][2, 3] = np.nan


def _shift(name, delta):
    def edit(d):
        d[G7 + "/" + name] = d[G7 + "/" + name] + delta
    return edit


BAD = {
    "W wrong shape": (lambda d: d.update({G7 + "/W": d[G7 + "/W"][:5]}), rf"{G7}/W has shape \(5, 8\); the schema says \(6, 8\) for n = 7"),
    "NaN in W": (_nan_in_W, rf"{G7}/W holds nan at index \(2, 3\); the schema says finite"),
    "W float32": (lambda d: d.update({G7 + "/W": d[G7 + "/W"].astype(np.float32)}), rf"{G7}/W has dtype float32; the schema says f8"),
    "W_pinv transposed": (lambda d: d.update({G7 + "/W_pinv": d[G7 + "/W_pinv"].T.copy()}), rf"{G7}/W_pinv has shape \(6, 8\)"),
    "r_lo shorter": (lambda d: d.update({G7 + "/r_lo": d[G7 + "/r_lo"][:-1]}), rf"{G7}/r_lo has shape \(1441,\) but {G7}/r_hi gives T = 1442"),
    "r_hi above 1": (_shift("r_hi", 0.6), rf"{G7}/r_hi holds .* the schema says <= 1.0"),
    "theta past 2 pi": (_shift("theta", 0.01), rf"{G7}/theta holds 6.28.*; the schema says < 6.283"),
    "theta decreasing": (lambda d: d.update({G7 + "/theta": d[G7 + "/theta"][::-1].copy()}), rf"{G7}/theta is not a strictly increasing"),
    "chart code 3": (lambda d: d[G7 + "/chart"].__setitem__((0, 0), 3), rf"{G7}/chart holds 3"),
    "CSR index out of range": (lambda d: d[G7 + "/A/indices"].__setitem__(0, 22), rf"{G7}/A/indices holds 22; the schema says <= 21"),
    "CSR row pointer": (lambda d: d[G7 + "/Abar/indptr"].__setitem__(-1, 7), rf"{G7}/Abar/indptr is not a CSR row pointer"),
    "CSR shape": (lambda d: d.update({G7 + "/A/shape": np.array([22, 21])}), rf"{G7}/A/shape is \(22, 21\); the schema says \(22, 22\)"),
    "half a CSR": (lambda d: d.pop(G7 + "/Abar/data"), rf"{G7}/Abar/indptr is present but Abar/data of the same set is missing"),
    "half the chart": (lambda d: d.pop(G7 + "/r_hi"), rf"{G7}/r_min is present but r_hi of the same set is missing"),
    "unknown dataset": (lambda d: d.update({G7 + "/extra": np.zeros(3)}), rf"{G7}/extra is not in tables/SCHEMA.md"),
    "flag 2": (lambda d: d.update({G7 + "/rows_monotone": np.uint8(2)}), rf"{G7}/rows_monotone holds 2"),
    "scalar infinity": (lambda d: d.update({G7 + "/kappa": np.float64(np.inf)}), rf"{G7}/kappa is inf"),
}


def test_valid_synthetic_file_passes(tmp_path, valence7):
    t = load_tables(write_file(tmp_path / "good.h5", valence7))
    assert t.valences() == [7] and t.get(7, "bclss", "W").shape == (6, 8)
    assert t.chart_valences() == [7] and t.chart_bounds(7).theta.shape == (1442,)


@pytest.mark.parametrize("case", sorted(BAD))
def test_schema_violation_raises_table_error_naming_file_and_dataset(tmp_path, valence7, case):
    edit, match = BAD[case]
    d = {k: v.copy() for k, v in valence7.items()}
    edit(d)
    p = write_file(tmp_path / "bad.h5", d)
    t = load_tables(p)  # the digests are valid: only the schema can object
    with pytest.raises(TableError, match=f"bad.h5: dataset (?:{match})"):
        t.get(7, "bclss", "W")
    with pytest.raises(TableError, match=f"<in memory>: dataset (?:{match})"):
        Tables.from_datasets(d)


def test_unknown_group_and_group_outside_the_layout(tmp_path):
    t = load_tables(write_file(tmp_path / "odd.h5", {"bclss/extra/x": np.zeros(3)}))
    with pytest.raises(TableError, match="odd.h5: group bclss/extra is not one tables/SCHEMA.md describes"):
        t.dataset("bclss/extra/x")
    p = tmp_path / "outside.h5"
    write_file(p, {"bclss/box_spline/offsets": np.zeros((12, 2), np.int64)})
    _rewrite_contents(p, lambda index: index.update({"bclss/x/y/z": index["bclss/box_spline"]}), reseal=True)
    with pytest.raises(TableError, match="outside.h5: the group index /contents is malformed"):
        load_tables(p)


def test_chart_less_file(tmp_path, valence7):
    eigen = {k: v for k, v in valence7.items() if k.split("/", 3)[3] in (
        "beta", "kappa", "W", "W_pinv", "leading_eigenvalues")}
    t = load_tables(write_file(tmp_path / "nochart.h5", eigen))
    assert t.valences() == [7] and t.chart_valences() == [] and not t.has_charts()
    with pytest.raises(TableError, match="nochart.h5: valence 7 \\(bclss\\) has no dataset 'r_min'"):
        t.chart_bounds(7)


# ---- paths, formats, versions ----

@pytest.mark.parametrize("bad", [123, 1.5, b"tables.h5", ["t.h5"], ""])
def test_path_of_wrong_type(bad):
    with pytest.raises(ParameterError, match="str or os.PathLike"):
        load_tables(bad)


def test_pathlike_accepted(shipped_copy):
    class Where:
        def __fspath__(self):
            return str(shipped_copy)

    assert load_tables(Where()) is load_tables(shipped_copy) is load_tables(str(shipped_copy))


def test_bad_paths(tmp_path):
    with pytest.raises(TableError, match=f"{tmp_path} is a directory"):
        load_tables(tmp_path)
    with pytest.raises(TableError, match="missing.h5 does not exist"):
        load_tables(tmp_path / "missing.h5")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(TableError, match="does not exist"):
        load_tables(tmp_path / "afile" / "t.h5")
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    with pytest.raises(TableError, match="pipe.h5 is a FIFO"):
        load_tables(fifo)  # said so, without blocking on a read
    with pytest.raises(TableError, match="null is a character device"):
        load_tables("/dev/null")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(shipped_copy):
    shipped_copy.chmod(0)
    with pytest.raises(TableError, match="copy.h5 is not readable"):
        load_tables(shipped_copy)


def test_truncated_and_not_hdf5(tmp_path):
    src = default_table_path()
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(src.read_bytes()[: os.path.getsize(src) // 2])
    with pytest.raises(TableError, match="truncated.h5"):
        load_tables(bad)
    noth5 = tmp_path / "plain.h5"
    noth5.write_text("not hdf5")
    with pytest.raises(TableError, match="cannot read table file .*plain.h5: not HDF5"):
        load_tables(noth5)
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    with pytest.raises(TableError, match="empty.h5"):
        load_tables(empty)


def test_wrong_format_version_and_index(tmp_path, shipped_copy):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(TableError, match="other.h5 is not a bclss table file"):
        load_tables(other)
    with h5py.File(shipped_copy, "r+") as f:
        f.attrs["format_version"] = np.int64(99)
    with pytest.raises(TableVersionError, match="copy.h5 has format_version 99"):
        load_tables(shipped_copy)
    with h5py.File(shipped_copy, "r+") as f:
        f.attrs["format_version"] = np.int64(1)
    with pytest.raises(TableVersionError, match="format_version 1.*regenerate it with: bclss-tables generate"):
        load_tables(shipped_copy)
    with h5py.File(shipped_copy, "r+") as f:
        f.attrs["format_version"] = np.int64(2)
        del f["contents"]
    with pytest.raises(TableError, match="copy.h5 has no group index /contents"):
        load_tables(shipped_copy)


def test_bclss_info_rejects_a_bad_table_file(tmp_path, capsys):
    from bclss_runtime.cli import main as bclss_main

    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert bclss_main(["info", "--tables", str(bad)]) == 2
    assert "bad.h5" in capsys.readouterr().err


# ---- what `import bclss_runtime` imports ----

def test_import_needs_numpy_only_and_h5py_comes_with_the_first_open():
    code = ("import sys; before = set(sys.modules); import bclss_runtime; "
            "new = {m.split('.')[0] for m in set(sys.modules) - before} - set(sys.stdlib_module_names); "
            "print(sorted(new)); print('h5py' in sys.modules); "
            "bclss_runtime.load_tables(); print('h5py' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    new, before_open, after_open = r.stdout.split("\n")[:3]
    assert set(eval(new)) <= {"bclss_runtime", "numpy"}, r.stdout  # the package and at most numpy
    assert (before_open, after_open) == ("False", "True"), r.stdout
