"""Validation and connectivity (bclss_runtime.mesh)."""

import numpy as np
import pytest

from bclss_runtime.errors import MeshError
from bclss_runtime.mesh import (
    coerce_mesh,
    mesh_connectivity,
    remove_unreferenced_vertices,
    validate_mesh,
)

from .synthetic_meshes import cone, grid, icosphere, sector_net

TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def _bad(kind):
    V, F = TET_V.copy(), TET_F.copy()
    if kind == "V shape":
        return V[:, :2], F, "shape"
    if kind == "F shape":
        return V, np.hstack([F, F[:, :1]]), "shape"
    if kind == "V dtype":
        return V.astype(complex), F, "dtype"
    if kind == "F dtype":
        return V, F.astype(float), "dtype"
    if kind == "ragged":
        return [[0, 0, 0], [1, 0]], F, "array"
    if kind == "no faces":
        return V, np.zeros((0, 3), dtype=np.int64), "no faces"
    if kind == "index out of range":
        F[2, 1] = 7
        return V, F, "face 2 has vertex index 7"
    if kind == "negative index":
        F[3, 0] = -1
        return V, F, "face 3 has vertex index -1"
    if kind == "NaN":
        V[2, 1] = np.nan
        return V, F, "vertex 2"
    if kind == "inf":
        V[1, 0] = np.inf
        return V, F, "vertex 1"
    if kind == "degenerate face":
        F[1] = [0, 1, 1]
        return V, F, "face 1 is degenerate"
    if kind == "unreferenced vertex":
        return np.vstack([V, [[5.0, 5, 5]]]), F, "vertex 4 is not used"
    if kind == "non-manifold edge":
        V2 = np.vstack([V, [[1.0, 1, 1]]])
        return V2, np.vstack([F, [[1, 2, 4]]]), "non-manifold edge 3 (1, 2)"
    if kind == "inconsistent orientation":
        F[3] = F[3, ::-1]
        return V, F, "inconsistent orientation"
    if kind == "bow-tie vertex":
        V2 = np.vstack([V, V[1:] + [3.0, 0, 0]])
        F2 = np.vstack([F, np.where(F == 0, 0, F + 3)])
        return V2, F2, "bow-tie) vertex 0"
    if kind == "bow-tie (open fans)":
        V2 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
        return V2, np.array([[0, 1, 2], [0, 3, 4]]), "bow-tie) vertex 0"
    if kind == "pillow (faces back to back)":
        return V[:3], np.array([[0, 1, 2], [0, 2, 1]]), "degenerate interior vertex 0: valence 2"
    raise AssertionError(kind)


BAD = [
    "V shape", "F shape", "V dtype", "F dtype", "ragged", "no faces", "index out of range",
    "negative index", "NaN", "inf", "degenerate face", "unreferenced vertex",
    "non-manifold edge", "inconsistent orientation", "bow-tie vertex", "bow-tie (open fans)",
    "pillow (faces back to back)",
]


@pytest.mark.parametrize("kind", BAD)
def test_bad_input_raises_named_mesh_error(kind):
    V, F, fragment = _bad(kind)
    with pytest.raises(MeshError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        mesh_connectivity(V, F)
    with pytest.raises(ValueError):  # MeshError is a ValueError too
        validate_mesh(V, F)


def test_input_not_modified_and_coerced():
    V = TET_V.astype(np.float32)
    F = TET_F.astype(np.uint16)
    V0, F0 = V.copy(), F.copy()
    Vc, Fc = coerce_mesh(V, F)
    assert Vc.dtype == np.float64 and Fc.dtype == np.int64
    assert np.array_equal(V, V0) and np.array_equal(F, F0)


def test_remove_unreferenced_vertices():
    V = np.vstack([[[9.0, 9, 9]], TET_V, [[5.0, 5, 5]]])
    V2, F2, kept = remove_unreferenced_vertices(V, TET_F + 1)
    assert kept.tolist() == [1, 2, 3, 4]
    assert np.array_equal(V2, TET_V) and np.array_equal(F2, TET_F)


def _check_rings(c):
    """Each consecutive ring pair (a, b) of v is a face (v, a, b) in ccw order."""
    corners = {tuple(np.roll(f, -k)) for f in c.faces.tolist() for k in range(3)}
    for v in range(c.n_vertices):
        r = c.one_ring(v).tolist()
        pairs = list(zip(r, r[1:])) + ([] if c.is_boundary_vertex[v] else [(r[-1], r[0])])
        assert all((v, a, b) in corners for a, b in pairs), v
        assert len(set(r)) == len(r) == c.valence[v]
        e = c.ring_edges[c.ring_offsets[v] : c.ring_offsets[v + 1]]
        assert np.array_equal(np.sort(c.edges[e], axis=1), np.sort(np.stack([np.full(len(r), v), r], 1), axis=1))


def test_closed_mesh_connectivity():
    V, F = icosphere(1)
    c = mesh_connectivity(V, F)
    assert (c.n_vertices, c.n_edges, c.n_faces, c.genus, c.n_components) == (42, 120, 80, 0, 1)
    assert c.boundary_loops == () and not c.is_boundary_edge.any()
    assert np.array_equal(c.edges, np.unique(np.sort(c.edges, axis=1), axis=0))  # sorted unique
    # face incidence: edge_faces/opposite consistent with faces
    for e in range(c.n_edges):
        i, j = c.edges[e]
        for col, (a, b) in enumerate(((i, j), (j, i))):
            f = c.faces[c.edge_faces[e, col]].tolist()
            k = f.index(a)
            assert f[(k + 1) % 3] == b and f[(k + 2) % 3] == c.edge_opposite[e, col]
    _check_rings(c)


def test_open_mesh_boundary_and_rings():
    V, F = grid(4, 3)
    c = mesh_connectivity(V, F)
    assert c.genus == 0 and len(c.boundary_loops) == 1
    loop = c.boundary_loops[0]
    assert len(loop) == 2 * (4 + 3) and set(loop.tolist()) == set(np.flatnonzero(c.is_boundary_vertex))
    # consecutive loop vertices are boundary edges oriented like the faces
    directed = {tuple(np.roll(f, -k)[:2]) for f in F.tolist() for k in range(3)}
    assert all((a, b) in directed for a, b in zip(loop, np.roll(loop, -1)))
    assert c.is_boundary_edge.sum() == len(loop)
    _check_rings(c)
    # boundary vertex ring runs from the neighbour b with boundary half-edge v->b
    for v in loop[:3]:
        r = c.one_ring(v)
        nxt = loop[(np.flatnonzero(loop == v)[0] + 1) % len(loop)]
        assert r[0] == nxt


def test_genus_of_torus():
    pytest.importorskip("trimesh")
    import trimesh

    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=12, minor_sections=8)
    c = mesh_connectivity(t.vertices, t.faces)
    assert c.genus == 1 and c.euler_characteristic == 0


def test_two_components_and_annulus():
    V, F = icosphere(0)
    c = mesh_connectivity(np.vstack([V, V + 3]), np.vstack([F, F + 12]))
    assert c.n_components == 2 and c.genus == 0
    Vs, Fs, _ = sector_net(5, 3)
    keep = ~np.isin(Fs, [0]).any(axis=1)  # remove the centre's faces: an annulus
    Vk, Fk, _ = remove_unreferenced_vertices(Vs, Fs[keep])
    c = mesh_connectivity(Vk, Fk)
    assert len(c.boundary_loops) == 2 and c.genus == 0


def test_valence_300_vertex():
    V, F = cone(300)
    c = mesh_connectivity(V, F)
    assert c.valence[0] == 300 and c.valence[301] == 300
    _check_rings(c)


def test_bunny_connectivity():
    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh("bunny")
    c = mesh_connectivity(V, F)
    assert (c.n_vertices, c.n_faces, c.genus, len(c.boundary_loops)) == (453, 902, 0, 0)
    assert int((c.valence != 6).sum()) == 299


@pytest.mark.parametrize("kind", BAD)
def test_validated_rings_raises_the_same_errors(kind):
    from bclss_runtime.mesh import validated_rings

    V, F, _ = _bad(kind)
    with pytest.raises(MeshError) as full:
        mesh_connectivity(V, F)
    with pytest.raises(MeshError) as light:
        validated_rings(V, F)
    assert str(light.value) == str(full.value)


def test_validated_rings_equal_connectivity():
    from bclss_runtime.mesh import validated_rings

    for V, F in (icosphere(2), grid(5, 4), cone(9), sector_net(7, 2)[:2]):
        c = mesh_connectivity(V, F)
        _, t = validated_rings(V, F)
        for name in ("valence", "is_boundary_vertex", "ring_offsets", "ring"):
            np.testing.assert_array_equal(getattr(t, name), getattr(c, name))
