"""bclss_runtime.connectivity against the definitions, computed here with plain Python sets.

Both paths are checked: ``build`` (the corner-fan fast path on valid meshes) and
``checked_build`` (the half-edge sort with every check); each array must equal what the
definitions in the MeshConnectivity docstring give.
"""

import numpy as np
import pytest

from bclss_runtime.connectivity import MeshConnectivity, build, checked_build, listing
from bclss_runtime.errors import MeshError

from .synthetic_meshes import cone, grid, icosphere, sector_net


def _meshes():
    yield "icosphere", icosphere(2)
    yield "grid", grid(5, 4)
    yield "cone", cone(7)
    yield "sector", sector_net(9, 3)[:2]


MESHES = list(_meshes())


def _by_definition(F, n):
    """Edges, face edges, valences, boundary flags and neighbour sets from the face list."""
    sides = {}
    for f, (a, b, c) in enumerate(F.tolist()):
        for k, (i, j) in enumerate(((a, b), (b, c), (c, a))):
            sides[(i, j)] = 3 * f + k
    edges = sorted({(min(i, j), max(i, j)) for i, j in sides})
    index = {e: k for k, e in enumerate(edges)}
    face_edges = [[index[(min(i, j), max(i, j))] for i, j in ((a, b), (b, c), (c, a))] for a, b, c in F.tolist()]
    nbrs = [set() for _ in range(n)]
    for i, j in edges:
        nbrs[i].add(j)
        nbrs[j].add(i)
    boundary = np.zeros(n, dtype=bool)
    for i, j in sides:
        if (j, i) not in sides:
            boundary[[i, j]] = True
    return np.array(edges), np.array(face_edges), sides, nbrs, boundary


@pytest.mark.parametrize("build_fn", [build, checked_build], ids=["build", "checked_build"])
@pytest.mark.parametrize("name,mesh", MESHES, ids=[m[0] for m in MESHES])
def test_connectivity_is_its_definition(name, mesh, build_fn):
    V, F = mesh
    F = np.ascontiguousarray(F, dtype=np.int64)
    n = V.shape[0]
    c = build_fn(F, n)
    assert isinstance(c, MeshConnectivity)
    edges, face_edges, sides, nbrs, boundary = _by_definition(F, n)
    np.testing.assert_array_equal(c.edges, edges)
    np.testing.assert_array_equal(c.face_edges, face_edges)
    for e, (i, j) in enumerate(edges.tolist()):
        assert c.edge_halfedges[e, 0] == sides.get((i, j), -1)
        assert c.edge_halfedges[e, 1] == sides.get((j, i), -1)
    np.testing.assert_array_equal(c.is_boundary_vertex, boundary)
    assert c.valence.tolist() == [len(s) for s in nbrs]
    face_set = {tuple(np.roll(f, -k)) for f in F.tolist() for k in range(3)}
    for v in range(n):
        ring = c.one_ring(v).tolist()
        assert set(ring) == nbrs[v] and len(ring) == len(nbrs[v])
        # counter-clockwise: consecutive neighbours span a face (v, p_j, p_j+1)
        pairs = list(zip(ring, ring[1:] + ring[:1]))
        if boundary[v]:
            pairs = pairs[:-1]  # from the boundary neighbour b (v -> b is a boundary side)
            assert (v, ring[0]) in sides and (ring[0], v) not in sides
        assert all((v, a, b) in face_set for a, b in pairs)
        spokes = c.ring_edges[c.ring_offsets[v]:c.ring_offsets[v + 1]]
        assert [tuple(edges[e]) for e in spokes] == [(min(v, p), max(v, p)) for p in ring]
    # Euler: chi = n - E + m, and the genus of these discs and spheres is 0
    assert c.euler_characteristic == n - len(edges) + F.shape[0]
    assert c.genus == 0 and c.n_components == 1
    assert len(c.boundary_loops) == (1 if boundary.any() else 0)


@pytest.mark.parametrize("name,mesh", MESHES, ids=[m[0] for m in MESHES])
def test_rings_only_is_the_same_rings(name, mesh):
    V, F = mesh
    F = np.ascontiguousarray(F, dtype=np.int64)
    full = build(F, V.shape[0])
    for fn in (build, checked_build):
        r = fn(F, V.shape[0], rings_only=True)
        for a in ("valence", "is_boundary_vertex", "ring_offsets", "ring"):
            np.testing.assert_array_equal(getattr(r, a), getattr(full, a))


def test_faults_name_the_edge_and_faces():
    V, F = icosphere(0)
    F = np.ascontiguousarray(F, dtype=np.int64)
    flipped = F.copy()
    flipped[3] = flipped[3, [0, 2, 1]]  # (0, 7, 10) -> (0, 10, 7): shares 0 -> 7 with face 2
    with pytest.raises(MeshError, match=r"inconsistent orientation at edge \d+ \(0, 7\): faces \[2, 3\]"):
        build(flipped, V.shape[0])
    fin = np.concatenate([F, [[F[0, 0], F[0, 1], V.shape[0]]]])  # a third face on face 0's first side
    with pytest.raises(MeshError, match=r"non-manifold edge \d+ \(0, 11\) is shared by 3 faces \[0, 4, 20\]"):
        build(fin, V.shape[0] + 1)


def test_listing():
    assert listing([3, 1, 4]) == "3, 1, 4"
    assert listing(np.arange(7)) == "0, 1, 2, 3, 4, ... (7 in all)"
    assert listing([]) == ""
