"""Shared fixtures and the size switch of the exhaustive checks.

``BCLSS_EXHAUSTIVE=full`` runs the tests marked ``exhaustive`` at full size (all
valences, fine charts); otherwise (CI) they run at a reduced size.

Fixtures for every test folder (runtime, parity, generator):

* ``shipped_tables`` / ``tables``: the shipped table file, loaded once per session;
  ``tables`` also checks that every supported valence (5, 7..64) carries its shape chart
  (the runtime tests rely on the true charts).
* ``bunny``: the bundled bunny ``(V, F)`` (453 vertices, 902 faces), read-only arrays
  shared by the session: a test that needs to change them copies them.
* ``dask_scratch`` (autouse): Dask's scratch space and the child processes' temporary
  folder inside the session's temporary folder; the run fails at its end if a process
  ignored them (``pytest_sessionfinish``).
"""

import os
import sys
import tempfile

import pytest

FULL = os.environ.get("BCLSS_EXHAUSTIVE", "").lower() == "full"


@pytest.fixture(scope="session")
def shipped_tables():
    from bclss_runtime.table_file import load_tables

    return load_tables()


@pytest.fixture(scope="session")
def tables():
    from tests.runtime.synthetic_tables import chart_tables

    return chart_tables()


@pytest.fixture(scope="session")
def bunny():
    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh()
    V.setflags(write=False)
    F.setflags(write=False)
    return V, F


_SCRATCH = {}
"""The session's scratch folders (``dask_scratch``), for the check at the session's end."""


@pytest.fixture(scope="session", autouse=True)
def dask_scratch(tmp_path_factory):
    """Dask's scratch space, and the temporary folder of every child process, in the
    session's temporary folder.

    ``DASK_TEMPORARY_DIRECTORY`` (and Dask's configuration in this process) points Dask's
    schedulers, nannies and workers, in this process or in any child (a LocalCluster's
    workers, ``dask scheduler`` / ``dask worker`` subprocesses), at ``scratch/dask``
    instead of ``/tmp/dask-scratch-space``. ``TMPDIR`` sends whatever a child process
    would put in the system's temporary folder to ``scratch/tmp`` (this process keeps its
    own: :func:`tempfile.gettempdir` is cached before it is set). Neither is restored at
    the end: restoring left a window in which a process still starting or shutting down
    could fall back to ``/tmp``; the variables end with this process.
    :func:`pytest_sessionfinish` fails the run if Dask's scratch space turns up in
    ``scratch/tmp`` (a process that ignored the setting) or the setting changed.
    """
    tempfile.gettempdir()  # this process's choice, cached before TMPDIR changes
    base = tmp_path_factory.mktemp("scratch")
    _SCRATCH.update(dask=base / "dask", tmp=base / "tmp")
    for folder in _SCRATCH.values():
        folder.mkdir()
    os.environ["DASK_TEMPORARY_DIRECTORY"] = str(_SCRATCH["dask"])
    os.environ["TMPDIR"] = str(_SCRATCH["tmp"])
    try:
        import dask.config

        dask.config.refresh()
    except ImportError:  # a minimal install has no Dask
        pass


def scratch_leaks():
    """What the session's processes put where :func:`dask_scratch` says they must not."""
    if not _SCRATCH:
        return []
    leaks = []
    stray = _SCRATCH["tmp"] / "dask-scratch-space"
    if stray.exists():
        leaks.append(f"{stray}: a child process kept Dask's scratch space in its temporary folder "
                     f"({sorted(p.name for p in stray.iterdir())}); without the session's TMPDIR "
                     f"it would have been /tmp/dask-scratch-space")
    if "dask" in sys.modules:
        import dask.config

        where = dask.config.get("temporary-directory", None)
        if where != str(_SCRATCH["dask"]):
            leaks.append(f"Dask's temporary-directory in the test process is {where!r}, not {_SCRATCH['dask']}")
    return leaks


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if :func:`scratch_leaks` finds anything."""
    leaks = scratch_leaks()
    if leaks:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.ensure_newline()
            reporter.write_sep("=", "scratch leaks (tests/conftest.py: dask_scratch)", red=True)
        for line in leaks:
            if reporter is not None:
                reporter.write_line(f"SCRATCH LEAK: {line}", red=True)
            else:
                print(f"SCRATCH LEAK: {line}", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
