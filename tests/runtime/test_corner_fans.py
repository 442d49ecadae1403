"""The fast fan path of connectivity.build against the checked (sort-based) path.

``connectivity.build`` takes :mod:`bclss_runtime.corner_fans` on a valid mesh and
``connectivity.checked_build`` otherwise. The checked path is the independent reference:
it derives the same arrays by a different algorithm (a sort of the half-edges, twins as
neighbours in edge order, fans walked through the twins). On every mesh here the two give
the same arrays bit for bit, or the fast path declines and ``build`` raises the checked
path's MeshError.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bclss_runtime import connectivity, corner_fans
from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.errors import MeshError
from bclss_runtime.mesh import coerce_mesh, remove_unreferenced_vertices
from bclss_runtime.rings import gather_rings

from .synthetic_meshes import cone, grid, icosphere, sector_net

FIELDS = ("valence", "is_boundary_vertex", "ring_offsets", "ring")
FULL = FIELDS + ("faces", "edges", "face_edges", "edge_halfedges", "edge_faces", "edge_opposite",
                 "ring_edges", "is_boundary_edge")


def _outcome(fn, F, n, rings_only):
    try:
        return fn(F, n, rings_only)
    except MeshError as exc:
        return exc


def assert_same_build(F, n):
    """build == checked_build on (F, n), for both the full connectivity and the rings."""
    for rings_only in (False, True):
        fast = _outcome(connectivity.build, F, n, rings_only)
        ref = _outcome(connectivity.checked_build, F, n, rings_only)
        if isinstance(ref, MeshError):
            assert isinstance(fast, MeshError) and str(fast) == str(ref)
            assert corner_fans.fan_connectivity(F, n, rings_only) is None
            continue
        assert not isinstance(fast, MeshError), fast
        for name in FULL if not rings_only else FIELDS:
            a, b = getattr(fast, name), getattr(ref, name)
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
        if rings_only and isinstance(fast, corner_fans.FanRings):
            assert_interior_rings(fast, ref)
        if not rings_only:
            assert len(fast.boundary_loops) == len(ref.boundary_loops)
            for a, b in zip(fast.boundary_loops, ref.boundary_loops):
                assert np.array_equal(a, b)
            assert fast.genus == ref.genus


def assert_interior_rings(fans, ref):
    """FanRings.interior_rings: per valence, the interior vertices ascending and their rings
    ring-major, as the checked path's CSR rings give them (rings.gather_rings)."""
    interior = ~ref.is_boundary_vertex
    for n in np.unique(ref.valence[interior]).tolist():
        verts = np.flatnonzero(interior & (ref.valence == n))
        for size in (7, 1 << 20):  # pieces, and whole chunks
            pieces = list(fans.interior_rings(n, size))
            assert all(0 < v.size <= size and r.shape == (n, v.size) for v, r in pieces)
            got_v = np.concatenate([v for v, _ in pieces])
            assert np.array_equal(got_v, verts)
            got = np.concatenate([r for _, r in pieces], axis=1)
            assert np.array_equal(got, gather_rings(ref, verts, n, ring_major=True))


def _shuffled(V, F, rng):
    """The same surface with vertices renumbered, faces reordered and corners rotated."""
    perm = rng.permutation(V.shape[0])
    F = perm[F][rng.permutation(F.shape[0])]
    rot = rng.integers(0, 3, F.shape[0])
    F = np.take_along_axis(F, (np.arange(3)[None, :] + rot[:, None]) % 3, axis=1)
    return np.zeros_like(V), F


def _open(V, F, keep):
    V, F, _ = remove_unreferenced_vertices(V, F[keep])
    return V, F


def _torus(nu=7, nv=5):
    u, v = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    vid = (u * nv + v)
    a, b = vid, ((u + 1) % nu) * nv + v
    c, d = ((u + 1) % nu) * nv + (v + 1) % nv, u * nv + (v + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.zeros((nu * nv, 3)), F.astype(np.int64)


def _valid_meshes():
    rng = np.random.default_rng(7)
    meshes = {"bunny": bundled_mesh(), "ico3": icosphere(3), "grid": grid(6, 5), "cone9": cone(9),
              "sector7": sector_net(7, 3)[:2], "sector5": sector_net(5, 1)[:2], "torus": _torus(),
              "cone200": cone(200), "cone300 (checked path)": cone(300)}
    V, F = icosphere(3)
    z = V[F][:, :, 2]
    meshes["ico3 two holes"] = _open(V, F, ~((z > 0.6).any(axis=1) | (z < -0.7).all(axis=1)))
    meshes["bunny shuffled"] = _shuffled(*bundled_mesh(), rng)
    meshes["grid shuffled"] = _shuffled(*grid(9, 4), rng)
    tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    meshes["one triangle"] = (tri, np.array([[0, 1, 2]]))
    meshes["two components"] = (np.zeros((10, 3)), np.vstack([cone(3)[1], cone(3)[1] + 5]))
    return meshes


@pytest.mark.parametrize("name", list(_valid_meshes()))
def test_fast_path_equals_checked_path_on_valid_meshes(name):
    V, F = _valid_meshes()[name]
    V, F = coerce_mesh(V, F)
    fast = corner_fans.fan_connectivity(F, V.shape[0])
    assert (fast is None) == name.endswith("(checked path)")
    assert_same_build(F, V.shape[0])
    rings = corner_fans.fan_rings(F, V.shape[0])
    assert (rings is None) == (fast is None)
    if rings is not None:  # whether or not build took the compiled kernel
        ref = connectivity.checked_build(F, V.shape[0], rings_only=True)
        assert_interior_rings(rings, ref)
        assert np.array_equal(rings.ring, ref.ring) and rings.ring.dtype == ref.ring.dtype


def test_fast_path_on_a_large_random_hull():
    """The scipy grouping (many corners) and chunked blocks of several fan sizes."""
    from scipy.spatial import ConvexHull

    P = np.random.default_rng(3).normal(size=(30000, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices.astype(np.int64)
    flip = np.einsum("ij,ij->i", np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]),
                     P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, ::-1]
    import scipy.sparse  # noqa: F401 -- loaded: the scipy grouping is used

    assert F.size >= corner_fans._SCIPY_ABOVE
    assert corner_fans.fan_connectivity(F, P.shape[0]) is not None
    assert_same_build(F, P.shape[0])
    keep = np.random.default_rng(4).random(F.shape[0]) > 0.002  # small holes, maybe bow-ties
    V2, F2 = _open(P, F, keep)
    assert_same_build(F2, V2.shape[0])


def _invalid(kind):
    V, F = icosphere(1)
    F = F.copy()
    if kind == "flipped face":
        F[5] = F[5, ::-1]
    elif kind == "duplicated face":
        F = np.vstack([F, F[3:4]])
    elif kind == "non-manifold edge":
        V = np.vstack([V, [[3.0, 3, 3]]])
        F = np.vstack([F, [[F[0, 0], F[0, 1], V.shape[0] - 1]]])
    elif kind == "bow-tie":
        V = np.vstack([V, V + 3.0])
        F2 = np.where(F == 0, 0, F + V.shape[0] // 2)
        F = np.vstack([F, F2])
        V, F, _ = remove_unreferenced_vertices(V, F)
    elif kind == "open bow-tie":
        keep = ~(F == 0).any(axis=1)
        keep[np.flatnonzero((F == 0).any(axis=1))[[0, 2]]] = True
        V, F = _open(V, F, keep)
    elif kind == "pillow":
        V, F = V[:3], np.array([[0, 1, 2], [0, 2, 1]])
    return coerce_mesh(V, F)


@pytest.mark.parametrize("kind", ["flipped face", "duplicated face", "non-manifold edge",
                                  "bow-tie", "open bow-tie", "pillow"])
def test_invalid_meshes_get_the_checked_error(kind):
    V, F = _invalid(kind)
    with pytest.raises(MeshError):
        connectivity.checked_build(F, V.shape[0])
    assert corner_fans.fan_connectivity(F, V.shape[0]) is None
    assert_same_build(F, V.shape[0])


@st.composite
def face_soups(draw):
    """Random faces on a few vertices: mostly invalid, sometimes a valid surface."""
    n = draw(st.integers(3, 7))
    tri = st.lists(st.integers(0, n - 1), min_size=3, max_size=3, unique=True)
    faces = draw(st.lists(tri, min_size=1, max_size=14))
    return n, np.array(faces, dtype=np.int64)


@settings(max_examples=400, deadline=None)
@given(face_soups())
def test_random_face_soups(soup):
    n, F = soup
    V, F, _ = remove_unreferenced_vertices(np.zeros((n, 3)), F)
    assert_same_build(F, V.shape[0])


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.3))
def test_randomly_holed_and_shuffled_spheres(seed, frac):
    rng = np.random.default_rng(seed)
    V, F = icosphere(2)
    V, F = _shuffled(V, F, rng)
    keep = rng.random(F.shape[0]) >= frac
    if not keep.any():
        keep[0] = True
    V, F = _open(np.zeros((V.shape[0], 3)), F, keep)
    assert_same_build(F, V.shape[0])
