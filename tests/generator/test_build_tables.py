"""generator.build_tables, eigen_tables, chart_tables: one valence's datasets against the
shipped tables (written by the same generator: the closed-form parts bit for bit, the float64
chart part to a few ulps) and Loop's closed forms."""

import numpy as np
import pytest

from bclss_runtime.table_file import load_tables
from generator.build_tables import valence_datasets, worker_pool
from generator.chart_tables import CHART_VALENCES, box_spline_datasets, chart_datasets
from generator.cli import default_output
from generator.eigen_tables import eigen_datasets


def _value(entry):
    """A dataset entry is (array, attributes) or the array."""
    return entry[0] if isinstance(entry, tuple) else entry


@pytest.fixture(scope="module")
def shipped():
    return load_tables()


def test_valence_datasets_without_charts_equal_the_shipped_ones(shipped):
    data, evidence = valence_datasets(5, charts=False)
    assert evidence == {}
    assert {p.split("/")[2] for p in data} == {"bclss", "loop"}
    for path, value in data.items():
        scheme, name = path.split("/")[2], "/".join(path.split("/")[3:])
        np.testing.assert_array_equal(_value(value), shipped.get(5, scheme, name), err_msg=path)


def test_eigen_datasets_loop_weights(shipped):
    d = eigen_datasets(7, "loop")
    lam = 3 / 8 + np.cos(2 * np.pi / 7) / 4
    # Loop's beta = (5/8 - lambda^2)/n; measured: 0 (1 ulp of room)
    np.testing.assert_allclose(float(_value(d["beta"])), (5 / 8 - lam**2) / 7, rtol=4e-16)
    np.testing.assert_array_equal(_value(d["W"]), shipped.get(7, "loop", "W"))


def test_chart_datasets_equal_the_shipped_chart(shipped):
    data, evidence = chart_datasets(5, "bclss")
    np.testing.assert_array_equal(_value(data["chart"]), shipped.get(5, "bclss", "chart"))
    # The chart part is float64 sampling plus an SLSQP polish (finite-difference gradients), so
    # it is reproducible to rounding only on the CPU that wrote the file: regenerated on an
    # AMD EPYC with AVX-512 (2026-12-24), r_max of n = 5 came out 3.4e-15 (7e-15 relative) off,
    # the rest bit for bit. 2e-14 is six times that; the tables claim 2e-12 (convergence).
    for name in ("r_min", "r_max", "r_lo", "r_hi"):
        np.testing.assert_allclose(_value(data[name]), shipped.get(5, "bclss", name), rtol=0, atol=2e-14,
                                   err_msg=name)
    assert abs(evidence["r_min_convergence"]) < 2e-12  # the README: two resolutions agree to < 2e-12


def test_box_spline_datasets_equal_the_shipped_ones(shipped):
    for path, value in box_spline_datasets().items():
        np.testing.assert_array_equal(_value(value), shipped.dataset(path), err_msg=path)


def test_chart_valences_and_default_output():
    assert CHART_VALENCES([3, 4, 5, 6, 7, 8, 64]) == [5, 7, 8, 64]
    assert default_output().name == "bclss_tables.h5" and default_output().parent.name == "tables"
    assert default_output().parent.parent.joinpath("generator", "cli.py").is_file()


def test_worker_pool_runs_single_threaded_workers():
    with worker_pool(2) as pool:
        got = list(pool.map(abs, [-3, 4, -5]))
    assert got == [3, 4, 5]
