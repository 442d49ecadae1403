"""Shared fixtures and the size switch of the exhaustive checks.

``BCLSS_EXHAUSTIVE=full`` runs the tests marked ``exhaustive`` at full size (all
valences, fine charts); otherwise (CI) they run at a reduced size.
"""

import os

import pytest

FULL = os.environ.get("BCLSS_EXHAUSTIVE", "").lower() == "full"


@pytest.fixture(scope="session")
def shipped_tables():
    from bclss_runtime.table_file import load_tables

    return load_tables()
