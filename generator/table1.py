"""Reproduction of the paper's Table 1 (BCLSS r_min / r_max for n = 5, 7..14).

SPEC section 5: the paper read its bounds off sampled charts and rounded to three
decimals; converged values agree with it to within 0.001.
"""

from dataclasses import dataclass

__all__ = ["PAPER_TABLE1", "Table1Row", "table1_from_scratch", "table1_from_tables", "format_table1", "format_certified_table1", "outward"]

PAPER_TABLE1 = {
    5: (0.403, 0.485), 7: (0.404, 0.455), 8: (0.385, 0.474), 9: (0.368, 0.492),
    10: (0.353, 0.513), 11: (0.339, 0.536), 12: (0.326, 0.562), 13: (0.313, 0.593),
    14: (0.301, 0.631),
}
"""Ginkel & Umlauf (2006), Table 1: valence -> (r_min, r_max)."""


@dataclass(frozen=True)
class Table1Row:
    n: int
    r_min: float
    r_max: float
    paper_r_min: float
    paper_r_max: float

    @property
    def d_min(self):
        return self.r_min - self.paper_r_min

    @property
    def d_max(self):
        return self.r_max - self.paper_r_max


def table1_from_scratch(valences=tuple(PAPER_TABLE1), k=16, progress=False):
    """Recompute the bounds from the stencils (no table file involved).

    Returns
    -------
    rows : list of Table1Row
    """
    from .build_tables import _progress
    from .eigenfunctions import refined_ring_net, ring_evaluator
    from .shape_chart import valence_chart

    ring_evaluator.cache_clear()
    refined_ring_net.cache_clear()
    rows = []
    for n in _progress(valences, progress, "table 1", len(valences)):
        c = valence_chart(n, "bclss", k=k, chart=False)
        rows.append(Table1Row(n, c.r_min, c.r_max, *PAPER_TABLE1[n]))
    return rows


def table1_from_tables(tables, valences=tuple(PAPER_TABLE1)):
    """Read the bounds from a loaded table file (:class:`bclss_runtime.table_file.Tables`)."""
    return [Table1Row(n, float(tables.get(n, "bclss", "r_min")), float(tables.get(n, "bclss", "r_max")),
                      *PAPER_TABLE1[n]) for n in valences]


def format_table1(rows):
    """Text table: ours, the paper's, and the differences."""
    lines = ["  n    r_min   paper   diff     r_max   paper   diff",
             "  --   ------  -----  -------   ------  -----  -------"]
    for r in rows:
        lines.append(f"  {r.n:2d}   {r.r_min:.5f}  {r.paper_r_min:.3f}  {r.d_min:+.4f}   "
                     f"{r.r_max:.5f}  {r.paper_r_max:.3f}  {r.d_max:+.4f}")
    worst = max(max(abs(r.d_min), abs(r.d_max)) for r in rows)
    lines.append(f"  largest |difference|: {worst:.4f} (paper values are rounded to 0.001 from sampled charts)")
    return "\n".join(lines)


def outward(lower, upper, digits=12):
    """``"[lower, upper]"`` with ``digits`` decimals, rounded outwards (the printed interval
    contains the stored one: rounding to nearest could cut off an end)."""
    from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal

    q = Decimal(1).scaleb(-digits)
    return (f"[{Decimal(float(lower)).quantize(q, rounding=ROUND_FLOOR)}, "
            f"{Decimal(float(upper)).quantize(q, rounding=ROUND_CEILING)}]")


def format_certified_table1(tables, valences=(5,) + tuple(range(7, 25))):
    """Proven enclosures of r_min / r_max (bclss-tables certify) beside the paper's values
    (n = 5, 7..14; r_max = 1 for n >= 19, where a witness proves it), then Loop's for n = 5,
    7..24 where the file holds them (``certify --loop-bounds``).

    Raises
    ------
    bclss_runtime.errors.TableError
        The file holds no certificates.
    """
    from bclss_runtime.errors import TableError

    def enclosure(n, scheme, bound):
        p = f"bclss/certificates/valence_{n:02d}/{scheme}"
        if tables.has_dataset(f"{p}/{bound}"):
            return outward(*(float(x) for x in tables.dataset(f"{p}/{bound}")))
        if bound == "r_max" and tables.has_dataset(f"{p}/r_max_one_witness"):
            return f"{'1 (witness: D > 0 at r = 1)':<32}"
        return None

    bar = "-" * 32
    lines = [f"  n   {'r_min proven enclosure':<32}  paper   {'r_max proven enclosure':<32}  paper",
             f"  --  {bar}  -----   {bar}  -----"]
    for n in valences:
        lo, hi = enclosure(n, "bclss", "r_min"), enclosure(n, "bclss", "r_max")
        if lo is None or hi is None:
            continue
        pm, px = PAPER_TABLE1.get(n, (None, None))
        fmt = (lambda x: f"{x:.3f}") if pm is not None else (lambda x: "  -  ")
        lines.append(f"  {n:2d}  {lo}  {fmt(pm)}   {hi}  {fmt(px)}")
    if len(lines) == 2:
        raise TableError(f"{tables.path} holds no certificates: run bclss-tables certify")
    loop = [f"  {n:2d}  {lo}          {hi}" for n in (5,) + tuple(range(7, 25))
            if (lo := enclosure(n, "loop", "r_min")) is not None and (hi := enclosure(n, "loop", "r_max")) is not None]
    if loop:
        lines += ["", "  Loop, for comparison (one ring; not in the paper's table):"] + loop
    lines.append("  (enclosures proven by interval arithmetic, printed rounded outwards; verify with "
                 "bclss-tables verify-certificates)")
    return "\n".join(lines)
