"""The paper's Figure 3 setting (bclss_runtime.overlap_figure): the net and what the figure reports."""

import numpy as np
import pytest


def test_figure3_net_is_the_papers_setting():
    from bclss_runtime.classification import HYBRID, classify
    from bclss_runtime.overlap_figure import PAIR, overlap_net
    from bclss_runtime.subdivision import subdivide

    mesh = overlap_net()
    val = mesh.connectivity.valence
    assert [int(val[v]) for v in PAIR] == [5, 7]
    assert PAIR[1] in mesh.connectivity.one_ring(PAIR[0])  # adjacent: overlapping 1-rings
    cls = classify(*subdivide(mesh, levels=1))  # exact after one step (docs/classification.md)
    assert (cls.code[cls.of(list(PAIR))] == HYBRID).all()
    interior = ~mesh.connectivity.is_boundary_vertex
    assert sorted(np.flatnonzero(interior & (val != 6)).tolist()) == [54, 65, 66, 77]


def test_overlap_figure_corrects_both_vertices_jointly(tmp_path, shipped_tables):
    """The figure's result is the joint optimisation of the pair: both non-hybrid after, the
    stacked system rank-deficient, so the d0 rows are dropped (the limit points may move)
    while the tangent planes are kept, and the PNG is written."""
    pytest.importorskip("matplotlib")
    from bclss_runtime.classification import HYBRID
    from bclss_runtime.limit import limit_normals
    from bclss_runtime.local_optimisation import correct_optimize
    from bclss_runtime.overlap_figure import PAIR, overlap_figure, overlap_net

    out = tmp_path / "f3.png"
    res = overlap_figure(out, levels=2, tables=shipped_tables, dpi=40)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ref = correct_optimize(overlap_net(), tables=shipped_tables, isolation_steps=1)
    np.testing.assert_array_equal(res.V, ref.V)
    assert set(PAIR) <= set(res.vertex.tolist())
    assert (res.after.code[res.after.of(list(PAIR))] != HYBRID).all()
    assert res.dropped_d0.all()
    n0 = limit_normals(*_level(overlap_net(), res.level))[list(PAIR)]
    n1 = limit_normals(res.V, res.F)[list(PAIR)]
    cos = np.abs(np.einsum("ij,ij->i", n0, n1))
    np.testing.assert_allclose(cos, 1.0, rtol=0, atol=1e-15)  # measured 1 - cos <= 2.2e-16


def _level(mesh, levels):
    from bclss_runtime.subdivision import subdivide

    return subdivide(mesh, levels=levels)
