"""Certified bounds: witnesses, box proofs, and their failure on false claims.

Truth used: the shipped tables' polished r_min / r_max (an independent sampled
computation, generator.shape_chart) must lie inside the proven enclosures; claims beyond
the true bound must be refuted; witnesses are re-evaluated in arb and in the float
curvature form (generator.shape_chart.curvature_form), and the signs must agree.
"""

import numpy as np
import pytest

from tests.conftest import FULL

from generator.certificates import CertificateError, check_leaves, check_tiling, decode, roots_for
from generator.certificate_tables import structure_witness
from generator.bound_certificates import certify_bound, d_at_arb
from generator.certify import prove
from generator.enclosures import patch_polynomials

# every BCLSS valence with a bound strictly inside (0, 1): r_min for n <= 24, r_max for n <= 18
CERTIFIED = [5] + list(range(7, 25))


def _float_D(n, scheme, tri, u, v, theta, r):
    from generator.eigenfunctions import ring_evaluator
    from generator.shape_chart import curvature_form

    ev = ring_evaluator(n, scheme)
    down = ev.tris[tri][0] == "down"
    x1, x2 = (1 - u, 1 - v) if down else (u, v)
    Q, _ = curvature_form(ev.evaluate([tri], [x1], [x2]))
    c = np.array([1 - r, r * np.cos(theta), r * np.sin(theta)])
    return float(c @ Q[0] @ c), float(np.abs(Q[0]).max())


@pytest.mark.parametrize("n", [22, 30])
def test_structure_witnesses_re_evaluate_with_the_claimed_sign(n, shipped_tables):
    at = np.asarray(shipped_tables.get(n, "bclss", "r_max_at"), dtype=float)
    assert float(shipped_tables.get(n, "bclss", "r_max")) == 1.0
    w = structure_witness(n, "bclss", at, "max")
    assert w is not None
    poly = patch_polynomials(n, "bclss")
    D = d_at_arb(poly, int(w[0]), w[1], w[2], w[3], 1.0)
    assert D > 0
    Df, scale = _float_D(n, "bclss", int(w[0]), w[1], w[2], w[3], 1.0)
    assert Df > 0 and abs(Df - float(D.mid())) < 1e-12 * scale
    if n >= 25:
        at0 = np.asarray(shipped_tables.get(n, "bclss", "r_min_at"), dtype=float)
        assert float(shipped_tables.get(n, "bclss", "r_min")) == 0.0
        w0 = structure_witness(n, "bclss", at0, "min")
        assert w0 is not None and d_at_arb(poly, int(w0[0]), w0[1], w0[2], 0.0, 0.0) < 0
    else:  # n = 22 has r_min > 0: no point with D < 0 at r = 0 where the table's r_min is attained
        assert float(shipped_tables.get(n, "bclss", "r_min")) > 0


def _check(n, scheme, kind, shipped_tables):
    name = f"r_{kind}"
    val = float(shipped_tables.get(n, scheme, name))
    at = np.asarray(shipped_tables.get(n, scheme, name + "_at"), dtype=float)
    c = certify_bound(n, scheme, kind, val, at)
    assert c.lower <= val <= c.upper
    assert c.upper - c.lower <= 1e-8
    return c


@pytest.mark.exhaustive
@pytest.mark.parametrize("kind", ["min", "max"])
@pytest.mark.parametrize("n", CERTIFIED if FULL else [5, 13])
def test_enclosures_contain_the_shipped_bounds(n, kind, shipped_tables):
    if kind == "max" and n > 18:
        assert float(shipped_tables.get(n, "bclss", "r_max")) == 1.0  # witnessed, no enclosure
        return
    _check(n, "bclss", kind, shipped_tables)


@pytest.mark.slow
@pytest.mark.parametrize("n,scheme,kind,expect", [
    (18, "bclss", "max", True),   # psi45_hyperbolic = 1 in the table
    (19, "bclss", "max", False),  # 0: the table's r_max = 1 witness has D > 0 at r = 1
    (24, "bclss", "min", True),   # psi3_elliptic = 1
    (25, "bclss", "min", False),  # 0: r_min = 0, a point with D < 0 at r = 0
    (40, "loop", "max", True),    # Loop's psi45_hyperbolic = 1 up to 64
])
def test_monotone_row_flags_proven_or_refuted_as_the_table_says(n, scheme, kind, expect, shipped_tables):
    flag = "psi3_elliptic" if kind == "min" else "psi45_hyperbolic"
    assert int(shipped_tables.get(n, scheme, flag)) == int(expect)  # the sampled generator's verdict
    res = prove(patch_polynomials(n, scheme), kind, 0.0, max_boxes=400_000)
    assert res.ok == expect, res.failure
    if not expect:
        assert "refuted" in res.failure  # a centre with the wrong sign, found at once
    else:
        leaves = decode(res.tree, roots_for(kind))
        assert len(leaves) == res.leaves
        check_leaves(patch_polynomials(n, scheme), leaves, kind, 0.0)
        if kind == "max":  # the same tree does not prove D < 0 on a range of r below 1
            with pytest.raises(CertificateError, match="not proven"):
                check_leaves(patch_polynomials(n, scheme), leaves, kind, 0.5)


@pytest.mark.slow
def test_a_claim_beyond_the_true_bound_is_refuted(shipped_tables):
    """T for an r just above the table's r_min: the box search finds the counterexample."""
    n = 5
    val = float(shipped_tables.get(n, "bclss", "r_min"))
    r = val + 1e-6
    res = prove(patch_polynomials(n, "bclss"), "min", r / (1 - r))
    assert not res.ok and "refuted" in res.failure


@pytest.fixture(scope="module")
def small_proof(shipped_tables):
    """A real certificate of n = 5's r_max (2 s)."""
    n = 5
    c = _check(n, "bclss", "max", shipped_tables)
    return c


@pytest.mark.slow
def test_a_perturbed_certificate_is_rejected(small_proof):
    poly = patch_polynomials(5, "bclss")
    roots = roots_for("max")
    leaves = decode(small_proof.proof.tree, roots)
    check_tiling(leaves, roots)
    check_leaves(poly, leaves, "max", small_proof.T)  # the genuine one passes
    # one box shrunk to its lower half: a gap
    shrunk = leaves.take(slice(None))
    shrunk.L = shrunk.L.copy()
    shrunk.i = shrunk.i.copy()
    k = len(shrunk) // 2
    shrunk.L[k, 0] += 1
    shrunk.i[k, 0] *= 2
    with pytest.raises(CertificateError, match="gap"):
        check_tiling(shrunk, roots)
    # the bound changed: a larger s-range (r_max claimed 1e-6 lower) fails on some box
    with pytest.raises(CertificateError, match="not proven"):
        r = small_proof.lower - 1e-6
        check_leaves(poly, leaves, "max", (1 - r) / r)
    # a damaged tree: one byte removed, or a leaf turned into a split
    with pytest.raises(CertificateError):
        decode(small_proof.proof.tree[:-1], roots)
    bad = small_proof.proof.tree.copy()
    bad[np.flatnonzero(bad == 0)[3]] = 1
    with pytest.raises(CertificateError):
        decode(bad, roots)


@pytest.mark.exhaustive
@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_characteristic_map_regular(scheme):
    valences = [5] + list(range(7, 65)) if FULL else [5, 7, 13, 64]
    for n in valences:
        poly = patch_polynomials(n, scheme)
        res = prove(poly, "jacobian", sign=1)
        assert res.ok, (n, res.failure)
        # and the opposite sign is refuted at once
        assert not prove(poly, "jacobian", sign=-1).ok
