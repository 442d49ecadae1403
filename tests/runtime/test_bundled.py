"""bclss_runtime.bundled: the shipped bunny, as the package stores it."""

import numpy as np
import pytest

from bclss_runtime.bundled import BUNDLED_MESHES, bundled_mesh, data_path
from bclss_runtime.errors import MeshError


def test_the_bunny_is_the_obj_file_as_stored():
    V, F = bundled_mesh("bunny")
    assert V.shape == (453, 3) and F.shape == (902, 3) and V.dtype == np.float64 and F.dtype == np.int64
    rows = [line.split() for line in data_path(BUNDLED_MESHES["bunny"]).read_text().splitlines()]
    np.testing.assert_array_equal(V, [[float(x) for x in r[1:4]] for r in rows if r and r[0] == "v"])
    np.testing.assert_array_equal(F, [[int(x.split("/")[0]) - 1 for x in r[1:4]] for r in rows if r and r[0] == "f"])
    assert 2 - len(V) + len({tuple(sorted(e)) for f in F.tolist() for e in zip(f, f[1:] + f[:1])}) - len(F) == 0  # genus 0
    assert data_path("bunny.LICENSE.txt").read_text().strip()


def test_unknown_names_are_mesh_errors():
    with pytest.raises(MeshError, match="no bundled data file 'nothing.obj'"):
        data_path("nothing.obj")
    with pytest.raises(MeshError, match="teapot"):
        bundled_mesh("teapot")
