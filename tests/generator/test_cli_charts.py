"""bclss-tables chart: pictures of the stated size with nothing cut off, its options, and the
output paths and valences it refuses before drawing anything."""

import ctypes
import os
import re
import resource
import signal
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.image import imread  # noqa: E402

import bclss_runtime.chart_figure as chart_figure_module  # noqa: E402
from bclss_runtime.chart_figure import CHART_COLOURS, IMAGE_SUFFIXES  # noqa: E402
from generator.cli import main  # noqa: E402
from tests.runtime.test_chart_figure import texts_outside  # noqa: E402

HYPERBOLIC, HYBRID, ELLIPTIC = 0, 1, 2
CHART_NAMES = ("chart", "chart_r", "chart_theta", "r_lo", "r_hi", "theta", "r_min", "r_max")


@pytest.fixture
def drawn(monkeypatch):
    """The figures the command draws (chart_figure wrapped, nothing else changed)."""
    figures = []
    real = chart_figure_module.chart_figure

    def recording(*a, **k):
        figures.append(real(*a, **k))
        return figures[-1]

    monkeypatch.setattr(chart_figure_module, "chart_figure", recording)
    return figures


@pytest.fixture
def no_drawing(monkeypatch):
    """Fail if the command loads tables or draws before refusing its arguments."""
    import bclss_runtime.table_file as tf

    monkeypatch.setattr(chart_figure_module, "chart_figure", lambda *a, **k: pytest.fail("drew before checking"))
    monkeypatch.setattr(tf, "load_tables", lambda *a, **k: pytest.fail("loaded tables before checking"))


def png_size(path):
    """(width, height) from the PNG header, read independently of matplotlib."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def stated(out):
    m = re.fullmatch(r"wrote (\S+) \((\d+) x (\d+) px; (\w+) charts of valence ([\d, -]+)\)\n", out)
    assert m, out
    return m.group(1), (int(m.group(2)), int(m.group(3))), m.group(4), m.group(5)


def panel_valences(fig):
    polar = [ax for ax in fig.axes if ax.name == "polar"]
    if len(polar) == 1:
        return [int(re.search(r"valence n = (\d+)", fig.get_suptitle()).group(1))]
    return [int(re.match(r"n = (\d+)", ax.get_title()).group(1)) for ax in polar]


@pytest.mark.parametrize("argv, valences, scheme, text", [
    (["--valence", "7"], [7], "bclss", "7"),
    (["--valence", "5-14"], [5, 7, 8, 9, 10, 11, 12, 13, 14], "bclss", "5, 7-14"),
    (["--valence", "5,7-14"], [5, 7, 8, 9, 10, 11, 12, 13, 14], "bclss", "5, 7-14"),
    (["--valence", "14,5,9-10", "--scheme", "loop"], [5, 9, 10, 14], "loop", "5, 9-10, 14"),
    (["--valence", "7", "--scheme", "loop", "--dpi", "200"], [7], "loop", "7"),
    (["--valence", "30", "--dpi", "45"], [30], "bclss", "30"),
])
def test_chart_png_has_the_stated_size_and_all_text_inside(tmp_path, capsys, drawn, argv, valences, scheme, text):
    out = tmp_path / "chart.png"
    assert main(["chart", *argv, "-o", str(out)]) == 0
    path, size, said_scheme, said_valences = stated(capsys.readouterr().out)
    assert (path, said_scheme, said_valences) == (str(out), scheme, text)
    assert png_size(out) == size
    (fig,) = drawn
    dpi = float(argv[argv.index("--dpi") + 1]) if "--dpi" in argv else 120
    assert size == tuple(int(v) for v in fig.get_size_inches() * dpi)
    assert panel_valences(fig) == valences
    assert ("BCLSS" if scheme == "bclss" else "Loop") in fig.get_suptitle()
    fig.canvas.draw()
    assert texts_outside(fig) == []
    assert list(tmp_path.iterdir()) == [out]  # no temporary left behind


def _polar_pixel(fig, image, theta, r):
    px, py = fig.axes[0].transData.transform((theta, r))
    return image[int(fig.bbox.height - py), int(px), :3]


def _close(rgb, code):
    return np.abs(rgb - np.array(to_rgb(CHART_COLOURS[code]))).max() < 2.5 / 255  # measured: 0


def test_tables_option_draws_that_file(tmp_path, capsys, drawn, shipped_tables):
    """A table file whose valence-7 chart is all hybrid, with other bounds, gives that picture."""
    from generator.table_writer import write_tables

    g = "bclss/valence_07/bclss"
    data = {f"{g}/{k}": (np.asarray(shipped_tables.get(7, "bclss", k)), {"meaning": k}) for k in CHART_NAMES}
    data[f"{g}/chart"] = (np.full_like(shipped_tables.get(7, "bclss", "chart"), HYBRID), {"meaning": "chart"})
    data[f"{g}/r_min"], data[f"{g}/r_max"] = (np.float64(0.25), {"meaning": "x"}), (np.float64(0.75), {"meaning": "x"})
    mine = tmp_path / "mine.h5"
    write_tables(mine, data, "test")
    for source, centre in ((["--tables", str(mine)], HYBRID), ([], ELLIPTIC)):
        out = tmp_path / f"c{len(source)}.png"
        assert main(["chart", "--valence", "7", *source, "-o", str(out)]) == 0
        fig = drawn.pop()
        image = imread(out)
        assert _close(_polar_pixel(fig, image, np.radians(60), 0.1), centre)
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        assert ("r_min = 0.25000" in legend) == bool(source) and ("r_max = 0.75000" in legend) == bool(source)
    capsys.readouterr()
    # a file without the chart part is refused naming the file and the dataset
    eigen_only = tmp_path / "eigen.h5"
    write_tables(eigen_only, {f"{g}/beta": (np.float64(0.1), {"meaning": "x"})}, "test")
    assert main(["chart", "--valence", "7", "--tables", str(eigen_only), "-o", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err == f"bclss-tables: error: {eigen_only}: valence 7 (bclss) has no dataset 'chart'\n"
    assert not (tmp_path / "x.png").exists()


@pytest.mark.slow
def test_from_scratch_gives_the_picture_of_the_tables(tmp_path, capsys):
    a, b = tmp_path / "scratch.png", tmp_path / "tables.png"
    assert main(["chart", "--valence", "7", "--from-scratch", "-o", str(a)]) == 0
    assert main(["chart", "--valence", "7", "-o", str(b)]) == 0
    # measured: identical pixels (the tables hold the same 16-samples-per-edge chart)
    assert np.array_equal(imread(a), imread(b))


def test_chart_command_imports_no_sympy(tmp_path):
    out = tmp_path / "c.png"
    code = f"""
        import sys
        from generator.cli import main
        status = main(["chart", "--valence", "5,7", "-o", {str(out)!r}])
        print(status, sorted(m for m in sys.modules if m.split(".")[0] in ("sympy", "mpmath")
                             or m.startswith("generator.") and m != "generator.cli"))
    """
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "0 []"
    assert png_size(out)[0] > 0


@pytest.mark.parametrize("bad, message", [
    ("6", "--valence: n = 6 is regular and has no shape chart"),
    ("6,6", "--valence: n = 6 is regular and has no shape chart"),
    ("4", "--valence: '4' outside 5..512"),
    ("3-7", "--valence: '3-7' outside 5..512"),
    ("x", "--valence: 'x' is not a valence or range like 3-64"),
    ("7-", "--valence: '7-' is not a valence or range like 3-64"),
    ("5,,7", "--valence: '' is not a valence or range like 3-64"),
    ("9-7", "--valence: range '9-7' is empty (start > end)"),
    ("513", "--valence: '513' outside 5..512"),
])
def test_chart_rejects_bad_valence(tmp_path, capsys, no_drawing, bad, message):
    assert main(["chart", "--valence", bad, "-o", str(tmp_path / "c.png")]) == 2
    assert capsys.readouterr().err == f"bclss-tables: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


def test_chart_rejects_bad_output_paths_before_drawing(tmp_path, capsys, no_drawing):
    (tmp_path / "folder.png").mkdir()
    (tmp_path / "afile").write_text("not a folder")
    suffixes = ", ".join(IMAGE_SUFFIXES)
    cases = [
        (tmp_path, f"{tmp_path} is a folder, not a file"),
        (tmp_path / "folder.png", f"{tmp_path / 'folder.png'} is a folder, not a file"),
        (tmp_path / "missing" / "c.png", f"{tmp_path / 'missing' / 'c.png'}: folder {tmp_path / 'missing'} does not exist"),
        (tmp_path / "afile" / "c.png", f"{tmp_path / 'afile' / 'c.png'}: {tmp_path / 'afile'} is not a folder"),
        (tmp_path / "c.xyz", f"{tmp_path / 'c.xyz'}: unsupported file type '.xyz'; use one of {suffixes}"),
        (tmp_path / "chart", f"{tmp_path / 'chart'}: unsupported file type ''; use one of {suffixes}"),
    ]
    before = sorted(tmp_path.rglob("*"))
    for path, message in cases:
        assert main(["chart", "--valence", "7", "-o", str(path)]) == 2, path
        assert capsys.readouterr().err == f"bclss-tables: error: {message}\n"
    assert sorted(tmp_path.rglob("*")) == before


def _without_dac_override():
    """preexec_fn: as root, drop the capabilities that let root write into read-only folders."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, from the bounding set before exec
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses Linux capabilities when run as root")
def test_chart_rejects_a_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    out = ro / "c.png"
    try:
        r = subprocess.run([sys.executable, "-m", "generator.cli", "chart", "--valence", "7", "-o", str(out)],
                           preexec_fn=_without_dac_override, capture_output=True, text=True, timeout=120)
    except subprocess.SubprocessError as exc:  # prctl refused in this container
        pytest.skip(f"cannot drop root's override of folder permissions: {exc}")
    finally:
        ro.chmod(0o755)
    assert r.returncode == 2
    assert r.stderr == f"bclss-tables: error: {out}: cannot write into {ro} (no write permission)\n"
    assert list(ro.iterdir()) == []


def test_chart_write_error_names_the_target(tmp_path):
    """A write that fails half-way (file size limit) names the image, removes the temporary
    file and leaves an existing image as it was."""
    out = tmp_path / "c.png"
    out.write_bytes(b"old picture")

    def small_files():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes fail with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))  # the picture is about 60 kB

    r = subprocess.run([sys.executable, "-m", "generator.cli", "chart", "--valence", "7", "-o", str(out)],
                       preexec_fn=small_files, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr == f"bclss-tables: error: cannot write {out}: File too large\n"
    assert list(tmp_path.iterdir()) == [out] and out.read_bytes() == b"old picture"


@pytest.mark.parametrize("dpi", ["0", "-5", "abc", "19", "601", "nan"])
def test_chart_rejects_bad_dpi(tmp_path, capsys, no_drawing, dpi):
    with pytest.raises(SystemExit) as e:
        main(["chart", "--valence", "7", "--dpi", dpi, "-o", str(tmp_path / "c.png")])
    assert e.value.code == 2
    assert "argument --dpi:" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
