"""Loop and BCLSS subdivision (bclss_runtime.subdivision)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bclss_runtime.errors import MeshError, ParameterError
from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.stencils import bclss_spoke_weights, loop_beta
from bclss_runtime.subdivision import subdivide, subdivision_matrix

from .synthetic_meshes import cone, grid, icosphere, sector_net, two_ring_block

SCHEMES = ["bclss", "loop"]


def _wobbly_sphere(sub=1):
    V, F = icosphere(sub)
    return V * (1 + 0.15 * np.sin(3 * V[:, :1]) * np.cos(2 * V[:, 1:2])), F


def _match(A, FA, B, FB):
    """Map vertices of A onto B by coordinates; return max distance, faces equal as sets."""
    d, idx = cKDTree(B).query(A)
    assert np.unique(idx).size == len(B) == len(A)
    same = set(map(tuple, np.sort(idx[FA], axis=1))) == set(map(tuple, np.sort(FB, axis=1)))
    return d.max(), same


def test_trimesh_uses_loop_1987_beta():
    import inspect

    pytest.importorskip("trimesh")
    import trimesh.remesh

    src = inspect.getsource(trimesh.remesh.subdivide_loop)
    assert "(40.0 - (2.0 * np.cos(2 * np.pi / k) + 3) ** 2) / (64 * k)" in src
    k = np.arange(3, 40)
    assert np.allclose((40.0 - (2.0 * np.cos(2 * np.pi / k) + 3) ** 2) / (64 * k), loop_beta(k), rtol=1e-15)


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_loop_equals_trimesh_on_closed_meshes(levels, bunny):
    pytest.importorskip("trimesh")
    import trimesh.remesh

    for V, F in (_wobbly_sphere(1), bunny):
        A, FA = subdivide(V, F, levels, "loop")
        B, FB = trimesh.remesh.subdivide_loop(V, F, iterations=levels)
        dist, same = _match(A, FA, B, FB)
        assert same and dist < 1e-12


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("mesh", ["bunny", "grid", "sphere", "cone7"])
def test_matrix_equals_subdivide_exactly(scheme, mesh, bunny):
    V, F = {"bunny": lambda: bunny, "grid": lambda: grid(5, 4), "sphere": lambda: _wobbly_sphere(1), "cone7": lambda: cone(7)}[mesh]()
    S, F1 = subdivision_matrix(V, F, scheme)
    V1, F1b = subdivide(V, F, 1, scheme)
    assert np.array_equal(S @ V, V1)
    assert np.array_equal(F1, F1b)
    c = mesh_connectivity(V, F)
    assert S.shape == (c.n_vertices + c.n_edges, c.n_vertices)
    assert np.abs(np.asarray(S.sum(axis=1)).ravel() - 1.0).max() < 4e-16 * max(10, S.getnnz(axis=1).max())


def test_output_order_and_faces():
    V, F = grid(2, 2)
    c = mesh_connectivity(V, F)
    V1, F1 = subdivide(V, F, 1, "loop")
    mids = V1[c.n_vertices :]
    # boundary edge points are midpoints of the sorted unique edges, in that order
    be = np.flatnonzero(c.is_boundary_edge)
    assert np.array_equal(mids[be], 0.5 * V[c.edges[be, 0]] + 0.5 * V[c.edges[be, 1]])
    a, b, cc = F[0]
    m = c.n_vertices + c.face_edges[0]
    assert F1[:4].tolist() == [[a, m[0], m[2]], [b, m[1], m[0]], [cc, m[2], m[1]], m.tolist()]
    mesh_connectivity(V1, F1)  # valid and consistently oriented


def test_exact_dyadic_weights():
    V, F = grid(4, 4)
    S, _ = subdivision_matrix(V, F, "loop")
    c = mesh_connectivity(V, F)
    interior = np.flatnonzero(~c.is_boundary_vertex & (c.valence == 6))
    v = interior[0]
    row = S[[v]].toarray().ravel()
    assert row[v] == 0.625 and set(row[c.one_ring(v)]) == {0.0625}
    e = np.flatnonzero(~c.is_boundary_edge)[0]
    row = S[[c.n_vertices + e]].toarray().ravel()
    assert sorted(row[row != 0]) == [0.125, 0.125, 0.375, 0.375]
    bv = np.flatnonzero(c.is_boundary_vertex)[0]
    row = S[[bv]].toarray().ravel()
    assert sorted(row[row != 0]) == [0.125, 0.125, 0.75]
    be = np.flatnonzero(c.is_boundary_edge)[0]
    row = S[[c.n_vertices + be]].toarray().ravel()
    assert sorted(row[row != 0]) == [0.5, 0.5]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_affine_invariance_and_linear_reproduction(scheme, bunny):
    V, F = bunny
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    S, _ = subdivision_matrix(V, F, scheme)
    assert np.allclose(S @ (V @ A + b), (S @ V) @ A + b, atol=1e-13)
    # a linear function of the positions is reproduced on a planar mesh
    Vg, Fg = grid(5, 5)
    Vg[:, 2] = 0.0
    Sg, _ = subdivision_matrix(Vg, Fg, scheme)
    f = Vg @ A[:, 0] + 2.0
    P = Sg @ Vg
    assert np.allclose(Sg @ f, P @ A[:, 0] + 2.0, atol=1e-13)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scheme=st.sampled_from(SCHEMES))
def test_rigid_motion_commutes(seed, scheme):
    V, F = cone(7)
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    t = rng.normal(size=3) * 10
    A, _ = subdivide(V, F, 2, scheme)
    B, _ = subdivide(V @ R.T + t, F, 2, scheme)
    assert np.allclose(B, A @ R.T + t, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scheme=st.sampled_from(SCHEMES))
def test_relabelling_permutes_output_only(seed, scheme):
    V, F = sector_net(7, 3)[:2]
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))  # new vertex i is old vertex perm[i]
    inv = np.argsort(perm)
    Fp = inv[F][rng.permutation(len(F))]
    Fp = np.roll(Fp, rng.integers(3), axis=1)  # rotate corners (orientation kept)
    A, FA = subdivide(V, F, 2, scheme)
    B, FB = subdivide(V[perm], Fp, 2, scheme)
    assert np.allclose(B[: len(V)], A[perm], atol=1e-14)
    dist, same = _match(B, FB, A, FA)
    assert same and dist < 1e-13


@pytest.mark.parametrize("scheme", SCHEMES)
def test_levels_equal_repeated_steps(scheme, bunny):
    for V, F in (bunny, grid(4, 3)):
        A, FA = subdivide(V, F, 3, scheme)
        B, FB = subdivide(*subdivide(*subdivide(V, F, 1, scheme), 1, scheme), 1, scheme)
        n1 = len(subdivide(V, F, 1, scheme)[0])
        # the first-level vertices keep their indices (positions up to summation order)
        assert np.allclose(A[:n1], B[:n1], rtol=0, atol=1e-14)
        dist, same = _match(A, FA, B, FB)
        assert same and dist < 1e-14


def test_bclss_spoke_rule_and_edge_between_extraordinary_vertices():
    V, F = cone(7)  # apex 0 and bottom 8 have valence 7, rim vertices valence 4
    c = mesh_connectivity(V, F)
    S, _ = subdivision_matrix(V, F, "bclss")
    L, _ = subdivision_matrix(V, F, "loop")
    ring = c.one_ring(0)
    cw = bclss_spoke_weights(7)
    for j, p in enumerate(ring):
        e = c.ring_edges[c.ring_offsets[0] + j]
        row = S[[c.n_vertices + e]].toarray().ravel()
        expect = np.zeros(c.n_vertices)
        expect[0] = 0.375
        expect[ring] = cw[(np.arange(7) - j) % 7]
        assert np.allclose(row, expect, atol=1e-16)
    # vertex rows stay Loop's
    assert np.array_equal(S[: c.n_vertices].toarray(), L[: c.n_vertices].toarray())
    # adjacent extraordinary vertices (the bunny has many): shared edge takes Loop's rule
    from bclss_runtime.bundled import bundled_mesh

    Vb, Fb = bundled_mesh("bunny")
    cb = mesh_connectivity(Vb, Fb)
    mod = (cb.valence >= 5) & (cb.valence != 6)
    both = np.flatnonzero(mod[cb.edges[:, 0]] & mod[cb.edges[:, 1]])
    one = np.flatnonzero(mod[cb.edges[:, 0]] ^ mod[cb.edges[:, 1]])
    assert both.size and one.size
    Sb, _ = subdivision_matrix(Vb, Fb, "bclss")
    Lb, _ = subdivision_matrix(Vb, Fb, "loop")
    rows_both = cb.n_vertices + both
    assert (Sb[rows_both] != Lb[rows_both]).nnz == 0
    rows_one = cb.n_vertices + one
    assert np.all(Sb[rows_one].getnnz(axis=1) > 4)


def test_valence_300_vertex():
    V, F = cone(300)
    for scheme in SCHEMES:
        S, F1 = subdivision_matrix(V, F, scheme)
        V2, F2 = subdivide(V, F, 2, scheme)
        assert np.isfinite(V2).all() and F2.shape == (16 * len(F), 3)
        assert np.abs(np.asarray(S.sum(axis=1)).ravel() - 1).max() < 1e-13
        assert np.array_equal(S @ V, subdivide(V, F, 1, scheme)[0])
    S, _ = subdivision_matrix(V, F, "bclss")
    assert S.getnnz(axis=1).max() == 301  # spoke rows of the valence-300 apex


def test_boundary_rules_and_plain_loop_at_boundary():
    V, F = sector_net(7, 3)[:2]  # valence-7 centre, open disc
    c = mesh_connectivity(V, F)
    V1, _ = subdivide(V, F, 1, "bclss")
    bv = np.flatnonzero(c.is_boundary_vertex)
    for v in bv[:5]:
        r = c.one_ring(v)
        assert np.array_equal(V1[v], 0.75 * V[v] + 0.125 * V[r[0]] + 0.125 * V[r[-1]])
    be = np.flatnonzero(c.is_boundary_edge)
    i, j = c.edges[be].T
    assert np.array_equal(V1[c.n_vertices + be], 0.5 * V[i] + 0.5 * V[j])


def test_bad_arguments():
    V, F = cone(5)
    for scheme in ("catmull", None):
        with pytest.raises(ParameterError, match="scheme"):
            subdivide(V, F, 1, scheme)
        with pytest.raises(ParameterError, match="scheme"):
            subdivision_matrix(V, F, scheme)
    for levels in (-1, 1.0, "2", True):
        with pytest.raises(ParameterError, match="levels"):
            subdivide(V, F, levels)
    with pytest.raises(MeshError):
        subdivide(V, F[:, :2])
    V0, F0 = subdivide(V, F, 0)
    assert np.array_equal(V0, V) and np.array_equal(F0, F)


@pytest.mark.parametrize("n", [5, 7, 8])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_two_ring_block_stays_in_the_two_ring(n, scheme):
    block, cols = two_ring_block(n, scheme)
    assert np.abs(np.delete(block, cols, axis=1)).max() == 0.0  # nothing outside the 2-ring
    # affine: every row sums to 1 (measured: to 2.2e-16); the generator's A: tests/parity
    np.testing.assert_allclose(block.sum(axis=1), 1.0, rtol=0, atol=1e-15)


def test_tracked_rings_equal_connectivity_of_the_refined_mesh():
    """Refiner: same mesh as subdivide, and the carried 1-rings of the old irregular
    vertices equal mesh_connectivity's on the refined mesh."""
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.mesh import mesh_connectivity
    from bclss_runtime.stencils import is_bclss_modified
    from bclss_runtime.subdivision import Refiner

    V, F = bundled_mesh()
    conn = mesh_connectivity(V, F)
    track = np.flatnonzero(~conn.is_boundary_vertex & is_bclss_modified(conn.valence))
    ref, V2 = Refiner(conn, "bclss"), V
    steps = [(1, None), (2, None)]  # (levels, refiner) stepping on; then final steps, fresh refiners
    for levels in (1, 2, 3):
        last = Refiner(conn, "bclss")
        W = V
        for i in range(levels):
            W = last.step(W, final=i + 1 == levels)  # rings() after a final step: made on first use
        steps.append((levels, (last, W)))
    for levels, done in steps:
        if done is None:
            V2 = ref.step(V2)
            F2, topo = ref.faces, ref.rings()
        else:
            F2, topo, V2 = done[0].faces, done[0].rings(), done[1]
        V3, F3 = subdivide(V, F, levels)
        np.testing.assert_array_equal(V2, V3)
        np.testing.assert_array_equal(F2, F3)
        c3 = mesh_connectivity(V3, F3)
        np.testing.assert_array_equal(topo.valence, c3.valence)
        np.testing.assert_array_equal(topo.is_boundary_vertex, c3.is_boundary_vertex)
        for v in track:
            np.testing.assert_array_equal(topo.ring[topo.ring_offsets[v]:topo.ring_offsets[v + 1]],
                                          c3.one_ring(v))
