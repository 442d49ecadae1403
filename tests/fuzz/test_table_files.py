"""Bad and forged table files.

Bad files (missing, empty, garbage, truncated, a directory, a FIFO, another format, a
wrong version or digest) must give a TableError naming the file. Forged files carry a
*valid* content digest (recomputed with the public ``content_digest``) over malformed
content: a dataset of the wrong shape, NaN or inf, text or complex numbers, empty, or
missing. Loading such a file and classifying / correcting a mesh that needs that valence
must give a TableError naming the dataset and the file, or the genuine result (the
dataset is not needed), or, for a missing chart, the documented "unsupported" report.
"""

import os
import shutil
import tempfile

import h5py
import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from bclss_runtime.classification import UNSUPPORTED, classify
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.symmetric_correction import correct_symmetric
from bclss_runtime.table_file import CONTENTS, contents_index, default_table_path, load_tables, valence_group

from . import meshes as M
from .invariants import defect, expect_ok, expect_typed_error, names_word, record_correct
from .isolation import run_isolated, shipped_tables
from .strategies import FULL, budget

pytestmark = pytest.mark.fuzz

DATASETS = ("W", "W_pinv", "r_lo", "r_hi", "theta", "r_min", "r_max", "chart", "chart_r", "chart_theta",
            "rows_monotone", "spoke_weights", "kappa", "beta", "leading_eigenvalues", "eigenvalues",
            "A/data", "A/indptr", "Abar/indices")
MALFORMATIONS = ("drop a row", "extra column", "transposed", "scalar", "3-D", "NaN", "inf", "text", "complex",
                 "empty", "missing")


def _malformed(a, how, rng):
    a = np.asarray(a)
    if how == "drop a row":
        return a[:-1] if a.ndim else np.array([a, a])
    if how == "extra column":
        return np.concatenate([a, a[..., :1]], axis=-1) if a.ndim else np.zeros((2, 2))
    if how == "transposed":
        return a.T.copy() if a.ndim == 2 and a.shape[0] != a.shape[1] else np.zeros((3, 1)) + a.ravel()[:1]
    if how == "scalar":
        return np.float64(a.ravel()[0]) if a.size else np.float64(1.0)
    if how == "3-D":
        return np.broadcast_to(a, (2,) + a.shape).copy()
    if how in ("NaN", "inf"):
        b = np.array(a, dtype=np.float64)
        flat = b.reshape(-1)
        if flat.size:
            flat[int(rng.integers(flat.size))] = np.nan if how == "NaN" else -np.inf
        return b.reshape(a.shape)
    if how == "text":
        return np.array([b"not a number"] * max(1, a.size)).reshape(a.shape if a.size else (1,))
    if how == "complex":
        return a.astype(np.complex128) + 1j
    if how == "empty":
        return np.zeros((0,) + a.shape[1:], dtype=a.dtype)
    raise ValueError(how)


def forge(path, valence, scheme, dataset, how, rng):
    """Write a table file holding valence ``valence`` (both schemes) with one dataset
    malformed, and a content digest that matches the malformed content."""
    t = shipped_tables()
    keep = (f"{valence_group(valence, 'bclss')}/", f"{valence_group(valence, 'loop')}/", "bclss/box_spline/")
    data = {k: v for k, v in t.read_all().items() if k.startswith(keep)}
    key = f"{valence_group(valence, scheme)}/{dataset}"
    if how == "missing":
        del data[key]
    else:
        data[key] = _malformed(data[key], how, rng)
    with h5py.File(path, "w") as f:
        for k, v in t.attrs.items():
            f.attrs[k] = v
        f.attrs["valences"] = np.array([valence])
        contents, digest = contents_index(data)  # digests that match the malformed content
        f.attrs["content_digest"] = digest
        f.create_dataset(CONTENTS, data=contents, dtype=h5py.string_dtype("utf-8"))
        for k, v in data.items():
            f.create_dataset(k, data=v)
    return key


def _use_tables(path, V, F):
    """What a user does with a table file: load it, classify, correct both ways."""
    tables = load_tables(path) if isinstance(path, str) else path
    out = []
    for fn in (classify, correct_symmetric, correct_optimize):
        r = fn(V, F, tables=tables)
        c = r if fn is classify else r.classification if fn is correct_symmetric else r.before
        out.append((fn.__name__, np.asarray(c.vertex), np.asarray(c.code), list(map(str, c.note)),
                    np.asarray(getattr(r, "V", np.zeros(0)))))
    return out


VALENCES = st.sampled_from((5, 7, 8, 9, 12, 16, 25) + ((33, 64) if FULL else ()))


@budget(6, 300)
@given(valence=VALENCES, scheme=st.sampled_from(("bclss", "loop")), dataset=st.sampled_from(DATASETS),
       how=st.sampled_from(MALFORMATIONS), seed=st.integers(0, 2**32 - 1))
@example(valence=7, scheme="bclss", dataset="W", how="drop a row", seed=0)
@example(valence=7, scheme="bclss", dataset="W", how="NaN", seed=0)
def test_forged_table_file(valence, scheme, dataset, how, seed):
    V, F = M.bipyramid(valence)
    V[0, 2] += 0.3  # the two apexes differ
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, "forged.h5")
        key = forge(path, valence, scheme, dataset, how, np.random.default_rng(seed))
        where = (f"load_tables + classify / correct_symmetric / correct_optimize on bipyramid({valence}) with "
                 f"{key} {how} (valid digest)")
        out = run_isolated(_use_tables, path, V, F)
    finally:
        shutil.rmtree(folder)
    if out.kind == "ok":
        genuine = expect_ok(run_isolated(_use_tables, shipped_tables(), V, F), where + " (genuine tables)",
                            key="tables-valid")
        for (name, vert, code, note, Vc), (_, gvert, gcode, _, gV) in zip(out.value, genuine):
            same = np.array_equal(vert, gvert) and np.array_equal(code, gcode) and np.array_equal(Vc, gV)
            chartless = how == "missing" and dataset.startswith(("chart", "r_lo", "r_hi", "theta")) and all(
                c == UNSUPPORTED and "chart" in t for c, t, v in zip(code, note, vert) if v in (0, valence + 1))
            if not (same or chartless):
                defect("forged-table", f"{where}: {name} returned a result different from the genuine tables' "
                       f"(classes {code.tolist()} vs {gcode.tolist()}) instead of a TableError naming {dataset!r}")
        record_correct()
        return
    expect_typed_error(out, where, key="forged-table", error_names=("TableError",),
                       culprit=lambda m: (names_word(m, dataset) or key in m) and "forged.h5" in m,
                       culprit_text=f"the dataset {dataset!r} and the file")


def _h5(path, attrs, data=None, index_of=None):
    """An HDF5 file with these root attributes and datasets; ``/contents`` (the group
    index of format 2) lists the digests of ``index_of`` (default: of ``data``)."""
    with h5py.File(path, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        if data:
            f.create_dataset(CONTENTS, data=contents_index(index_of or data)[0], dtype=h5py.string_dtype("utf-8"))
        for k, v in (data or {}).items():
            f.create_dataset(k, data=v)


def _open_and_read(path):
    """What a user's first use does: open the file and read its groups (format 2 checks a
    group's digest when the group is first read)."""
    return load_tables(path).read_all()


BAD_FILES = ("missing", "empty", "garbage", "truncated", "directory", "fifo", "mesh file", "no format attribute",
             "format_version 99", "format_version text", "digest mismatch", "no digest")


@pytest.mark.parametrize("kind", BAD_FILES)
@budget(1, 20)
@given(cut=st.floats(0.0, 0.99), seed=st.integers(0, 2**32 - 1))
def test_bad_table_file(kind, cut, seed):
    rng = np.random.default_rng(seed)
    folder = tempfile.mkdtemp()
    try:
        path = os.path.join(folder, "tables.h5")
        src = str(default_table_path())
        attrs = dict(shipped_tables().attrs)
        small = {"bclss/box_spline/offsets": shipped_tables().dataset("bclss/box_spline/offsets")}
        if kind == "empty":
            open(path, "wb").close()
        elif kind == "garbage":
            with open(path, "wb") as fh:
                fh.write(rng.bytes(int(rng.integers(1, 5000))))
        elif kind == "truncated":
            with open(src, "rb") as fh, open(path, "wb") as out:
                out.write(fh.read(int(cut * os.path.getsize(src))))
        elif kind == "directory":
            os.mkdir(path)
        elif kind == "fifo":
            os.mkfifo(path)
        elif kind == "mesh file":
            with open(path, "w") as fh:
                fh.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        elif kind == "no format attribute":
            _h5(path, {k: v for k, v in attrs.items() if k != "format"}, small)
        elif kind.startswith("format_version"):
            version = np.int64(99) if kind.endswith("99") else "1"
            _h5(path, dict(attrs, format_version=version, content_digest=contents_index(small)[1]), small)
        elif kind == "digest mismatch":
            _h5(path, dict(attrs, content_digest=contents_index(small)[1]), {k: v + 1 for k, v in small.items()},
                index_of=small)
        elif kind == "no digest":
            _h5(path, {k: v for k, v in attrs.items() if k != "content_digest"}, small)
        out = run_isolated(_open_and_read, path, timeout=30)
    finally:
        shutil.rmtree(folder)
    where = f"load_tables({kind} file)"
    exists = kind != "missing"
    expect_typed_error(out, where, key="bad-table-file", error_names=("TableError",),
                       culprit=lambda m: "tables.h5" in m
                       and not (exists and ("does not exist" in m or "no such" in m.lower())),
                       culprit_text="the file (and, for a path that exists, not 'does not exist')")
