"""The options of ``bclss-tables certify`` and ``verify-certificates`` on copies of the shipped
table file. Independent truth: the shipped r_min / r_max were computed by sampling and
polishing (generator.shape_chart), not by the interval search, and must lie in the proven
enclosures the commands write."""

import shutil

import h5py
import numpy as np
import pytest

from bclss_runtime.cell_bounds import BOUNDS_GROUP, PROOFS_GROUP
from generator.cli import main
from tests.generator.conftest import without_groups

pytest.importorskip("flint")


def _copy(shipped_tables, tmp_path, name):
    path = tmp_path / name
    shutil.copy(shipped_tables.path, path)
    return path


def _enclosure(path, n, scheme, bound):
    with h5py.File(path, "r") as f:
        return (np.asarray(f[f"bclss/certificates/valence_{n:02d}/{scheme}/{bound}"]),
                float(f[f"bclss/valence_{n:02d}/{scheme}/{bound}"][()]))


@pytest.mark.slow
def test_certify_loop_bounds_with_workers(shipped_tables, tmp_path, capsys):
    path = _copy(shipped_tables, tmp_path, "loop.h5")
    assert main(["certify", "--valence", "5", "--scheme", "loop", "--loop-bounds", "--workers", "2",
                 "--tables", str(path)]) == 0
    assert "n =  5 loop: Jacobian sign +1" in capsys.readouterr().out
    for bound in ("r_min", "r_max"):
        (lo, hi), shipped = _enclosure(path, 5, "loop", bound)
        assert lo <= shipped <= hi and hi - lo <= 1e-8, (bound, lo, shipped, hi)
    with h5py.File(path, "r") as f:
        assert list(f["bclss/certificates"]) == ["valence_05"]  # the group is replaced, not merged
        assert list(f["bclss/certificates/valence_05"]) == ["loop"]
    without_groups(path, BOUNDS_GROUP, PROOFS_GROUP)  # the claims only (the cells: test_cell_certificates)
    assert main(["verify-certificates", "--quiet", "--tables", str(path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith(f"5 certified claims verified in {path} (")  # --quiet: the total only


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["bclss", "both"])
def test_certify_schemes(shipped_tables, tmp_path, capsys, scheme):
    """--scheme bclss encloses the BCLSS bounds; both adds Loop's regularity (no Loop bounds
    without --loop-bounds)."""
    path = _copy(shipped_tables, tmp_path, f"{scheme}.h5")
    assert main(["certify", "--valence", "7", "--scheme", scheme, "--tables", str(path)]) == 0
    capsys.readouterr()
    (lo, hi), shipped = _enclosure(path, 7, "bclss", "r_min")
    assert lo <= shipped <= hi and hi - lo <= 1e-8
    with h5py.File(path, "r") as f:
        schemes = sorted(f["bclss/certificates/valence_07"])
        assert schemes == (["bclss", "loop"] if scheme == "both" else ["bclss"])
        if scheme == "both":
            assert "r_min" not in f["bclss/certificates/valence_07/loop"]
            assert int(f["bclss/certificates/valence_07/loop/jacobian_sign"][()]) == 1


@pytest.mark.slow
def test_generate_certify_writes_the_shipped_kinds_of_certificate(shipped_tables, tmp_path, capsys):
    """generate --certify: one command for a file like the shipped one (here n = 5, about 20 s):
    its certificates and cell certificates re-prove, and they agree with the shipped ones."""
    path = tmp_path / "g5.h5"
    assert main(["generate", "--valence", "5", "--certify", "--workers", "2", "--quiet", "-o", str(path)]) == 0
    capsys.readouterr()
    with h5py.File(path, "r") as f:
        steps = [c.split()[1] for c in str(f.attrs["command"]).split(" && ")]
        assert steps == ["generate", "certify", "certify-cells"] and "--certify" not in f.attrs["command"]
        groups = set(f["bclss"])
    assert {"certificates", "cell_bounds", "cell_certificates"} <= groups
    assert main(["verify-certificates", "--tables", str(path), "--quiet"]) == 0
    assert "cell bounds verified" in capsys.readouterr().out
    for scheme in ("bclss", "loop"):
        for bound in ("r_min", "r_max"):
            (lo, hi), value = _enclosure(path, 5, scheme, bound)  # value: sampled and polished, not searched
            assert lo <= value <= hi and hi - lo <= 1e-8, (scheme, bound)
            # another CPU than the shipped file's: BCLSS r_max came out 3.4e-15 above the shipped value,
            # and its witness proves r_max >= 0.48405651321089965, 3e-15 above the shipped float
            assert abs(value - float(shipped_tables.get(5, scheme, bound))) <= 1e-14, (scheme, bound)
    with h5py.File(path, "r") as f, h5py.File(shipped_tables.path, "r") as g:
        for k in ("lo", "hi"):
            ours, theirs = (np.asarray(h[f"bclss/cell_bounds/valence_05/bclss/{k}"]) for h in (f, g))
            assert ours.shape == theirs.shape and np.allclose(ours, theirs, rtol=0, atol=1e-12), k


def test_generate_certify_refuses_no_charts(tmp_path, capsys):
    assert main(["generate", "--valence", "5", "--certify", "--no-charts", "-o", str(tmp_path / "x.h5")]) == 2
    assert "--certify needs the charts" in capsys.readouterr().err
    assert main(["generate", "--valence", "5", "--certify", "--scheduler", "tcp://127.0.0.1:1",
                 "-o", str(tmp_path / "x.h5")]) == 2  # refused before any connection is tried
    assert "--certify needs the charts and a local run" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_certify_refuses_a_valence_list_without_a_chart_valence(shipped_tables, tmp_path, capsys):
    """--valence 6 alone used to write 0 datasets and so remove every certificate from the file."""
    path = _copy(shipped_tables, tmp_path, "six.h5")
    before = path.read_bytes()
    assert main(["certify", "--valence", "6", "--tables", str(path)]) == 2
    assert "n = 6 is regular" in capsys.readouterr().err
    assert path.read_bytes() == before  # untouched
    assert main(["certify", "--valence", "5", "--workers", "0", "--tables", str(path)]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err


def test_verify_certificates_says_when_a_file_holds_none(shipped_tables, tmp_path, capsys):
    path = without_groups(_copy(shipped_tables, tmp_path, "none.h5"), "bclss/certificates", BOUNDS_GROUP,
                          PROOFS_GROUP)
    assert main(["verify-certificates", "--tables", str(path)]) == 1
    assert f"{path} holds no certificates (run bclss-tables certify)" in capsys.readouterr().err
