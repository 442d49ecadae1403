"""What a correction reports about the vertices it could not correct.

Both correctors (:mod:`bclss_runtime.symmetric_correction`,
:mod:`bclss_runtime.local_optimisation`) leave a hybrid vertex as it is when no target
class is reachable within the safety margin, and say why with
:func:`uncorrectable_reasons`. The usual cause is the valence: for the BCLSS the pure
psi4/psi5 combinations stop being hyperbolic on the whole ring from n = 19 (r_max = 1,
no hyperbolic guarantee at some angles), and psi3 alone stops being elliptic from n = 25
(r_min = 0), so from n = 25 some angles have neither guarantee and a vertex there cannot
be corrected by changing d3..d5 (docs/classification.md). A UV sphere's poles (valence
32) are the common case: a convex surface, reported "hybrid, uncorrectable".
"""

import numpy as np


__all__ = ["uncorrectable_reasons", "valence_note"]


def valence_note(bounds):
    """What the chart of one valence can guarantee, as a clause (empty if both classes can)."""
    no_ell = bounds.r_min <= 0.0
    no_hyp = bounds.r_max >= 1.0
    if no_ell and no_hyp:
        return (f"for valence {bounds.n} the BCLSS chart has angles with neither an elliptic nor a "
                "hyperbolic guarantee (n >= 25: r_min = 0 and r_max = 1)")
    if no_hyp:
        return (f"for valence {bounds.n} the BCLSS chart has angles without a hyperbolic guarantee "
                "(n >= 19: r_max = 1)")
    if no_ell:
        return f"for valence {bounds.n} the BCLSS chart has angles without an elliptic guarantee (r_min = 0)"
    return ""


def uncorrectable_reasons(cls, rows, tables, margin, bounds="chart"):
    """Why each listed hybrid vertex has no reachable target.

    Parameters
    ----------
    cls : Classification
    rows : (u,) int array
        Rows of ``cls`` that were left uncorrected.
    tables : Tables
    margin : float
        The safety margin in r the corrector used.
    bounds : {"chart", "chart_free"}

    Returns
    -------
    reasons : (u,) object array of str
    """
    rows = np.asarray(rows, dtype=np.int64)
    out = np.empty(rows.size, dtype=object)
    for i, row in enumerate(rows):
        n = int(cls.valence[row])
        h3, theta = float(cls.h[row, 0]), float(cls.theta[row])
        b = tables.chart_bounds(n)
        if not h3 > 0:
            out[i] = f"valence {n}: h3 = 0 (no quadratic part along the normal to scale)"
            continue
        if bounds == "chart":
            r_lo = float(b.r_lo_at(np.array([theta]))[0])
            r_hi = float(b.r_hi_at(np.array([theta]))[0])
            where = f"valence {n} at theta = {np.degrees(theta):.1f} deg: the chart boundaries there are"
        else:
            r_lo, r_hi = b.r_min, b.r_max
            where = f"valence {n}: the chart-free bounds are"
        parts = [f"{where} r_lo = {r_lo:.3g}, r_hi = {r_hi:.3g}, leaving no elliptic (r < r_lo - {margin:g}) "
                 f"and no hyperbolic (r > r_hi + {margin:g}) target"]
        note = valence_note(b)
        if note:
            parts.append(note)
        parts.append("no correction of d3..d5 makes it elliptic or hyperbolic")
        out[i] = "; ".join(parts)
    return out
