"""Figures: each command writes a PNG of the size it was drawn at, with no text outside the
canvas (what a picture cannot hide; the pictures themselves were looked at)."""

import struct

import pytest

pytest.importorskip("matplotlib")


def _png_size(path):
    with open(path, "rb") as fh:
        head = fh.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture
def drawn(monkeypatch):
    """Capture every figure the runtime saves, with its text extents in pixels."""
    import bclss_runtime.curvature_figure as cf

    seen = []
    real = cf.save_png

    def spy(fig, path):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        tight = fig.get_tightbbox(renderer)  # inches: every drawn artist, text included
        seen.append((tuple(int(round(x)) for x in fig.get_size_inches() * fig.dpi), tight, fig.get_size_inches()))
        return real(fig, path)

    import bclss_runtime.overlap_figure as of

    monkeypatch.setattr(cf, "save_png", spy)
    monkeypatch.setattr(of, "save_png", spy)  # imported by name there
    return seen


def _check(seen, path):
    (w, h), tight, (wi, hi) = seen[-1]
    assert _png_size(path) == (w, h)
    # matplotlib's tight bounding box of everything drawn lies inside the figure
    assert tight.x0 >= 0 and tight.y0 >= 0 and tight.x1 <= wi and tight.y1 <= hi, (tight, wi, hi)


def test_figure_command(tmp_path, drawn):
    from bclss_runtime.bundled import data_path
    from bclss_runtime.cli import main

    out = tmp_path / "f.png"
    assert main(["figure", str(data_path("bunny.obj")), "-o", str(out), "--levels", "2", "--vertex", "15"]) == 0
    _check(drawn, out)


def test_figure3_command(tmp_path, drawn):
    from bclss_runtime.cli import main

    out = tmp_path / "f3.png"
    assert main(["figure3", "-o", str(out), "--levels", "2"]) == 0
    _check(drawn, out)


def test_vertex_must_be_a_corrected_one(tmp_path, capsys):
    from bclss_runtime.bundled import data_path
    from bclss_runtime.cli import main

    assert main(["figure", str(data_path("bunny.obj")), "-o", str(tmp_path / "f.png"), "--vertex", "1"]) == 2
    assert "--vertex 1 was not corrected (corrected: 8, 15, 16" in capsys.readouterr().err
