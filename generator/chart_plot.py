"""Polar plots of shape charts as in the paper (radius r, angle theta).

Green elliptic, red hybrid, blue hyperbolic; dashed circles at r_min and r_max.
"""

import numpy as np

__all__ = ["plot_charts"]

_COLOURS = ("#3b6fd6", "#d63b3b", "#2e9e4a")  # hyperbolic, hybrid, elliptic


def _draw(ax, chart, chart_r, chart_theta, r_min, r_max, title):
    from matplotlib.colors import ListedColormap

    dth = chart_theta[1] - chart_theta[0]
    th_edges = np.append(chart_theta - dth / 2, chart_theta[-1] + dth / 2)
    dr = chart_r[1] - chart_r[0]
    r_edges = np.append(chart_r - dr / 2, chart_r[-1] + dr / 2)
    ax.pcolormesh(th_edges, r_edges, chart, cmap=ListedColormap(_COLOURS), vmin=0, vmax=2, shading="flat")
    circle = np.linspace(0, 2 * np.pi, 361)
    for r, style in ((r_min, "--"), (r_max, ":")):
        if 0 < r < 1:
            ax.plot(circle, np.full_like(circle, r), "k" + style, lw=0.8)
    ax.set_ylim(0, 1)
    ax.set_yticks([0.25, 0.5, 0.75])
    ax.set_yticklabels([])
    ax.set_xticklabels([])
    ax.set_title(title, fontsize=9)


def plot_charts(charts, path, scheme="bclss"):
    """Draw one chart or a grid of small multiples to ``path`` (PNG/PDF/SVG).

    Parameters
    ----------
    charts : list of dict
        Each with keys n, chart (R, T) uint8, chart_r (R,), chart_theta (T,), r_min, r_max.
    path : str or os.PathLike
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    k = len(charts)
    cols = min(k, 5)
    rows = (k + cols - 1) // cols
    fig = plt.figure(figsize=(2.6 * cols, 2.8 * rows + 0.5))
    for i, c in enumerate(charts):
        ax = fig.add_subplot(rows, cols, i + 1, projection="polar")
        _draw(ax, c["chart"], c["chart_r"], c["chart_theta"], c["r_min"], c["r_max"],
              f"n = {c['n']}  r_min {c['r_min']:.3f}  r_max {c['r_max']:.3f}")
    fig.legend(handles=[Patch(color=_COLOURS[2], label="elliptic"), Patch(color=_COLOURS[1], label="hybrid"),
                        Patch(color=_COLOURS[0], label="hyperbolic")], loc="lower center", ncol=3, fontsize=8)
    fig.suptitle(f"Shape charts ({scheme}); radius r, angle theta; dashed r_min, dotted r_max", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    fig.savefig(path, dpi=120)
    plt.close(fig)
