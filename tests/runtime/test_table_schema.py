"""bclss_runtime.table_schema: group paths and the per-dataset checks of tables/SCHEMA.md."""

import numpy as np
import pytest

from bclss_runtime.errors import TableError
from bclss_runtime.table_schema import check_group, group_of, parse_group, valence_group


def test_group_paths():
    assert valence_group(7, "bclss") == "bclss/valence_07/bclss" and valence_group(64, "loop") == "bclss/valence_64/loop"
    assert parse_group("bclss/valence_07/bclss") == (7, "bclss") and parse_group("bclss/box_spline") == (None, "box_spline")
    assert group_of("bclss/valence_07/bclss/A/data") == "bclss/valence_07/bclss"
    assert group_of("bclss/box_spline/coefficients") == "bclss/box_spline"


def test_the_shipped_groups_pass_and_damaged_ones_are_named(tables):
    group = valence_group(7, "bclss")
    names = [p for p in tables.dataset_names() if p.startswith(group + "/")]
    data = {p[len(group) + 1:]: np.array(tables.dataset(p)) for p in names}
    check_group("shipped", group, data)  # no error
    bad = dict(data, W=data["W"].astype(np.float32))
    with pytest.raises(TableError, match="W"):
        check_group("damaged.h5", group, bad)
    nan = dict(data, beta=np.array(np.nan))
    with pytest.raises(TableError, match="beta"):
        check_group("damaged.h5", group, nan)
    missing = {k: v for k, v in data.items() if k != "r_lo"}  # the chart set must be complete
    with pytest.raises(TableError, match="damaged.h5"):
        check_group("damaged.h5", group, missing)
