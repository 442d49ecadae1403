"""bclss-tables table1 / chart commands."""

import pytest

from generator.cli import main


def test_table1_from_tables(capsys):
    assert main(["table1", "--from-tables"]) == 0
    out = capsys.readouterr().out
    assert "read from" in out
    for n in (5, 7, 14):
        assert f"\n  {n:2d}   " in out
    assert "largest |difference|: 0.000" in out


@pytest.mark.parametrize("valence", ["7", "5-9"])
def test_chart_png(tmp_path, valence, capsys):
    out = tmp_path / "chart.png"
    assert main(["chart", "--valence", valence, "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000


@pytest.mark.parametrize("bad", ["6", "4", "x"])
def test_chart_rejects_bad_valence(tmp_path, bad, capsys):
    assert main(["chart", "--valence", bad, "-o", str(tmp_path / "c.png")]) == 2
    assert "--valence" in capsys.readouterr().err
    assert not (tmp_path / "c.png").exists()


def test_chart_rejects_unknown_image_type(tmp_path, capsys):
    assert main(["chart", "--valence", "7", "-o", str(tmp_path / "c.xyz")]) == 2
    assert "unsupported file type" in capsys.readouterr().err
