"""Local isolation (bclss_runtime.evaluation_levels) against refining the whole mesh.

Independent truth: the same evaluation with the isolation region replaced by the whole mesh
(what the runtime did before), which every other evaluation test checks against deep
subdivision and the limit stencils; the region must give the same numbers bit for bit. The
region's definition is checked against a breadth-first search of its own.
"""

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

import bclss_runtime.evaluation_levels as levels_module
from bclss_runtime import ParameterError
from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.evaluation import evaluate
from bclss_runtime.evaluation_levels import isolation_region
from bclss_runtime.mesh import Mesh
from bclss_runtime.subdivision import subdivide

from ..fuzz.meshes import icosphere
from .synthetic_meshes import flip_edges, sector_net

FIELDS = ("position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature", "mean_curvature", "level")


def _irregular(name):
    """Meshes with many adjacent extraordinary vertices (edge flips), and the bunny."""
    rng = np.random.default_rng(7)
    if name == "bunny":
        return Mesh(*bundled_mesh("bunny"))
    if name == "flipped bunny":
        V, F = subdivide(*bundled_mesh("bunny"), 1, "loop")
        return Mesh(V, flip_edges(F, rng, 2000))
    if name == "flipped disc":  # a boundary inside the regions
        V, F, _ = sector_net(7, 6)
        return Mesh(V, flip_edges(F, rng, 200))
    V, F = icosphere(2)
    return Mesh(V, flip_edges(F, rng, 60))


def _points(mesh, rng, faces=4, per_face=300):
    boundary = np.asarray(mesh.connectivity.is_boundary_vertex)[mesh.F].any(axis=1)
    f = np.repeat(rng.choice(np.flatnonzero(~boundary), faces, replace=False), per_face)
    u, v = rng.random(f.size), rng.random(f.size)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    return f, u, v


def _whole(monkeypatch):
    monkeypatch.setattr(levels_module, "isolation_region", lambda conn, faces, rings: np.arange(conn.faces.shape[0]))


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
@pytest.mark.parametrize("name", ["bunny", "flipped bunny", "flipped icosphere", "flipped disc"])
def test_local_isolation_equals_refining_the_whole_mesh(name, scheme, monkeypatch):
    mesh = _irregular(name)
    rng = np.random.default_rng(len(name))
    for _ in range(3):
        f, u, v = _points(mesh, rng)
        local = evaluate(mesh, None, f, u, v, scheme=scheme)
        with monkeypatch.context() as m:
            _whole(m)
            whole = evaluate(mesh, None, f, u, v, scheme=scheme)
        for field in FIELDS:
            assert np.array_equal(getattr(local, field), getattr(whole, field), equal_nan=True), field
        if scheme == "bclss":
            assert local.level.max() >= 2  # the region was refined more than once


def test_one_ring_is_not_enough(monkeypatch):
    """With only the faces at the corners of the faces to isolate (ISOLATION_RINGS = 1) their
    neighbours' valences are wrong and the BCLSS rules differ: the comparison above can fail."""
    mesh = _irregular("bunny")
    f, u, v = _points(mesh, np.random.default_rng(1))
    with monkeypatch.context() as m:
        _whole(m)
        whole = evaluate(mesh, None, f, u, v)
    monkeypatch.setattr(levels_module, "ISOLATION_RINGS", 1)
    one = evaluate(mesh, None, f, u, v)
    assert not np.array_equal(one.position, whole.position)
    monkeypatch.setattr(levels_module, "ISOLATION_RINGS", 2)  # the bound of the module docstring
    two = evaluate(mesh, None, f, u, v)
    assert all(np.array_equal(getattr(two, k), getattr(whole, k), equal_nan=True) for k in FIELDS)


@pytest.mark.parametrize("rings", [1, 2, 3])
def test_isolation_region_is_a_manifold_neighbourhood(rings):
    mesh = _irregular("flipped bunny")
    conn = mesh.connectivity
    E = np.asarray(conn.edges)
    n = mesh.n_vertices
    graph = csr_matrix((np.ones(2 * len(E)), (E.ravel(), E[:, ::-1].ravel())), shape=(n, n))
    rng = np.random.default_rng(rings)
    for k in (1, 5, 40):
        faces = rng.choice(mesh.n_faces, k, replace=False)
        region = isolation_region(conn, faces, rings)
        dist = shortest_path(graph, unweighted=True, indices=np.unique(mesh.F[faces])).min(axis=0)
        near = np.flatnonzero((dist[mesh.F] <= rings - 1).any(axis=1))
        assert np.isin(near, region).all() and np.isin(faces, region).all()
        assert np.array_equal(region, np.unique(region))
        F = mesh.F[region]
        used = np.unique(F)
        Mesh(mesh.V[used], np.searchsorted(used, F))  # a valid (manifold) mesh: no MeshError
        if k == 1:
            assert region.size < 0.05 * mesh.n_faces  # 3,608 faces; measured 25 .. 89


def test_few_points_refine_only_their_neighbourhood():
    """20 points on a 14,432-face mesh with thousands of extraordinary vertices: refining the
    whole mesh three times would make 923,648 faces; their regions stay below a limit of 200,000
    (measured: 4,751 extraordinary vertices, 1,632 region faces, 104,448 at level 3)."""
    V, F = subdivide(*bundled_mesh("bunny"), 2, "loop")
    mesh = Mesh(V, flip_edges(F, np.random.default_rng(0), 3000))
    f, u, v = _points(mesh, np.random.default_rng(2), faces=20, per_face=1)
    e = evaluate(mesh, None, f, u, v, max_faces=200_000)
    assert e.level.max() == 3
    with pytest.raises(ParameterError, match="isolating faces for exact evaluation"):
        evaluate(mesh, None, np.arange(mesh.n_faces), 0.2, 0.2, max_faces=200_000)
