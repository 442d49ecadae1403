"""Limit positions, normals and Gauss curvature (bclss_runtime.limit)."""

import numpy as np
import pytest

from bclss_runtime.limit import gauss_curvature, limit_normals, limit_positions
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.stencils import loop_kappa, subdominant_eigenvalue
from bclss_runtime.subdivision import subdivide

from .synthetic_meshes import cone, grid, icosphere, sector_net

SCHEMES = ["bclss", "loop"]


def _bumpy_sphere(sub=1, seed=0):
    V, F = icosphere(sub)
    rng = np.random.default_rng(seed)
    return V * (1 + 0.2 * rng.random((len(V), 1))), F


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("mesh", ["sphere", "bunny"])
def test_subdivision_converges_to_limit_at_rate_mu(scheme, mesh):
    """|p^(k) - L| shrinks by exactly mu_n = lambda_n**2 per step (index-0 block)."""
    if mesh == "bunny":
        from bclss_runtime.bundled import bundled_mesh

        V, F = bundled_mesh("bunny")
    else:
        V, F = _bumpy_sphere()
    n = len(V)
    L = limit_positions(V, F, scheme)
    err = [np.linalg.norm(subdivide(V, F, k, scheme)[0][:n] - L, axis=1) for k in range(5)]
    mu = subdominant_eigenvalue(mesh_connectivity(V, F).valence) ** 2
    first = 1 if scheme == "bclss" else 0  # BCLSS: exact from level 1 on
    for k in range(first, 4):
        ok = err[k] > 1e-9
        assert np.allclose(err[k + 1][ok] / err[k][ok], mu[ok], rtol=1e-6)
    assert err[4].max() < 0.05 * err[0].max()


def test_bclss_limit_differs_from_naive_kappa_stencil():
    """Next to an extraordinary vertex the level-0 kappa stencil is not the BCLSS limit."""
    V, F = _bumpy_sphere()
    naive = limit_positions(V, F, "loop")
    exact = limit_positions(V, F, "bclss")
    assert np.abs(naive - exact).max() > 1e-4
    V1, F1 = subdivide(V, F, 1, "bclss")
    assert np.allclose(limit_positions(V1, F1, "bclss")[: len(V)], exact, atol=1e-15)


def test_limit_stencil_weights():
    V, F = sector_net(7, 3)[:2]
    L = limit_positions(V, F, "loop")
    c = mesh_connectivity(V, F)
    k = loop_kappa(7)
    assert np.allclose(L[0], (1 - 7 * k) * V[0] + k * V[c.one_ring(0)].sum(0), atol=1e-15)
    b = np.flatnonzero(c.is_boundary_vertex)[0]
    r = c.one_ring(b)
    assert np.allclose(L[b], 2 / 3 * V[b] + (V[r[0]] + V[r[-1]]) / 6, atol=1e-15)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_sphere_limit_normals_radial(scheme):
    V, F = icosphere(2)
    Vk, Fk = subdivide(V, F, 1, scheme)
    N = limit_normals(Vk, Fk, scheme)
    L = limit_positions(Vk, Fk, scheme)
    radial = L / np.linalg.norm(L, axis=1)[:, None]
    assert np.isclose(np.linalg.norm(N, axis=1), 1).all()
    assert np.degrees(np.arccos(np.clip((N * radial).sum(1), -1, 1))).max() < 1.5
    # icosahedron vertices: symmetric, so the limit normal is exactly radial
    V0, F0 = icosphere(0)
    N0 = limit_normals(V0, F0, scheme)
    assert np.allclose(N0, V0 / np.linalg.norm(V0, axis=1)[:, None], atol=1e-14)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_limit_normals_match_fine_mesh(scheme):
    """Normals at old vertices agree with the fine limit mesh's face normals around them."""
    V, F = _bumpy_sphere(0, seed=3)
    N = limit_normals(V, F, scheme)
    Vk, Fk = subdivide(V, F, 5, scheme)
    Lk = limit_positions(Vk, Fk, scheme)
    fn = np.cross(Lk[Fk[:, 1]] - Lk[Fk[:, 0]], Lk[Fk[:, 2]] - Lk[Fk[:, 0]])
    for v in range(len(V)):
        around = (Fk == v).any(axis=1)
        m = fn[around].sum(0)
        m /= np.linalg.norm(m)
        # measured: at most 0.00103 degrees at level 5 (both schemes; 0.0037 at level 4,
        # 0.00029 at level 6: the fine mesh converges to the exact normal)
        assert np.degrees(np.arccos(min(1.0, float(N[v] @ m)))) < 0.003


def test_boundary_normals_oriented():
    V, F = grid(6, 6)
    N = limit_normals(V, F, "loop")
    assert np.isfinite(N).all() and (N[:, 2] > 0.8).all()
    N2 = limit_normals(V, F[:, ::-1], "loop")
    assert np.allclose(N2, -N, atol=1e-12)


def test_valence_300_limit():
    """Apex and bottom of valence 300: the limit points are on the axis (symmetry) and are
    the limits of subdivision, approached by exactly mu_300 per step (mu_4 at the ring)."""
    V, F = cone(300)
    L = limit_positions(V, F, "bclss")
    N = limit_normals(V, F, "bclss")
    assert L.shape == (302, 3)
    assert np.abs(L[[0, 301], :2]).max() <= 2e-16  # measured 3.4e-17
    err = np.array([np.linalg.norm(subdivide(V, F, k, "bclss")[0][:302] - L, axis=1) for k in range(1, 4)])
    mu = subdominant_eigenvalue(mesh_connectivity(V, F).valence) ** 2  # 0.3906 (apex), 0.1406 (ring)
    # measured: ratios equal mu to 3.6e-13 relative; a limit point off by delta would give
    # |c mu^k - delta| instead, whose ratios are not mu
    np.testing.assert_allclose(err[1:] / err[:-1], np.broadcast_to(mu, (2, 302)), rtol=2e-12, atol=0)
    assert np.allclose(N[0], [0, 0, 1], atol=1e-12) and np.allclose(N[301], [0, 0, -1], atol=1e-12)


def test_gauss_curvature_sphere_and_boundary_nan():
    V, F = icosphere(4, radius=2.0)
    K = gauss_curvature(V, F)
    assert np.allclose(K, 0.25, rtol=0.005, atol=0)  # measured: 0.0014 relative
    V, F = grid(5, 5)
    K = gauss_curvature(V, F)
    c = mesh_connectivity(V, F)
    assert np.isnan(K[c.is_boundary_vertex]).all() and np.isfinite(K[~c.is_boundary_vertex]).all()


def test_gauss_curvature_bunny_limit_surface():
    """Against libigl (angle defect over its mixed Voronoi mass matrix, Meyer et al. 2003)
    and Gauss-Bonnet (the bunny is closed, genus 0: total curvature 4 pi)."""
    igl = pytest.importorskip("igl")
    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh("bunny")
    Vk, Fk = subdivide(V, F, 2, "bclss")
    L = limit_positions(Vk, Fk, "bclss")
    K = gauss_curvature(L, Fk)
    area = igl.massmatrix(L, Fk, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
    K_igl = igl.gaussian_curvature(L, Fk) / area
    scale = np.abs(K_igl).max()
    np.testing.assert_allclose(K, K_igl, rtol=0, atol=5e-14 * scale)  # measured 1.3e-14 * scale
    assert abs((K * area).sum() - 4 * np.pi) < 1e-11  # measured 1.8e-12


def _tetrahedron():
    V = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    return V, F


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("shift", [0.0, 3.0, 1e3])
def test_planar_net_normals_are_the_planes_or_nan(scheme, shift):
    """A tetrahedron with vertex 3 moved onto vertex 1 lies in the plane of 0, 1, 2, and so
    does its limit surface: every normal is +-(1, 1, -1)/sqrt 3 or NaN. At vertex 2 (Loop)
    one tangent is exactly 0 and computes to rounding noise (1e-16): NaN, not the
    arbitrary direction [0, .707, -.707] a test relative to the tangents alone gave."""
    V, F = _tetrahedron()
    V[3] = V[1]
    V = V + shift
    N = limit_normals(V, F, scheme)
    plane = np.array([1.0, 1, -1]) / np.sqrt(3)
    finite = np.isfinite(N).all(axis=1)
    assert (finite | np.isnan(N).all(axis=1)).all()
    # measured: finite rows are the plane's normal to 2.2e-16 (up to sign)
    np.testing.assert_allclose(np.abs(N[finite] @ plane), 1.0, rtol=0, atol=1e-15)
    if scheme == "loop":
        assert np.isnan(N[2]).all()


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("offset", [[0.0, 0, 0], [1.0, 2, 3], [66.0, 34, 79], [-3e5, 1e5, 7e4]])
def test_collapsed_ring_normal_is_nan_wherever_it_lies(scheme, offset):
    """Vertex 0 of an icosahedron and its whole 1-ring on one point: both tangents are
    exactly 0 (rounding noise in floating point), so the normal is NaN at every position;
    every other vertex keeps a unit normal."""
    V, F = icosphere(0)
    V = V * 100
    ring = np.unique(F[(F == 0).any(axis=1)])
    V[ring] = offset
    N = limit_normals(V, F, scheme)
    assert np.isnan(N[0]).all()
    far = np.setdiff1d(np.arange(len(V)), ring)
    np.testing.assert_allclose(np.linalg.norm(N[far], axis=1), 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_small_ring_far_from_the_origin_keeps_its_normal(scheme):
    """The rounding floor is far below real tangents: a sphere of radius 1e-8 moved 1 away
    (8 significant digits of its shape left) has the normals of the unmoved sphere."""
    V, F = _bumpy_sphere(1, seed=4)
    V = V * 1e-8
    N0 = limit_normals(V, F, scheme)
    N1 = limit_normals(V + [1.0, -0.5, 0.25], F, scheme)
    assert np.isfinite(N1).all()
    # measured: 7.0e-8 (bclss), 3.5e-8 (loop): the moved coordinates keep ~8 digits of the shape
    np.testing.assert_allclose(N1, N0, rtol=0, atol=3e-7)


@pytest.mark.parametrize("k", [-1000, -500, -3, 5, 500, 1000])
def test_planar_and_collapsed_normals_same_bits_at_every_scale(k):
    """Powers of two are exact: the floor scales with the mesh, so NaN rows and finite
    rows are the same at 2**k."""
    V, F = _tetrahedron()
    V[3] = V[1]
    W, G = icosphere(0)
    W = W * 100
    W[np.unique(G[(G == 0).any(axis=1)])] = [1.0, 2, 3]
    for (A, B) in ((V, F), (W, G)):
        for scheme in SCHEMES:
            np.testing.assert_array_equal(limit_normals(np.ldexp(A, k), B, scheme), limit_normals(A, B, scheme))


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("k", [-1000, -540, 540, 1000])
def test_boundary_normal_orientation_at_every_scale(scheme, k):
    """The bunny without face 102: boundary vertex 16 is one where Hoppe's rule points
    against the faces and the area-weighted face normals turn it round. Those face normals
    (products of two edges) underflowed below about 1e-154 and overflowed above 1e154, so
    the vertex's normal flipped with the scale. At 2**k every bit is the same; at 10**k
    the coordinates' own rounding moves the normals by up to 8.3e-15 (measured, bclss)."""
    import warnings

    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh("bunny")
    F = np.delete(F, 102, axis=0)
    ref = limit_normals(V, F, scheme)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert ref[16] @ fn[(F == 16).any(axis=1)].sum(axis=0) > 0  # the documented orientation
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / invalid-value warnings either
        np.testing.assert_array_equal(limit_normals(np.ldexp(V, k), F, scheme), ref)
        decimal = limit_normals(V * 10.0 ** (0.3 * k), F, scheme)
    np.testing.assert_allclose(decimal, ref, rtol=0, atol=3e-14)
