"""Hypothesis profiles and the run tally of the fuzz suite.

``fuzz-ci`` (default): few examples per test, derandomized (the same cases every run,
no flaky CI), no shrinking, no example database (nothing written into the repository).
``fuzz-full`` (``BCLSS_FUZZ=full``): hundreds of examples per test (``BCLSS_FUZZ_EXAMPLES``,
default 150), random; its example database lives in the system temp folder, never in the
repository. Shrinking (up to minutes per failing test, every step a child process) only
with ``BCLSS_FUZZ_SHRINK=1``: the defect messages say what is wrong without it.

The profiles are applied by decorating the tests with ``strategies.FUZZ``, not loaded
globally, so the other test modules keep their own hypothesis settings. Hypothesis also
writes a cache (``.hypothesis/constants``) whatever the database: its storage folder is
moved to the system temp folder (for the whole session, unless
``HYPOTHESIS_STORAGE_DIRECTORY`` says otherwise), so that no run leaves files in the
repository.
"""

import json
import os
import tempfile

try:
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.configuration import set_hypothesis_home_dir
    from hypothesis.database import DirectoryBasedExampleDatabase
except ImportError:  # minimal install: the fuzz suite needs hypothesis (the test extra)
    collect_ignore_glob = ["test_*.py"]
else:
    if not os.environ.get("HYPOTHESIS_STORAGE_DIRECTORY"):
        set_hypothesis_home_dir(os.path.join(tempfile.gettempdir(), "bclss-hypothesis"))
    _checks = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
               HealthCheck.large_base_example]
    # no shrinking in CI: a failing case is reported as drawn (the message says what is wrong),
    # so an open defect costs seconds, not minutes of shrinking
    settings.register_profile("fuzz-ci", max_examples=6, deadline=None, derandomize=True, database=None,
                              phases=(Phase.explicit, Phase.generate), suppress_health_check=_checks,
                              print_blob=True)
    _phases = tuple(Phase) if os.environ.get("BCLSS_FUZZ_SHRINK") else (Phase.explicit, Phase.reuse,
                                                                        Phase.generate, Phase.target)
    settings.register_profile(
        "fuzz-full", max_examples=int(os.environ.get("BCLSS_FUZZ_EXAMPLES", "150")), deadline=None,
        database=DirectoryBasedExampleDatabase(os.path.join(tempfile.gettempdir(), "bclss-fuzz-hypothesis")),
        phases=_phases, suppress_health_check=_checks, print_blob=True)


def pytest_terminal_summary(terminalreporter):
    try:
        from tests.fuzz.invariants import TALLY
    except ImportError:
        return
    if not TALLY["cases"]:
        return
    tr = terminalreporter
    tr.section("bclss fuzz tally")
    tr.write_line(f"cases: {TALLY['cases']}, typed errors: {TALLY['typed_errors']}, "
                  f"correct results: {TALLY['correct_results']}, defect hits: "
                  f"{sum(d['count'] for d in TALLY['defects'].values())} "
                  f"({len(TALLY['defects'])} distinct)")
    for key, entry in sorted(TALLY["defects"].items()):
        tr.write_line(f"  [{key}] x{entry['count']}: {entry['example'].splitlines()[0][:300]}")
    path = os.environ.get("BCLSS_FUZZ_REPORT")
    if path:
        with open(path, "w") as fh:
            json.dump(TALLY, fh, indent=1)
