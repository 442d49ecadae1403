"""Chart pictures drawn from tables: the colours land where the chart says, nothing is cut off."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from bclss_runtime.errors import ParameterError, TableError, UnsupportedValenceError

mpl = pytest.importorskip("matplotlib")
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.image import imread  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from bclss_runtime.chart_figure import CHART_COLOURS, chart_figure, write_chart_figure  # noqa: E402

HYPERBOLIC, HYBRID, ELLIPTIC = 0, 1, 2


class PatternTables:
    """Chart data with a known, asymmetric pattern (independent of any generator).

    Elliptic for r < 0.3; from 0.3 to 0.6 hybrid in the upper half-plane (theta in
    (0, pi)), elliptic in the lower one; hyperbolic beyond 0.6 except in the first
    quadrant, where it stays hybrid up to 0.8. r_lo / r_hi are the matching boundaries.
    """

    def __init__(self, valences=(7,), T=720, R=200):
        theta = np.arange(T) * (2 * np.pi / T)
        r = (np.arange(R) + 0.5) / R
        th_c = theta[::2]
        upper = (th_c > 0) & (th_c < np.pi)
        first = (th_c > 0) & (th_c < np.pi / 2)
        chart = np.full((R, T // 2), HYPERBOLIC, np.uint8)
        chart[r[:, None] < np.where(first, 0.8, 0.6)[None, :]] = HYBRID
        chart[(r[:, None] < 0.6) & ~upper[None, :]] = ELLIPTIC
        chart[r < 0.3] = ELLIPTIC
        up_all, first_all = (theta > 0) & (theta < np.pi), (theta > 0) & (theta < np.pi / 2)
        self.data = {n: dict(chart=chart, chart_r=r, chart_theta=th_c, theta=theta,
                             r_lo=np.where(up_all, 0.3, 0.6), r_hi=np.where(first_all, 0.8, 0.6),
                             r_min=np.float64(0.3), r_max=np.float64(0.8)) for n in valences}

    def get(self, n, scheme, name):
        if n not in self.data:
            raise UnsupportedValenceError(f"valence {n} not here")
        return self.data[n][name]


def _pixel(image, fig, ax, x, y):
    """RGB of the saved image at data point (x, y) of ``ax``."""
    px, py = ax.transData.transform((x, y))
    return image[int(fig.bbox.height - py), int(px), :3]


def _expected(code):
    return np.array(to_rgb(CHART_COLOURS[code]))


def _assert_colour(got, code, where):
    # measured: exactly the cell colour (difference 0) away from lines and grid
    assert np.abs(got - _expected(code)).max() < 2.5 / 255, f"{where}: {got} is not {_expected(code)}"


@pytest.fixture
def drawn(monkeypatch):
    """The figures write_chart_figure draws, as it drew them."""
    import bclss_runtime.chart_figure as cf

    figures = []

    def recording(*a, **k):
        figures.append(chart_figure(*a, **k))
        return figures[-1]

    monkeypatch.setattr(cf, "chart_figure", recording)
    return figures


@pytest.fixture
def render(drawn):
    def run(tables, valences, path, **kw):
        size = write_chart_figure(tables, valences, path, **kw)
        (fig,) = drawn
        drawn.clear()
        assert type(fig.canvas).__name__ == "FigureCanvasAgg"
        return size, fig, imread(path)

    return run


# sample points (theta, r) away from cell borders, grid lines (every 45 degrees, r = 0.2 k;
# r = 0.5 in small multiples), tick labels (on the 22.5 degree ray) and the r_lo / r_hi / r_min / r_max lines
SAMPLES = [
    (np.radians(60), 0.15, ELLIPTIC), (np.radians(200), 0.15, ELLIPTIC),
    (np.radians(60), 0.45, HYBRID), (np.radians(120), 0.45, HYBRID),
    (np.radians(200), 0.45, ELLIPTIC), (np.radians(300), 0.45, ELLIPTIC),
    (np.radians(60), 0.7, HYBRID), (np.radians(120), 0.7, HYPERBOLIC),
    (np.radians(250), 0.7, HYPERBOLIC), (np.radians(60), 0.9, HYPERBOLIC),
]


def test_single_chart_colours_where_the_chart_says(tmp_path, render):
    t = PatternTables()
    size, fig, img = render(t, [7], tmp_path / "c.png", dpi=100)
    assert img.shape[:2] == (size[1], size[0])
    polar, unrolled = fig.axes
    for th, r, code in SAMPLES:
        _assert_colour(_pixel(img, fig, polar, th, r), code, f"polar theta {np.degrees(th):.0f} r {r}")
    # the unrolled panel shows theta in degrees, r zoomed to where r_lo / r_hi run (0.3..0.8)
    lo, hi = unrolled.get_ylim()
    assert lo <= 0.3 and hi >= 0.8 and (lo, hi) != (0, 1)
    for th, r, code in SAMPLES:
        if lo < r < hi:
            _assert_colour(_pixel(img, fig, unrolled, np.degrees(th), r), code, f"unrolled {np.degrees(th):.0f} {r}")


def test_single_chart_draws_the_boundaries(tmp_path, render):
    t = PatternTables()
    _, fig, img = render(t, [7], tmp_path / "c.png", dpi=100)
    unrolled = fig.axes[1]
    # r_lo is drawn black at 0.3 over the upper half, r_hi gold at 0.8 over the first quadrant
    for deg in (60, 100, 150):
        assert _pixel(img, fig, unrolled, deg, 0.3).max() < 0.25, deg
    for deg in (30, 60):
        got = _pixel(img, fig, unrolled, deg, 0.8)
        assert got[0] > 0.9 and got[1] > 0.7 and got[2] < 0.2, deg


def test_small_multiples_one_panel_per_valence(tmp_path, render):
    t = PatternTables(valences=(5, 7, 9))
    t.data[9]["chart"] = np.full_like(t.data[9]["chart"], HYBRID)  # tell the panels apart
    size, fig, img = render(t, [5, 7, 9], tmp_path / "g.png", dpi=90)
    assert img.shape[:2] == (size[1], size[0])
    assert len(fig.axes) == 3
    titles = [ax.get_title().splitlines()[0] for ax in fig.axes]
    assert titles == ["n = 5", "n = 7", "n = 9"]
    for th, r, code in SAMPLES:
        for ax in fig.axes[:2]:
            _assert_colour(_pixel(img, fig, ax, th, r), code, f"{ax.get_title()} {th:.2f} {r}")
        _assert_colour(_pixel(img, fig, fig.axes[2], th, r), HYBRID, f"n = 9 {th:.2f} {r}")


def test_shipped_chart_of_valence_7_matches_its_cells(tmp_path, render, shipped_tables):
    size, fig, img = render(shipped_tables, [7], tmp_path / "c.png", dpi=100)
    chart = shipped_tables.get(7, "bclss", "chart")
    cr, ct = shipped_tables.get(7, "bclss", "chart_r"), shipped_tables.get(7, "bclss", "chart_theta")
    polar = fig.axes[0]
    for deg, r in ((60, 0.1), (100, 0.43), (200, 0.43), (300, 0.7), (170, 0.95)):
        i, j = np.argmin(abs(cr - r)), np.argmin(abs(ct - np.radians(deg)))
        _assert_colour(_pixel(img, fig, polar, ct[j], cr[i]), int(chart[i, j]), f"{deg} {r}")
    assert {int(chart[np.argmin(abs(cr - r)), 0]) for r in (0.1, 0.43, 0.7)} == {ELLIPTIC, HYBRID, HYPERBOLIC}


def texts_outside(fig):
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    bad = []
    for t in fig.findobj(Text):
        if not t.get_visible() or not t.get_text().strip():
            continue
        e = t.get_window_extent(renderer)
        if e.x0 < box.x0 - 0.5 or e.y0 < box.y0 - 0.5 or e.x1 > box.x1 + 0.5 or e.y1 > box.y1 + 0.5:
            bad.append((t.get_text(), tuple(np.round(e.extents, 1))))
    return bad


@pytest.mark.parametrize("valences, scheme, dpi", [
    ([7], "bclss", 120), ([7], "loop", 60), ([30], "bclss", 200), ([5, 7], "bclss", 120),
    ([5, 7, 8, 9, 10, 11, 12, 13, 14], "bclss", 120), ([5] + list(range(7, 65)), "bclss", 50),
])
def test_no_text_outside_the_canvas(shipped_tables, valences, scheme, dpi):
    fig = chart_figure(shipped_tables, valences, scheme=scheme, dpi=dpi)
    fig.canvas.draw()
    assert texts_outside(fig) == []


def test_write_is_atomic_and_refuses_unknown_type(tmp_path, shipped_tables):
    out = tmp_path / "c.svg"
    write_chart_figure(shipped_tables, [7], out)
    assert out.read_bytes()[:5] in (b"<?xml", b"<svg ")
    assert list(tmp_path.iterdir()) == [out]  # no temporary left behind
    with pytest.raises(ParameterError, match=r"c\.xyz: unsupported image type '\.xyz'"):
        write_chart_figure(shipped_tables, [7], tmp_path / "c.xyz")


def test_missing_or_inconsistent_data_is_a_table_error(tmp_path, shipped_tables):
    with pytest.raises(TableError, match=r"valence 3 \(bclss\) has no dataset 'chart'"):
        write_chart_figure(shipped_tables, [3], tmp_path / "c.png")
    with pytest.raises(UnsupportedValenceError, match="valence 65"):
        write_chart_figure(shipped_tables, [65], tmp_path / "c.png")
    t = PatternTables()
    t.data[7]["chart"] = t.data[7]["chart"][:, :-1]
    with pytest.raises(TableError, match=r"valence 7 \(bclss\): chart has shape \(200, 359\)"):
        chart_figure(t, [7])
    t = PatternTables()
    t.data[7]["chart"] = t.data[7]["chart"] + 3
    with pytest.raises(TableError, match="code 5"):
        chart_figure(t, [7])
    with pytest.raises(ParameterError, match="no valences"):
        chart_figure(t, [])
    with pytest.raises(ParameterError, match="scheme must be 'bclss' or 'loop', not 'Loop'"):
        chart_figure(t, [7], scheme="Loop")
    for dpi in (0, -1, float("nan"), "120"):
        with pytest.raises(ParameterError, match="dpi must be a positive number"):
            chart_figure(t, [7], dpi=dpi)
    assert list(tmp_path.iterdir()) == []


def _run(code):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120)


def test_drawing_needs_neither_sympy_nor_the_generator(tmp_path):
    r = _run(f"""
        import sys
        from bclss_runtime.table_file import load_tables
        from bclss_runtime.chart_figure import write_chart_figure
        write_chart_figure(load_tables(), [7, 8], {str(tmp_path / "c.png")!r})
        print(sorted(m for m in sys.modules if m.split(".")[0] in ("sympy", "mpmath", "generator")))
        print("matplotlib.pyplot" in sys.modules)  # no pyplot, so no interactive backend
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "[]\nFalse\n"


def test_without_matplotlib_the_error_says_what_to_install(tmp_path):
    r = _run(f"""
        import sys
        sys.modules["matplotlib"] = None  # as if not installed
        from bclss_runtime.errors import OptionalDependencyError
        from bclss_runtime.table_file import load_tables
        from bclss_runtime.chart_figure import write_chart_figure
        try:
            write_chart_figure(load_tables(), [7], {str(tmp_path / "c.png")!r})
        except OptionalDependencyError as exc:
            print(exc)
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ("drawing charts needs matplotlib, which is not installed: "
                        "pip install 'bclss[figures]'\n")
    assert list(tmp_path.iterdir()) == []
