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


def test_small_meshes_and_the_switch_take_the_numpy_path(monkeypatch):
    V, F = coerce_mesh(*icosphere(2))
    assert compiled_fans.ring_fans(F, V.shape[0]) is compiled_fans.NOT_USED  # below MIN_CORNERS
    monkeypatch.setenv("BCLSS_COMPILED", "0")
    assert not compiled_fans.enabled()
    assert compiled_fans.ring_fans(F, V.shape[0], force=True) is compiled_fans.NOT_USED


def assert_same_rings(F, n):
    """The kernel's rings equal the numpy path's (or both decline)."""
    pytest.importorskip("numba")
    got = compiled_fans.ring_fans(F, n, force=True)
    ref = corner_fans.fan_connectivity(F, n, True)
    if ref is None:
        assert got is None
        return
    assert got is not None
    for name in FIELDS:
        a, b = got[name], ref[name]
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name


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
    pytest.importorskip("numba")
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
    """A hull large enough for the kernel: every field of the result bit for bit."""
    pytest.importorskip("numba")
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

    def recording(F, n, force=False):
        out = real(F, n, force)
        used.append(isinstance(out, dict))
        return out

    monkeypatch.setattr(compiled_fans, "ring_fans", recording)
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
