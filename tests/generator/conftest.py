"""The generator's tests need its extra (sympy, mpmath): on an install without it (CI's
minimal environment) the whole directory is left out of collection."""

import importlib.util

collect_ignore_glob = ["test_*.py"] if importlib.util.find_spec("sympy") is None else []
