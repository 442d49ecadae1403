"""bclss_runtime.rings: 1-rings gathered per valence, against the faces themselves.

Independent truth: a vertex's neighbours are the other corners of its faces, and its
ring is counter-clockwise when each consecutive pair (p_j, p_{j+1}) closes a face
(v, p_j, p_{j+1}) in the mesh's own corner order. Modified vertices are the interior ones
of valence >= 5, != 6; a Loop spoke joins two of them.
"""

import numpy as np
import pytest

from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.rings import closed_rings, gather_rings, modified_vertices, ring_groups

from .synthetic_meshes import grid


def _oriented_faces(F):
    return {tuple(np.roll(f, -k)) for f in F.tolist() for k in range(3)}


@pytest.fixture(scope="module")
def conn(bunny):
    return mesh_connectivity(*bunny)


def test_groups_hold_every_interior_vertex_with_its_ccw_ring(bunny, conn):
    V, F = bunny
    faces = _oriented_faces(F)
    groups = ring_groups(conn)
    seen = np.concatenate([g.vertex for g in groups.values()])
    assert sorted(seen.tolist()) == list(range(len(V)))  # the bunny is closed: every vertex interior
    assert list(groups) == sorted(groups)
    for n, g in groups.items():
        assert g.ring.shape == (g.vertex.size, n) and (np.diff(g.vertex) > 0).all()
        for v, ring in zip(g.vertex.tolist(), g.ring.tolist()):
            assert set(ring) == set(F[(F == v).any(axis=1)].ravel().tolist()) - {v}
            assert all((v, ring[j], ring[(j + 1) % n]) in faces for j in range(n))


def test_gather_and_closed_rings_agree_with_the_groups(conn):
    for n, g in ring_groups(conn).items():
        np.testing.assert_array_equal(gather_rings(conn, g.vertex, n), g.ring)
        np.testing.assert_array_equal(gather_rings(conn, g.vertex, n, ring_major=True), g.ring.T)
        np.testing.assert_array_equal(closed_rings(conn, g.vertex, n), g.closed_rings())
        assert g.closed_rings()[:, 0].tolist() == g.vertex.tolist()


def test_modified_vertices_and_loop_spokes(bunny, conn):
    V, F = bunny
    valence = np.bincount(F.ravel(), minlength=len(V))  # closed mesh: faces per vertex = valence
    mod = modified_vertices(conn)
    np.testing.assert_array_equal(mod, (valence >= 5) & (valence != 6))
    for scheme in ("bclss", "loop"):
        for n, g in ring_groups(conn, scheme).items():
            want = mod[g.vertex][:, None] & mod[g.ring] if scheme == "bclss" else np.zeros_like(g.ring, bool)
            np.testing.assert_array_equal(g.loop_spokes, want)
            np.testing.assert_array_equal(g.exact_at_level0, ~want.any(axis=1))


def test_boundary_vertices_are_not_grouped_and_subsets_select():
    V, F = grid(5, 4)
    conn = mesh_connectivity(V, F)
    groups = ring_groups(conn)
    grouped = np.concatenate([g.vertex for g in groups.values()])
    assert not conn.is_boundary_vertex[grouped].any()
    assert set(grouped.tolist()) == set(np.flatnonzero(~conn.is_boundary_vertex).tolist())
    sub = np.sort(grouped)[::2]
    part = ring_groups(conn, subset=sub, valences=[6])
    assert list(part) == [6] and set(part[6].vertex.tolist()) == set(sub.tolist()) & set(groups[6].vertex.tolist())
