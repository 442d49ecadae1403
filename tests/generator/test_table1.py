"""generator.table1: Table 1 read from the tables, against the paper's printed values."""

import numpy as np

from bclss_runtime.table_file import load_tables
from generator.table1 import PAPER_TABLE1, Table1Row, format_table1, table1_from_tables

# Ginkel & Umlauf (2006), Table 1, typed in from the paper (independent of PAPER_TABLE1)
PAPER = {5: (0.403, 0.485), 7: (0.404, 0.455), 8: (0.385, 0.474), 9: (0.368, 0.492), 10: (0.353, 0.513),
         11: (0.339, 0.536), 12: (0.326, 0.562), 13: (0.313, 0.593), 14: (0.301, 0.631)}


def test_table1_from_tables_and_its_text():
    tables = load_tables()
    rows = table1_from_tables(tables)
    assert [r.n for r in rows] == sorted(PAPER) and all(isinstance(r, Table1Row) for r in rows)
    for r in rows:
        assert (r.paper_r_min, r.paper_r_max) == PAPER[r.n] == tuple(PAPER_TABLE1[r.n])
        assert r.r_min == float(tables.get(r.n, "bclss", "r_min")) and r.r_max == float(tables.get(r.n, "bclss", "r_max"))
        # the paper read its values off charts and rounded to 0.001: measured 0.00094 at most
        assert abs(r.r_min - r.paper_r_min) < 0.001 and abs(r.r_max - r.paper_r_max) < 0.001
    text = format_table1(rows)
    for r in rows:
        line = next(ln for ln in text.splitlines() if ln.split()[:1] == [str(r.n)])
        assert f"{r.r_min:.5f}" in line and f"{r.r_max:.5f}" in line and f"{r.r_min - r.paper_r_min:+.4f}" in line


def test_printed_enclosures_are_rounded_outwards():
    """outward() against exact decimal expansions: the printed interval contains the stored floats,
    and is at most one unit of the last printed digit wider at each end."""
    from decimal import Decimal

    from generator.table1 import outward

    rng = np.random.default_rng(5)
    for lo in rng.uniform(0, 1, 500):
        hi = lo + 4e-9
        a, b = (Decimal(x) for x in outward(lo, hi)[1:-1].split(", "))
        assert a <= Decimal(float(lo)) and Decimal(float(hi)) <= b
        assert Decimal(float(lo)) - a < Decimal("1e-12") and b - Decimal(float(hi)) < Decimal("1e-12")
    # the shipped Loop r_min of n = 7, 3.4e-13 above the printed 12 decimals when rounded to nearest
    assert outward(0.355309276063, 0.35530928006344475) == "[0.355309276063, 0.355309280064]"


def test_certified_table1_rows_hold_the_tables_values_beside_the_paper():
    """format_certified_table1 on the shipped file: one row per n = 5, 7..24, each printed
    enclosure (rounded outwards) holding the table's sampled r_min / r_max, the paper's value
    beside n <= 14, r_max = 1 by a witness from n = 19 on."""
    from generator.table1 import format_certified_table1

    tables = load_tables()
    text = format_certified_table1(tables).split("Loop, for comparison")[0]
    rows = [ln for ln in text.splitlines() if ln.strip()[:1].isdigit()]
    assert [int(r.split()[0]) for r in rows] == [5] + list(range(7, 25))
    for row in rows:
        n = int(row.split()[0])
        parts = row.replace("[", " ").replace("]", " ").replace(",", " ").split()
        assert float(parts[1]) <= float(tables.get(n, "bclss", "r_min")) <= float(parts[2]), n
        if n <= 14:
            assert (float(parts[3]), float(parts[6])) == PAPER[n]
        if n <= 18:
            lo, hi = float(parts[-3]), float(parts[-2])  # the r_max enclosure, before the paper column
            assert lo <= float(tables.get(n, "bclss", "r_max")) <= hi, n
        else:
            assert "1 (witness: D > 0 at r = 1)" in row and float(tables.get(n, "bclss", "r_max")) == 1.0
