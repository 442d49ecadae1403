"""bclss_runtime.refinement: the next level's topology by index arithmetic, against the
numbering the module documents (rebuilt here from the edge list) and against the topology
derived from scratch (mesh_connectivity) on the refined faces."""

import numpy as np
import pytest

from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.refinement import child_faces, level_from_connectivity, opposite_corners, refine

from .synthetic_meshes import grid


def _edge_id(lev):
    return {tuple(e): k for k, e in enumerate(lev.edges.T.tolist())}


@pytest.fixture(params=["bunny", "grid"])
def level(request, bunny):
    V, F = bunny if request.param == "bunny" else grid(5, 4)
    return level_from_connectivity(mesh_connectivity(V, F)), np.asarray(F)


def test_level_from_connectivity_edges_and_halves(level):
    lev, F = level
    want = {(min(a, b), max(a, b)) for f in F.tolist() for a, b in zip(f, f[1:] + f[:1])}
    assert set(_edge_id(lev)) == want and (lev.edges[0] < lev.edges[1]).all()
    third = opposite_corners(lev.faces)
    for e, (i, j) in enumerate(lev.edges.T.tolist()):
        for side, (a, b) in enumerate(((i, j), (j, i))):
            h = lev.edge_half[side, e]
            if h >= 0:  # half-edge 3f + k runs faces[f, k] -> faces[f, k+1]
                f, k = divmod(int(h), 3)
                assert (lev.faces[f, k], lev.faces[f, (k + 1) % 3]) == (a, b)
                assert third[h] == lev.faces[f, (k + 2) % 3]


def test_child_faces_follow_the_documented_numbering(level):
    lev, F = level
    eid = _edge_id(lev)
    mid = lambda a, b: lev.n + eid[(min(a, b), max(a, b))]  # noqa: E731
    want = []
    for a, b, c in lev.faces.tolist():
        m = [mid(a, b), mid(b, c), mid(c, a)]
        corners = [a, b, c]
        want += [[corners[k], m[k], m[(k + 2) % 3]] for k in range(3)] + [m]
    np.testing.assert_array_equal(child_faces(lev), want)


def test_refine_equals_the_topology_from_scratch(level):
    lev, _ = level
    F1 = child_faces(lev)
    got = refine(lev, F1)
    ref = level_from_connectivity(mesh_connectivity(np.zeros((lev.n + lev.edges.shape[1], 3)), F1))
    assert got.n == ref.n and np.array_equal(got.faces, F1)
    assert set(_edge_id(got)) == set(_edge_id(ref))
    assert set(got.groups) == set(ref.groups)
    for key, (verts, ring, _) in got.groups.items():
        rverts, rring, _ = ref.groups[key]
        order = np.argsort(verts)
        np.testing.assert_array_equal(verts[order], np.sort(rverts))
        pos = {int(v): i for i, v in enumerate(rverts.tolist())}
        for g in order[:200]:
            a, b = ring[:, g].tolist(), rring[:, pos[int(verts[g])]].tolist()
            if key[1]:  # boundary: from one boundary neighbour to the other, the same way
                assert a == b
            else:  # interior: the same cycle (the start may differ)
                s = b.index(a[0])
                assert a == b[s:] + b[:s]
