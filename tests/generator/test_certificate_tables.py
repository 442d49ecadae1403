"""bclss-tables certify / verify-certificates on a copy of the shipped table file."""

import numpy as np
import pytest

from bclss_runtime.table_file import load_tables
from generator.certificate_tables import verify_certificates
from generator.certificates import CertificateError
from generator.cli import main
from tests.generator.conftest import edited_copy as _edited, shipped_copy_after, without_groups

# the certify fixture: one certify run of n = 5, 22, 30 (about 15 s: n = 22's r_min enclosure is the
# largest part) shared by the module, without the cell groups (whose re-proof, 74 s CPU, is
# test_cell_certificates' business)


@pytest.fixture(scope="module")
def certified_file(tmp_path_factory, shipped_tables):
    from bclss_runtime.cell_bounds import BOUNDS_GROUP, PROOFS_GROUP

    path = shipped_copy_after(tmp_path_factory.mktemp("cert"), shipped_tables,
                              ["certify", "--valence", "5,22,30", "--scheme", "bclss"])
    return without_groups(path, BOUNDS_GROUP, PROOFS_GROUP)


@pytest.mark.slow
def test_certify_then_verify_and_table1(certified_file, capsys):
    assert main(["verify-certificates", "--tables", str(certified_file)]) == 0
    out = capsys.readouterr().out
    assert "certified claims verified" in out
    assert main(["table1", "--certified", "--tables", str(certified_file)]) == 0
    out = capsys.readouterr().out
    assert "0.403" in out and "[0.40365" in out
    # the other datasets are unchanged
    a, b = load_tables(certified_file), load_tables()
    assert np.array_equal(a.get(7, "bclss", "W"), b.get(7, "bclss", "W"))


@pytest.mark.slow
def test_an_injected_wrong_r_min_is_caught(certified_file, tmp_path):
    bad = tmp_path / "bad.h5"
    _edited(certified_file, bad, "bclss/valence_05/bclss/r_min", lambda x: np.float64(x + 1e-3))
    with pytest.raises(CertificateError, match="outside the proven"):
        verify_certificates(load_tables(bad), log=lambda s: None)
    assert main(["verify-certificates", "--tables", str(bad)]) == 1


@pytest.mark.slow
def test_a_raised_stored_bound_is_caught(certified_file, tmp_path):
    bad = tmp_path / "bad2.h5"
    _edited(certified_file, bad, "bclss/certificates/valence_05/bclss/r_min", lambda x: x + np.array([1e-6, 0]))
    with pytest.raises(CertificateError, match="not what the box proof"):
        verify_certificates(load_tables(bad), log=lambda s: None)


@pytest.mark.slow
def test_a_flipped_tree_byte_is_caught(certified_file, tmp_path):
    bad = tmp_path / "bad3.h5"

    def flip(t):
        t = t.copy()
        t[np.flatnonzero(t == 0)[5]] = 3
        return t

    _edited(certified_file, bad, "bclss/certificates/valence_05/bclss/r_min_tree", flip)
    with pytest.raises(CertificateError):
        verify_certificates(load_tables(bad), log=lambda s: None)


def _shipped_certificates(tables):
    names = [k for k in tables.dataset_names() if k.startswith("bclss/certificates/") and
             k.endswith(("/r_min", "/r_max"))]
    if not names:
        pytest.skip("the shipped table file holds no certificates (bclss-tables certify adds them)")
    return names


@pytest.mark.exhaustive
def test_shipped_enclosures_contain_the_shipped_bounds(shipped_tables):
    for name in _shipped_certificates(shipped_tables):
        _, _, vkey, scheme, item = name.split("/")
        n = int(vkey.split("_")[1])
        lower, upper = (float(x) for x in shipped_tables.dataset(name))
        value = float(shipped_tables.get(n, scheme, item))
        assert lower <= value <= upper, name
        assert upper - lower <= 1e-8, name  # the goal; every shipped one is 4e-9 wide


@pytest.mark.exhaustive
def test_shipped_certificates_verify(shipped_tables):
    """Every stored certificate re-proven (the reduced-size twin: test_certify_then_verify_and_table1)."""
    from tests.conftest import FULL

    if not FULL:
        pytest.skip("full size only (BCLSS_EXHAUSTIVE=full); the default run verifies n = 5, 22, 30")
    _shipped_certificates(shipped_tables)
    assert verify_certificates(shipped_tables, log=lambda s: None) > 0


def test_every_flag_of_the_shipped_table_has_its_certificate(shipped_tables):
    """Each monotone-row flag is 1 with its box proof stored, or 0 with the witness that disproves it.

    (Presence only; test_shipped_certificates_verify re-proves them at full size.)"""
    names = set(shipped_tables.dataset_names())
    if not any(k.startswith("bclss/certificates/") for k in names):
        pytest.skip("the shipped table file holds no certificates")
    for scheme in ("bclss", "loop"):
        for n in [5] + list(range(7, 65)):
            p = f"bclss/certificates/valence_{n:02d}/{scheme}"
            for flag, witness in (("psi3_elliptic", "r_min_zero_witness"), ("psi45_hyperbolic", "r_max_one_witness")):
                stored = f"{p}/{flag}_tree" if int(shipped_tables.get(n, scheme, flag)) else f"{p}/{witness}"
                assert stored in names, (n, scheme, flag)
            monotone = int(shipped_tables.get(n, scheme, "rows_monotone"))
            assert monotone == (int(shipped_tables.get(n, scheme, "psi3_elliptic"))
                                and int(shipped_tables.get(n, scheme, "psi45_hyperbolic"))), (n, scheme)


def test_certified_table1_shows_loop_after_the_paper_valences(shipped_tables, capsys):
    """The shipped file holds Loop's enclosures for n = 5, 7..24 (certify --loop-bounds); table1
    --certified prints them, and each contains the table's sampled Loop r_min / r_max."""
    if not shipped_tables.has_dataset("bclss/certificates/valence_05/loop/r_min"):
        pytest.skip("the shipped table file holds no Loop enclosures")
    assert main(["table1", "--certified", "--tables", str(shipped_tables.path)]) == 0
    out = capsys.readouterr().out
    rows = out.split("Loop, for comparison")[1].splitlines()[1:]
    seen = []
    for line in rows:
        if not line.strip().startswith(tuple("0123456789")):
            continue
        n = int(line.split()[0])
        lo1, hi1, lo2, hi2 = (float(x) for x in line.replace("[", " ").replace("]", " ").replace(",", " ").split()[1:])
        assert lo1 <= float(shipped_tables.get(n, "loop", "r_min")) <= hi1, n
        assert lo2 <= float(shipped_tables.get(n, "loop", "r_max")) <= hi2, n
        assert hi1 - lo1 <= 1e-8 and hi2 - lo2 <= 1e-8, n
        seen.append(n)
    assert seen == [5] + list(range(7, 25))
