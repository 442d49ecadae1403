"""Exact evaluation of the limit surface (bclss_runtime.evaluation).

Independent truth: the limit stencils applied after deep subdivision (exact at every
vertex of every level, bclss_runtime.limit); the subdivided vertex positions themselves
(converging at the rates the eigenvalues give); the tangent plane from the limit normals;
geometric identities (shared edges, convexity) and the shape classes of the tables' charts.
"""

import numpy as np
import pytest

from bclss_runtime import MeshError, ParameterError, UnsupportedValenceError
from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.classification import CLASS_NAMES, classify
from bclss_runtime.evaluation import _CHILD_J, _CHILD_SHIFT, evaluate
from bclss_runtime.limit import limit_normals, limit_positions
from bclss_runtime.mesh import Mesh
from bclss_runtime.subdivision import subdivide
from bclss_runtime.table_file import load_tables

from .synthetic_meshes import sector_net

SCHEMES = ["bclss", "loop"]


def _descend(f, s, t, levels):
    """Level-``levels`` face and parameters of the point (f, s, t) (children 4f + c)."""
    for _ in range(levels):
        w0 = 1 - s - t
        c = 0 if w0 >= 0.5 else 1 if s >= 0.5 else 2 if t >= 0.5 else 3
        s, t = _CHILD_J[c] @ np.array([s, t]) + _CHILD_SHIFT[c]
        f = 4 * f + c
    return f, s, t


def _vertex_at(FL, f, s, t, levels):
    """The level-``levels`` vertex at the dyadic parameter (s, t) of level-0 face f."""
    f, s, t = _descend(f, s, t, levels)
    key = (int(round(s)), int(round(t)))
    assert abs(s - key[0]) < 1e-9 and abs(t - key[1]) < 1e-9
    return FL[f, {(0, 0): 0, (1, 0): 1, (0, 1): 2}[key]]


def _dyadic_points(rng, count, levels):
    K = 2 ** levels
    i = rng.integers(0, K + 1, count)
    j = (rng.random(count) * (K + 1 - i)).astype(np.int64)
    return i / K, j / K


def _torus(nu=8, nv=6, R=2.0, r=0.7):
    """A closed regular (valence 6 everywhere) triangulated torus."""
    a, b = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    th, ph = 2 * np.pi * (a + 0.5 * b) / nu, 2 * np.pi * b / nv
    V = np.stack([(R + r * np.cos(ph)) * np.cos(th), (R + r * np.cos(ph)) * np.sin(th), r * np.sin(ph)], -1)
    V = V.reshape(-1, 3) * (1 + 0.05 * np.sin(3 * a + 2 * b)).reshape(-1, 1)
    idx = lambda i, j: (i % nu) * nv + (j % nv)  # noqa: E731
    F = []
    for i in range(nu):
        for j in range(nv):
            F += [(idx(i, j), idx(i + 1, j), idx(i, j + 1)), (idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1))]
    return V, np.array(F, dtype=np.int64)


def _octahedron():
    V = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]])
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 2, 1], [5, 3, 2], [5, 4, 3], [5, 1, 4]])
    return V, F


def _interior_faces(V, F):
    bnd = np.asarray(Mesh(V, F).connectivity.is_boundary_vertex)
    return np.flatnonzero(~bnd[F].any(axis=1))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_regular_faces_equal_the_limit_at_every_dyadic_vertex(scheme):
    """A regular torus: the box spline equals the limit stencil after 6 steps (max 1.8e-15 measured)."""
    V, F = _torus()
    L = 6
    VL, FL = subdivide(V, F, L, scheme)
    lim = limit_positions(VL, FL, scheme)
    s, t = _dyadic_points(np.random.default_rng(1), 2000, L)
    f = np.random.default_rng(2).integers(0, len(F), s.size)
    e = evaluate(V, F, f, s, t, scheme=scheme)
    ref = lim[[_vertex_at(FL, *p, L) for p in zip(f, s, t)]]
    assert np.abs(e.position - ref).max() < 1e-14
    assert (e.level == 0).all()


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("n", [3, 4, 5, 7, 12])
def test_faces_at_one_extraordinary_vertex_equal_deep_subdivision(scheme, n):
    """Level-6 vertices near a valence-n centre: exact limit stencil values (max 8.9e-16 measured)."""
    V, F, _ = sector_net(n, 3)
    L = 6
    VL, FL = subdivide(V, F, L, scheme)
    lim = limit_positions(VL, FL, scheme)
    rng = np.random.default_rng(n)
    faces = _interior_faces(V, F)
    f = rng.choice(faces, 600)
    s, t = _dyadic_points(rng, f.size, L)
    # and points very close to the centre (distances 2^-1 .. 2^-6, powers m = 0..5 of A)
    f = np.concatenate([f, np.zeros(12, dtype=np.int64)])
    s = np.concatenate([s, 2.0 ** -np.arange(1, 7), 2.0 ** -np.arange(1, 7)])
    t = np.concatenate([t, np.zeros(6), 2.0 ** -np.arange(1, 7)])
    e = evaluate(V, F, f, s, t, scheme=scheme)
    ref = lim[[_vertex_at(FL, *p, L) for p in zip(f, s, t)]]
    assert np.abs(e.position - ref).max() < 1e-14


@pytest.mark.parametrize("scheme", SCHEMES)
def test_bunny_faces_of_every_kind_equal_deep_subdivision(scheme):
    """Bunny: faces with 0..3 extraordinary corners (isolated by up to 3 steps): max 5.7e-16 measured."""
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    L = 5
    VL, FL = subdivide(mesh, levels=L, scheme=scheme)
    lim = limit_positions(VL, FL, scheme)
    nrm = limit_normals(VL, FL, scheme)
    rng = np.random.default_rng(0)
    f = rng.integers(0, mesh.n_faces, 3000)
    s, t = _dyadic_points(rng, f.size, L)
    e = evaluate(mesh, None, f, s, t, scheme=scheme)
    at = [_vertex_at(FL, *p, L) for p in zip(f, s, t)]
    assert np.abs(e.position - lim[at]).max() < 1e-14
    # normals: 5.2e-13 measured (the limit normals' tangents are ring stencils, ours derivatives)
    assert np.abs(e.normal - nrm[at]).max() < 2e-12
    assert set(np.unique(e.level)) >= {0, 1} and e.level.max() <= 3


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("n", [3, 5, 9])
def test_vertex_positions_converge_at_the_predicted_rate(scheme, n):
    """Raw level-k positions: the centre approaches the exact value by mu = lambda^2 per step,
    a regular dyadic vertex by 1/4 per step (the regular subdominant-squared eigenvalue)."""
    V, F, _ = sector_net(n, 4)
    lam = 3 / 8 + np.cos(2 * np.pi / n) / 4
    centre = evaluate(V, F, 0, 0.0, 0.0, scheme=scheme, derivatives=0).position[0]
    other = evaluate(V, F, 0, 0.25, 0.5, scheme=scheme, derivatives=0).position[0]
    errs_c, errs_o = [], []
    for k in range(2, 9):
        VL, FL = subdivide(V, F, k, scheme)
        errs_c.append(np.linalg.norm(VL[0] - centre))
        errs_o.append(np.linalg.norm(VL[_vertex_at(FL, 0, 0.25, 0.5, k)] - other))
    rate_c = np.array(errs_c[1:]) / np.array(errs_c[:-1])
    rate_o = np.array(errs_o[1:]) / np.array(errs_o[:-1])
    assert np.allclose(rate_c, lam**2, rtol=1e-6)  # exact ratio (index-0 block), rtol: rounding
    assert abs(rate_o[-1] - 0.25) < 0.02  # asymptotic: 1/4 + O(1/8 relative)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_vertex_limit_point_and_tangent_plane(scheme):
    """At every bunny vertex, from every incident face: the limit point (w0) and the limit
    normal (w1 x w2) of bclss_runtime.limit; max 4.4e-16 / 2.2e-14 measured."""
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    lim = limit_positions(mesh, None, scheme)
    nrm = limit_normals(mesh, None, scheme)
    f = np.repeat(np.arange(mesh.n_faces), 3)
    corner = np.tile(np.arange(3), mesh.n_faces)
    u = (corner == 1).astype(float)
    v = (corner == 2).astype(float)
    e = evaluate(mesh, None, f, u, v, scheme=scheme)
    vert = F[f, corner]
    assert np.abs(e.position - lim[vert]).max() < 1e-14
    assert np.abs(e.normal - nrm[vert]).max() < 1e-13
    ev = np.asarray(mesh.connectivity.valence)[vert] != 6
    assert np.isnan(e.du[ev]).all() and np.isfinite(e.du[~ev]).all()
    # approaching an extraordinary vertex at distance eps, the normal tends to the tangent
    # plane's as (rho / lambda)^log2(1/eps), rho the largest eigenvalue below lambda (Loop's
    # index-2 sigma comes close to lambda: slow): deviation / prediction measured <= 18.7
    # for eps = 1e-6 and 1e-9, both schemes
    tables = load_tables()
    n = np.asarray(mesh.connectivity.valence)[vert[ev]]
    rate = {}
    for k in np.unique(n).tolist():
        lam = np.asarray(tables.get(k, scheme, "evaluation/eigenvalues"))
        lam1 = 3 / 8 + np.cos(2 * np.pi / k) / 4
        rate[k] = lam[lam < lam1 - 1e-12].max() / lam1
    r = np.array([rate[k] for k in n.tolist()])
    for eps in (1e-6, 1e-9):
        near = evaluate(mesh, None, f[ev], np.where(u[ev] > 0, 1 - 2 * eps, eps), np.where(v[ev] > 0, 1 - 2 * eps, eps),
                        scheme=scheme)
        dev = np.abs(near.normal - nrm[vert[ev]]).max(axis=1)
        assert (dev < 40 * r ** np.log2(1 / eps)).all()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_shared_edges_agree(scheme):
    """Positions, normals and the derivative along the edge from both faces of every bunny edge
    (positions 5.6e-16, normals 2.2e-14 measured)."""
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    conn = mesh.connectivity
    half = np.asarray(conn.edge_halfedges)
    fa, ka = np.divmod(half[:, 0], 3)
    fb, kb = np.divmod(half[:, 1], 3)
    rng = np.random.default_rng(3)
    x = rng.random(half.shape[0])  # fraction from edge vertex i to j

    def params(k, frac):  # point at `frac` along side k (corner k -> k+1)
        bary = np.zeros((k.size, 3))
        bary[np.arange(k.size), k] = 1 - frac
        bary[np.arange(k.size), (k + 1) % 3] = frac
        return bary[:, 1], bary[:, 2]

    ua, va = params(ka, x)  # half-edge i -> j in face a
    ub, vb = params(kb, 1 - x)  # j -> i in face b
    A = evaluate(mesh, None, fa, ua, va, scheme=scheme)
    B = evaluate(mesh, None, fb, ub, vb, scheme=scheme)
    assert np.abs(A.position - B.position).max() < 1e-12
    ok = np.isfinite(A.normal).all(axis=1) & np.isfinite(B.normal).all(axis=1)
    assert ok.all()
    assert np.abs(A.normal[ok] - B.normal[ok]).max() < 1e-12


def test_sign_of_gauss_curvature_matches_the_shape_class():
    """Near each bunny vertex the BCLSS surface is its central surface: K > 0 next to elliptic
    vertices and K < 0 next to hyperbolic ones, all around the vertex (2^-30 away)."""
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    c = classify(mesh)
    names = np.array(CLASS_NAMES)[c.code]
    keep = np.isin(names, ["elliptic", "hyperbolic"])
    assert keep.sum() > 100
    F = mesh.F
    ang = np.linspace(0.05, 0.95, 7)
    fs, ks, want = [], [], []
    for vtx, name in zip(c.vertex[keep], names[keep]):
        faces, corner = np.nonzero(F == vtx)
        fs.append(np.repeat(faces, ang.size))
        ks.append(np.repeat(corner, ang.size))
        want.append(np.full(faces.size * ang.size, 1.0 if name == "elliptic" else -1.0))
    f, k, want = np.concatenate(fs), np.concatenate(ks), np.concatenate(want)
    a = np.resize(ang, f.size) * 2.0**-30
    b = (1 - np.resize(ang, f.size)) * 2.0**-30
    bary = np.zeros((f.size, 3))
    bary[np.arange(f.size), k] = 1 - a - b
    bary[np.arange(f.size), (k + 1) % 3] = a
    bary[np.arange(f.size), (k + 2) % 3] = b
    K = evaluate(mesh, None, f, bary[:, 1], bary[:, 2]).gauss_curvature
    assert (np.sign(K) == want).all()


def test_convex_surface_has_positive_curvatures():
    """The Loop surface of the octahedron is convex: K > 0 and H > 0 (outward normals) at
    random parameters of every face (every face has three extraordinary corners)."""
    V, F = _octahedron()
    rng = np.random.default_rng(4)
    u, v = rng.random(4000), rng.random(4000)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    f = rng.integers(0, 8, u.size)
    e = evaluate(V, F, f, u, v, scheme="loop")
    assert (e.gauss_curvature > 0).all() and (e.mean_curvature > 0).all()
    assert (np.einsum("pc,pc->p", e.normal, e.position) > 0).all()  # outward


@pytest.mark.parametrize("scheme", SCHEMES)
def test_derivatives_match_finite_differences(scheme):
    """First and second derivatives against central differences of the positions (and of the
    first derivatives), on the bunny away from vertices; measured 1.0e-10 / 9.6e-10 relative
    (step 1e-5: the truncation and rounding errors of the differences)."""
    V, F = bundled_mesh("bunny")
    mesh = Mesh(V, F)
    rng = np.random.default_rng(5)
    f = rng.integers(0, mesh.n_faces, 500)
    u = 0.2 + 0.3 * rng.random(f.size)
    v = 0.2 + 0.3 * rng.random(f.size)
    h = 1e-5
    e = evaluate(mesh, None, f, u, v, scheme=scheme)
    pu = evaluate(mesh, None, f, u + h, v, scheme=scheme)
    mu = evaluate(mesh, None, f, u - h, v, scheme=scheme)
    pv = evaluate(mesh, None, f, u, v + h, scheme=scheme)
    mv = evaluate(mesh, None, f, u, v - h, scheme=scheme)
    scale = np.abs(e.du).max()
    assert np.abs((pu.position - mu.position) / (2 * h) - e.du).max() < 1e-9 * scale
    assert np.abs((pv.position - mv.position) / (2 * h) - e.dv).max() < 1e-9 * scale
    scale2 = np.abs(e.duu).max()
    assert np.abs((pu.du - mu.du) / (2 * h) - e.duu).max() < 1e-8 * scale2
    assert np.abs((pv.dv - mv.dv) / (2 * h) - e.dvv).max() < 1e-8 * scale2
    assert np.abs((pv.du - mv.du) / (2 * h) - e.duv).max() < 1e-8 * scale2


def test_derivative_orders_and_shapes():
    V, F = bundled_mesh("bunny")
    e0 = evaluate(V, F, [1, 2], [0.1, 0.2], [0.3, 0.1], derivatives=0)
    e2 = evaluate(V, F, [1, 2], [0.1, 0.2], [0.3, 0.1])
    assert e0.du is None and e0.normal is None and e0.gauss_curvature is None
    assert np.array_equal(e0.position, e2.position)
    for name in ("position", "du", "dv", "duu", "duv", "dvv", "normal"):
        assert getattr(e2, name).shape == (2, 3)
    assert e2.gauss_curvature.shape == e2.mean_curvature.shape == (2,)
    one = evaluate(V, F, 3, 0.2, 0.2)  # scalars
    assert one.position.shape == (1, 3)


def test_inputs_are_not_modified():
    V, F = bundled_mesh("bunny")
    V0, F0 = V.copy(), F.copy()
    f, u, v = np.array([0, 5]), np.array([0.1, 0.2]), np.array([0.1, 0.3])
    evaluate(V, F, f, u, v)
    assert np.array_equal(V, V0) and np.array_equal(F, F0)
    assert np.array_equal(f, [0, 5]) and np.array_equal(u, [0.1, 0.2])


@pytest.mark.parametrize("face, u, v, match", [
    ([0, 902], [0.1, 0.1], [0.1, 0.1], r"face\[1\] = 902 is not a face"),
    ([0, -1], [0.1, 0.1], [0.1, 0.1], r"face\[1\] = -1"),
    ([0.5], [0.1], [0.1], "integer face indices"),
    ([0, 1], [0.1, np.nan], [0.1, 0.1], r"u\[1\] is nan"),
    ([0, 1], [0.1, 0.1], [0.1, np.inf], r"v\[1\] is inf"),
    ([0, 1, 2], [0.1, 0.7, 0.1], [0.1, 0.7, 0.1], r"\(u, v\)\[1\] .* outside the triangle .*face 1"),
    ([0, 1], [0.1, -0.1], [0.1, 0.1], r"\(u, v\)\[1\]"),
    ([0, 1], [0.1, 0.2, 0.3], [0.1, 0.1], "lengths"),
])
def test_bad_parameters_name_the_point(face, u, v, match):
    V, F = bundled_mesh("bunny")
    with pytest.raises(ParameterError, match=match):
        evaluate(V, F, face, u, v)


def test_bad_options_and_meshes():
    V, F = bundled_mesh("bunny")
    with pytest.raises(ParameterError, match="derivatives"):
        evaluate(V, F, 0, 0.1, 0.1, derivatives=3)
    with pytest.raises(ParameterError, match="scheme"):
        evaluate(V, F, 0, 0.1, 0.1, scheme="catmull")
    with pytest.raises(MeshError):
        evaluate(V, F[:, :2], 0, 0.1, 0.1)


def test_boundary_faces_are_refused_by_name():
    V, F, _ = sector_net(5, 3)
    bnd = np.asarray(Mesh(V, F).connectivity.is_boundary_vertex)
    f = int(np.flatnonzero(bnd[F].any(axis=1))[0])
    with pytest.raises(ParameterError, match=rf"face\[1\] = {f} has a corner on the boundary"):
        evaluate(V, F, [0, f], [0.1, 0.1], [0.1, 0.1])


def test_valence_beyond_the_tables():
    n = 70
    phi = 2 * np.pi * np.arange(n) / n
    V = np.vstack([[0, 0, 1.0], np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1), [0, 0, -1.0]])
    F = [(0, 1 + j, 1 + (j + 1) % n) for j in range(n)] + [(n + 1, 1 + (j + 1) % n, 1 + j) for j in range(n)]
    with pytest.raises(UnsupportedValenceError, match="70"):
        evaluate(V, np.array(F), 0, 0.1, 0.1, scheme="loop")


def test_cli_evaluate_writes_what_the_library_gives(tmp_path, capsys):
    from bclss_runtime.cli import main
    from bclss_runtime.evaluation_command import sample_parameters
    from bclss_runtime.mesh_io import write_mesh

    V, F = bundled_mesh("bunny")
    src = tmp_path / "bunny.obj"
    write_mesh(src, V, F)
    out = tmp_path / "pts.npz"
    assert main(["evaluate", str(src), "--samples", "500", "--seed", "7", "-o", str(out), "--scheme", "loop"]) == 0
    assert "500 points on 902 faces (loop)" in capsys.readouterr().out
    got = np.load(out)
    f, u, v = sample_parameters(np.arange(len(F)), 500, 7)
    e = evaluate(V, F, f, u, v, scheme="loop")
    assert np.array_equal(got["face"], f) and np.array_equal(got["u"], u)
    for name in ("position", "normal", "gauss_curvature", "mean_curvature", "level"):
        assert np.array_equal(got[name], getattr(e, name), equal_nan=name != "level")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bunny.obj", "pts.npz"]  # no temporary left


def test_cli_evaluate_refuses_bad_output_and_boundary_only_meshes(tmp_path, capsys):
    from bclss_runtime.cli import main
    from bclss_runtime.mesh_io import write_mesh

    V, F = bundled_mesh("bunny")
    src = tmp_path / "bunny.obj"
    write_mesh(src, V, F)
    assert main(["evaluate", str(src), "--samples", "5", "-o", str(tmp_path / "pts.txt")]) == 2
    assert "unknown extension '.txt'" in capsys.readouterr().err
    disc = tmp_path / "disc.obj"
    Vd, Fd, _ = sector_net(5, 1)  # every face touches the boundary
    write_mesh(disc, Vd, Fd)
    assert main(["evaluate", str(disc), "--samples", "5", "-o", str(tmp_path / "p.npz")]) == 2
    assert "every face has a corner on the boundary" in capsys.readouterr().err
    assert not (tmp_path / "p.npz").exists()


def test_tables_without_the_evaluation_part_are_refused_by_name():
    from bclss_runtime import TableError
    from bclss_runtime.table_file import Tables

    base = load_tables()
    keep = ("valence_05/bclss", "valence_06/bclss")
    data = {k: v for k, v in base.read_all().items()
            if "/evaluation/" not in k and (k.startswith("bclss/box_spline/") or any(g in k for g in keep))}
    old = Tables.from_datasets(data, path="old.h5")
    V, F, _ = sector_net(5, 3)
    with pytest.raises(TableError, match="old.h5.*no dataset 'evaluation/eigenvalues'.*regenerate"):
        evaluate(V, F, 0, 0.2, 0.2, tables=old)


def test_isolation_respects_max_faces():
    V, F = bundled_mesh("bunny")
    with pytest.raises(ParameterError, match="isolating faces for exact evaluation.*max_faces"):
        evaluate(V, F, np.arange(len(F)), 0.2, 0.2, max_faces=10_000)  # level 2 needs 14,432
    assert evaluate(V, F, 5, 0.2, 0.2, max_faces=10_000, scheme="loop").level[0] <= 1


def test_tables_written_without_charts_are_refused_with_the_reason():
    """``bclss-tables generate --no-charts`` writes the evaluation/ group but not the box spline
    (part of the chart part, tests/generator/test_cli.py): a TableError that says so."""
    from bclss_runtime import TableError

    from .synthetic_tables import chart_free_tables

    t = chart_free_tables()
    V, F, _ = sector_net(5, 3)
    for face in (0, 20):  # an eigen face, then a regular one
        with pytest.raises(TableError, match=r"no dataset 'bclss/box_spline/coefficients'.*--no-charts lacks it"):
            evaluate(V, F, face, 0.2, 0.2, tables=t)
