"""The paper's Figure 3 as a command: two extraordinary vertices with overlapping 1-rings.

:func:`overlap_net` builds the setting of Figure 3 of Ginkel & Umlauf (2006): a control
net with a valence-5 and a valence-7 vertex whose 1-rings overlap, both hybrid. It is a
regular 12 x 12 triangle grid (a height field) in which one edge is flipped: a flip takes
one neighbour from each end of the edge and gives one to each opposite vertex, so it makes
the valences 5, 5, 7, 7 (a flip cannot make a single 5-7 pair: the valence sum is fixed).
The heights are a quadratic plus noise from a fixed seed, chosen (once, by search) so that
the valence-5 vertex 65 and the valence-7 vertex 77 are hybrid; a test checks that they
are. After one BCLSS step the two sit two apart and their 1-rings share one vertex, the
overlapping case of the paper's section 4.3, which the local optimisation solves jointly
(``isolation_steps=1``; docs/corrections.md).

:func:`overlap_figure` draws the control net with both 1-rings, and the Gauss curvature
of the limit surface around the pair before and after the local optimisation.
"""

import numpy as np

from .curvature_figure import (
    CLIP_PERCENTILE,
    ZOOM_LEVEL,
    _basis,
    _draw,
    _patch,
    _corner_parameters,
    _grid_parameters,
    _pyplot,
    _surfaces,
    save_png,
)
from .limit import limit_positions
from .mesh import Mesh
from .parameters import check_output_size

__all__ = ["overlap_net", "overlap_figure", "PAIR"]

PAIR = (65, 77)
"""The valence-5 and valence-7 vertex of :func:`overlap_net`."""
_SEED = 88


def overlap_net():
    """The control net of Figure 3.

    Returns
    -------
    mesh : Mesh
        144 vertices, 242 faces, open (one boundary loop); interior valences 6 except
        5 at vertices 65, 66 and 7 at 54, 77.
    """
    N = 12
    j, i = np.divmod(np.arange(N * N), N)
    V = np.stack([i + 0.5 * j, j * np.sqrt(3) / 2, np.zeros(N * N)], axis=1)
    q = (np.arange(N - 1)[None, :] + N * np.arange(N - 1)[:, None]).ravel()
    F = np.concatenate([np.stack([q, q + 1, q + N], 1), np.stack([q + 1, q + N + 1, q + N], 1)])
    a, b = 65, 66  # flip the edge a-b: faces (a, b, c) and (b, a, d) become (c, a, d), (c, d, b)
    k1 = np.flatnonzero(((F == a) & (np.roll(F, -1, 1) == b)).any(1))[0]
    k2 = np.flatnonzero(((F == b) & (np.roll(F, -1, 1) == a)).any(1))[0]
    c = int(np.setdiff1d(F[k1], (a, b))[0])
    d = int(np.setdiff1d(F[k2], (a, b))[0])
    F[k1], F[k2] = (c, a, d), (c, d, b)
    rng = np.random.default_rng(_SEED)
    A = rng.normal(size=6)
    xy = V[:, :2] - V[[a, b], :2].mean(axis=0)
    near = np.hypot(xy[:, 0], xy[:, 1]) < 3
    V[:, 2] = (0.15 * (A[0] * xy[:, 0] ** 2 + A[1] * xy[:, 1] ** 2 + A[2] * xy[:, 0] * xy[:, 1])
               + 0.04 * rng.normal(size=N * N) * near)
    return Mesh(V, F)


def overlap_figure(path, levels=4, tables=None, dpi=110, max_faces=None):
    """Draw Figure 3: the net, and the curvature before / after the local optimisation.

    Parameters
    ----------
    path : str or os.PathLike
        Output PNG.
    levels : int
        Subdivision level of the drawn limit surfaces.
    tables : Tables or path, optional
    max_faces : int, optional
        Refuse to draw (or refine) more than this many faces (default
        :data:`~bclss_runtime.parameters.MAX_FACES`).

    Returns
    -------
    result : OptimizedCorrection
        Of ``correct_optimize(overlap_net(), isolation_steps=1)``.
    """
    from .local_optimisation import correct_optimize

    mesh = overlap_net()
    check_output_size(mesh.F.shape[0], levels, max_faces, what="the drawn limit surface")
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    res = correct_optimize(mesh, tables=tables, isolation_steps=1, max_faces=max_faces)
    conn = mesh.connectivity
    fig = plt.figure(figsize=(10.5, 7.6), dpi=dpi, layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 0.9])
    axes = top.subplots(1, 3)
    ax = axes[0]
    E = conn.edges
    ax.add_collection(LineCollection(mesh.V[E][:, :, :2], colors="0.6", linewidths=0.6))
    for v, colour in zip(PAIR, ("tab:green", "tab:purple")):
        ring = conn.one_ring(v)
        closed = np.append(ring, ring[0])
        ax.plot(mesh.V[closed, 0], mesh.V[closed, 1], color=colour, linewidth=1.6)
        ax.scatter(*mesh.V[v, :2], color=colour, s=30, zorder=3, label=f"vertex {v}, n = {int(conn.valence[v])}")
    centre = mesh.V[list(PAIR)].mean(axis=0)
    ax.set_xlim(centre[0] - 3.2, centre[0] + 3.2)
    ax.set_ylim(centre[1] - 3.2, centre[1] + 3.2)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.legend(loc="lower left", fontsize=7, frameon=False)
    ax.set_title("control net: overlapping 1-rings", fontsize=9)
    # one evaluation per surface: its grid and the corner triangles of both vertices
    after_mesh = Mesh(res.V, res.F)
    surfaces = []
    for m, grid_levels, level in ((mesh, levels, 0), (after_mesh, max(levels - res.level, 1), res.level)):
        parts = [_grid_parameters(m, grid_levels)]
        parts += [_corner_parameters(m, v, 2.0 ** (level - ZOOM_LEVEL), 24) for v in PAIR]
        surfaces.append(_surfaces(m, parts, tables))
    before, after = surfaces[0][0], surfaces[1][0]
    basis = _basis([0.0, 0.0, 1.0])
    patches = [_patch(L, F, centre, 2.0) for L, F, _ in (before, after)]
    marks = limit_positions(mesh, scheme="bclss")[list(PAIR)]
    after_marks = limit_positions(after_mesh, scheme="bclss")[list(PAIR)]
    ks = np.concatenate([np.abs(s[2][np.unique(p)]) for s, p in zip((before, after), patches)])
    ks = ks[np.isfinite(ks)]
    scale = float(np.percentile(ks, CLIP_PERCENTILE)) if ks.size else 1.0
    norm = Normalize(-scale, scale)
    cmap = plt.get_cmap("RdBu_r")
    cls_b = res.before
    names = dict(zip(cls_b.vertex.tolist(), cls_b.names.tolist()))
    names_a = dict(zip(res.after.vertex.tolist(), res.after.names.tolist()))
    for ax, (L, F, K), p, label, nm in zip(axes[1:], (before, after), patches,
                                           ("before", "after local optimisation"), (names, names_a)):
        _draw(ax, L, p, K, basis, scale, cmap, norm, marks)
        ax.set_title(f"{label}: {nm.get(PAIR[0], '?')} / {nm.get(PAIR[1], '?')}", fontsize=9)
    cb = top.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[1:].tolist(), shrink=0.8)
    cb.set_label(f"Gauss curvature K (clipped at {CLIP_PERCENTILE:g}th pct of |K|)", fontsize=7)
    cb.ax.tick_params(labelsize=7)
    # second row: each vertex within 2^-ZOOM_LEVEL, where its class has settled; K = 0 in black
    zooms = bottom.subplots(1, 4)
    bottom.suptitle(f"the limit surface within 2^-{ZOOM_LEVEL} of each vertex (K = 0 in black)", fontsize=9)
    for k, v in enumerate(PAIR):
        surf = [surfaces[0][1 + k], surfaces[1][1 + k]]
        ks = np.abs(np.concatenate([K for _, _, K in surf]))
        ks = ks[np.isfinite(ks)]
        sc = float(np.percentile(ks, CLIP_PERCENTILE)) if ks.size else 1.0
        nz = Normalize(-sc, sc)
        centres = (marks[k], after_marks[k])
        for j, ((P, T, K), label, nm) in enumerate(zip(surf, ("before", "after"), (names, names_a))):
            ax = zooms[2 * k + j]
            _draw(ax, P, T, K, basis, sc, cmap, nz, centres[j], zero=True)
            ax.set_title(f"vertex {v} {label}: {nm.get(v, '?')}", fontsize=8)
        cz = bottom.colorbar(plt.cm.ScalarMappable(norm=nz, cmap=cmap), ax=zooms[2 * k:2 * k + 2].tolist(),
                             shrink=0.8)
        cz.ax.tick_params(labelsize=7)
    save_png(fig, path)
    plt.close(fig)
    return res
