"""bclss_runtime.raw_mesh: polygons to triangles, and the faces named in the file's numbering."""

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.raw_mesh import FileNumbering, faces_from_polygons, first_index


def _fan(polys):
    """Fan triangulation written out: (v0, vi, vi+1)."""
    return [[p[0], p[i], p[i + 1]] for p in polys for i in range(1, len(p) - 1)]


POLYS = [[0, 1, 2], [2, 1, 3, 4], [4, 3, 5, 6, 7], [7, 6, 8]]


def test_fan_triangulation_by_hand():
    refs = np.array([v for p in POLYS for v in p], dtype=np.int64)
    counts = np.array([len(p) for p in POLYS], dtype=np.int64)
    F, src, n_poly = faces_from_polygons("m.obj", refs, counts, FileNumbering(1), triangulate=True)
    np.testing.assert_array_equal(F, _fan(POLYS))
    np.testing.assert_array_equal(src, [k for k, p in enumerate(POLYS) for _ in range(len(p) - 2)])
    assert n_poly == 2
    tri = np.array([[0, 1, 2], [2, 1, 3]], dtype=np.int64)
    F, src, n = faces_from_polygons("m.obj", tri.ravel(), np.array([3, 3]), FileNumbering(1), triangulate=False)
    assert np.array_equal(F, tri) and src is None and n == 0


def test_polygons_and_short_faces_are_named_in_the_files_numbering():
    refs = np.array([v for p in POLYS for v in p], dtype=np.int64)
    counts = np.array([len(p) for p in POLYS], dtype=np.int64)
    lines = np.array([10, 11, 12, 13])  # the faces' lines in the file
    with pytest.raises(MeshError, match=r"m\.obj: .*2.*11.*4 vertices.*--triangulate.*2 polygons") as e:
        faces_from_polygons("m.obj", refs, counts, FileNumbering(1, face_lines=lines), triangulate=False)
    assert e.value.face == 1
    with pytest.raises(MeshError, match=r"has only 2 vertices; a face needs at least 3"):
        faces_from_polygons("m.obj", np.array([0, 1, 0, 1, 2]), np.array([2, 3]), FileNumbering(1), triangulate=True)
    assert first_index(np.array([False, False, True, True])) == 2
