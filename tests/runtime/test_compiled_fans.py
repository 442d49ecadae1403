"""The optional compiled ring kernel (bclss_runtime.compiled_fans) against the numpy fan path.

Without numba (the minimal install) the kernel is never used: ``build`` takes the numpy
path and ``ring_fans`` says NOT_USED. With numba, on every mesh of
``test_corner_fans`` (valid ones, invalid ones, random face soups, holed spheres) the
kernel gives the numpy path's arrays bit for bit, or declines exactly where it declines;
and classification of a mesh large enough for the kernel is the same with and without it.
"""

import numpy as np
import pytest
from hypothesis import given, settings

from bclss_runtime import compiled_fans, connectivity, corner_fans
from bclss_runtime.mesh import coerce_mesh, remove_unreferenced_vertices

from .test_corner_fans import FIELDS, _invalid, _open, _shuffled, _valid_meshes, face_soups
from .synthetic_meshes import icosphere


@pytest.fixture(autouse=True)
def _threshold_the_meshes_here_cross(monkeypatch):
    """The shipped threshold (2^24 corners) needs meshes of millions of faces; the kernel's
    own tests use 2^16, which the meshes below are built to cross (or not)."""
    monkeypatch.setattr(compiled_fans, "MIN_CORNERS", 1 << 16)


def _needs_kernel():
    """Skip unless numba is installed and the kernel is not switched off (``BCLSS_COMPILED=0``)."""
    pytest.importorskip("numba")
    if not compiled_fans.enabled():
        pytest.skip("the compiled kernel is switched off (BCLSS_COMPILED=0)")


def test_without_numba_the_numpy_path_runs(monkeypatch):
    monkeypatch.setattr(compiled_fans, "_KERNEL", [None])  # as if numba were absent
    V, F = coerce_mesh(*icosphere(6))
    assert 3 * F.shape[0] >= compiled_fans.MIN_CORNERS
    assert not compiled_fans.enabled()
    assert compiled_fans.ring_fans(F, V.shape[0]) is compiled_fans.NOT_USED
    topo = connectivity.build(F, V.shape[0], rings_only=True)
    ref = corner_fans.fan_connectivity(F, V.shape[0], True)
    for name in FIELDS:
        assert np.array_equal(getattr(topo, name), ref[name])


def test_small_meshes_rings_and_the_switch_take_the_numpy_path(monkeypatch):
    V, F = coerce_mesh(*icosphere(2))
    monkeypatch.setattr(compiled_fans, "loaded", lambda: False)  # a fresh process
    assert compiled_fans.ring_fans(F, V.shape[0], full=True) is compiled_fans.NOT_USED  # below MIN_CORNERS
    V, F = coerce_mesh(*icosphere(6))
    assert 3 * F.shape[0] >= compiled_fans.MIN_CORNERS
    monkeypatch.setattr(compiled_fans, "loaded", lambda: True)
    assert compiled_fans.ring_fans(F, V.shape[0]) is compiled_fans.NOT_USED  # rings only: never
    monkeypatch.setenv("BCLSS_COMPILED", "0")
    assert not compiled_fans.enabled()
    assert compiled_fans.ring_fans(F, V.shape[0], force=True) is compiled_fans.NOT_USED


FULL_KEYS = FIELDS + ("edges", "face_edges", "edge_halfedges", "ring_edges", "start", "boundary_half")


def test_once_loaded_the_kernel_serves_small_full_connectivities_too():
    _needs_kernel()
    V, F = coerce_mesh(*icosphere(2))
    assert 3 * F.shape[0] < compiled_fans.MIN_CORNERS
    compiled_fans.ring_fans(F, V.shape[0], force=True)  # loads (compiles) it
    assert compiled_fans.loaded()
    got = compiled_fans.ring_fans(F, V.shape[0], full=True)
    assert isinstance(got, dict)
    assert np.array_equal(got["edges"], corner_fans.fan_connectivity(F, V.shape[0])["edges"])


def assert_same_rings(F, n):
    """The kernel's arrays equal the numpy path's (or both decline), rings only and full."""
    _needs_kernel()
    for full in (False, True):
        got = compiled_fans.ring_fans(F, n, force=True, full=full)
        ref = corner_fans.fan_connectivity(F, n, not full)
        if ref is None:
            assert got is None
            continue
        assert got is not None
        assert sorted(got) == sorted(ref)
        for name in FULL_KEYS if full else FIELDS:
            a, b = got[name], ref[name]
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
            assert a.flags.c_contiguous == b.flags.c_contiguous, name  # the same layout


@pytest.mark.parametrize("name", list(_valid_meshes()))
def test_kernel_equals_numpy_path_on_valid_meshes(name):
    V, F = coerce_mesh(*_valid_meshes()[name])
    assert_same_rings(F, V.shape[0])


@pytest.mark.parametrize("kind", ["flipped face", "duplicated face", "non-manifold edge",
                                  "bow-tie", "open bow-tie", "pillow"])
def test_kernel_declines_invalid_meshes(kind):
    V, F = _invalid(kind)
    assert corner_fans.fan_connectivity(F, V.shape[0], True) is None
    assert_same_rings(F, V.shape[0])


def test_kernel_declines_a_vertex_without_faces():
    V, F = coerce_mesh(*icosphere(1))
    F = np.where(F == 3, 2, F)  # vertex 3 unused (and the faces around it degenerate: not coerced)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    _needs_kernel()
    assert compiled_fans.ring_fans(F, V.shape[0], force=True) is None


@settings(max_examples=300, deadline=None)
@given(face_soups())
def test_kernel_on_random_face_soups(soup):
    n, F = soup
    V, F, _ = remove_unreferenced_vertices(np.zeros((n, 3)), F)
    assert_same_rings(F, V.shape[0])


def test_kernel_on_holed_shuffled_spheres():
    rng = np.random.default_rng(11)
    for frac in (0.0, 0.01, 0.05, 0.2):
        V, F = icosphere(4)
        V, F = _shuffled(V, F, rng)
        V, F = _open(np.zeros((V.shape[0], 3)), F, rng.random(F.shape[0]) >= frac)
        assert_same_rings(F, V.shape[0])


def test_classification_is_the_same_with_and_without_the_kernel(monkeypatch):
    """A hull large enough for the kernel, which classification (rings only) no longer uses:
    with it forced on, every field of the result bit for bit."""
    _needs_kernel()
    from scipy.spatial import ConvexHull

    from bclss_runtime.classification import classify
    from bclss_runtime.table_file import load_tables

    P = np.random.default_rng(5).normal(size=(12000, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    F = ConvexHull(P).simplices.astype(np.int64)
    flip = np.einsum("ij,ij->i", np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]),
                     P[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, ::-1]
    assert 3 * F.shape[0] >= compiled_fans.MIN_CORNERS
    tables = load_tables()
    used = []
    real = compiled_fans.ring_fans

    def recording(F, n, force=False, full=False):
        out = real(F, n, force, full)
        used.append(isinstance(out, dict))
        return out

    monkeypatch.setattr(compiled_fans, "ring_fans", recording)
    assert classify(P, F, tables).vertex.size and used == [False]  # rings only: the numpy path
    used.clear()
    monkeypatch.setattr(compiled_fans, "ring_fans", lambda F, n, force=False, full=False:
                        recording(F, n, True, full))
    with_kernel = classify(P, F, tables)
    monkeypatch.setenv("BCLSS_COMPILED", "0")
    without = classify(P, F, tables)
    assert used == [True, False]  # the kernel made the first one
    for name in ("vertex", "valence", "boundary", "level", "exact_at_level0", "d", "normal", "h", "r",
                 "theta", "code", "margin", "decided_by", "note"):
        a, b = getattr(with_kernel, name), getattr(without, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        if a.dtype.kind == "f":
            assert np.array_equal(a.view(np.int64), b.view(np.int64)), name
        else:
            assert np.array_equal(a, b), name


def test_subdivision_and_limits_are_the_same_with_and_without_the_kernel(monkeypatch):
    """The full connectivity by the kernel: subdivide two levels (bclss) and limit normals, bits."""
    _needs_kernel()
    from bclss_runtime.limit import limit_normals
    from bclss_runtime.subdivision import subdivide

    V, F = icosphere(6)
    V = V * (1 + 0.1 * np.sin(7 * V[:, :1]))  # not a sphere: the stencils see varied data
    V, F = _open(V, F, ~(V[F][:, :, 2] > 0.8).any(axis=1))  # a hole: boundary rules too
    V = np.asarray(V, dtype=np.float64)
    assert 3 * F.shape[0] >= compiled_fans.MIN_CORNERS and compiled_fans.enabled()
    V2, F2 = subdivide(V, F, levels=2)
    N = limit_normals(V, F)
    monkeypatch.setenv("BCLSS_COMPILED", "0")
    V2n, F2n = subdivide(V, F, levels=2)
    assert np.array_equal(V2.view(np.int64), V2n.view(np.int64)) and np.array_equal(F2, F2n)
    assert np.array_equal(limit_normals(V, F), N, equal_nan=True)
