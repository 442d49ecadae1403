"""Proven cell bounds at runtime: the ring cells, the lookup, and the ``certified`` flag.

Independent truth: the ring cells are checked against the chart's symmetries computed from
cell centres (angles, not the index formula); the flag is checked on 1-rings built to land
just inside or just outside a bound, by many times the vertex's own error bound, with
bounds made up for the test (the decision, not the proofs, is under test here; the
proofs are tested in tests/generator/test_cell_certificates.py).
"""

import numpy as np
import pytest

from bclss_runtime.cell_bounds import BOUNDS_GROUP, CellBounds, cell_bounds, has_cell_bounds, ring_cells
from bclss_runtime.classification import ELLIPTIC, HYBRID, HYPERBOLIC, classify
from bclss_runtime.errors import TableError
from bclss_runtime.table_file import Tables

N, G = 5, 1440


@pytest.mark.parametrize("n,grid", [(5, 1440), (7, 1442), (8, 1440), (12, 1440), (25, 1450)])
def test_ring_cells_are_the_orbits_of_the_chart_symmetries(n, grid):
    cells, cell_of = ring_cells(n, grid)
    w = 2 * np.pi / grid
    assert cells.size == grid and np.array_equal(np.sort(cells.ravel()), np.arange(grid))  # a partition
    assert cells.shape[1] == (2 * n if n % 2 else n)
    for j in range(cells.shape[0]):
        centre = (j + 0.5) * w  # ring cell j is the full-circle cell j of [0, P/2]
        images = {int(np.floor(((s * centre + 4 * np.pi * k / n) % (2 * np.pi)) / w))
                  for k in range(n) for s in (1, -1)}
        assert images == set(cells[j].tolist()), j
        assert (cell_of[cells[j]] == j).all()
    period = (2 if n % 2 else 4) * np.pi / n
    assert cells.shape[0] * w == pytest.approx(period / 2)  # the fundamental domain [0, P/2]


def test_ring_cells_refuse_a_grid_without_the_symmetry():
    with pytest.raises(ValueError, match="multiple of 10"):
        ring_cells(5, 1441)


def test_extremes_take_every_cell_the_error_interval_meets():
    cells, cell_of = ring_cells(N, G)
    lo = 0.30 + 1e-3 * np.arange(len(cells))
    cb = CellBounds(N, G, lo, 1 - lo)
    w = 2 * np.pi / G
    m = 17
    mid = np.array([(m + 0.5) * w])
    got_lo, got_hi = cb.extremes(mid, np.array([1e-12]))
    assert got_lo[0] == lo[cell_of[m]] and got_hi[0] == 1 - lo[cell_of[m]]
    border = np.array([m * w])  # the cells m - 1 and m meet here
    got_lo, got_hi = cb.extremes(border, np.array([1e-12]))
    assert got_lo[0] == min(lo[cell_of[m - 1]], lo[cell_of[m]])
    assert got_hi[0] == max(1 - lo[cell_of[m - 1]], 1 - lo[cell_of[m]])
    got_lo, got_hi = cb.extremes(mid, np.array([np.pi]))  # any angle
    assert got_lo[0] == lo.min() and got_hi[0] == (1 - lo).max()
    got_lo, _ = cb.extremes(mid + 2 * np.pi * 3, np.array([1e-12]))  # any real angle
    assert got_lo[0] == lo[cell_of[m]]


def _tables(lo, hi, grid=G, n=N):
    """The shipped valence-n group (BCLSS) and a cell-bounds group with the given bounds."""
    from bclss_runtime.table_file import load_tables

    base = load_tables()
    prefix = f"bclss/valence_{n:02d}/bclss/"
    data = {k: np.array(base.dataset(k)) for k in base.dataset_names() if k.startswith(prefix)}
    p = f"{BOUNDS_GROUP}/valence_{n:02d}/bclss"
    data.update({f"{p}/grid": np.int64(grid), f"{p}/lo": np.asarray(lo, float), f"{p}/hi": np.asarray(hi, float)})
    return Tables.from_datasets(data, path="cells.h5")


def _fan(r, theta, n=N, shift=(0.0, 0.0, 0.0), tables=None):
    """A valence-n fan whose centre has chart coordinates (r, theta) to rounding.

    p0 = 0, p_i = (cos phi_i, sin phi_i, z_i), z = a + b cos 2 phi + c sin 2 phi: d1, d2 lie
    in the plane z = 0 and d3, d4, d5 along z, so h = (W3 z, W4 z, W5 z), linear in (a, b, c).
    """
    phi = 2 * np.pi * np.arange(1, n + 1) / n
    W = np.asarray(tables.get(n, "bclss", "W"))
    basis = np.stack([np.ones(n), np.cos(2 * phi), np.sin(2 * phi)], axis=1)  # z on the ring
    M = W[3:6, 1:] @ basis
    abc = np.linalg.solve(M, [1 - r, r * np.cos(theta), r * np.sin(theta)])
    V = np.zeros((n + 1, 3))
    V[1:, 0], V[1:, 1], V[1:, 2] = np.cos(phi), np.sin(phi), basis @ abc
    F = np.array([[0, i, i % n + 1] for i in range(1, n + 1)])
    return V + np.asarray(shift), F


def _centre(V, F, tables):
    c = classify(V, F, tables=tables)
    i = int(np.flatnonzero(c.vertex == 0)[0])
    return c, i


def test_just_inside_is_certified_and_just_outside_is_not():
    cells, cell_of = ring_cells(N, G)
    lo = np.full(len(cells), 0.38)
    hi = np.full(len(cells), 0.50)
    t = _tables(lo, hi)
    theta = (40.5) * 2 * np.pi / G
    c, i = _centre(*_fan(0.38, theta, tables=t), t)
    err = c.r_error[i]
    assert 0 < err < 5e-13 and 0 < c.theta_error[i] < 1e-12  # measured 9.6e-14 and 1.8e-13
    for step, elliptic_certified in ((-50 * err, True), (50 * err, False)):
        c, i = _centre(*_fan(0.38 + step, theta, tables=t), t)
        assert c.code[i] == ELLIPTIC  # the true r_lo of n = 5 is 0.4036 or more
        assert bool(c.certified[i]) is elliptic_certified, (step, c.r[i], c.r_error[i])
        assert abs(c.r[i] - (0.38 + step)) < err  # the ring landed where it was built to
    for step, hyperbolic_certified in ((50 * err, True), (-50 * err, False)):
        c, i = _centre(*_fan(0.50 + step, theta, tables=t), t)
        assert c.code[i] == HYPERBOLIC  # the true r_hi of n = 5 is 0.4841 or less
        assert bool(c.certified[i]) is hyperbolic_certified, (step, c.r[i], c.r_error[i])
    c, i = _centre(*_fan(0.45, theta, tables=t), t)
    assert c.code[i] == HYBRID and not c.certified[i]


def test_a_far_away_ring_needs_a_wider_margin():
    cells, _ = ring_cells(N, G)
    t = _tables(np.full(len(cells), 0.38), np.full(len(cells), 0.50))
    theta = 40.5 * 2 * np.pi / G
    near = _centre(*_fan(0.38 - 1e-9, theta, tables=t), t)
    far = _centre(*_fan(0.38 - 1e-9, theta, shift=(3e5, -1e5, 2e5), tables=t), t)
    (cn, i_n), (cf, i_f) = near, far
    assert cn.certified[i_n] and cf.r_error[i_f] > 1e4 * cn.r_error[i_n]  # the error grows with |p|
    assert cf.code[i_f] == ELLIPTIC and not cf.certified[i_f]  # 1e-9 inside is within its error


def test_at_a_cell_border_both_cells_count():
    cells, cell_of = ring_cells(N, G)
    lo = np.where(np.arange(len(cells)) % 2 == 0, 0.380, 0.381)
    t = _tables(lo, np.full(len(cells), 0.5))
    w = 2 * np.pi / G
    c, i = _centre(*_fan(0.3805, 41.5 * w, tables=t), t)  # inside cell 41 (ring cell 41, lo 0.381)
    assert cell_of[41] == 41 and c.certified[i]
    c, i = _centre(*_fan(0.3805, 41 * w, tables=t), t)  # on the border of cells 40 (0.380) and 41
    assert c.code[i] == ELLIPTIC and not c.certified[i]


def test_an_undecided_orientation_needs_both_angles():
    """h3 = 0 exactly (r = 1, a pure psi4/psi5 ring): the exact normal may be either; D is
    even in c, so the exact point is (1, theta) or (1, theta + pi): both must be proven."""
    cells, cell_of = ring_cells(N, G)
    w = 2 * np.pi / G
    theta = 40.5 * w
    opposite = cell_of[int(np.floor((theta + np.pi) / w)) % G]
    hi = np.full(len(cells), 0.5)
    t = _tables(np.full(len(cells), 0.38), hi)
    c, i = _centre(*_fan(1.0, theta, tables=t), t)
    assert c.code[i] == HYPERBOLIC and c.certified[i]
    hi[opposite] = 1.0  # nothing proven at theta + pi
    assert opposite != cell_of[40]
    t = _tables(np.full(len(cells), 0.38), hi)
    c, i = _centre(*_fan(1.0, theta, tables=t), t)
    assert c.code[i] == HYPERBOLIC and not c.certified[i]


def test_without_cell_bounds_nothing_is_certified(bunny, tables):
    """The same tables without the two cell groups: the same classes, nothing certified."""
    keep = [k for k in tables.dataset_names() if k.startswith("bclss/valence_") and "/bclss/" in k]
    bare = Tables.from_datasets({k: np.array(tables.dataset(k)) for k in keep}, path="bare.h5")
    assert not has_cell_bounds(bare, 5) and cell_bounds(bare, 5) is None
    c = classify(*bunny, tables=bare)
    assert not c.certified.any() and np.isnan(c.r_error).all() and np.isnan(c.theta_error).all()
    full = classify(*bunny, tables=tables)
    np.testing.assert_array_equal(c.code, full.code)
    np.testing.assert_array_equal(c.r, full.r)
    if has_cell_bounds(tables, 5):  # the shipped file (bclss-tables certify-cells)
        assert full.certified.sum() > 200  # measured: all 243 elliptic and hyperbolic vertices


def test_certified_vertices_are_elliptic_or_hyperbolic_and_inside_the_bounds(bunny):
    cells, _ = ring_cells(N, G)
    t = _tables(np.full(len(cells), 0.40), np.full(len(cells), 0.486))
    c = classify(*bunny, tables=t)
    five = c.valence == 5
    assert c.certified[five].sum() > 100  # 125 of the 125 elliptic / hyperbolic n = 5 vertices
    assert np.isin(c.code[c.certified], (ELLIPTIC, HYPERBOLIC)).all()
    ell = c.certified & (c.code == ELLIPTIC)
    hyp = c.certified & (c.code == HYPERBOLIC)
    assert (c.r[ell] + c.r_error[ell] < 0.40).all() and (c.r[hyp] - c.r_error[hyp] > 0.486).all()
    assert np.isfinite(c.r_error[five]).all() and np.isnan(c.r_error[~five]).all()


def test_bad_cell_groups_are_refused():
    cells, _ = ring_cells(N, G)
    with pytest.raises(TableError, match="cannot exceed"):
        _tables(np.full(len(cells), 0.6), np.full(len(cells), 0.5))
    t = _tables(np.full(len(cells) - 1, 0.3), np.full(len(cells) - 1, 0.5))
    with pytest.raises(TableError, match="one per ring cell"):
        cell_bounds(t, N)
    t = _tables(np.full(len(cells), 0.3), np.full(len(cells), 0.5), grid=1441)
    with pytest.raises(TableError, match="multiple of 10"):
        cell_bounds(t, N)
    with pytest.raises(TableError, match="lo holds -0.1"):
        _tables(np.full(len(cells), -0.1), np.full(len(cells), 0.5))  # outside [0, 1]


def test_a_corrected_mesh_keeps_its_certificates(bunny, tables):
    """correct_optimize re-classifies only the moved rings (Classification.updated): its
    certified flags equal a fresh classification of the mesh it returns."""
    from bclss_runtime.correction import correct_mesh

    if not has_cell_bounds(tables, 5):
        pytest.skip("the tables hold no cell bounds (bclss-tables certify-cells)")
    res = correct_mesh(*bunny, method="optimize", tables=tables)
    fresh = classify(res.V, res.F, tables=tables)
    rows = fresh.of(res.after.vertex)
    np.testing.assert_array_equal(res.after.code, fresh.code[rows])
    np.testing.assert_array_equal(res.after.certified, fresh.certified[rows])
    assert res.after.certified.sum() > res.before.certified.sum()  # the corrected vertices are proven now
