"""Parity tests: the runtime against the generator (its exact or 40-digit references).

They need the generator's extra (sympy, mpmath): on an install without it (CI's minimal
environment, a plain ``pip install bclss``) the whole folder is left out of collection,
as tests/generator is, so the runtime's own tests run there and nothing here errors.
"""

import importlib.util

collect_ignore_glob = ([] if all(importlib.util.find_spec(m) is not None for m in ("sympy", "mpmath"))
                       else ["test_*.py"])
