"""The chunk kernel of exact evaluation against the polynomial calculus written out here.

A piece is 15 monomial coefficients s^i t^j per local coordinate (in the kernel's SLOTS order),
an offset, a frame Q and the factors g0, g1, g2, rho, kappa (evaluation_kernels): the world
surface is ``offset + g0 Q diag(1, 1, rho) y(s, t)`` with (s, t) = sigma J (u, v) + c,
sigma = g1 / g0 = sqrt(g2 / g0), and kappa = rho / g0. The reference below forms that world
polynomial, evaluates it, differentiates it term by term, applies the chain rule, and forms the
normal and K, H from the fundamental forms by their textbook definitions, point by point.
"""

import numpy as np
import pytest

import bclss_runtime.evaluation_kernels as kernels
from bclss_runtime.evaluation_kernels import FACTORS, FRAME, OFFSET, SLOTS, Workspace, evaluate_pieces, framed_pieces, \
    n_outputs, unit_piece


def _reference(piece, s, t, J):
    g0, g1, g2, rho, kappa = piece[FACTORS]
    sigma = g1 / g0
    Q = piece[FRAME].reshape(3, 3)
    coef = piece[:45].reshape(15, 3) @ np.diag([1.0, 1.0, rho]) @ Q.T * g0  # world coefficients
    off = piece[OFFSET]

    def d(a, b):  # d^(a+b) / ds^a dt^b of the polynomial at (s, t)
        total = np.zeros(3)
        for k, (i, j) in enumerate(SLOTS):
            if i >= a and j >= b:
                f = np.prod(range(i - a + 1, i + 1)) * np.prod(range(j - b + 1, j + 1))
                total += f * coef[k] * s ** (i - a) * t ** (j - b)
        return total

    x = d(0, 0) + off
    xs, xt = d(1, 0), d(0, 1)
    H2 = np.array([[d(2, 0), d(1, 1)], [d(1, 1), d(0, 2)]])  # (2, 2, 3)
    Jm = sigma * np.array([[J[0], J[1]], [J[2], J[3]]])
    xu = xs * Jm[0, 0] + xt * Jm[1, 0]
    xv = xs * Jm[0, 1] + xt * Jm[1, 1]
    second = np.einsum("ai,abc,bj->ijc", Jm, H2, Jm)  # J^T H J
    n = np.cross(xu, xv)
    n /= np.linalg.norm(n)
    E, F, G = xu @ xu, xu @ xv, xv @ xv
    L, M, N = second[0, 0] @ n, second[0, 1] @ n, second[1, 1] @ n
    K = (L * N - M * M) / (E * G - F * F)
    Hm = -(E * N - 2 * F * M + G * L) / (2 * (E * G - F * F))
    return np.concatenate([x, xu, xv, second[0, 0], second[0, 1], second[1, 1], n, [K, Hm]])


def _graph_pieces(rng, U, framed):
    """Pieces of graph surfaces (s, t, z(s, t)) plus noise: well-conditioned fundamental forms;
    ``framed``: in a random rotated frame, with factors (g0 = 0.3, sigma = 8, rho = 0.2)."""
    pieces = unit_piece(U)
    pieces[:, :45] = 0.1 * rng.normal(size=(U, 45))
    pieces[:, OFFSET] = rng.normal(size=(U, 3))
    col = {e: k for k, e in enumerate(SLOTS)}
    pieces[:, 3 * col[(1, 0)] + 0] += 1.0  # y1 = s + ...
    pieces[:, 3 * col[(0, 1)] + 1] += 1.0  # y2 = t + ...
    if framed:
        for p in range(U):
            Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            pieces[p, FRAME] = (Q * np.sign(np.linalg.det(Q))).ravel()
        g0, sigma, rho = 0.3, 8.0, 0.2
        pieces[:, FACTORS] = [g0, g0 * sigma, g0 * sigma**2, rho, rho / g0]
    return pieces


@pytest.mark.parametrize("framed", [False, True])
@pytest.mark.parametrize("with_J", [False, True])
def test_kernel_is_the_polynomial_calculus(with_J, framed):
    rng = np.random.default_rng(11 + with_J + 2 * framed)
    U, P = 7, 300
    pieces = _graph_pieces(rng, U, framed)
    idx = rng.integers(0, U, P)
    s, t = rng.random(P), rng.random(P)
    s, t = np.minimum(s, 1 - t), t
    if with_J:  # a dyadic map with rotation entries 0, +-1 and scale 2^d, as the router uses
        J = tuple(np.full(P, v) for v in (0.0, -4.0, 4.0, 4.0))
    else:
        J = None
    ws = Workspace(P, 2)
    out = np.empty((n_outputs(2), P))
    assert framed_pieces(pieces).all() == framed and framed_pieces(pieces).any() == framed
    evaluate_pieces(ws, pieces, idx, s, t, J, out, framed_pieces(pieces))  # unframed: the world-coordinate chunk
    Jr = (1.0, 0.0, 0.0, 1.0) if J is None else tuple(float(j[0]) for j in J)
    ref = np.stack([_reference(pieces[idx[p]], s[p], t[p], Jr) for p in range(P)], axis=1)
    scale = np.abs(ref).max(axis=1, keepdims=True)
    err = np.abs(out - ref) / scale
    # measured: 5.8e-16 (positions, derivatives, normals), 4.1e-15 (K, H; the kernel forms them in
    # (s, t), the reference in (u, v): both round) of each row's largest value
    assert err[:21].max() <= 1.5e-15, err[:21].max()
    assert err[21:].max() <= 1e-14, err[21:].max()


def test_lower_orders_write_their_rows_only():
    rng = np.random.default_rng(3)
    pieces = _graph_pieces(rng, 4, True)
    idx = rng.integers(0, 4, 50)
    s, t = rng.random(50) / 2, rng.random(50) / 2
    full = np.empty((n_outputs(2), 50))
    evaluate_pieces(Workspace(50, 2), pieces, idx, s, t, None, full)
    for order in (0, 1):
        out = np.full((n_outputs(order), 50), np.nan)
        evaluate_pieces(Workspace(50, order), pieces, idx, s, t, None, out)
        rows = 3 if order == 0 else 9
        np.testing.assert_array_equal(out[:rows], full[:rows])
        if order == 1:  # the normal follows the first derivatives
            np.testing.assert_array_equal(out[9:12], full[18:21])


@pytest.mark.parametrize("order", [0, 1, 2])
def test_world_coordinate_chunks_give_the_bits_of_the_frame(order, monkeypatch):
    """A chunk of unframed pieces skips the rotation by Q = I: the same bits as rotating, also
    where the local value is -0 (the rotation's sum starts at +0, so it gives +0) and where a
    value overflows to inf (the rotation makes 0 x inf = NaN in the other coordinates: such a
    chunk must rotate)."""
    rng = np.random.default_rng(5 + order)
    U, P = 6, 400
    pieces = _graph_pieces(rng, U, False)
    pieces[:3, 2:45:3] = 0.0  # pieces 0..2 planar: z and its (s, t) derivatives are +0
    idx = rng.integers(0, U, P)
    s, t = rng.random(P) / 2, rng.random(P) / 2
    # J00, J10 < 0: the planar pieces' local z_u = (+0) J00 + (+0) J10 is -0 + -0 = -0
    J = tuple(np.full(P, v) for v in (-4.0, 4.0, -4.0, -4.0))
    huge = pieces.copy()
    huge[5, 0:45:3] = 1e308  # x of piece 5 overflows: inf, and NaN in y, z after the rotation
    rotations = []
    original = kernels._rotate

    def counted(*args):
        rotations.append(1)
        original(*args)

    monkeypatch.setattr(kernels, "_rotate", counted)
    for table, rotates in ((pieces, False), (huge, True)):
        framed = framed_pieces(table)
        assert not framed.any()
        got, want = np.empty((2, n_outputs(order), P))
        rotations.clear()
        with np.errstate(over="ignore", invalid="ignore"):
            evaluate_pieces(Workspace(P, order), table, idx, s, t, J if order else None, got, framed)
            assert bool(rotations) == rotates
            evaluate_pieces(Workspace(P, order), table, idx, s, t, J if order else None, want)  # with the frame
        assert got.tobytes() == want.tobytes()
        if order and not rotates:
            zu = want[5][idx < 3]
            assert (zu == 0).all() and not np.signbit(zu).any()  # +0, where a plain copy would give -0
    assert np.isnan(want).any() and np.isinf(want).any()  # the overflow reached the rotation's NaN
