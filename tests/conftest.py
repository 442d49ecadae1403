"""Shared fixtures and the size switch of the exhaustive checks.

``BCLSS_EXHAUSTIVE=full`` runs the tests marked ``exhaustive`` at full size (all
valences, fine charts); otherwise (CI) they run at a reduced size.

Fixtures for every test folder (runtime, parity, generator):

* ``shipped_tables`` / ``tables``: the shipped table file, loaded once per session;
  ``tables`` also checks that every supported valence (5, 7..64) carries its shape chart
  (the runtime tests rely on the true charts).
* ``bunny``: the bundled bunny ``(V, F)`` (453 vertices, 902 faces), read-only arrays
  shared by the session: a test that needs to change them copies them.
"""

import os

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


@pytest.fixture(scope="session", autouse=True)
def dask_scratch(tmp_path_factory):
    """Dask's workers keep their scratch space in the session's temporary folder, not in
    /tmp/dask-scratch-space (left behind with lock files after a run). Set in the
    environment, so the worker processes of a LocalCluster read it too."""
    old = os.environ.get("DASK_TEMPORARY_DIRECTORY")
    os.environ["DASK_TEMPORARY_DIRECTORY"] = str(tmp_path_factory.mktemp("dask"))
    try:
        import dask.config

        dask.config.refresh()
    except ImportError:  # a minimal install has no Dask
        pass
    yield
    if old is None:
        os.environ.pop("DASK_TEMPORARY_DIRECTORY", None)
    else:
        os.environ["DASK_TEMPORARY_DIRECTORY"] = old
