"""bclss_runtime.correction_report: what the chart of a valence can guarantee, from the
stored r_min / r_max, and the reason given for an uncorrectable vertex (a UV sphere's pole)."""

import numpy as np
import pytest

from bclss_runtime.chart_bounds import chart_bounds
from bclss_runtime.correction import correct_mesh
from bclss_runtime.correction_report import valence_note


@pytest.mark.parametrize("n", [5, 7, 18, 19, 24, 25, 32, 64])
def test_valence_note_follows_the_stored_bounds(tables, n):
    cb = chart_bounds(tables, n)
    note = valence_note(cb)
    no_ell, no_hyp = float(tables.get(n, "bclss", "r_min")) <= 0, float(tables.get(n, "bclss", "r_max")) >= 1
    assert (note == "") == (not no_ell and not no_hyp)
    assert ("neither" in note) == (no_ell and no_hyp) and (f"valence {n}" in note) == bool(note)
    assert (no_hyp, no_ell) == (n >= 19, n >= 25)  # the tables' record (docs/classification.md)


def _uv_sphere(longitudes, bands=16):
    th = np.linspace(0, np.pi, bands + 1)[1:-1]
    ph = 2 * np.pi * np.arange(longitudes) / longitudes
    V = [[0, 0, 1]] + [[np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)] for t in th for p in ph] + [[0, 0, -1]]
    F, ring = [], lambda i, j: 1 + i * longitudes + j % longitudes  # noqa: E731
    for j in range(longitudes):
        F.append([0, ring(0, j), ring(0, j + 1)])
        F.append([len(V) - 1, ring(bands - 2, j + 1), ring(bands - 2, j)])
        for i in range(bands - 2):
            F += [[ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)], [ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]]
    return np.array(V, float), np.array(F)


@pytest.mark.parametrize("method", ["symmetric", "optimize"])
def test_a_valence_32_pole_is_uncorrectable_with_the_valence_as_reason(tables, method):
    V, F = _uv_sphere(32)
    res = correct_mesh(V, F, method=method, tables=tables)
    poles = {0, len(V) - 1}
    assert poles <= {int(v) for v in res.uncorrectable}
    for v, why in zip(res.uncorrectable, res.uncorrectable_reason):
        if int(v) in poles:
            assert "valence 32" in why and "neither" in why
