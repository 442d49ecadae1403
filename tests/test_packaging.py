"""A built wheel carries the tables and a runtime that never imports sympy."""

import os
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


def _requirement_dirs(wheel):
    """Directories the running interpreter imports ``wheel``'s requirements from.

    The wheel's ``Requires-Dist`` (extras left out, markers evaluated here), followed
    through each requirement's own requirements; each distribution's directory as
    ``importlib.metadata`` finds it, so a venv, a plain interpreter's site-packages and a
    ``PYTHONPATH`` directory (``pip install --target``) all work.
    """
    import email
    import importlib.metadata as md
    import zipfile

    from packaging.requirements import Requirement

    with zipfile.ZipFile(wheel) as z:
        meta = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        todo = email.message_from_bytes(z.read(meta)).get_all("Requires-Dist") or []
    seen, dirs = set(), []
    while todo:
        req = Requirement(todo.pop())
        if (req.marker is not None and not req.marker.evaluate({"extra": ""})) or req.name.lower() in seen:
            continue
        seen.add(req.name.lower())
        dist = md.distribution(req.name)
        d = str(Path(dist.locate_file("")).resolve())
        if d not in dirs:
            dirs.append(d)
        todo += dist.requires or []
    return seen, dirs


@pytest.mark.slow
def test_wheel_installs_and_loads_tables_elsewhere(tmp_path):
    """The wheel, installed into a venv that sees none of the checkout: its
    requirements come from the running environment through a ``.pth`` file, which
    ``site`` appends after the venv's own site-packages, so the wheel's copy of
    ``bclss_runtime`` wins over any other (an editable install's ``.pth`` is not read)."""
    pytest.importorskip("build")
    pytest.importorskip("hatchling")  # --no-isolation builds with the installed backend
    dist = tmp_path / "dist"
    r = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    wheel = next(dist.glob("bclss-*.whl"))
    names, dep_dirs = _requirement_dirs(wheel)
    assert {"numpy", "scipy", "h5py"} <= names, names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)  # no system site-packages
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    r = subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--force-reinstall", str(wheel)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          capture_output=True, text=True, env=env, check=True).stdout.strip()
    (Path(site) / "bclss_test_requirements.pth").write_text("".join(d + "\n" for d in dep_dirs))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = textwrap.dedent(
        f"""
        import sys
        from pathlib import Path
        import bclss_runtime, numpy, scipy, h5py
        from bclss_runtime.table_file import load_tables, default_table_path
        t = load_tables()
        site = Path({site!r}).resolve()
        assert site in Path(bclss_runtime.__file__).resolve().parents, bclss_runtime.__file__
        assert site in default_table_path().resolve().parents, default_table_path()
        assert site not in Path(numpy.__file__).resolve().parents  # from the running environment
        checkout = [m for m, mod in list(sys.modules.items())
                    if Path({str(ROOT)!r}) in Path(getattr(mod, "__file__", None) or "/").resolve().parents]
        assert not checkout, checkout
        assert 7 in t.valences("bclss")
        assert "sympy" not in sys.modules and "generator" not in sys.modules
        print("ok", default_table_path())
        """
    )
    r = subprocess.run([str(py), "-c", code], capture_output=True, text=True, cwd=elsewhere, env=env)
    assert r.returncode == 0 and "ok" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([str(venv / "bin" / "bclss"), "info"], capture_output=True, text=True, cwd=elsewhere, env=env)
    assert r.returncode == 0 and r.stdout.strip(), r.stdout + r.stderr  # the console script


@pytest.mark.slow
def test_sdist_carries_license_docs_and_tables(tmp_path):
    pytest.importorskip("build")
    pytest.importorskip("hatchling")
    import tarfile

    r = subprocess.run([sys.executable, "-m", "build", "--sdist", "--no-isolation", "--outdir", str(tmp_path), str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    with tarfile.open(next(tmp_path.glob("bclss-*.tar.gz"))) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    wanted = {"LICENSE", "README.md", "pyproject.toml", "tables/bclss_tables.h5", "bclss_runtime/data/bunny.obj"}
    wanted |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*") if p.is_file()}
    assert wanted <= names, sorted(wanted - names)
