"""A built wheel carries the tables and a runtime that never imports sympy."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_runtime_does_not_import_sympy_or_generator():
    # every runtime module, imported; optional libraries (matplotlib, meshio) stay lazy
    code = "import sys, pkgutil, importlib, bclss_runtime; " \
           "mods = [m.name for m in pkgutil.iter_modules(bclss_runtime.__path__)]; " \
           "[importlib.import_module('bclss_runtime.' + m) for m in mods]; " \
           "bclss_runtime.load_tables(); assert len(mods) > 15, mods; " \
           "bad = [m for m in sys.modules if m.split('.')[0] in ('sympy', 'generator', 'matplotlib', 'meshio', 'mpmath')]; " \
           "print(bad); sys.exit(1 if bad else 0)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.slow
def test_wheel_installs_and_loads_tables_elsewhere(tmp_path):
    dist = tmp_path / "dist"
    r = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    wheel = next(dist.glob("bclss-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    py = venv / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--force-reinstall", str(wheel)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = textwrap.dedent(
        """
        import sys, bclss_runtime
        from bclss_runtime.table_file import load_tables, default_table_path
        t = load_tables()
        assert "site-packages" in bclss_runtime.__file__, bclss_runtime.__file__
        assert "site-packages" in str(default_table_path()), default_table_path()
        assert 7 in t.valences("bclss")
        assert "sympy" not in sys.modules
        print("ok", default_table_path())
        """
    )
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=elsewhere)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr
