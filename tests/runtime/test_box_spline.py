"""The numeric box-spline evaluator (bclss_runtime.box_spline) on the shipped coefficients:
identities of the box spline (partition of unity, the limit stencil at the corners, the
down-triangle mapping), input checks, and no sympy at import. Against the generator's exact
basis: tests/parity/test_box_spline.py."""

import subprocess
import sys

import numpy as np
import pytest

from bclss_runtime import TableError
from bclss_runtime import box_spline as rt


@pytest.fixture(scope="module")
def coeffs(tables):
    return np.array(tables.dataset("bclss/box_spline/coefficients"))


def test_partition_of_unity_numeric(coeffs):
    g = np.linspace(0.0, 1.0, 11)
    uu, vv = np.meshgrid(g, g)
    keep = (uu + vv) <= 1
    B = rt.evaluate_basis(coeffs, uu[keep], vv[keep])
    np.testing.assert_allclose(B[0].sum(axis=1), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(B[1:].sum(axis=2), 0.0, rtol=0, atol=1e-13)
    assert B[0].min() >= -1e-15


def test_corner_values_are_the_limit_stencil(coeffs):
    B = rt.evaluate_basis(coeffs, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])[0]
    index = {tuple(o): k for k, o in enumerate(rt.OFFSETS.tolist())}
    neighbours = [(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)]
    for row, corner in zip(B, [(0, 0), (1, 0), (0, 1)]):
        expected = np.zeros(12)
        expected[index[corner]] = 0.5
        for d in neighbours:
            expected[index[(corner[0] + d[0], corner[1] + d[1])]] = 1 / 12
        np.testing.assert_allclose(row, expected, rtol=0, atol=1e-15)


def _cubic_reference():
    """A cubic f (Cartesian), and g = f + h^2/8 Lap f as a function of lattice coordinates."""
    sp = pytest.importorskip("sympy")  # exact derivatives of the reference cubic
    X, Y, a, c = sp.symbols("X Y a c")
    h = sp.Rational(3, 10)
    f = 1 - 2 * X + X * Y + 3 * Y**2 - X**3 / 2 + 2 * X**2 * Y - Y**3
    g = f + h**2 / 8 * (sp.diff(f, X, 2) + sp.diff(f, Y, 2))
    cart = {X: h * (a + c / 2), Y: h * sp.sqrt(3) / 2 * c}
    f_lat = sp.lambdify((a, c), f.subs(cart, simultaneous=True), "numpy")
    g_lat = g.subs(cart, simultaneous=True)
    g_derivs = [sp.lambdify((a, c), sp.diff(g_lat, a, i, c, j), "numpy") for i, j in rt.DERIVATIVES]
    return f_lat, g_derivs


def test_down_triangle_mapping_and_derivative_signs(coeffs):
    # data from a cubic: every patch (up or down) equals g = f + h^2/8 Lap f, so the
    # down-triangle rule u = 1 - x1, v = 1 - x2, d/dx = -d/du, d2 unchanged must give
    # g and its lattice derivatives at points of the down triangle (1,0),(1,1),(0,1).
    f_lat, g_derivs = _cubic_reference()
    rng = np.random.default_rng(7)
    s = rng.random((30, 2))
    s = s[s.sum(axis=1) <= 1]
    xs1, xs2 = 1.0 - s[:, 0], 1.0 - s[:, 1]  # points of the down triangle
    net = rt.down_triangle_offsets()
    P = f_lat(net[:, 0].astype(float), net[:, 1].astype(float))
    B = rt.evaluate_basis(coeffs, 1.0 - xs1, 1.0 - xs2)
    sign = np.array([1, -1, -1, 1, 1, 1], dtype=float)
    got = sign[:, None] * (B @ P)
    for r in range(6):
        want = np.broadcast_to(g_derivs[r](xs1, xs2), xs1.shape)
        np.testing.assert_allclose(got[r], want, rtol=0, atol=1e-13)
    # and the same on the up triangle itself
    P = f_lat(rt.OFFSETS[:, 0].astype(float), rt.OFFSETS[:, 1].astype(float))
    got = rt.evaluate_basis(coeffs, s[:, 0], s[:, 1]) @ P
    for r in range(6):
        want = np.broadcast_to(g_derivs[r](s[:, 0], s[:, 1]), s[:, 0].shape)
        np.testing.assert_allclose(got[r], want, rtol=0, atol=1e-13)


def test_scalar_input_gives_one_point(coeffs):
    B = rt.evaluate_basis(coeffs, 0.2, 0.3)
    assert B.shape == (6, 1, 12)
    np.testing.assert_array_equal(B[:, 0], rt.evaluate_basis(coeffs, [0.2], [0.3])[:, 0])


def test_bad_inputs_raise(coeffs):
    with pytest.raises(TableError):
        rt.evaluate_basis(coeffs[:, :14], [0.1], [0.1])
    with pytest.raises(ValueError):  # TableError is also a ValueError
        rt.evaluate_basis(coeffs.T, [0.1], [0.1])
    bad = coeffs.copy()
    bad[0, 0] = np.nan
    with pytest.raises(TableError):
        rt.evaluate_basis(bad, [0.1], [0.1])
    with pytest.raises(ValueError):
        rt.evaluate_basis(coeffs, [0.1, 0.2], [0.1])
    with pytest.raises(ValueError):
        rt.evaluate_basis(coeffs, [[0.1]], [[0.1]])


def test_runtime_module_does_not_import_sympy():
    code = (
        "import sys, bclss_runtime.box_spline; "
        "bad = [m for m in ('sympy', 'generator') if m in sys.modules]; "
        "sys.exit(1 if bad else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
