"""The data behind the curvature figures: exact limit surfaces on face grids and at a vertex.

Independent truths: the limit stencils of :mod:`bclss_runtime.limit` for the grid corners, the
grid's own combinatorics, and the classification (eigencoefficients and the shape charts, not
the evaluation tables) for the sign of K right at each corrected vertex.
"""

import numpy as np
import pytest

from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC
from bclss_runtime.correction import correct_mesh
from bclss_runtime.curvature_figure import ZOOM_LEVEL, corner_surface, limit_curvature
from bclss_runtime.limit import limit_positions
from bclss_runtime.mesh import as_mesh


@pytest.fixture(scope="module")
def mesh():
    from bclss_runtime.bundled import bundled_mesh

    return as_mesh(*bundled_mesh())


@pytest.mark.parametrize("levels", [0, 1, 2])
def test_face_grids_cover_each_face_once(mesh, levels):
    P, T, K, faces = limit_curvature(mesh, levels=levels)
    k = 2**levels
    per = (k + 1) * (k + 2) // 2
    assert faces.tolist() == list(range(mesh.F.shape[0]))  # the bunny is closed
    assert P.shape == (faces.size * per, 3) and K.shape == (P.shape[0],)
    assert T.shape == (faces.size * k * k, 3)
    # each face's triangles use its own points, each point at least once
    assert (T // per == np.repeat(np.arange(faces.size), k * k)[:, None]).all()
    assert np.unique(T).size == P.shape[0]
    # the triangles turn like their faces: a triangle's normal agrees with its control
    # face's normal (measured: 99.7 % of the triangles; the rest sit where the limit surface
    # turns away from the control face)
    n = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    face_n = np.cross(mesh.V[mesh.F[:, 1]] - mesh.V[mesh.F[:, 0]], mesh.V[mesh.F[:, 2]] - mesh.V[mesh.F[:, 0]])
    assert (np.einsum("ij,ij->i", n, np.repeat(face_n, k * k, axis=0)) > 0).mean() > 0.99


def test_grid_corners_are_the_limit_points(mesh):
    """Corners at valence-6 vertices are the limit stencil's points; extraordinary corners
    are 2^-20 inside the face, so within lambda^20 of an edge length."""
    P, T, K, faces = limit_curvature(mesh, levels=2)
    per = 15
    corner_points = P.reshape(faces.size, per, 3)[:, [0, 14, 4]]  # grid points (0,0), (1,0), (0,1)
    L = limit_positions(mesh, scheme="bclss")[mesh.F]
    d = np.linalg.norm(corner_points - L, axis=2)
    regular = mesh.connectivity.valence[mesh.F] == 6
    size = np.linalg.norm(np.ptp(mesh.V, axis=0))
    assert d[regular].max() <= 1e-15 * size  # measured 1.3e-16 x size
    assert d[~regular].max() <= 1e-5 * size  # measured 2.7e-6 x size (about lambda^20 x an edge)
    assert np.isfinite(K).all()  # no corner on an extraordinary vertex itself


@pytest.mark.parametrize("method", ["optimize", "symmetric"])
def test_the_zooms_show_the_class(mesh, shipped_tables, method):
    """Within 2^-ZOOM_LEVEL of each hybrid vertex K takes both signs before the correction,
    and after it the one sign of the vertex's new class (K > 0 elliptic, K < 0 hyperbolic)."""
    res = correct_mesh(mesh, method=method, tables=shipped_tables)
    before = res.classification if method == "symmetric" else res.before
    hybrid = before.vertex[before.code == HYBRID]
    assert hybrid.size == 20
    for v in hybrid:
        _, _, K0 = corner_surface(mesh, vertex=int(v), tables=shipped_tables)
        _, _, K1 = corner_surface(res.V, res.F, vertex=int(v), size=2.0 ** (res.level - ZOOM_LEVEL), tables=shipped_tables)
        assert K0.min() < 0 < K0.max(), v
        code = res.after.code[res.after.of([v])][0]
        assert code in (ELLIPTIC, HYPERBOLIC), v
        assert ((K1 > 0) if code == ELLIPTIC else (K1 < 0)).all(), v


def test_faces_at_a_boundary_are_left_out(mesh):
    """A hole next to a vertex: its faces with a boundary corner are not evaluated (the crease
    limit is not supported), the others are; the whole-model grid leaves out the same kind."""
    v = 8
    ring0 = mesh.connectivity.one_ring(v)[0]
    hole = np.flatnonzero((mesh.F == ring0).any(axis=1) & ~(mesh.F == v).any(axis=1))[0]
    holey = as_mesh(mesh.V, np.delete(mesh.F, hole, axis=0))
    around = (holey.F == v).any(axis=1)
    cut = holey.connectivity.is_boundary_vertex[holey.F].any(axis=1)
    assert (around & cut).sum() == 3 and (around & ~cut).sum() == 2
    P, T, K = corner_surface(holey, vertex=v, samples=4)
    assert P.shape[0] == 2 * 15 and np.isfinite(K).all()
    _, _, _, faces = limit_curvature(holey, levels=0)
    assert faces.tolist() == np.flatnonzero(~cut).tolist()


def test_one_evaluation_of_grid_and_zooms_equals_each_alone(mesh, shipped_tables):
    """The figure evaluates a surface's grid and the zooms of all its vertices at once; each
    part equals its own limit_curvature / corner_surface, bit for bit (each point's arithmetic
    does not depend on the batch)."""
    from bclss_runtime.curvature_figure import _corner_parameters, _grid_parameters, _surfaces

    size = 2.0**-ZOOM_LEVEL
    parts = [_grid_parameters(mesh, 1)] + [_corner_parameters(mesh, v, size, 24) for v in [8, 15, 16]]
    grid, *together = _surfaces(mesh, parts, shipped_tables)
    P1, T1, K1, _ = limit_curvature(mesh, levels=1, tables=shipped_tables)
    np.testing.assert_array_equal(grid[0], P1)
    np.testing.assert_array_equal(grid[1], T1)
    np.testing.assert_array_equal(grid[2], K1)
    for v, (P, T, K) in zip([8, 15, 16], together):
        P1, T1, K1 = corner_surface(mesh, vertex=v, size=size, tables=shipped_tables)
        np.testing.assert_array_equal(T, T1)
        np.testing.assert_array_equal(P, P1)
        np.testing.assert_array_equal(K, K1)


def test_the_drawn_surface_is_bounded_by_max_faces(mesh, shipped_tables, tmp_path, capsys):
    """902 faces x 4^3 = 57,728 drawn triangles: refused one below, by the library and by the
    command (before its corrections, which would need only 14,432), and no file is written."""
    pytest.importorskip("matplotlib")
    from bclss_runtime.cli import main
    from bclss_runtime.curvature_figure import correction_figure
    from bclss_runtime.errors import ParameterError

    corrected = {"optimize": correct_mesh(mesh, method="optimize", tables=shipped_tables)}
    out = tmp_path / "f.png"
    with pytest.raises(ParameterError, match=r"the drawn limit surface.*57,728 faces.*limit of 57,727"):
        correction_figure(mesh, corrected, out, levels=3, tables=shipped_tables, max_faces=57727)
    assert not out.exists()
    from bclss_runtime.bundled import data_path

    assert main(["figure", str(data_path("bunny.obj")), "-o", str(out), "--levels", "3", "--max-faces", "20000"]) == 2
    assert "the drawn limit surface" in capsys.readouterr().err and not out.exists()
