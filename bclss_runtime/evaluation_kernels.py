"""Per-chunk numerics of exact evaluation: polynomial pieces to derivatives, normals, curvatures.

Internal to :mod:`bclss_runtime.evaluation` (docs/exact_evaluation.md). Every point evaluates a
quartic polynomial piece in its own parameters (s, t); the pieces' monomial coefficients are
formed per piece (:mod:`bclss_runtime.evaluation_patches`) and gathered per point. The cost
is dominated by passes over per-point arrays, so a chunk of :data:`CHUNK_POINTS` points goes
through a fixed sequence of in-place ufuncs and ``einsum`` contractions on preallocated,
component-major (``(.., 3, P)``) buffers that stay in cache:

1. gather the pieces' 48 numbers row by row (contiguous 384-byte rows: cheap; a random
   gather of the transposed table would cost several times more) and transpose them in
   cache-sized blocks;
2. form the 15 products ``s^i t^j`` once, and the derivative bases (``i s^(i-1) t^j`` ...) by
   one gather and one scaling of those products;
3. one contraction per output row (value, d/ds, d/dt, d2/ds2, d2/dsdt, d2/dt2): the monomials
   are held in the evaluation order :data:`SLOTS`, in which each row reads a contiguous slice;
4. the chain rule to the level-0 (u, v), the normal and the fundamental forms, written
   straight into the chunk's columns of the outputs (the points are evaluated in the
   caller's order: scattering 23 output rows would cost more than all of the above).
"""

import numpy as np

from .box_spline import MONOMIALS

__all__ = ["CHUNK_POINTS", "SLOTS", "PERM", "PIECE_COLUMNS", "Workspace", "evaluate_pieces", "n_outputs"]

CHUNK_POINTS = 4096
"""Points evaluated at once (the chunk's buffers, about 6 MB, stay in cache; 2048 and 4096 measured alike)."""
_TRANSPOSE_BLOCK = 512
PIECE_COLUMNS = 48
"""Columns of a piece: 15 monomials x 3 coordinates (slot-major), then the position offset (3)."""

SLOTS = ((0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 3), (1, 2), (2, 2), (1, 1), (2, 1), (3, 1),
         (1, 0), (2, 0), (3, 0), (4, 0))
"""Evaluation order of the 15 monomials ``s^i t^j`` as (i, j): d/ds reads slots 5..14, d/dt
1..10, d2/dsdt 5..10, d2/dt2 2..7, d2/ds2 7..14 (two zero weights), the value all 15."""
PERM = np.array([MONOMIALS.tolist().index(list(e)) for e in SLOTS], dtype=np.int64)
"""``MONOMIALS`` index of each slot: coefficients in slot order are ``coef[PERM]``."""
_DERIV = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))  # rows 1..5: (d/ds order, d/dt order)
_SLICE = ((0, 15), (5, 15), (1, 11), (7, 15), (5, 11), (2, 8))  # slots read by rows 0..5


def _derivative_basis():
    """(SRC, FACT, row bounds): derivative basis entry = FACT * product[SRC]."""
    src, fact, bounds = [], [], [0]
    for (da, db), (lo, hi) in zip(_DERIV, _SLICE[1:]):
        for i, j in SLOTS[lo:hi]:
            if i >= da and j >= db:
                fa = 1 if da == 0 else (i if da == 1 else i * (i - 1))
                fb = 1 if db == 0 else (j if db == 1 else j * (j - 1))
                src.append(SLOTS.index((i - da, j - db)))
                fact.append(float(fa * fb))
            else:
                src.append(0)
                fact.append(0.0)
        bounds.append(len(src))
    return np.array(src, dtype=np.int64), np.array(fact)[:, None], bounds


_SRC, _FACT, _BOUNDS = _derivative_basis()


def n_outputs(order):
    """Rows of the output block: 3 per derivative row, then normal (3), K, H."""
    return (3, 12, 23)[order]


class Workspace:
    """Preallocated buffers for chunks of P points and derivative order ``order``."""

    def __init__(self, P, order):
        rows = (1, 3, 6)[order]
        self.P, self.order, self.rows = P, order, rows
        self.gathered = np.empty((P, PIECE_COLUMNS))
        self.mono = np.empty((16, 3, P))
        self.W = np.empty((15, P))
        self.D = np.empty((_SRC.size, P))
        self.res = np.empty((rows, 3, P))
        self.tmp = np.empty((5, 3, P))


def _powers(W, s, t):
    """The 15 products s^i t^j in SLOTS order, as ps[i] * pt[j] (ps = 1, s, s*s, s^2 s, s^2 s^2)."""
    W[0] = 1.0
    W[1] = t
    np.multiply(t, t, out=W[2])
    np.multiply(W[2], t, out=W[3])
    np.multiply(W[2], W[2], out=W[4])
    W[11] = s
    np.multiply(s, s, out=W[12])
    np.multiply(W[12], s, out=W[13])
    np.multiply(W[12], W[12], out=W[14])
    np.multiply(s, W[3], out=W[5])
    np.multiply(s, W[2], out=W[6])
    np.multiply(W[12], W[2], out=W[7])
    np.multiply(s, t, out=W[8])
    np.multiply(W[12], t, out=W[9])
    np.multiply(W[13], t, out=W[10])


def evaluate_pieces(ws, pieces, idx, s, t, J, out):
    """Evaluate the pieces ``pieces[idx]`` at (s, t) into ``out``.

    Parameters
    ----------
    ws : Workspace
        Of size P = ``idx.size``.
    pieces : (U, 48) float64
        Monomial coefficients of the pieces, slot-major (``[slot * 3 + coordinate]``, slots in
        :data:`SLOTS` order), then an offset (3) added to the positions.
    idx : (P,) int64
        Piece of each point.
    s, t : (P,) float64
    J : tuple of four (P,) float64, or None
        d(s, t)/d(u, v) entries (J00, J01, J10, J11); None for the identity.
    out : (n_outputs(order), P) float64
        Written: position (3), then for order >= 1 du, dv (3 each), for order 2 duu, duv, dvv
        (3 each), then the unit normal (3), and for order 2 K and H. Each row contiguous.
    """
    P, order, B = ws.P, ws.order, out
    g = ws.gathered
    np.take(pieces, idx, axis=0, out=g, mode="clip")
    mono = ws.mono
    for a in range(0, P, _TRANSPOSE_BLOCK):
        b = min(a + _TRANSPOSE_BLOCK, P)
        np.copyto(mono[:, :, a:b], g[a:b].reshape(b - a, 16, 3).transpose(1, 2, 0))
    W = ws.W
    _powers(W, s, t)
    pos = B[0:3]
    np.einsum("mp,mcp->cp", W, mono[:15], out=pos)
    pos += mono[15]
    if order == 0:
        return
    D, res = ws.D, ws.res
    np.take(W, _SRC, axis=0, out=D, mode="clip")
    D *= _FACT
    for r in range(1, ws.rows):
        lo, hi = _SLICE[r]
        np.einsum("mp,mcp->cp", D[_BOUNDS[r - 1]:_BOUNDS[r]], mono[lo:hi], out=res[r])
    xu, xv = B[3:6], B[6:9]
    tmp = ws.tmp
    if J is None:
        xu[...] = res[1]
        xv[...] = res[2]
    else:
        J00, J01, J10, J11 = J
        # (s, t) = J (u, v) + const: x_u = x_s J00 + x_t J10, x_v = x_s J01 + x_t J11
        np.multiply(res[1], J00, out=xu)
        np.multiply(res[2], J10, out=tmp[0])
        xu += tmp[0]
        np.multiply(res[1], J01, out=xv)
        np.multiply(res[2], J11, out=tmp[0])
        xv += tmp[0]
    if order == 2:
        xss, xst, xtt = res[3], res[4], res[5]
        duu, duv, dvv = B[9:12], B[12:15], B[15:18]
        if J is None:
            duu[...], duv[...], dvv[...] = xss, xst, xtt
        else:  # J^T H J, each product formed as J (J H) so that large J with tiny H cannot overflow
            a0, a1, b0, b1, w = tmp
            np.multiply(xss, J00, out=a0)  # (H J)[0, 0]
            np.multiply(xst, J10, out=w)
            a0 += w
            np.multiply(xss, J01, out=a1)  # (H J)[0, 1]
            np.multiply(xst, J11, out=w)
            a1 += w
            np.multiply(xst, J00, out=b0)  # (H J)[1, 0]
            np.multiply(xtt, J10, out=w)
            b0 += w
            np.multiply(xst, J01, out=b1)  # (H J)[1, 1]
            np.multiply(xtt, J11, out=w)
            b1 += w
            np.multiply(a0, J00, out=duu)
            np.multiply(b0, J10, out=w)
            duu += w
            np.multiply(a1, J00, out=duv)
            np.multiply(b1, J10, out=w)
            duv += w
            np.multiply(a1, J01, out=dvv)
            np.multiply(b1, J11, out=w)
            dvv += w
    nrm = B[3 * ws.rows:3 * ws.rows + 3]
    w = tmp[0]
    np.multiply(xu[1], xv[2], out=nrm[0])
    np.multiply(xu[2], xv[1], out=w[0])
    nrm[0] -= w[0]
    np.multiply(xu[2], xv[0], out=nrm[1])
    np.multiply(xu[0], xv[2], out=w[0])
    nrm[1] -= w[0]
    np.multiply(xu[0], xv[1], out=nrm[2])
    np.multiply(xu[1], xv[0], out=w[0])
    nrm[2] -= w[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        n2 = np.einsum("cp,cp->p", nrm, nrm, out=w[1])
        np.sqrt(n2, out=n2)
        nrm /= n2
        if order == 2:
            _curvatures(B, xu, xv, nrm, tmp)


def _curvatures(B, xu, xv, nrm, tmp):
    """K and H into the block's last two rows from the fundamental forms."""
    E, Fm, G, L, M = tmp[1, 0], tmp[1, 1], tmp[1, 2], tmp[2, 0], tmp[2, 1]
    N, det, x = tmp[2, 2], tmp[3, 0], tmp[3, 1]
    np.einsum("cp,cp->p", xu, xu, out=E)
    np.einsum("cp,cp->p", xu, xv, out=Fm)
    np.einsum("cp,cp->p", xv, xv, out=G)
    np.einsum("cp,cp->p", B[9:12], nrm, out=L)
    np.einsum("cp,cp->p", B[12:15], nrm, out=M)
    np.einsum("cp,cp->p", B[15:18], nrm, out=N)
    K, H = B[21], B[22]
    np.multiply(E, G, out=det)
    np.multiply(Fm, Fm, out=x)
    det -= x  # E G - F^2
    np.multiply(L, N, out=K)
    np.multiply(M, M, out=x)
    K -= x
    K /= det  # (L N - M^2) / det
    np.multiply(E, N, out=H)
    np.multiply(Fm, 2.0, out=x)
    x *= M
    H -= x
    np.multiply(G, L, out=x)
    H += x  # E N - 2 F M + G L
    det *= 2.0
    H /= det
    np.negative(H, out=H)
