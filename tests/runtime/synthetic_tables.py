"""Tables with shape-chart data for the runtime tests.

Until the shipped tables carry ``r_min``, ``r_max``, ``r_lo``, ``r_hi`` (checked with
``tables.has(7, "bclss", "r_lo")``), :func:`chart_tables` adds a stand-in built from the
paper's Table 1 (SPEC section 5): constant ``r_lo = r_min``, ``r_hi = r_max``, and the
chart that follows from them, for n = 5, 7..14. That stand-in is conservative (the true
chart is elliptic up to ``r_lo(theta) >= r_min``), so tests that need the *true* chart
(e.g. hybrid vertices against brute force) check :func:`has_shipped_chart`.
"""

from functools import lru_cache

import numpy as np

from bclss_runtime.table_file import Tables, load_tables, valence_group

TABLE1 = {
    5: (0.403, 0.485), 7: (0.404, 0.455), 8: (0.385, 0.474), 9: (0.368, 0.492),
    10: (0.353, 0.513), 11: (0.339, 0.536), 12: (0.326, 0.562), 13: (0.313, 0.593),
    14: (0.301, 0.631),
}


def has_shipped_chart(tables=None):
    tables = load_tables() if tables is None else tables
    return tables.has(7, "bclss", "r_lo")


@lru_cache(maxsize=1)
def chart_tables():
    """The shipped tables if they have charts, else the Table 1 stand-in."""
    base = load_tables()
    if has_shipped_chart(base):
        return base
    data = dict(base.read_all())
    T, R = 1440, 200
    theta = np.arange(T) * (2 * np.pi / T)
    chart_r = (np.arange(R) + 0.5) / R
    for n, (rmin, rmax) in TABLE1.items():
        g = valence_group(n, "bclss")
        row = np.where(chart_r < rmin, 2, np.where(chart_r > rmax, 0, 1)).astype(np.uint8)
        data.update({
            f"{g}/r_min": np.float64(rmin), f"{g}/r_max": np.float64(rmax),
            f"{g}/theta": theta, f"{g}/r_lo": np.full(T, rmin), f"{g}/r_hi": np.full(T, rmax),
            f"{g}/chart": np.repeat(row[:, None], 360, axis=1), f"{g}/chart_r": chart_r,
            f"{g}/chart_theta": (np.arange(360) + 0.5) * (2 * np.pi / 360),
            f"{g}/elliptic_everywhere": np.uint8(1), f"{g}/hyperbolic_everywhere": np.uint8(1),
            f"{g}/rows_monotone": np.uint8(1),
        })
    return Tables.from_datasets(data, dict(base.attrs), base.read_all_attributes(), base.path)
