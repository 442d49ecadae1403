"""bclss-tables: --version, table1, generate, the paths and valences it refuses, a closed pipe,
and generator workers that end with their parent."""

import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.sparse as sp

from bclss_runtime.errors import UsageError
from bclss_runtime.table_file import load_tables
from generator.cli import main, parse_valences

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "generator.cli"]

# Ginkel & Umlauf (2006), Table 1 (BCLSS r_min, r_max), typed in from the paper
PAPER = {5: (0.403, 0.485), 7: (0.404, 0.455), 8: (0.385, 0.474), 9: (0.368, 0.492), 10: (0.353, 0.513),
         11: (0.339, 0.536), 12: (0.326, 0.562), 13: (0.313, 0.593), 14: (0.301, 0.631)}

EIGEN_NAMES = {"beta", "kappa", "spoke_weights", "spoke_eigenvalues", "eigenvalues", "eigenvalue_fourier_index",
               "leading_eigenvalues", "right_eigenvectors", "right_eigenvectors_ring", "left_eigenvectors", "W",
               "W_pinv", *(f"{m}/{p}" for m in ("A", "Abar") for p in ("indptr", "indices", "data", "shape")),
               *(f"evaluation/{k}" for k in ("eigenvalues", "fourier_index", "jordan", "coefficients", "net_values",
                                             "net_points", "net_index", "triangles"))}
CHART_NAMES = {"chart", "chart_r", "chart_theta", "theta", "r_lo", "r_hi", "r_min", "r_max", "r_min_at",
               "r_max_at", "characteristic_map_regular", "psi3_elliptic", "psi45_hyperbolic", "rows_monotone",
               "elliptic_everywhere", "hyperbolic_everywhere"}


def test_version():
    with open(ROOT / "pyproject.toml", "rb") as f:
        version = tomllib.load(f)["project"]["version"]
    with h5py.File(ROOT / "tables" / "bclss_tables.h5", "r") as f:  # the format this generator wrote
        fmt = int(f.attrs["format_version"])
    r = subprocess.run([*CLI, "--version"], capture_output=True, text=True, timeout=60)
    assert (r.returncode, r.stderr) == (0, "")
    assert r.stdout == f"bclss-tables {version} (writes table format_version {fmt})\n"


# --- table1 -------------------------------------------------------------------------------

ROW = re.compile(r"^ +(\d+)   (\d\.\d{5})  (\d\.\d{3})  ([+-]\d\.\d{4})   (\d\.\d{5})  (\d\.\d{3})  ([+-]\d\.\d{4})$")


def table1_rows(text):
    """valence -> (r_min, r_max) as printed, checking the printed paper values and differences."""
    rows = {}
    for line in text.splitlines():
        m = ROW.match(line)
        if m:
            n, rmin, pmin, dmin, rmax, pmax, dmax = m.groups()
            n, rmin, rmax = int(n), float(rmin), float(rmax)
            assert (float(pmin), float(pmax)) == PAPER[n]
            assert abs(rmin - PAPER[n][0] - float(dmin)) <= 6e-5 and abs(rmax - PAPER[n][1] - float(dmax)) <= 6e-5
            rows[n] = (rmin, rmax)
    worst = float(re.search(r"largest \|difference\|: (\d\.\d{4})", text).group(1))
    assert worst == pytest.approx(max(abs(v - p) for n in rows for v, p in zip(rows[n], PAPER[n])), abs=6e-5)
    return rows


def test_table1_from_tables(capsys):
    assert main(["table1", "--from-tables"]) == 0
    out = capsys.readouterr().out
    assert f"read from {load_tables().path}" in out
    rows = table1_rows(out)
    assert sorted(rows) == sorted(PAPER)
    for n, (rmin, rmax) in rows.items():  # measured: largest difference 0.00094 (n = 5, r_max)
        assert abs(rmin - PAPER[n][0]) < 0.001 and abs(rmax - PAPER[n][1]) < 0.001, n


@pytest.mark.slow
def test_table1_from_scratch_matches_the_paper_and_the_tables(capsys):
    """The whole derivation through the command line (about 15 s of CPU)."""
    assert main(["table1", "--quiet"]) == 0
    scratch = capsys.readouterr().out
    assert "recomputed from scratch" in scratch
    rows = table1_rows(scratch)
    assert sorted(rows) == sorted(PAPER)
    for n, (rmin, rmax) in rows.items():  # measured: largest difference 0.00094 (n = 5, r_max)
        assert abs(rmin - PAPER[n][0]) < 0.001 and abs(rmax - PAPER[n][1]) < 0.001, n
    assert main(["table1", "--from-tables"]) == 0
    # measured: the recomputed bounds equal the stored ones to the last bit (difference 0.0),
    # so the printed five decimals agree exactly
    assert table1_rows(capsys.readouterr().out) == rows


def test_table1_into_a_closed_pipe_is_quiet():
    """`bclss-tables table1 --from-tables | head -1`: no BrokenPipeError traceback."""
    r, w = os.pipe()
    os.close(r)  # the reader is gone before anything is written
    try:
        p = subprocess.run([*CLI, "table1", "--from-tables"], stdout=w, stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(w)
    assert (p.returncode, p.stderr) == (1, b"")
    shell = subprocess.run(f"{' '.join(CLI)} table1 --from-tables | head -1", shell=True, capture_output=True,
                           text=True, timeout=60)
    assert shell.stderr == ""
    assert shell.stdout.startswith("Table 1 of Ginkel & Umlauf (2006)") and shell.stdout.count("\n") == 1


# --- generate -----------------------------------------------------------------------------

def test_generate_no_charts(tmp_path, capsys):
    out = tmp_path / "eigen.h5"
    argv = ["generate", "--valence", "5,7-8", "-o", str(out), "--no-charts", "--quiet"]
    assert main(argv) == 0
    assert re.fullmatch(rf"wrote {re.escape(str(out))} \(\d+ datasets, valences 5\.\.8, [\d.]+ s, digest [0-9a-f]{{16}}\)\n",
                        capsys.readouterr().out)
    assert list(tmp_path.iterdir()) == [out]
    with h5py.File(out, "r") as f:  # what the file holds, read without the reader under test
        datasets = []
        f.visititems(lambda name, obj: datasets.append(name) if isinstance(obj, h5py.Dataset) else None)
    assert not [d for d in datasets if d.startswith("bclss/box_spline")]
    t = load_tables(out)
    assert t.attrs["command"] == "bclss-tables " + " ".join(argv)
    assert list(t.attrs["valences"]) == [5, 7, 8] and "chart_valences" not in t.attrs
    for scheme in ("bclss", "loop"):
        assert t.valences(scheme) == [5, 7, 8]
        for n in (5, 7, 8):
            prefix = f"bclss/valence_{n:02d}/{scheme}/"
            names = {d[len(prefix):] for d in datasets if d.startswith(prefix)}
            assert names == EIGEN_NAMES, (n, scheme, names ^ EIGEN_NAMES)
            assert all(t.has(n, scheme, k) for k in EIGEN_NAMES)
            assert not any(t.has(n, scheme, k) for k in CHART_NAMES)
            _check_eigen(t, n, scheme)


def _check_eigen(t, n, scheme):
    """The stored eigenstructure against identities and Loop's closed forms."""
    g = lambda name: t.get(n, scheme, name)  # noqa: E731
    A = sp.csr_matrix((g("A/data"), g("A/indices"), g("A/indptr")), shape=tuple(g("A/shape")))
    assert A.shape == (3 * n + 1, 3 * n + 1)
    V, lam, Wl = g("right_eigenvectors"), g("leading_eigenvalues"), g("left_eigenvectors")
    np.testing.assert_allclose(A @ V, V * lam, atol=1e-12)  # A v_i = lambda_i v_i
    np.testing.assert_allclose(Wl @ A, lam[:, None] * Wl, atol=1e-12)  # w_i A = lambda_i w_i
    np.testing.assert_allclose(Wl @ V, np.eye(len(lam)), atol=1e-12)  # w_i v_j = delta_ij
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A.toarray()).real)[::-1], g("eigenvalues"), atol=1e-9)
    lam1 = 3 / 8 + np.cos(2 * np.pi / n) / 4
    beta = (5 / 8 - lam1**2) / n  # Loop's weight; the BCLSS keeps Loop's vertex rule
    assert float(g("beta")) == pytest.approx(beta, rel=1e-14)
    assert float(g("kappa")) == pytest.approx(1 / (3 / (8 * beta) + n), rel=1e-14)
    np.testing.assert_allclose(lam[:3], [1, lam1, lam1], rtol=1e-14)
    if scheme == "loop":
        np.testing.assert_allclose(g("spoke_weights"), [3 / 8, 1 / 8] + [0] * (n - 3) + [1 / 8], atol=1e-15)


@pytest.mark.parametrize("text, valences", [
    ("7", [7]), ("3-6", [3, 4, 5, 6]), ("5,7-9", [5, 7, 8, 9]), (" 9 , 5-6 ", [5, 6, 9]), ("5,5-6,6", [5, 6]),
    ("64", [64]), ("512", [512]),
])
def test_parse_valences(text, valences):
    assert parse_valences(text) == valences


@pytest.mark.parametrize("text, message", [
    ("2", "--valence: '2' outside 3..512"), ("513", "--valence: '513' outside 3..512"),
    ("abc", "--valence: 'abc' is not a valence or range like 3-64"),
    ("5-", "--valence: '5-' is not a valence or range like 3-64"),
    ("-5", "--valence: '-5' is not a valence or range like 3-64"),
    ("5,", "--valence: '' is not a valence or range like 3-64"),
    ("5.5", "--valence: '5.5' is not a valence or range like 3-64"),
    ("9-5", "--valence: range '9-5' is empty (start > end)"),
    ("", "--valence: '' is not a valence or range like 3-64"),
])
def test_generate_rejects_bad_valence_exactly(tmp_path, capsys, text, message):
    with pytest.raises(UsageError) as e:
        parse_valences(text)
    assert str(e.value) == message
    assert main(["generate", "--valence", text, "-o", str(tmp_path / "t.h5"), "--quiet"]) == 2
    assert capsys.readouterr().err == f"bclss-tables: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def no_work(monkeypatch):
    import generator.build_tables as bt

    monkeypatch.setattr(bt, "build_datasets", lambda *a, **k: pytest.fail("computed before checking the output"))


def test_generate_refuses_a_folder(tmp_path, capsys, no_work):
    (tmp_path / "t.h5").mkdir()
    for target in (tmp_path, tmp_path / "t.h5"):
        assert main(["generate", "--valence", "5", "-o", str(target), "--quiet"]) == 2
        assert capsys.readouterr().err == f"bclss-tables: error: {target} is a folder, not a file\n"
    assert list(tmp_path.rglob("*")) == [tmp_path / "t.h5"]


def test_generate_refuses_unsupported_suffix(tmp_path, capsys, no_work):
    out = tmp_path / "t.txt"
    assert main(["generate", "--valence", "5", "-o", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err == f"bclss-tables: error: {out}: unsupported file type '.txt'; use one of .h5, .hdf5\n"
    assert list(tmp_path.iterdir()) == []


def test_generate_outside_a_source_checkout_needs_o(tmp_path):
    """The generator installed without the repository (no tables/SCHEMA.md beside it)."""
    site = tmp_path / "site-packages"
    shutil.copytree(ROOT / "generator", site / "generator", ignore=shutil.ignore_patterns("__pycache__"))
    shipped = ROOT / "tables" / "bclss_tables.h5"
    stamp = shipped.stat().st_mtime_ns
    code = f"""
        import sys
        sys.path.insert(0, {str(site)!r})
        import generator.cli
        assert generator.cli.__file__.startswith({str(site)!r}), generator.cli.__file__
        sys.exit(generator.cli.main(["generate", "--valence", "5", "--no-charts", "--quiet"]))
    """
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr == "bclss-tables: error: not running from a source checkout: give the output file with -o\n"
    assert not [p for p in tmp_path.rglob("*") if p.suffix in (".h5", ".tmp")]
    assert shipped.stat().st_mtime_ns == stamp


def _small_files():
    """preexec_fn: writes beyond 20 kB fail with EFBIG (as on a full disk)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))


def test_generate_write_error_names_the_target(tmp_path):
    out = tmp_path / "t.h5"
    out.write_bytes(b"old tables")
    r = subprocess.run([*CLI, "generate", "--valence", "5", "--no-charts", "--quiet", "-o", str(out)],
                       preexec_fn=_small_files, capture_output=True, text=True, timeout=120)
    assert list(tmp_path.iterdir()) == [out] and out.read_bytes() == b"old tables"
    # the writer builds the HDF5 image in memory and writes it with plain file I/O, so a full
    # disk is a TableError naming the target (it crashed the interpreter in HDF5 before)
    assert (r.returncode, r.stderr) == (2, f"bclss-tables: error: {out}: cannot write: File too large\n")


# --- workers die with their parent ----------------------------------------------------------

def _proc_children(pid):
    """(pid, command line) of the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
            out.append((int(d), cmd))
    return out


def _alive(pid):
    """True while ``pid`` runs (a zombie has ended: only its exit status is left)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] not in ("Z", "X")


def _kill_parent_and_watch(argv, tmp_path, want_workers=2):
    p = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and p.poll() is None:
            kids = _proc_children(p.pid)
            if sum("spawn_main" in cmd for _, cmd in kids) >= want_workers:
                break
            time.sleep(0.2)
        workers = [pid for pid, cmd in kids if "spawn_main" in cmd]
        assert len(workers) >= want_workers, f"workers never started: {kids}"
        time.sleep(1.5)  # let them get busy
        assert p.poll() is None, "the run ended by itself before it was killed"
        assert all(_alive(pid) for pid in workers), "a worker ended by itself before the kill"
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        killed = time.monotonic()
        while time.monotonic() < killed + 30 and any(_alive(pid) for pid, _ in kids):
            time.sleep(0.1)
        return {f"{pid} {cmd[-60:]}": _alive(pid) for pid, cmd in kids}, time.monotonic() - killed
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for pid, _ in kids:  # teardown: never leave a worker behind, whatever failed
            if _alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_generate_workers_die_with_their_parent(tmp_path):
    # valences 20..64 with charts take minutes: the run is certainly busy when killed
    alive, seconds = _kill_parent_and_watch([*CLI, "generate", "--valence", "20-64", "-o", str(tmp_path / "t.h5"),
                                            "--quiet"], tmp_path)
    # the workers and the resource tracker are gone (within the 30 s watch; measured about
    # 1.5 s alone, 7 s on 2 loaded cores: how fast is the benchmarks' business, not a test's)
    assert not any(alive.values()), (alive, seconds)
    assert not list(tmp_path.glob("*.h5"))


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_workers_of_a_pool_opened_off_the_main_thread_die_too(tmp_path):
    """Off the main thread there is no kernel parent-death signal: the watchdog alone."""
    script = tmp_path / "pool_in_a_thread.py"  # a file: spawned workers import spin() from it
    script.write_text(textwrap.dedent("""
        import threading, time
        from generator.build_tables import worker_pool

        def spin(seconds):  # pure Python, holds the GIL most of the time
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                sum(range(1000))
            return seconds

        def run():
            with worker_pool(2) as pool:
                assert list(pool.map(spin, [600, 600])) == [600, 600]

        if __name__ == "__main__":
            t = threading.Thread(target=run)
            t.start()
            t.join()
    """))
    alive, seconds = _kill_parent_and_watch([sys.executable, str(script)], tmp_path)
    assert not any(alive.values()), (alive, seconds)  # measured about 1.5 s alone
