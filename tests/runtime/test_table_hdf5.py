"""bclss_runtime.table_hdf5: reading a table file's header and groups with h5py, and the
checks made before any read."""

import os
import re

import h5py
import numpy as np
import pytest

from bclss_runtime.errors import TableError
from bclss_runtime.table_hdf5 import attr_value, frozen, read_group, read_header, regular_file


def test_attr_values_become_python():
    assert attr_value(b"bclss-tables") == "bclss-tables" and type(attr_value(np.int64(2))) is int
    assert type(attr_value(np.float64(0.5))) is float
    a = attr_value(np.arange(3))
    assert not a.flags.writeable and a.tolist() == [0, 1, 2]
    f = frozen(np.zeros(2))
    assert not f.flags.writeable and frozen("x") == "x"


def test_header_and_a_group_equal_h5pys_own_reading(tables):
    attrs, contents = read_header(tables.path)
    with h5py.File(tables.path, "r") as f:
        assert attrs["content_digest"] == f.attrs["content_digest"] and attrs["format_version"] == int(f.attrs["format_version"])
        assert contents == f["contents"][()].decode()
        group = "bclss/valence_07/bclss"
        got = read_group(tables.path, group, ["W", "beta"], attrs["content_digest"])
        np.testing.assert_array_equal(got["W"], f[group]["W"][()])
        assert float(got["beta"]) == float(f[group]["beta"][()])


def test_files_that_are_not_regular_are_refused(tmp_path):
    size, _, _ = regular_file(__file__)
    assert size == os.path.getsize(__file__)
    with pytest.raises(TableError, match="directory"):
        regular_file(tmp_path)
    with pytest.raises(TableError, match=re.escape(str(tmp_path / "none.h5"))):
        regular_file(tmp_path / "none.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(TableError, match="text.h5"):
        read_header(tmp_path / "text.h5")
