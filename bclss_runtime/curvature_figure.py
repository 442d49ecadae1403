"""Gauss-curvature figures of limit surfaces before and after a correction.

Like the paper's Figs. 2-3: the Gauss curvature of the limit surface on a diverging
colour scale, elliptic (K > 0) red, parabolic (K = 0) pale yellow, hyperbolic (K < 0)
blue, with the corrected vertices marked. matplotlib (the ``figures`` extra) is imported
lazily. Rendering is a painter's-algorithm orthographic projection in 2-D (fast for
10^5 faces, unlike mplot3d).
"""

import numpy as np

from .limit import gauss_curvature_on, limit_positions_on
from .mesh import as_mesh
from .subdivision import Refiner

__all__ = ["limit_curvature", "curvature_figure"]


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("figures need matplotlib: pip install 'bclss[figures]'") from exc
    return plt


def limit_curvature(V, F=None, levels=2):
    """Discrete Gauss curvature of the limit surface, sampled after ``levels`` steps.

    Parameters
    ----------
    V : (n,3) array_like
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


def _view_basis(azim, elev):
    a, e = np.radians(azim), np.radians(elev)
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # towards viewer
    up = np.array([0.0, 0.0, 1.0]) if abs(view[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    right = np.cross(up, view)
    right /= np.linalg.norm(right)
    return right, np.cross(view, right), view


def curvature_figure(panels, path, azim=-90.0, elev=0.0, up_axis=1, title=None):
    """Draw one or more Gauss-curvature panels into a PNG.

    Parameters
    ----------
    panels : list of (label, L, F, K, marked)
        ``L (N,3)`` positions, ``F (M,3)`` faces, ``K (N,)`` curvature, ``marked``
        ``(k,)`` vertex ids to mark (may be empty).
    path : str or os.PathLike
        Output file.
    azim, elev : float
        View direction in degrees (after rotating ``up_axis`` to z).
    up_axis : {0, 1, 2}
        Model axis that points up (the bunny: 1, y up).
    title : str, optional

    Notes
    -----
    The colour scale is symmetric about K = 0, clipped at the 95th percentile of
    ``|K|`` over all panels, with a cube-root compression so that the parabolic band
    stays visible (paper Figs. 2-3: elliptic / parabolic / hyperbolic).
    """
    plt = _pyplot()
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize

    perm = {0: [1, 2, 0], 1: [2, 0, 1], 2: [0, 1, 2]}[up_axis]
    right, upv, view = _view_basis(azim, elev)
    allK = np.concatenate([np.asarray(p[3])[np.isfinite(p[3])] for p in panels])
    scale = np.percentile(np.abs(allK), 95) if allK.size else 1.0
    scale = scale if scale > 0 else 1.0
    norm = Normalize(-1.0, 1.0)
    cmap = plt.get_cmap("RdYlBu_r")
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 5.5), squeeze=False)
    for ax, (label, L, F, K, marked) in zip(axes[0], panels):
        P = np.asarray(L)[:, perm]
        F = np.asarray(F)
        x, y, z = P @ right, P @ upv, P @ view
        Kf = np.nan_to_num(np.asarray(K)[F].mean(axis=1))
        val = np.cbrt(np.clip(Kf / scale, -1, 1))
        order = np.argsort(z[F].mean(axis=1))
        polys = np.stack([x[F], y[F]], axis=2)[order]
        pc = PolyCollection(polys, facecolors=cmap(norm(val[order])), edgecolors="none")
        ax.add_collection(pc)
        marked = np.asarray(marked, dtype=np.int64)
        if marked.size:
            ax.scatter(x[marked], y[marked], s=14, c="k", marker="o", zorder=3,
                       label=f"corrected ({marked.size})")
            ax.legend(loc="lower right", fontsize=8)
        ax.set_xlim(x.min(), x.max())
        ax.set_ylim(y.min(), y.max())
        ax.set_aspect("equal")
        ax.set_axis_off()
        ax.set_title(label, fontsize=10)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=axes[0].tolist(), shrink=0.6, ticks=[-1, 0, 1])
    cb.ax.set_yticklabels(["hyperbolic", "parabolic", "elliptic"])
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)
