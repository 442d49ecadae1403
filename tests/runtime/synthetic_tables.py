"""Table variants for the runtime tests.

:func:`chart_tables` is the shipped file, checked to carry the shape-chart data of every
supported valence (the runtime tests rely on the true charts, never on a stand-in).
:func:`chart_free_tables` is the shipped file without its chart part, as
``bclss-tables generate --no-charts`` writes it.
"""

from functools import lru_cache

from bclss_runtime.chart_bounds import has_chart
from bclss_runtime.table_file import Tables, load_tables

CHART_DATASETS = (
    "r_min", "r_max", "r_min_at", "r_max_at", "theta", "r_lo", "r_hi", "chart", "chart_r",
    "chart_theta", "characteristic_map_regular", "psi3_elliptic", "psi45_hyperbolic",
    "rows_monotone", "elliptic_everywhere", "hyperbolic_everywhere",
)
"""Per-valence datasets of the chart part (tables/SCHEMA.md); ``--no-charts`` omits them."""


@lru_cache(maxsize=1)
def chart_tables():
    """The shipped tables; AssertionError if a valence 5, 7..64 lacks its chart."""
    tables = load_tables()
    missing = [n for n in [5, *range(7, 65)] if not has_chart(tables, n)]
    assert not missing, f"shipped tables have no chart for valences {missing}"
    return tables


@lru_cache(maxsize=1)
def chart_free_tables():
    """The shipped tables without the chart part (datasets, box spline, chart root attributes)."""
    base = load_tables()
    data = {k: v for k, v in base.read_all().items()
            if k.rsplit("/", 1)[-1] not in CHART_DATASETS and not k.startswith("bclss/box_spline/")}
    attrs = {k: v for k, v in base.attrs.items() if k != "chart_valences" and not k.startswith("max_")}
    dattrs = {k: v for k, v in base.read_all_attributes().items() if k in data}
    return Tables.from_datasets(data, attrs, dattrs, base.path)
