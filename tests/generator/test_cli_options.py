"""bclss-tables options no other test runs: generate --workers / --scheduler, table1
--tables, chart --scheme bclss; each against an independent result (the shipped tables,
the paper's Table 1, the default drawing)."""

import shutil

import h5py
import numpy as np
import pytest

from bclss_runtime.table_file import load_tables
from generator.cli import main

# Ginkel & Umlauf (2006), Table 1, typed in from the paper
PAPER = {5: (0.403, 0.485), 7: (0.404, 0.455), 8: (0.385, 0.474), 9: (0.368, 0.492), 10: (0.353, 0.513),
         11: (0.339, 0.536), 12: (0.326, 0.562), 13: (0.313, 0.593), 14: (0.301, 0.631)}


def _digest(path):
    with h5py.File(path, "r") as f:
        return str(f.attrs["content_digest"])


@pytest.mark.slow
def test_generate_workers_and_scheduler_write_the_same_tables(tmp_path):
    """One worker, two workers and a Dask scheduler: the same content digest, and the same
    W as the shipped tables (bit for bit)."""
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    a, b, c = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    assert main(["generate", "--valence", "5", "--no-charts", "--quiet", "--workers", "1", "-o", str(a)]) == 0
    assert main(["generate", "--valence", "5", "--no-charts", "--quiet", "--workers", "2", "-o", str(b)]) == 0
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main(["generate", "--valence", "5", "--no-charts", "--quiet", "--scheduler", cluster.scheduler_address,
                     "-o", str(c)]) == 0
    assert _digest(a) == _digest(b) == _digest(c)
    shipped = load_tables()
    for scheme in ("bclss", "loop"):
        np.testing.assert_array_equal(load_tables(c).get(5, scheme, "W"), shipped.get(5, scheme, "W"))


def test_table1_from_a_given_table_file(tmp_path, capsys):
    copy = tmp_path / "copy.h5"
    shutil.copyfile(load_tables().path, copy)
    assert main(["table1", "--from-tables", "--tables", str(copy)]) == 0
    out = capsys.readouterr().out
    assert str(copy) in out
    rows = {int(line.split()[0]): line.split() for line in out.splitlines() if line.strip()[:2].strip().isdigit()}
    assert sorted(rows) == sorted(PAPER)
    for n, (rmin, rmax) in PAPER.items():
        # the paper rounds to 0.001 from sampled charts: ours are within 0.00094 (README)
        assert abs(float(rows[n][1]) - rmin) < 0.001 and abs(float(rows[n][4]) - rmax) < 0.001


def test_chart_scheme_bclss_is_the_default_and_loop_differs(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.image as mpimg

    a, b, c = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"
    assert main(["chart", "--valence", "7", "-o", str(a), "--dpi", "40"]) == 0
    assert main(["chart", "--valence", "7", "-o", str(b), "--dpi", "40", "--scheme", "bclss"]) == 0
    assert main(["chart", "--valence", "7", "-o", str(c), "--dpi", "40", "--scheme", "loop"]) == 0
    ia, ib, ic = mpimg.imread(a), mpimg.imread(b), mpimg.imread(c)
    assert np.array_equal(ia, ib) and ia.shape == ic.shape and not np.array_equal(ia, ic)
