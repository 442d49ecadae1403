"""Invariances of the public functions on the bundled bunny (plain arrays in, arrays out).

Transforms. A similarity ``x -> s Q x + t`` (Q a rotation, s in 1e-3..1e3, t of the size of
the scaled mesh) keeps every class and commutes with subdivision, limits and both
corrections. A mirror image is the same with Q a reflection; a reflection turns a
counter-clockwise (outward) face order into a clockwise one, so a mirrored mesh is
``(V M^T, F[:, ::-1])``: positions reflected *and* every face reversed. Classes do not depend
on the orientation (the normal is chosen with h3 >= 0) but limit normals and the stated
input convention do. A relabelling permutes the vertices (and shuffles and rotates the
faces); a face rotation (a b c -> b c a) changes nothing.

Output vertex order (README): after one step the old vertices come first with their ids,
then one vertex per edge in sorted edge order; :func:`_child_map` maps a relabelled
mesh's level-1 vertices onto the original's by that rule alone. From the second step on
the order follows index arithmetic on the previous level (it depends on the face order and
orientation), so finer outputs are matched by coordinates with the plain subdivision of
both meshes (:func:`_coordinate_map`).
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bclss_runtime.chart_bounds import chart_bounds
from bclss_runtime.classification import UNSUPPORTED, classify
from bclss_runtime.limit import limit_normals, limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.subdivision import subdivide
from bclss_runtime.symmetric_correction import correct_symmetric

hypothesis = pytest.importorskip("hypothesis")  # the test extra
given, settings, st = hypothesis.given, hypothesis.settings, hypothesis.strategies

MIRROR = np.diag([-1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def size(bunny):
    return float(np.ptp(bunny[0], axis=0).max())


@pytest.fixture(scope="module")
def base(bunny, tables):
    V, F = bunny
    return {"cls": classify(V, F, tables), "sym": correct_symmetric(V, F, tables=tables),
            "opt": correct_optimize(V, F, tables=tables)}


def _similarity(V, F, seed, scale, mirror, size):
    """(V', F', A, t) with V' = V A^T + t; F reversed for a mirror image (module docstring)."""
    A = scale * Rotation.random(random_state=seed).as_matrix() @ (MIRROR if mirror else np.eye(3))
    t = scale * size * np.random.default_rng(seed).uniform(-5, 5, 3)
    return V @ A.T + t, (F[:, ::-1].copy() if mirror else F), A, t


def _relabelled(F, seed, n):
    """(perm, F'): new vertex i is old perm[i]; faces shuffled, each rotated cyclically."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    Fp = np.argsort(perm)[F][rng.permutation(F.shape[0])]
    k = rng.integers(3, size=Fp.shape[0])
    return perm, np.take_along_axis(Fp, (k[:, None] + np.arange(3)) % 3, axis=1)


def _sorted_edges(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.unique(E, axis=0)


def _child_map(F, Fp, m):
    """Level-1 map from the level-1 mesh of (V, F) to that of the relabelled (V', Fp), given
    the level-0 map m (Fp's faces are m[F]'s), by the documented order alone."""
    n = m.size
    E, Ep = _sorted_edges(F), _sorted_edges(Fp)
    mapped = np.sort(m[E], axis=1)
    key = lambda e: e[:, 0] * (n + 1) + e[:, 1]  # noqa: E731
    idx = np.searchsorted(key(Ep), key(mapped))
    assert np.array_equal(Ep[idx], mapped)
    return np.concatenate([m, n + idx])


def _coordinate_map(P, Pp, size):
    """m with Pp[m[i]] = P[i] (matching points, a permutation); asserts the match is clean."""
    d, m = cKDTree(Pp).query(P)
    assert np.unique(m).size == P.shape[0] == Pp.shape[0]
    assert d.max() <= 1e-14 * size, d.max()  # measured 2.5e-15; points are >= 1.2e-3 apart
    return m


def _canonical_faces(F):
    k = np.argmin(F, axis=1)
    G = np.take_along_axis(F, (k[:, None] + np.arange(3)) % 3, axis=1)
    return G[np.lexsort(G.T[::-1])]


def _reduced_theta(tables, c):
    out = np.full(len(c), np.nan)
    for n in np.unique(c.valence[c.code != UNSUPPORTED]):
        rows = np.flatnonzero((c.valence == n) & (c.code != UNSUPPORTED))
        out[rows] = chart_bounds(tables, int(n)).reduce_theta(c.theta[rows])
    return out


def _assert_same_classes(tables, c, ref, rows=None, r_tol=None, theta_tol=None):
    """Same codes, r, margins and reduced theta (rows of ``c`` in the order of ``ref``)."""
    rows = np.arange(len(c)) if rows is None else rows
    np.testing.assert_array_equal(c.code[rows], ref.code)
    np.testing.assert_array_equal(np.isnan(c.r[rows]), np.isnan(ref.r))
    ok = ~np.isnan(ref.r)
    np.testing.assert_allclose(c.r[rows][ok], ref.r[ok], rtol=0, atol=r_tol)
    np.testing.assert_allclose(c.margin[rows][ok], ref.margin[ok], rtol=0, atol=r_tol)
    np.testing.assert_allclose(_reduced_theta(tables, c)[rows][ok], _reduced_theta(tables, ref)[ok],
                               rtol=0, atol=theta_tol)


# Measured (40 similarities with s = 10^U(-3, 3), |t| <= 5 s size, half of them mirrored;
# 4 relabellings), tolerances about 4x. Errors under a similarity are rounding of the
# transformed coordinates (|t| is several times the mesh) amplified in the small
# second-order coefficients d3..d5.
SIM_R_TOL = 2e-11  # r and margin: measured 5.4e-12
SIM_THETA_TOL = 1e-10  # reduced theta: measured 2.2e-11 (small rho: d theta = d h / rho)
SIM_ALPHA_RTOL = 1e-11  # alpha_T: measured 2.1e-12
SIM_POS_TOL = 4e-14  # x size x s, corrected positions and limit displacement: measured 9.3e-15
SIM_OPT_TOL = 1e-14  # x size x s, correct_optimize (no mirror): measured 2.7e-15
SIM_LIMIT_TOL = 1e-14  # x size x s: measured 2.2e-15
SIM_NORMAL_TOL = 2.5e-12  # measured 6.1e-13
REL_POS_TOL = 1e-15  # x size, subdivision / corrections after relabelling: measured 2.2e-16
REL_LIMIT_TOL = 7e-16  # x size: measured 1.7e-16
REL_NORMAL_TOL = 1e-13  # measured 2.4e-14
REL_R_TOL = 5e-13  # measured 1.1e-13
REL_THETA_TOL = 7e-12  # measured 1.7e-12

similarities = dict(seed=st.integers(0, 2**32 - 1), log_scale=st.floats(-3, 3), mirror=st.booleans())


@settings(max_examples=25, deadline=None)
@given(**similarities)
def test_classification_under_similarity(bunny, tables, base, size, seed, log_scale, mirror):
    V, F = bunny
    V2, F2, _, _ = _similarity(V, F, seed, 10.0**log_scale, mirror, size)
    c = classify(V2, F2, tables)
    np.testing.assert_array_equal(c.vertex, base["cls"].vertex)
    _assert_same_classes(tables, c, base["cls"], r_tol=SIM_R_TOL, theta_tol=SIM_THETA_TOL)


@settings(max_examples=10, deadline=None)
@given(**similarities)
def test_limits_under_similarity(bunny, size, seed, log_scale, mirror):
    V, F = bunny
    s = 10.0**log_scale
    V2, F2, A, t = _similarity(V, F, seed, s, mirror, size)
    np.testing.assert_allclose(limit_positions(V2, F2), limit_positions(V, F) @ A.T + t, rtol=0,
                               atol=SIM_LIMIT_TOL * s * size)
    # the reflected outward normal is the outward normal of the mirrored (re-oriented) mesh
    np.testing.assert_allclose(limit_normals(V2, F2), limit_normals(V, F) @ (A / s).T, rtol=0,
                               atol=SIM_NORMAL_TOL)


@settings(max_examples=6, deadline=None)
@given(**similarities)
def test_symmetric_correction_under_similarity(bunny, tables, base, size, seed, log_scale, mirror):
    V, F = bunny
    s = 10.0**log_scale
    V2, F2, A, t = _similarity(V, F, seed, s, mirror, size)
    res, ref = correct_symmetric(V2, F2, tables=tables), base["sym"]
    np.testing.assert_array_equal(res.vertex, ref.vertex)
    np.testing.assert_array_equal(res.target, ref.target)
    np.testing.assert_allclose(res.alpha_T, ref.alpha_T, rtol=SIM_ALPHA_RTOL, atol=0)
    # one step: the documented vertex order does not depend on the orientation
    np.testing.assert_allclose(res.V, ref.V @ A.T + t, rtol=0, atol=SIM_POS_TOL * s * size)
    np.testing.assert_allclose(res.limit_displacement, ref.limit_displacement @ A.T, rtol=0,
                               atol=SIM_POS_TOL * s * size)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), log_scale=st.floats(-3, 3))
def test_local_optimisation_under_rigid_motion_and_scale(bunny, tables, base, size, seed, log_scale):
    V, F = bunny
    s = 10.0**log_scale
    V2, F2, A, t = _similarity(V, F, seed, s, False, size)
    res, ref = correct_optimize(V2, F2, tables=tables), base["opt"]
    np.testing.assert_array_equal(res.vertex, ref.vertex)
    np.testing.assert_array_equal(res.target, ref.target)
    m = _coordinate_map(subdivide(V, F, 2)[0] @ A.T + t, subdivide(V2, F2, 2)[0], s * size)
    assert res.level == ref.level == 2
    np.testing.assert_allclose(res.V[m], ref.V @ A.T + t, rtol=0, atol=SIM_OPT_TOL * s * size)
    np.testing.assert_allclose(res.ring_change, s * ref.ring_change, rtol=0, atol=SIM_OPT_TOL * s * size)


@pytest.mark.parametrize("target", ["paper", "min_norm"])
def test_local_optimisation_of_the_mirror_image(bunny, tables, base, size, target):
    """The mirror image (reflected, faces reversed) is corrected into the mirror image."""
    V, F = bunny
    V2, F2, A, t = _similarity(V, F, 3, 1.0, True, size)
    ref = base["opt"] if target == "min_norm" else correct_optimize(V, F, tables=tables, target=target)
    res = correct_optimize(V2, F2, tables=tables, target=target)
    np.testing.assert_array_equal(res.vertex, ref.vertex)
    np.testing.assert_array_equal(res.target, ref.target)
    m = _coordinate_map(subdivide(V, F, 2)[0] @ A.T + t, subdivide(V2, F2, 2)[0], size)
    _check_optimize(res.V[m], ref.V @ A.T + t, SIM_OPT_TOL * size, target, "a mirror image")


def _check_optimize(got, want, tol, target, what):
    err = np.abs(got - want).max()
    assert err <= tol, (
        f"correct_optimize(target={target!r}) of {what}: corrected positions differ by {err:.3g} "
        f"(rounding allows {tol:.3g}). min_norm_targets searches theta' on a grid fixed in "
        "absolute theta (360 points, then two local refinements), which a relabelling (theta + "
        "4 pi j/n) or a reflection (-theta) does not map onto itself, so the chosen target moves "
        "by about the final grid step")


@pytest.mark.parametrize("seed", [0, 1])
def test_relabelling(bunny, tables, base, size, seed):
    """Relabelled vertices, shuffled faces, rotated corners: subdivision, limits, classes and
    the symmetric correction agree after mapping the ids (old vertices keep their ids)."""
    V, F = bunny
    perm, Fp = _relabelled(F, seed, V.shape[0])
    inv = np.argsort(perm)
    Vp = V[perm]
    # subdivision: old vertices first, edge vertices in sorted edge order (README)
    V1, F1 = subdivide(V, F, 1)
    V1p, F1p = subdivide(Vp, Fp, 1)
    m1 = _child_map(F, Fp, inv)  # original level-1 id -> relabelled level-1 id
    np.testing.assert_allclose(V1p[m1], V1, rtol=0, atol=REL_POS_TOL * size)
    np.testing.assert_array_equal(_canonical_faces(m1[F1]), _canonical_faces(F1p))
    np.testing.assert_allclose(limit_positions(Vp, Fp)[inv], limit_positions(V, F), rtol=0,
                               atol=REL_LIMIT_TOL * size)
    np.testing.assert_allclose(limit_normals(Vp, Fp)[inv], limit_normals(V, F), rtol=0, atol=REL_NORMAL_TOL)
    ref = base["cls"]
    c = classify(Vp, Fp, tables)
    _assert_same_classes(tables, c, ref, rows=c.of(inv[ref.vertex]), r_tol=REL_R_TOL, theta_tol=REL_THETA_TOL)
    sym, sref = correct_symmetric(Vp, Fp, tables=tables), base["sym"]
    np.testing.assert_array_equal(sym.vertex, np.sort(inv[sref.vertex]))
    np.testing.assert_allclose(sym.V[m1], sref.V, rtol=0, atol=REL_POS_TOL * size)


@pytest.mark.parametrize("target", ["paper", "min_norm"])
def test_local_optimisation_after_relabelling(bunny, tables, base, size, target):
    V, F = bunny
    perm, Fp = _relabelled(F, 0, V.shape[0])
    inv = np.argsort(perm)
    ref = base["opt"] if target == "min_norm" else correct_optimize(V, F, tables=tables, target=target)
    res = correct_optimize(V[perm], Fp, tables=tables, target=target)
    assert res.level == ref.level == 2
    np.testing.assert_array_equal(res.vertex, np.sort(inv[ref.vertex]))
    m2 = _coordinate_map(subdivide(V, F, 2)[0], subdivide(V[perm], Fp, 2)[0], size)
    _check_optimize(res.V[m2], ref.V, REL_POS_TOL * size, target, "a relabelled mesh")


def test_face_rotation_changes_nothing(bunny, tables, base, size):
    """(a b c) -> (b c a) for every face: bit-identical results (measured: identical; the
    level-2 output of correct_optimize in another vertex order, module docstring)."""
    V, F = bunny
    Fr = np.roll(F, -1, axis=1)
    V1, F1 = subdivide(V, F, 1)
    V1r, F1r = subdivide(V, Fr, 1)
    np.testing.assert_array_equal(V1r, V1)
    np.testing.assert_array_equal(_canonical_faces(F1r), _canonical_faces(F1))
    np.testing.assert_array_equal(limit_positions(V, Fr), limit_positions(V, F))
    np.testing.assert_array_equal(limit_normals(V, Fr), limit_normals(V, F))
    c, ref = classify(V, Fr, tables), base["cls"]
    for name in ("vertex", "code", "d", "h", "r", "theta", "margin", "decided_by"):
        np.testing.assert_array_equal(getattr(c, name), getattr(ref, name), err_msg=name)
    sym = correct_symmetric(V, Fr, tables=tables)
    np.testing.assert_array_equal(sym.vertex, base["sym"].vertex)
    np.testing.assert_array_equal(sym.V, base["sym"].V)
    opt = correct_optimize(V, Fr, tables=tables)
    np.testing.assert_array_equal(opt.vertex, base["opt"].vertex)
    m2 = _coordinate_map(subdivide(V, F, 2)[0], subdivide(V, Fr, 2)[0], size)
    np.testing.assert_array_equal(opt.V[m2], base["opt"].V)
