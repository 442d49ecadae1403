"""The redesigned runtime reproduces the pre-redesign outputs on the bunny bit for bit
(on another CPU, outputs of BLAS products to rounding: ``CROSS_CPU``).

``tests/data/bunny_reference.npz`` holds the outputs of every public function written by
the runtime before the topology redesign (``tests/data/make_bunny_reference.py``, commit
1de5c4d). One deliberate change: ``correct_symmetric`` with more than one step now numbers
the vertices created after the first level as ``subdivide`` does (one refinement carried
down, index arithmetic) instead of by a fresh edge sort per level; for those the test
compares the positions as a set of rows, and checks the faces against ``subdivide``.

A second, later change: ``correct_optimize``'s default ``min_norm`` target searches theta' in
the chart's fundamental domain (it searched a grid fixed in absolute theta, which made the
result depend on the ring's labelling and orientation, by up to 3.7e-8 x size). Its targets
move by the search's resolution; those outputs are compared to it.
"""

from pathlib import Path

import numpy as np
import pytest

REF = Path(__file__).resolve().parent.parent / "data" / "bunny_reference.npz"


@pytest.fixture(scope="module")
def now():
    import sys

    sys.path.insert(0, str(REF.parent))
    try:
        from make_bunny_reference import reference_outputs
    finally:
        sys.path.pop(0)
    return reference_outputs()


@pytest.fixture(scope="module")
def ref():
    with np.load(REF) as data:
        return dict(data)


RETARGETED = {  # key -> tolerance, a few times the measured change (1.5e-8, 3.7e-7, 1.2e-7, 1.3e-6)
    "optimize_auto_V": 5e-8, "optimize_auto_h_target": 1.2e-6, "optimize_1_V": 4e-7, "optimize_1_h_target": 4e-6,
}

RENUMBERED = ("symmetric_b2_V", "symmetric_eps_V_head", "symmetric_eps_V_sha256", "symmetric_b2_F_sha256",
              "symmetric_eps_F_sha256")


CROSS_CPU = {  # key -> tolerance: the tangents come from BLAS products, whose kernels (and so
    # their rounding) depend on the CPU; on an AMD EPYC with AVX-512 (2026-12-24) the unit
    # normals differ from the reference machine's by at most 2.7e-15 (BCLSS) and 1.5e-15 (Loop)
    "limit_normals_bclss": 1e-14, "limit_normals_loop": 1e-14,
}


def test_same_names(now, ref):
    assert sorted(now) == sorted(ref)


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f" and b.dtype.kind == "f":
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)


def test_bit_identical_outputs(now, ref):
    differ = [k for k in ref if k not in RENUMBERED and k not in RETARGETED and k not in CROSS_CPU
              and not _same(now[k], ref[k])]
    assert not differ, differ


def test_outputs_from_blas_products_agree_to_rounding(now, ref):
    for key, tol in CROSS_CPU.items():
        np.testing.assert_allclose(now[key], ref[key], rtol=0, atol=tol, err_msg=key)


def test_retargeted_optimize_outputs_agree_to_the_search_resolution(now, ref):
    for key, tol in RETARGETED.items():
        np.testing.assert_allclose(now[key], ref[key], rtol=0, atol=tol, err_msg=key)
    for key in ("optimize_auto_vertex", "optimize_1_vertex", "optimize_auto_level", "optimize_1_level"):
        assert _same(now[key], ref[key]), key


def test_renumbered_symmetric_outputs_are_a_permutation(now, ref):
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.subdivision import subdivide
    from bclss_runtime.symmetric_correction import correct_symmetric

    V, F = bundled_mesh()
    a = np.asarray(now["symmetric_b2_V"])
    b = np.asarray(ref["symmetric_b2_V"])
    n0, n1 = V.shape[0], subdivide(V, F, 1)[0].shape[0]
    np.testing.assert_array_equal(a[:n0], b[:n0])  # level-0 vertices: bit for bit
    # level-1 vertices keep their ids; their level-2 vertex points sum the same ring from
    # another starting neighbour, so they agree to rounding (measured: 2.2e-16, 1 ulp)
    np.testing.assert_allclose(a[n0:n1], b[n0:n1], rtol=0, atol=4.5e-16)
    # the level-2 vertices: the same rows in another order
    sa = a[n1:][np.lexsort(a[n1:].T[::-1])]
    sb = b[n1:][np.lexsort(b[n1:].T[::-1])]
    np.testing.assert_allclose(sa, sb, rtol=0, atol=4.5e-16)
    res = correct_symmetric(V, F, a=0, b=2)
    np.testing.assert_array_equal(res.F, subdivide(V, F, 2)[1])
