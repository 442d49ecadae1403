"""bclss-tables certify-cells and the checker of its certificates, on a copy of the shipped file.

Independent truth: the proven per-cell bounds must lie below (above) the chart boundaries
sampled by generator.shape_chart at a finer resolution (24 samples per triangle edge
instead of the 16 the targets came from) and at angles inside the cells other than those
the targets used; a certificate made false (a bound raised, a range widened beyond the
true boundary, a tree byte changed, the table contradicting a bound) must be rejected.
"""

import shutil

import h5py
import numpy as np
import pytest

from bclss_runtime.cell_bounds import BOUNDS_GROUP, PROOFS_GROUP, cell_bounds, ring_cells
from bclss_runtime.table_file import load_tables
from generator.bound_certificates import proven_bound
from generator.cell_certificates import verify_cell_certificates
from generator.certificates import CertificateError
from generator.cli import main
from tests.generator.conftest import edited_copy as _edited, shipped_copy_after, without_groups

pytest.importorskip("flint")
N = 5
P_B, P_C = f"{BOUNDS_GROUP}/valence_05/bclss", f"{PROOFS_GROUP}/valence_05/bclss"


@pytest.fixture(scope="module")
def cell_file(tmp_path_factory, shipped_tables):
    return shipped_copy_after(tmp_path_factory.mktemp("cells"), shipped_tables,
                              ["certify-cells", "--valence", "5", "--workers", "2"])


@pytest.mark.slow
def test_certify_cells_proves_every_cell_and_keeps_the_rest(cell_file, shipped_tables, capsys):
    t = load_tables(cell_file)
    lo, hi = (np.asarray(t.dataset(f"{P_B}/{k}")) for k in ("lo", "hi"))
    assert (lo > 0).all() and (hi < 1).all() and lo.size == 144  # every ring cell of n = 5 closed
    old, new = _digests(shipped_tables.path), _digests(cell_file)
    other = lambda digests: {g: d for g, d in digests.items() if not g.startswith("bclss/cell_")}  # noqa: E731
    assert other(new) == other(old) and len(other(old)) >= 125  # nothing else changed
    assert sorted(set(new) - set(other(new))) == [BOUNDS_GROUP, PROOFS_GROUP]
    with h5py.File(cell_file, "r") as f:
        assert list(f[BOUNDS_GROUP]) == ["valence_05"]  # the groups are replaced, not merged
    assert t.attrs["command"].endswith(f"&& bclss-tables certify-cells --valence 5 --workers 2 --tables {cell_file}")
    assert verify_cell_certificates(t, log=lambda s: None) == 288
    capsys.readouterr()
    scoped = without_groups(shutil.copy(cell_file, cell_file.parent / "scoped.h5"), "bclss/certificates")
    assert main(["verify-certificates", "--workers", "2", "--tables", str(scoped)]) == 0  # cells only: 424 claims 190 s
    out = capsys.readouterr().out
    assert "n = 5 bclss cells: 144 lower and 144 upper bounds of 144 cells verified" in out
    assert "; 288 cell bounds verified too)" in out.splitlines()[-1]


def _digests(path):
    """Group path -> content digest, from the file's /contents index."""
    import json

    with h5py.File(path, "r") as f:
        text = f["contents"][()]
    return {g: e["digest"] for g, e in json.loads(text.decode() if isinstance(text, bytes) else text).items()}


@pytest.mark.slow
def test_proven_bounds_lie_below_and_above_finer_samples(cell_file):
    """At 24 samples per edge and at 1/8, 3/8, 5/8, 7/8 of each cell (the targets used 16
    samples at 0, 1/4, 1/2, 3/4): every sample of r_lo lies above lo of its cell, every
    sample of r_hi below hi."""
    from generator.chart_tables import K_CHECK
    from generator.shape_chart import valence_chart

    t = load_tables(cell_file)
    cb = cell_bounds(t, N)
    _, cell_of = ring_cells(N, cb.grid)
    step = 2 * np.pi / cb.grid
    gap_lo, gap_hi = [], []
    for frac in (0.125, 0.375, 0.625, 0.875):
        c = valence_chart(N, "bclss", k=K_CHECK, chart=False, polish=False, theta_offset=frac * step)
        gap_lo.append(c.r_lo - cb.lo[cell_of])
        gap_hi.append(cb.hi[cell_of] - c.r_hi)
    gap_lo, gap_hi = np.array(gap_lo), np.array(gap_hi)
    assert gap_lo.min() > 0 and gap_hi.min() > 0
    # measured: the gaps are the margin 1e-4 plus the variation of the boundary within a
    # ring cell, 1.0001e-4 .. 2.37e-4 (r_lo) and 1.0002e-4 .. 2.35e-4 (r_hi)
    assert gap_lo.min() >= 0.9e-4 and gap_hi.min() >= 0.9e-4
    assert gap_lo.max() < 5e-4 and gap_hi.max() < 5e-4
    ell, hyp = cb.area_fractions(np.asarray(t.get(N, "bclss", "r_lo")), np.asarray(t.get(N, "bclss", "r_hi")))
    assert ell > 0.999 and hyp > 0.999  # measured 0.99965 and 0.99972


def _raised(x, c=40, by=1e-3):
    x = np.array(x)
    x[c] += by
    return x


@pytest.mark.slow
def test_a_raised_bound_is_rejected(cell_file, tmp_path):
    t = _edited(cell_file, tmp_path / "a.h5", f"{P_B}/lo", _raised)
    with pytest.raises(CertificateError, match=r"lo\[40\] .* is not what its range"):
        verify_cell_certificates(t, log=lambda s: None)


@pytest.mark.slow
def test_a_range_beyond_the_true_boundary_is_rejected(cell_file, tmp_path):
    """lo_T and lo of one ring cell raised by 2e-5 (still 8e-5 below the sampled r_lo, so the
    comparison with the table cannot object): consistent with each other, but the boxes of
    the tree no longer prove the claim, and only the re-proof of the leaves can see that."""
    t0 = load_tables(cell_file)
    samp = np.asarray(t0.get(N, "bclss", "r_lo"))
    cells, _ = ring_cells(N, 1440)
    c = 40
    r = float(np.asarray(t0.dataset(f"{P_B}/lo"))[c]) + 2e-5
    assert r < samp[cells[c]].min() - 5e-5
    T = r / (1 - r)
    a = _edited(cell_file, tmp_path / "b0.h5", f"{P_C}/lo_T", lambda x: np.where(np.arange(x.size) == c, T, x))
    b = _edited(a.path, tmp_path / "b.h5", f"{P_B}/lo",
                lambda x: np.where(np.arange(x.size) == c, min(proven_bound("min", T), 0.48), x))
    with pytest.raises(CertificateError, match="is not proven"):
        verify_cell_certificates(b, log=lambda s: None)


@pytest.mark.slow
def test_a_changed_tree_byte_is_rejected(cell_file, tmp_path):
    def flip(tree):
        tree = np.array(tree)
        tree[np.flatnonzero(tree == 0)[1000]] = 3  # a proven leaf becomes a theta split
        return tree

    t = _edited(cell_file, tmp_path / "c.h5", f"{P_C}/hi_tree", flip)
    with pytest.raises(CertificateError):
        verify_cell_certificates(t, log=lambda s: None)


@pytest.mark.slow
def test_a_table_that_contradicts_a_bound_is_rejected(cell_file, tmp_path):
    t = load_tables(cell_file)
    lo = np.asarray(t.dataset(f"{P_B}/lo"))
    cells, _ = ring_cells(N, 1440)
    m = int(cells[7, 0])
    bad = _edited(cell_file, tmp_path / "d.h5", "bclss/valence_05/bclss/r_lo",
                  lambda x: np.where(np.arange(x.size) == m, lo[7] - 1e-6, x))
    with pytest.raises(CertificateError, match=r"sampled r_lo contradicts the proven lo\[7\]"):
        verify_cell_certificates(bad, log=lambda s: None)
    missing = _edited(cell_file, tmp_path / "e.h5", f"{P_C}/hi_S", None)
    with pytest.raises(CertificateError, match="has no proof"):
        verify_cell_certificates(missing, log=lambda s: None)


def test_certify_cells_refuses_bad_arguments(shipped_tables, tmp_path, capsys):
    path = tmp_path / "t.h5"
    shutil.copy(shipped_tables.path, path)
    assert main(["certify-cells", "--valence", "6", "--tables", str(path)]) == 2
    assert "regular" in capsys.readouterr().err
    assert main(["certify-cells", "--valence", "5", "--workers", "0", "--tables", str(path)]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err
    assert main(["certify-cells", "--valence", "5", "--tables", str(tmp_path / "missing.h5")]) == 2
    assert "missing.h5" in capsys.readouterr().err
    assert main(["verify-certificates", "--workers", "0", "--tables", str(path)]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err


def test_shipped_cell_bounds_lie_inside_the_sampled_boundaries(shipped_tables):
    """The shipped bounds (bclss-tables certify-cells) against the shipped sampled boundaries
    at every grid angle: lo below r_lo, hi above r_hi, by the margin 1e-4 or more."""
    if not shipped_tables.has_dataset(f"{P_B}/lo"):
        pytest.skip("the shipped table file holds no cell certificates (bclss-tables certify-cells)")
    for n in [5, *range(7, 25)]:
        cb = cell_bounds(shipped_tables, n)
        _, cell_of = ring_cells(n, cb.grid)
        r_lo, r_hi = (np.asarray(shipped_tables.get(n, "bclss", k)) for k in ("r_lo", "r_hi"))
        assert (cb.lo > 0).all() and (r_lo - cb.lo[cell_of]).min() >= 0.99e-4, n  # measured >= 1.0e-4
        if n <= 18:
            assert (cb.hi < 1).all() and (cb.hi[cell_of] - r_hi).min() >= 0.99e-4, n
        else:  # r_hi = 1: nothing claimed
            assert (cb.hi == 1).all(), n


@pytest.mark.exhaustive
def test_shipped_cell_certificates_verify(shipped_tables):
    """Every shipped cell bound re-proven (about 5 minutes CPU; the reduced-size twin is the
    n = 5 run above)."""
    from tests.conftest import FULL

    if not FULL:
        pytest.skip("full size only (BCLSS_EXHAUSTIVE=full)")
    if not shipped_tables.has_dataset(f"{P_B}/lo"):
        pytest.skip("the shipped table file holds no cell certificates")
    assert verify_cell_certificates(shipped_tables, log=lambda s: None, workers=2) == 2808
