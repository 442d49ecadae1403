"""A minimal install (numpy, scipy, h5py and bclss, no extras) works as far as it can.

The bundled bunny loads and ``bclss info`` reads it; a command that needs an optional
package (matplotlib for figures) exits with status 2 and the install command, without a
traceback. These tests mean something only where the optional packages are really
absent, so they are skipped elsewhere; CI's minimal environment (``.ci/run``) runs them
and fails if any of them was skipped there.
"""

import importlib.util
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
BUNNY_OBJ = ROOT / "bclss_runtime" / "data" / "bunny.obj"
OPTIONAL = ("meshio", "matplotlib", "sympy", "mpmath", "trimesh", "igl", "numba")  # extras and test-only packages
PRESENT = [m for m in OPTIONAL if importlib.util.find_spec(m) is not None]
# the console script of this environment; cwd is a temporary directory, so the installed
# package is imported (the wheel's copy after a non-editable install), not the checkout
BCLSS = shutil.which("bclss", path=str(Path(sys.executable).parent))

installed = pytest.mark.skipif(BCLSS is None, reason="bclss is not installed in this environment")
minimal = pytest.mark.skipif(bool(PRESENT), reason=f"not a minimal install: {', '.join(PRESENT)} importable")
no_matplotlib = pytest.mark.skipif("matplotlib" in PRESENT, reason="matplotlib is installed")


def _obj_counts():
    """Vertex and face counts of the bundled OBJ, counted from its text (independent of any reader)."""
    lines = BUNNY_OBJ.read_text().splitlines()
    return sum(s.startswith("v ") for s in lines), sum(s.startswith("f ") for s in lines)


def _run(argv, cwd):
    return subprocess.run(argv, capture_output=True, text=True, cwd=cwd, timeout=300)


@installed
@minimal
def test_bundled_bunny_loads_without_optional_packages(tmp_path):
    code = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        from bclss_runtime.bundled import bundled_mesh
        V, F = bundled_mesh()
        np.savez({str(tmp_path / "bunny.npz")!r}, V=V, F=F)
        print(sorted(m for m in sys.modules if m.split(".")[0] in {OPTIONAL + ("generator",)!r}))
        """
    )
    r = _run([sys.executable, "-c", code], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip() == "[]", r.stdout
    got = np.load(tmp_path / "bunny.npz")
    lines = BUNNY_OBJ.read_text().splitlines()
    V = np.array([[float(x) for x in s.split()[1:4]] for s in lines if s.startswith("v ")])
    F = np.array([[int(x) - 1 for x in s.split()[1:4]] for s in lines if s.startswith("f ")])
    assert V.shape == (453, 3) and F.shape == (902, 3)  # as bclss_runtime.bundled documents
    assert got["V"].dtype == np.float64 and got["F"].dtype == np.int64
    assert np.array_equal(got["V"], V) and np.array_equal(got["F"], F)


@installed
@minimal
def test_info_reads_the_bunny(tmp_path):
    r = _run([BCLSS, "info", str(BUNNY_OBJ)], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    n_v, n_f = _obj_counts()
    assert f"vertices: {n_v}\n" in r.stdout and f"faces: {n_f}\n" in r.stdout, r.stdout


@installed
@no_matplotlib
@pytest.mark.parametrize("command", ["figure", "demo"])
def test_figure_commands_exit_2_with_the_install_command(tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()  # a usable output path: the missing package is the only fault
    argv = [BCLSS, "figure", str(BUNNY_OBJ), "-o", str(out / "f.png")] if command == "figure" \
        else [BCLSS, "demo", "-o", str(out)]
    r = _run(argv + ["--levels", "0"], tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "pip install 'bclss[figures]'" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert not list(out.glob("*.png"))  # no figure was written
