"""Gauss-curvature figures of limit surfaces before and after a correction.

Like the paper's Figure 2: the whole model with its hybrid vertices marked (before), then
for a few corrected vertices a zoom on the limit surface right at the vertex before the
correction and after each method, coloured by the Gauss curvature K of the limit surface
on a numeric, symmetric, diverging scale (K > 0 elliptic red, K < 0 hyperbolic blue),
clipped at the 98th percentile of |K| over the three zooms of that vertex, with the curves
K = 0 drawn in black in the zooms.

K is exact: the limit surface is evaluated (:func:`~bclss_runtime.evaluation.evaluate`,
docs/exact_evaluation.md) on a grid of ``2**levels`` steps along each face edge for the whole
model, and on the corner triangles of parameter size ``2**-ZOOM_LEVEL`` around a zoomed vertex.
There the surface shows the curvature pattern the vertex's shape class describes: near an
extraordinary vertex the BCLSS's K is bounded and tends to a function of the direction alone
(docs/eigenfunctions_and_charts.md), so a hybrid vertex shows both colours around it and a
corrected one a single colour. At an extraordinary vertex itself K has no single value, so
grid points on an extraordinary corner of a face are taken ``2**-20`` inside the face. Faces
with a boundary corner (whose crease limit is not evaluated) are not drawn.

Rendering is a painter's-algorithm orthographic projection in 2-D with Gouraud-shaded
faces (fast for 10^5 faces, unlike mplot3d); a marker is drawn only where it is visible
(front-facing and not hidden by a nearer face, by a coarse depth buffer). matplotlib (the
``figures`` extra) is imported lazily.
"""

import numpy as np

from .errors import ParameterError, require
from .evaluation import evaluate
from .limit import limit_normals, limit_positions
from .mesh import as_mesh
from .parameters import check_output_size

__all__ = ["CLIP_PERCENTILE", "ZOOM_LEVEL", "corner_surface", "correction_figure", "limit_curvature"]

CLIP_PERCENTILE = 98.0
"""Percentile of |K| at which the colour scale of a zoom is clipped."""

ZOOM_LEVEL = 8
"""A zoom shows the limit surface within ``2**-ZOOM_LEVEL`` of the vertex (in the parameters of
the input's faces): there the vertex's shape class has settled (the terms beyond the shape
chart's decay like (lambda_next / mu)^ZOOM_LEVEL relative to the chart's: at most 1.9 %, at
n = 5, among the valences with a chart, 5 and 7..64; 0.15 % at n = 7)."""

_CORNER_INSET = 2.0**-20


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


def _grid(k):
    """Parameters (s, t) of a grid of k steps along each edge of a triangle, and its k^2 triangles."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    idx = np.full((k + 1, k + 1), -1, dtype=np.int64)
    idx[keep] = np.arange(int(keep.sum()))
    a, b = i[:-1, :-1], j[:-1, :-1]
    up = (a + b) <= k - 1
    down = (a + b) <= k - 2
    tri = np.concatenate([
        np.stack([idx[a[up], b[up]], idx[a[up] + 1, b[up]], idx[a[up], b[up] + 1]], axis=1),
        np.stack([idx[a[down] + 1, b[down]], idx[a[down] + 1, b[down] + 1], idx[a[down], b[down] + 1]], axis=1),
    ])
    return i[keep] / k, j[keep] / k, tri


def _inset(mesh, face, u, v):
    """Move the points that sit on an extraordinary corner 2^-20 inside their face (module docstring)."""
    u, v = u.copy(), v.copy()
    conn = mesh.connectivity
    odd = (conn.valence != 6) & ~conn.is_boundary_vertex
    d = _CORNER_INSET
    w = 1.0 - u - v
    for k, on, (cu, cv) in ((0, w == 1, (d, d)), (1, u == 1, (1 - 2 * d, d)), (2, v == 1, (d, 1 - 2 * d))):
        move = on & odd[mesh.F[face, k]]
        u[move], v[move] = cu, cv
    return u, v


def _grid_parameters(mesh, levels):
    """(faces, u, v, points per face, grid triangles) of :func:`limit_curvature`."""
    faces = np.flatnonzero(~mesh.connectivity.is_boundary_vertex[mesh.F].any(axis=1))
    s, t, tri = _grid(2 ** int(levels))
    return faces, np.tile(s, faces.size), np.tile(t, faces.size), s.size, tri


def _surfaces(mesh, parts, tables):
    """Evaluate sampled parts of one mesh in one call (one isolation of its faces).

    ``parts``: (faces, u, v, points per face, grid triangles) tuples. Returns one (P, T, K)
    per part: its limit points, its triangles (indices into its P) and the Gauss curvature.
    """
    face = np.concatenate([np.repeat(p[0], p[3]) for p in parts])
    u, v = _inset(mesh, face, np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts]))
    e = evaluate(mesh, None, face, u, v, derivatives=2, scheme="bclss", tables=tables)
    out, lo = [], 0
    for faces, _, _, per, tri in parts:
        hi = lo + faces.size * per
        T = (tri[None, :, :] + per * np.arange(faces.size)[:, None, None]).reshape(-1, 3)
        out.append((e.position[lo:hi], T, e.gauss_curvature[lo:hi]))
        lo = hi
    return out


def limit_curvature(V, F=None, levels=3, tables=None):
    """Exact Gauss curvature of the BCLSS limit surface on a grid of every interior face.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
    F : (m,3) array_like of int
    levels : int
        Each face is sampled ``2**levels`` times along each edge (the resolution of
        ``levels`` subdivision steps).
    tables : Tables or path, optional

    Returns
    -------
    P : (N,3) float64 array
        Limit points: ``(2**levels + 1)(2**levels + 2)/2`` per drawn face, faces in order.
    T : (M,3) int64 array
        Triangles of the grids, counter-clockwise like the faces.
    K : (N,) float64 array
        Gauss curvature of the limit surface at P (:func:`~bclss_runtime.evaluation.evaluate`);
        points on an extraordinary corner are taken 2^-20 inside their face (module docstring).
    faces : (f,) int64 array
        The drawn faces: those without a boundary corner.
    """
    mesh = as_mesh(V, F)
    grid = _grid_parameters(mesh, levels)
    return (*_surfaces(mesh, [grid], tables)[0], grid[0])


def corner_surface(V, F=None, vertex=0, size=2.0**-ZOOM_LEVEL, samples=24, tables=None):
    """Exact limit surface on the corner triangles of parameter size ``size`` around a vertex.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
    F : (m,3) array_like of int
    vertex : int
        An interior vertex.
    size : float
        In (0, 1]: on each face around ``vertex`` the points ``vertex + a (next - vertex) +
        b (previous - vertex)`` with ``a, b >= 0``, ``a + b <= size``.
    samples : int
        Grid steps along each edge of a corner triangle.
    tables : Tables or path, optional

    Returns
    -------
    P, T, K
        As :func:`limit_curvature`, for the corner triangles of the faces around ``vertex``
        without a boundary corner, in face order; an extraordinary ``vertex`` itself is taken 2^-20 inside each face.
    """
    mesh = as_mesh(V, F)
    return _surfaces(mesh, [_corner_parameters(mesh, vertex, size, samples)], tables)[0]


def _corner_parameters(mesh, vertex, size, samples):
    """(faces, u, v, points per face, grid triangles) of :func:`corner_surface`."""
    faces, corner = np.nonzero(mesh.F == vertex)
    interior = ~mesh.connectivity.is_boundary_vertex[mesh.F[faces]].any(axis=1)
    faces, corner = faces[interior], corner[interior]
    s, t, tri = _grid(int(samples))
    a = np.tile(s * size, faces.size)
    b = np.tile(t * size, faces.size)
    c = np.repeat(corner, s.size)
    # corner c of face (x0, x1, x2) at the vertex: barycentric weights (1 - a - b) there, a on
    # the next corner, b on the previous one; (u, v) are the weights of x1, x2
    u = np.select([c == 0, c == 1], [a, 1.0 - a - b], default=b)
    v = np.select([c == 0, c == 1], [b, a], default=1.0 - a - b)
    return faces, u, v, s.size, tri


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


def _draw(ax, P, T, K, basis, scale, cmap, norm, marks=None, mark_label=None, zero=False):
    """Draw triangles T of points P coloured by K; mark the visible ones of the points ``marks``.

    ``zero`` also draws the curves K = 0 (the parabolic lines where the sign changes) in black:
    for a small patch that no part of itself hides, such as a zoom.

    Triangles are drawn far to near (painter's algorithm) with Gouraud shading of the point
    values K: one ``tripcolor`` call, which Agg rasterises in C (a polygon collection of the
    same faces took 2.6x as long and left hairline seams between faces).
    """
    right, upv, view = basis
    x, y, z = P @ right, P @ upv, P @ view
    order = np.argsort(z[T].mean(axis=1))
    Kv = np.clip(np.nan_to_num(np.asarray(K, dtype=np.float64)), -scale, scale)
    ax.tripcolor(x, y, T[order], Kv, shading="gouraud", cmap=cmap, norm=norm)
    if zero and Kv.min() < 0 < Kv.max():
        ax.tricontour(x, y, T, Kv, levels=[0.0], colors="k", linewidths=0.7)
    if marks is not None and len(marks):
        M = np.asarray(marks, dtype=np.float64).reshape(-1, 3)
        mx, my, mz = M @ right, M @ upv, M @ view
        vis = _visible(x, y, z, T, mx, my, mz)
        if vis.any():
            ax.scatter(mx[vis], my[vis], s=18, facecolors="none", edgecolors="k", linewidths=1.2, zorder=3,
                       label=mark_label)
    pad = 0.03 * max(np.ptp(x[T]), np.ptp(y[T]))
    ax.set_xlim(x[T].min() - pad, x[T].max() + pad)
    ax.set_ylim(y[T].min() - pad, y[T].max() + pad)
    ax.set_aspect("equal")
    ax.set_axis_off()


def _visible(x, y, z, T, mx, my, mz, grid=256):
    """Which marks (mx, my, mz) no nearer triangle covers (coarse depth buffer over centroids)."""
    cx, cy, cz = x[T].mean(axis=1), y[T].mean(axis=1), z[T].mean(axis=1)
    x0, y0 = x[T].min(), y[T].min()
    s = max(np.ptp(x[T]), np.ptp(y[T])) / (grid - 1) or 1.0
    zbuf = np.full((grid, grid), -np.inf)
    np.maximum.at(zbuf, (np.clip(((cx - x0) / s).astype(int), 0, grid - 1),
                         np.clip(((cy - y0) / s).astype(int), 0, grid - 1)), cz)
    i = np.clip(((mx - x0) / s).astype(int), 0, grid - 1)
    j = np.clip(((my - y0) / s).astype(int), 0, grid - 1)
    P = np.stack([x, y, z], 1)
    edge = np.sqrt(np.median(np.sum((P[T[:, 0]] - P[T[:, 1]]) ** 2, 1)))
    return mz >= zbuf[i, j] - 2 * edge


def _patch(P, T, centre, radius):
    """Triangles whose corners all lie within ``radius`` of ``centre``."""
    inside = np.linalg.norm(P - centre, axis=1) <= radius
    return T[inside[T].all(axis=1)]


def _class_of(classification, v):
    """Class name of vertex v in a Classification, or "regular"."""
    pos = np.searchsorted(classification.vertex, v)
    if pos < classification.vertex.size and classification.vertex[pos] == v:
        return str(classification.names[pos])
    return "regular"


def correction_figure(mesh, corrected, path, levels=3, view=None, vertex=None, zooms=3, dpi=110, tables=None,
                      max_faces=None):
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
        The whole model is sampled ``2**levels`` times along each face edge.
    view : (azim, elev) degrees, optional
        View of the whole model; default: the front (azim 0, elev 0, y up).
    vertex : int, optional
        Zoom on this corrected vertex only; default: the first ``zooms`` corrected ones.
    zooms : int
        Number of zoomed vertices by default.
    dpi : int
    tables : Tables or path, optional
    max_faces : int, optional
        Refuse to draw more than this many triangles for the whole model (its faces times
        ``4**levels``; default :data:`~bclss_runtime.parameters.MAX_FACES`).

    Raises
    ------
    ParameterError
        ``vertex`` is not a corrected vertex, or the drawing would exceed ``max_faces``.
    OptionalDependencyError
        matplotlib is missing.
    """
    check_output_size(mesh.F.shape[0], levels, max_faces, what="the drawn limit surface")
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
    meshes = {"before": (mesh, 0, before_cls)}
    for name, res in corrected.items():
        meshes[name] = (as_mesh(res.V, res.F), res.level, res.after)
    cmap = plt.get_cmap("RdBu_r")
    ncols = len(meshes)
    nrows = 1 + show.size
    # a fixed grid (no layout engine: constrained layout took half the drawing time), the
    # last narrow column for the colour bars
    fig = plt.figure(figsize=(3.3 * ncols + 0.9, 3.2 * nrows), dpi=dpi)
    gs = fig.add_gridspec(nrows, ncols + 1, width_ratios=[1] * ncols + [0.06], left=0.01, right=0.93,
                          bottom=0.02, top=1 - 0.3 / nrows, wspace=0.05, hspace=0.18)
    # one evaluation per surface: the input's whole-model grid together with its zooms
    grid = _grid_parameters(mesh, levels)
    corners = {name: [_corner_parameters(m, int(v), min(1.0, 2.0 ** (level - ZOOM_LEVEL)), 24) for v in show]
               for name, (m, level, _) in meshes.items()}
    zoomed = {name: _surfaces(meshes[name][0], ([grid] if name == "before" else []) + parts, tables)
              for name, parts in corners.items()}
    (P, T, K), zoomed["before"] = zoomed["before"][0], zoomed["before"][1:]
    drawn = grid[0]
    limits = {name: limit_positions(m, scheme="bclss") for name, (m, _, _) in meshes.items()}
    # row 0: the whole model with its hybrid vertices
    ax = fig.add_subplot(gs[0, ncols // 2])
    finite = np.abs(K[np.isfinite(K)])
    scale0 = float(np.percentile(finite, CLIP_PERCENTILE)) if finite.size else 1.0
    norm0 = Normalize(-scale0, scale0)
    azim, elev = (0.0, 0.0) if view is None else view
    marks = limits["before"][hybrid]  # the input's limit points
    _draw(ax, P, T, K, _basis(_view_direction(azim, elev)), scale0, cmap, norm0, marks)
    skipped = mesh.F.shape[0] - drawn.size
    ax.set_title(f"BCLSS limit surface: {hybrid.size} hybrid vertices (visible ones circled)"
                 + (f"; {skipped} boundary faces not drawn" if skipped else ""), fontsize=9, y=1.0)
    sm = plt.cm.ScalarMappable(norm=norm0, cmap=cmap)
    cb = fig.colorbar(sm, cax=fig.add_subplot(gs[0, ncols]))
    cb.set_label(f"K (clipped at {CLIP_PERCENTILE:g}th pct of |K|)", fontsize=7)
    cb.ax.tick_params(labelsize=7)
    # rows 1..: the limit surface within 2^-ZOOM_LEVEL of each shown vertex, centred on its
    # limit point in each surface (S_{a,b} moves it), seen along the input's limit normal
    normals = limit_normals(mesh, scheme="bclss")
    for row, v in enumerate(show, start=1):
        v = int(v)
        zoom = {name: z[row - 1] for name, z in zoomed.items()}
        basis = _basis(normals[v])
        ks = np.concatenate([np.abs(Kz) for _, _, Kz in zoom.values()])
        ks = ks[np.isfinite(ks)]
        scale = float(np.percentile(ks, CLIP_PERCENTILE)) if ks.size else 1.0
        norm = Normalize(-scale, scale)
        for col, (name, (Pz, Tz, Kz)) in enumerate(zoom.items()):
            ax = fig.add_subplot(gs[row, col])
            _draw(ax, Pz, Tz, Kz, basis, scale, cmap, norm, limits[name][v], zero=True)
            cls = _class_of(meshes[name][2], v)
            title = f"before ({cls})" if name == "before" else f"after {name} ({cls})"
            if name != "before" and v not in corrected[name].vertex:
                title += ", not corrected"
            m = meshes[name][0]
            cut = int((m.connectivity.is_boundary_vertex[m.F].any(axis=1) & (m.F == v).any(axis=1)).sum())
            if cut:
                title += f"\n({cut} faces at the boundary not drawn)"
            ax.set_title(f"vertex {v}, n = {int(mesh.connectivity.valence[v])}: {title}", fontsize=8, y=1.0)
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        cb = fig.colorbar(sm, cax=fig.add_subplot(gs[row, ncols]))
        cb.set_label(f"K within 2^-{ZOOM_LEVEL} of the vertex", fontsize=7)
        cb.ax.tick_params(labelsize=7)
    save_png(fig, path)
    plt.close(fig)

