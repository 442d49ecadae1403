"""Gauss-curvature figures of limit surfaces before and after a correction.

Like the paper's Figure 2: the whole model with its hybrid vertices marked (before), then
for a few corrected vertices a zoom on the limit surface around the vertex before the
correction and after each method, coloured by the Gauss curvature K of the limit surface
on a numeric, symmetric, diverging scale (K > 0 elliptic red, K < 0 hyperbolic blue),
clipped at the 98th percentile of |K| over the inner half of the zooms of that vertex,
so that the sign change of a hybrid vertex is visible. K is the discrete Gauss curvature (angle defect
over mixed area) of the limit positions of the mesh subdivided ``levels`` times
(:func:`~bclss_runtime.limit.gauss_curvature`).

Rendering is a painter's-algorithm orthographic projection in 2-D with Gouraud-shaded
faces (fast for 10^5 faces, unlike mplot3d); a marker is drawn only where it is visible (front-facing and not hidden
by a nearer face, by a coarse depth buffer). matplotlib (the ``figures`` extra) is
imported lazily.
"""

import numpy as np

from .errors import ParameterError, require
from .limit import gauss_curvature_on, limit_positions_on
from .mesh import as_mesh
from .subdivision import Refiner

__all__ = ["CLIP_PERCENTILE", "correction_figure", "limit_curvature"]

CLIP_PERCENTILE = 98.0
"""Percentile of |K| at which the colour scale of a zoom is clipped."""


def _pyplot():
    require("matplotlib", "figures", "drawing figures")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path):
    """Write a figure as PNG atomically (temporary name, then rename); errors name ``path``.

    zlib level 1: the figure's smooth colour fields compress 25 % less than at the default
    level 6, in half the time (0.17 s against 0.30 s for the bunny's figure).
    """
    from .atomic_write import atomic_output
    from .errors import UsageError

    with atomic_output(path, error=UsageError) as tmp:
        fig.savefig(tmp, format="png", pil_kwargs={"compress_level": 1})


def limit_curvature(V, F=None, levels=2):
    """Discrete Gauss curvature of the limit surface, sampled after ``levels`` steps.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
    F : (m,3) array_like of int
    levels : int
        BCLSS steps before taking limit positions.

    Returns
    -------
    L : (N,3) float64 array
        Limit positions of the level-``levels`` vertices (old vertex ids first).
    F : (M,3) int64 array
    K : (N,) float64 array
        :func:`~bclss_runtime.limit.gauss_curvature` of ``(L, F)``.
    """
    mesh = as_mesh(V, F)
    ref = Refiner(mesh.connectivity, "bclss")
    Vk = mesh.V
    for _ in range(levels):
        Vk = ref.step(Vk)
    L = limit_positions_on(ref.lev, Vk, "bclss")
    return L, ref.faces, gauss_curvature_on(L, ref.faces, ref.is_boundary_vertex)


def _basis(view):
    view = np.asarray(view, dtype=np.float64)
    view = view / np.linalg.norm(view)
    up = np.array([0.0, 1.0, 0.0]) if abs(view[1]) < 0.95 else np.array([0.0, 0.0, 1.0])
    right = np.cross(up, view)
    right /= np.linalg.norm(right)
    return right, np.cross(view, right), view


def _view_direction(azim, elev):
    """Unit vector towards the viewer; azimuth about the y (up) axis, from +z."""
    a, e = np.radians(azim), np.radians(elev)
    return np.array([np.cos(e) * np.sin(a), np.sin(e), np.cos(e) * np.cos(a)])


def _draw(ax, L, F, K, basis, scale, cmap, norm, marked=(), mark_label=None):
    """Draw faces F of positions L coloured by K; mark the visible ones of ``marked``.

    Faces are drawn far to near (painter's algorithm) with Gouraud shading of the vertex
    values K: one ``tripcolor`` call, which Agg rasterises in C (a polygon collection of the
    same faces took 2.6x as long and left hairline seams between faces).
    """
    right, upv, view = basis
    x, y, z = L @ right, L @ upv, L @ view
    order = np.argsort(z[F].mean(axis=1))
    Kv = np.clip(np.nan_to_num(np.asarray(K, dtype=np.float64)), -scale, scale)
    ax.tripcolor(x, y, F[order], Kv, shading="gouraud", cmap=cmap, norm=norm)
    marked = np.asarray(marked, dtype=np.int64)
    if marked.size:
        vis = marked[_visible(x, y, z, F, marked)]
        if vis.size:
            ax.scatter(x[vis], y[vis], s=18, facecolors="none", edgecolors="k", linewidths=1.2, zorder=3,
                       label=mark_label)
    pad = 0.03 * max(np.ptp(x[F]), np.ptp(y[F]))
    ax.set_xlim(x[F].min() - pad, x[F].max() + pad)
    ax.set_ylim(y[F].min() - pad, y[F].max() + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()


def _visible(x, y, z, F, verts, grid=256):
    """Which ``verts`` no nearer face covers (coarse depth buffer over face centroids)."""
    cx, cy, cz = x[F].mean(axis=1), y[F].mean(axis=1), z[F].mean(axis=1)
    x0, y0 = x[F].min(), y[F].min()
    s = max(np.ptp(x[F]), np.ptp(y[F])) / (grid - 1) or 1.0
    zbuf = np.full((grid, grid), -np.inf)
    np.maximum.at(zbuf, (np.clip(((cx - x0) / s).astype(int), 0, grid - 1),
                         np.clip(((cy - y0) / s).astype(int), 0, grid - 1)), cz)
    i = np.clip(((x[verts] - x0) / s).astype(int), 0, grid - 1)
    j = np.clip(((y[verts] - y0) / s).astype(int), 0, grid - 1)
    edge = np.sqrt(np.median(np.sum((np.stack([x, y, z], 1)[F[:, 0]] - np.stack([x, y, z], 1)[F[:, 1]]) ** 2, 1)))
    return z[verts] >= zbuf[i, j] - 2 * edge


def _patch(L, F, centre, radius):
    """Faces whose corners all lie within ``radius`` of ``centre``."""
    inside = np.linalg.norm(L - centre, axis=1) <= radius
    return F[inside[F].all(axis=1)]


def _normal_at(L, F, v):
    """Area-weighted normal of the faces around vertex ``v`` (viewing direction of a zoom)."""
    around = F[(F == v).any(axis=1)]
    n = np.cross(L[around[:, 1]] - L[around[:, 0]], L[around[:, 2]] - L[around[:, 0]]).sum(axis=0)
    return n / np.linalg.norm(n)


def correction_figure(mesh, corrected, path, levels=3, view=None, vertex=None, zooms=3, dpi=110):
    """Paper Figure 2 for one mesh: hybrid vertices, and zooms before / after each correction.

    Parameters
    ----------
    mesh : Mesh
        The input control mesh.
    corrected : dict of str -> correction result
        ``{"optimize": ..., "symmetric": ...}`` from :func:`~bclss_runtime.correction.correct_mesh`.
    path : str or os.PathLike
        Output PNG (check it first: :func:`~bclss_runtime.mesh_io.check_output_path`).
    levels : int
        Subdivision level of the drawn surfaces (relative to the input).
    view : (azim, elev) degrees, optional
        View of the whole model; default: the front (azim 0, elev 0, y up).
    vertex : int, optional
        Zoom on this corrected vertex only; default: the first ``zooms`` corrected ones.
    zooms : int
        Number of zoomed vertices by default.
    dpi : int

    Raises
    ------
    ParameterError
        ``vertex`` is not a corrected vertex.
    OptionalDependencyError
        matplotlib is missing.
    """
    plt = _pyplot()
    from matplotlib.colors import Normalize

    first = next(iter(corrected.values()))
    before_cls = first.classification if first.method == "symmetric" else first.before
    hybrid = before_cls.vertex[before_cls.code == 1]
    done = np.unique(np.concatenate([r.vertex for r in corrected.values()]))
    if vertex is not None:
        if vertex not in done:
            raise ParameterError(f"--vertex {vertex} was not corrected (corrected: "
                                 f"{', '.join(map(str, done[:10]))}{', ...' if done.size > 10 else ''})")
        show = np.array([vertex])
    else:
        show = done[:zooms]
    surfaces = {"before": limit_curvature(mesh, levels=levels)}
    for name, res in corrected.items():
        surfaces[name] = limit_curvature(res.V, res.F, levels=max(levels - res.level, 1))
    cmap = plt.get_cmap("RdBu_r")
    ncols = len(surfaces)
    nrows = 1 + show.size
    # a fixed grid (no layout engine: constrained layout took half the drawing time), the
    # last narrow column for the colour bars
    fig = plt.figure(figsize=(3.3 * ncols + 0.9, 3.2 * nrows), dpi=dpi)
    gs = fig.add_gridspec(nrows, ncols + 1, width_ratios=[1] * ncols + [0.06], left=0.01, right=0.93,
                          bottom=0.02, top=1 - 0.3 / nrows, wspace=0.05, hspace=0.18)
    # row 0: the whole model with its hybrid vertices
    L, Fk, K = surfaces["before"]
    ax = fig.add_subplot(gs[0, ncols // 2])
    finite = np.abs(K[np.isfinite(K)])
    scale0 = float(np.percentile(finite, CLIP_PERCENTILE)) if finite.size else 1.0
    norm0 = Normalize(-scale0, scale0)
    azim, elev = (0.0, 0.0) if view is None else view
    _draw(ax, L, Fk, K, _basis(_view_direction(azim, elev)), scale0, cmap, norm0, hybrid)
    ax.set_title(f"BCLSS limit surface: {hybrid.size} hybrid vertices (visible ones circled)", fontsize=9,
                 y=1.0)
    sm = plt.cm.ScalarMappable(norm=norm0, cmap=cmap)
    cb = fig.colorbar(sm, cax=fig.add_subplot(gs[0, ncols]))
    cb.set_label(f"K (clipped at {CLIP_PERCENTILE:g}th pct of |K|)", fontsize=7)
    cb.ax.tick_params(labelsize=7)
    # rows 1..: zooms
    conn = mesh.connectivity
    for row, v in enumerate(show, start=1):
        Lb = surfaces["before"][0]
        basis = _basis(_normal_at(Lb, surfaces["before"][1], int(v)))
        # the limit surface is self-similar around v: one level-0 spoke length shows the
        # pattern of the whole neighbourhood (docs/eigenfunctions_and_charts.md)
        radius = float(np.linalg.norm(mesh.V[conn.one_ring(v)] - mesh.V[v], axis=1).mean())
        patches = {name: _patch(Ls, Fs, Lb[v], radius) for name, (Ls, Fs, Ks) in surfaces.items()}
        # colour scale from the inner half, where the hybrid pattern lives
        inner = {name: _patch(Ls, Fs, Lb[v], 0.5 * radius) for name, (Ls, Fs, Ks) in surfaces.items()}
        ks = np.concatenate([np.abs(surfaces[n][2][np.unique(p)]) for n, p in inner.items() if p.size])
        ks = ks[np.isfinite(ks)]
        scale = float(np.percentile(ks, CLIP_PERCENTILE)) if ks.size else 1.0
        norm = Normalize(-scale, scale)
        for col, (name, (Ls, Fs, Ks)) in enumerate(surfaces.items()):
            ax = fig.add_subplot(gs[row, col])
            if patches[name].size:
                _draw(ax, Ls, patches[name], Ks, basis, scale, cmap, norm, [int(v)])
            else:
                ax.set_axis_off()
            title = "before" if name == "before" else f"after {name}"
            if name != "before" and int(v) not in corrected[name].vertex:
                title += " (not corrected)"
            ax.set_title(f"vertex {int(v)}, n = {int(mesh.connectivity.valence[v])}: {title}", fontsize=8, y=1.0)
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        cb = fig.colorbar(sm, cax=fig.add_subplot(gs[row, ncols]))
        cb.set_label("Gauss curvature K", fontsize=7)
        cb.ax.tick_params(labelsize=7)
    save_png(fig, path)
    plt.close(fig)
