"""put_rows (bclss_runtime.row_copy) against numpy's fancy assignment, byte for byte."""

import numpy as np
import pytest

from bclss_runtime.row_copy import put_rows


def test_put_rows_copies_whole_rows_as_fancy_assignment_does():
    rng = np.random.default_rng(4)
    dst = rng.standard_normal((7, 50, 3))
    src = rng.standard_normal((7, 50, 3))
    src.ravel()[::11] = np.nan  # bytes copied as they are
    src.ravel()[5::13] = -0.0
    rows = np.flatnonzero(rng.random(350) < 0.4)
    ref = dst.reshape(-1, 3).copy()
    ref[rows] = src.reshape(-1, 3)[rows]
    got = dst.copy()
    put_rows(got, rows, src, 3, gather=True)
    assert got.reshape(-1, 3).tobytes() == ref.tobytes()
    D = np.zeros((20, 6, 3))
    rows = np.flatnonzero(rng.random(20) < 0.5)
    part = rng.standard_normal((rows.size, 6, 3))
    put_rows(D, rows, part, 18)  # whole (6, 3) blocks as rows of 18
    ref = np.zeros((20, 6, 3))
    ref[rows] = part
    assert D.tobytes() == ref.tobytes()
    with pytest.raises((ValueError, AttributeError)):  # never writes into a silent copy
        put_rows(dst.transpose(1, 0, 2), rows, src, 3, gather=True)
