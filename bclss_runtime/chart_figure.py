"""Pictures of shape charts read from the tables (radius r, angle theta, as in the paper).

A chart is drawn as a polar plot: the coefficient point c = (1 - r, r cos theta,
r sin theta) sits at radius r and angle theta; each cell is coloured green (elliptic),
red (hybrid) or blue (hyperbolic), the paper's colours. Circles mark r_min and r_max; a
single valence also shows the boundaries r_lo(theta) and r_hi(theta). Several valences
become a grid of small multiples sharing one legend.

Only matplotlib is needed (the ``figures`` extra), imported lazily; drawing uses the Agg
canvas, never an interactive backend. The chart data come from any object with a
``get(n, scheme, name)`` method, such as :class:`bclss_runtime.table_file.Tables`.
"""

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import ParameterError, TableError, require

__all__ = ["IMAGE_SUFFIXES", "CHART_COLOURS", "chart_figure", "write_chart_figure"]

IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
"""File types :func:`write_chart_figure` writes (chosen by suffix)."""

CHART_COLOURS = ("#3b6fd6", "#d63b3b", "#2e9e4a")
"""Colours of the chart codes 0 hyperbolic (blue), 1 hybrid (red), 2 elliptic (green)."""

_NAMES = ("chart", "chart_r", "chart_theta", "r_lo", "r_hi", "theta", "r_min", "r_max")
_LINE = {"r_lo": dict(color="black", lw=1.2, ls="-"), "r_hi": dict(color="#ffcc00", lw=1.2, ls="-"),
         "r_min": dict(color="black", lw=0.9, ls=(0, (4, 2))), "r_max": dict(color="black", lw=0.9, ls=(0, (1, 1.5)))}


def _read(tables, n, scheme):
    """The chart datasets of one valence, checked for consistent shapes."""
    c = {name: np.asarray(tables.get(n, scheme, name)) for name in _NAMES}
    where = f"valence {n} ({scheme})"
    R, T = len(c["chart_r"]), len(c["chart_theta"])
    if c["chart"].shape != (R, T) or R < 2 or T < 2:
        raise TableError(f"{where}: chart has shape {c['chart'].shape}, expected (len(chart_r), len(chart_theta)) = ({R}, {T})")
    if c["r_lo"].shape != c["theta"].shape or c["r_hi"].shape != c["theta"].shape:
        raise TableError(f"{where}: r_lo / r_hi do not match theta in length")
    if c["chart"].size and int(c["chart"].max()) > 2:
        raise TableError(f"{where}: chart holds code {int(c['chart'].max())}; codes are 0, 1, 2")
    c["r_min"], c["r_max"] = float(c["r_min"]), float(c["r_max"])
    return c


def _edges(centres):
    """Cell edges of a uniform grid of cell centres."""
    h = centres[1] - centres[0]
    return np.append(centres - h / 2, centres[-1] + h / 2)


def _column_runs(chart):
    """Runs of equal codes down each column of ``chart`` (R, T).

    Returns
    -------
    start, stop, column, code : (k,) int arrays
        Run ``m`` covers rows ``start[m]:stop[m]`` of column ``column[m]``.
    """
    R = chart.shape[0]
    begins = np.ones(chart.shape, dtype=bool)
    begins[1:] = chart[1:] != chart[:-1]
    column, start = np.nonzero(begins.T)  # column-major: runs of one column in row order
    last = np.append(column[1:] != column[:-1], True)
    stop = np.where(last, R, np.append(start[1:], R))
    return start, stop, column, chart[start, column]


def _cells(ax, x_edges, r_edges, chart):
    """Fill the chart cells: per code one path of rectangles, one per run down a column.

    A chart has a few runs per column (elliptic, hybrid, hyperbolic), so three paths of
    about T rectangles replace pcolormesh's R T cells, and each path is transformed in
    one call: same picture, much faster in polar axes. A column is 1/T of the circle
    wide, so a rectangle's straight outer edge is as good as the arc.
    """
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    start, stop, col, code = _column_runs(np.asarray(chart))
    x0, x1, r0, r1 = x_edges[col], x_edges[col + 1], r_edges[start], r_edges[stop]
    corners = np.stack([np.stack(p, 1) for p in ((x0, r0), (x1, r0), (x1, r1), (x0, r1), (x0, r0))], 1)
    kinds = np.array([MplPath.MOVETO] + [MplPath.LINETO] * 3 + [MplPath.CLOSEPOLY], dtype=MplPath.code_type)
    for k, colour in enumerate(CHART_COLOURS):
        mine = code == k
        if mine.any():
            path = MplPath(corners[mine].reshape(-1, 2), np.tile(kinds, int(mine.sum())))
            # add_artist, not add_patch: the limits are set by the caller, and add_patch's
            # data-limit update walks every segment
            ax.add_artist(PathPatch(path, facecolor=colour, edgecolor="none", antialiased=False,
                                    rasterized=True, zorder=0))


def _bound_label(name, value):
    if name == "r_min":
        return f"r_min = {value:.5f}" if value > 0 else "r_min = 0 (no elliptic guarantee)"
    return f"r_max = {value:.5f}" if value < 1 else "r_max = 1 (no hyperbolic guarantee)"


def _draw(ax, c, boundaries, small):
    """One chart into polar axes ``ax``; returns the legend handles of the lines drawn."""
    _cells(ax, _edges(c["chart_theta"]), _edges(c["chart_r"]), c["chart"])
    handles = []
    if boundaries:
        th = np.append(c["theta"], c["theta"][0] + 2 * np.pi)  # close the periodic curves
        for name in ("r_lo", "r_hi"):
            (line,) = ax.plot(th, np.append(c[name], c[name][0]), **_LINE[name], label=f"{name}(θ)")
            handles.append(line)
    circle = np.linspace(0, 2 * np.pi, 721)
    for name in ("r_min", "r_max"):  # 0 and 1 mean "no guarantee": no circle (the title says so)
        if 0 < c[name] < 1:
            (line,) = ax.plot(circle, np.full_like(circle, c[name]), **_LINE[name], label=_bound_label(name, c[name]))
            handles.append(line)
    ax.set_ylim(0, 1)
    ax.grid(color="white", alpha=0.45, lw=0.6)
    ax.set_rlabel_position(22.5)  # between the 0 and 45 degree rays
    if small:
        ax.set_rticks([0.5, 1.0])
        ax.set_xticks(np.radians([0, 90, 180, 270]))
        ax.tick_params(labelsize=7, pad=1)
    else:
        ax.set_rticks([0.2, 0.4, 0.6, 0.8, 1.0])
        ax.tick_params(labelsize=9)
    from matplotlib import patheffects

    for label in ax.get_yticklabels():  # radial labels sit on the chart: outline them
        label.set_path_effects([patheffects.withStroke(linewidth=2.5, foreground="white")])
    return handles


def _class_patches():
    from matplotlib.patches import Patch

    return [Patch(color=CHART_COLOURS[2], label="elliptic"), Patch(color=CHART_COLOURS[1], label="hybrid"),
            Patch(color=CHART_COLOURS[0], label="hyperbolic")]


def chart_figure(tables, valences, scheme="bclss", dpi=120):
    """Draw the shape charts of ``valences`` into a new matplotlib figure.

    Parameters
    ----------
    tables : Tables or object with ``get(n, scheme, name)``
        Source of ``chart``, ``chart_r``, ``chart_theta``, ``r_lo``, ``r_hi``, ``theta``,
        ``r_min``, ``r_max`` (tables/SCHEMA.md).
    valences : sequence of int
        One valence: a single large chart with r_lo(theta), r_hi(theta), r_min, r_max.
        Several: small multiples with r_min and r_max.
    scheme : {"bclss", "loop"}
    dpi : float
        Resolution; the figure is ``figure.get_size_inches() * dpi`` pixels.

    Returns
    -------
    figure : matplotlib.figure.Figure
        With an Agg canvas and constrained layout; not registered with pyplot.

    Raises
    ------
    UnsupportedValenceError, TableError
        A valence or dataset is missing, or the datasets are inconsistent.
    OptionalDependencyError
        matplotlib is not installed.
    ParameterError
        ``valences`` is empty, ``scheme`` unknown or ``dpi`` not a positive number.
    """
    require("matplotlib", "figures", "drawing charts")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    valences = [int(n) for n in valences]
    if not valences:
        raise ParameterError("chart_figure: no valences given")
    if scheme not in ("bclss", "loop"):
        raise ParameterError(f"chart_figure: scheme must be 'bclss' or 'loop', not {scheme!r}")
    if not (isinstance(dpi, (int, float)) and 0 < dpi < math.inf):
        raise ParameterError(f"chart_figure: dpi must be a positive number, not {dpi!r}")
    charts = [_read(tables, n, scheme) for n in valences]  # every dataset before any drawing
    name = {"bclss": "BCLSS", "loop": "Loop"}[scheme]
    if len(charts) == 1:
        return _single(Figure, FigureCanvasAgg, valences[0], charts[0], name, dpi)
    return _grid(Figure, FigureCanvasAgg, valences, charts, name, dpi)


def _single(Figure, Canvas, n, c, name, dpi):
    """Polar chart (left) and the chart unrolled over theta, zoomed to the hybrid band (right)."""
    fig = Figure(figsize=(11.0, 5.4), dpi=dpi, layout="constrained")
    Canvas(fig)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.15))
    ax = fig.add_subplot(gs[0], projection="polar")
    handles = _draw(ax, c, boundaries=True, small=False)
    ax.set_xlabel("angle θ", fontsize=10, labelpad=4)
    ax.text(np.radians(22.5), 1.17, "radius r", ha="left", va="center", fontsize=10)
    ax.set_title("(c3, c4, c5) = (1 − r, r cos θ, r sin θ)", fontsize=10, pad=14)
    _unrolled(fig.add_subplot(gs[1]), c)
    missing = [_bound_label(k, c[k]) for k in ("r_min", "r_max") if not 0 < c[k] < 1]
    fig.suptitle("\n".join([f"{name} shape chart, valence n = {n}"] + ([", ".join(missing)] if missing else [])),
                 fontsize=13 if not missing else 11)
    entries = _class_patches() + handles
    fig.legend(handles=entries, loc="outside lower center", ncol=len(entries), fontsize=9, frameon=False)
    return fig


def _unrolled(ax, c):
    """The chart over theta in degrees (x) and r (y), zoomed to where r_lo and r_hi run."""
    deg = np.degrees
    edges = _edges(c["chart_theta"])
    edges = np.append(edges, edges[1] + 2 * np.pi)  # repeat the first column past 360 degrees
    _cells(ax, deg(edges), _edges(c["chart_r"]), np.concatenate([c["chart"], c["chart"][:, :1]], axis=1))
    th = deg(np.append(c["theta"], c["theta"][0] + 2 * np.pi))
    for key in ("r_lo", "r_hi"):
        ax.plot(th, np.append(c[key], c[key][0]), **_LINE[key])
    for key in ("r_min", "r_max"):
        if 0 < c[key] < 1:
            ax.axhline(c[key], **_LINE[key])
    lo, hi = float(np.min(c["r_lo"])), float(np.max(c["r_hi"]))
    pad = max(0.25 * (hi - lo), 0.02)
    lo, hi = max(0.0, lo - pad), min(1.0, hi + pad)
    ax.set_ylim(lo, hi)
    ax.set_xlim(0, 360)
    ax.set_xticks(np.arange(0, 361, 45))
    ax.set_xlabel("angle θ (degrees)", fontsize=10)
    ax.set_ylabel("radius r", fontsize=10)
    ax.tick_params(labelsize=9)
    zoom = "r zoomed: " if (lo, hi) != (0.0, 1.0) else ""
    ax.set_title(f"unrolled, {zoom}chart cells (Δr = {c['chart_r'][1] - c['chart_r'][0]:.4f}) and the exact boundaries",
                 fontsize=10)


def _grid(Figure, Canvas, valences, charts, name, dpi):
    k = len(charts)
    rows = math.ceil(k / max(5, math.ceil(math.sqrt(k))))  # at most 5 columns up to 25 charts
    cols = math.ceil(k / rows)
    fig = Figure(figsize=(max(2.45 * cols, 7.0), 2.7 * rows + 0.9), dpi=dpi, layout="constrained")  # room for the legend
    fig.get_layout_engine().set(w_pad=0.1, h_pad=0.12)
    Canvas(fig)
    for i, (n, c) in enumerate(zip(valences, charts)):
        ax = fig.add_subplot(rows, cols, i + 1, projection="polar")
        _draw(ax, c, boundaries=False, small=True)
        ax.set_title(f"n = {n}\nr_min {c['r_min']:.3f}, r_max {c['r_max']:.3f}", fontsize=8, pad=12)
    import matplotlib.lines as mlines

    legend = _class_patches() + [mlines.Line2D([], [], **_LINE["r_min"], label="r_min circle"),
                                 mlines.Line2D([], [], **_LINE["r_max"], label="r_max circle")]
    fig.legend(handles=legend, loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle(f"{name} shape charts: radius r (0 centre, 1 rim), angle θ", fontsize=11)
    return fig


def write_chart_figure(tables, valences, path, scheme="bclss", dpi=120):
    """Draw the charts and write them to ``path`` (type from the suffix), atomically.

    The image is written under a temporary name in the same folder and renamed when
    complete; on any failure the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    tables, valences, scheme, dpi
        As in :func:`chart_figure`.
    path : str or os.PathLike
        Output file; suffix one of :data:`IMAGE_SUFFIXES`.

    Returns
    -------
    size : (int, int)
        Width and height in pixels of the image at ``dpi`` (``figsize * dpi``, truncated);
        for a vector format, divide by ``dpi`` for inches.

    Raises
    ------
    OSError
        Writing failed; the message names ``path`` (never the temporary file), ``errno``
        is the cause's.
    ParameterError
        Unsupported suffix, or as in :func:`chart_figure`.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if "." + fmt not in IMAGE_SUFFIXES:
        raise ParameterError(f"{path}: unsupported image type {path.suffix!r}; use one of {', '.join(IMAGE_SUFFIXES)}")
    fig = chart_figure(tables, valences, scheme=scheme, dpi=dpi)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format=fmt, dpi=dpi)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(tmp)
        err = OSError(f"cannot write {path}: {exc.strerror or type(exc).__name__}")
        err.errno = exc.errno
        raise err from None
    except BaseException:
        _unlink(tmp)
        raise
    renderer = fig.canvas.get_renderer()  # the Agg canvas at this dpi: the pixel size of a raster image
    return int(renderer.width), int(renderer.height)


def _unlink(p):
    if p is None:
        return
    try:
        os.unlink(p)
    except FileNotFoundError:
        pass
