"""Per-chunk numerics of exact evaluation: polynomial pieces to derivatives, normals, curvatures.

Internal to :mod:`bclss_runtime.evaluation` (docs/exact_evaluation.md). Every point evaluates a
quartic polynomial piece in its own parameters (s, t); the pieces' monomial coefficients are
formed per piece (:mod:`bclss_runtime.evaluation_patches`) and gathered per point.

**Local frame and factored scales.** A piece is written in a local orthonormal frame Q (columns
e1, e2, e3) with the scales of its coordinates factored out: the surface is

    x(s, t) = offset + g0 Q (y1(s, t), y2(s, t), rho y3(s, t)),

its first (second) derivatives carry g1 (g2) in place of g0, and the piece's Gauss and mean
curvature are ``kappa^2`` and ``kappa`` times those of the scaled surface. A regular piece has
Q = I and all factors 1. An eigen piece at ring level m has e1, e2 spanning the tangent plane at
its extraordinary vertex and e3 its normal, g0 = lambda^m, g1 = 2^(m+2) g0, g2 = 4^(m+2) g0,
rho = (nu / lambda)^m and kappa = (nu / lambda^2)^m (nu: the largest eigenvalue of a mode
that leaves the tangent plane), so that y1 .. y3 and their derivatives are O(1) at every m.
Near the vertex the tangential part of x_uu is about (lambda / nu)^m times its normal part;
formed in world coordinates, the rounding of the former swamped the latter (K, H off by
2^m x 1e-16 relative, and NaN beyond about 2^-300). In the frame, the fundamental forms are
sums of terms of one size, each accurate to rounding.

The cost is dominated by passes over per-point arrays, so a chunk of :data:`CHUNK_POINTS`
points goes through a fixed sequence of in-place ufuncs and ``einsum`` contractions on
preallocated, component-major (``(.., 3, P)``) buffers that stay in cache:

1. gather the pieces' 64 numbers row by row (contiguous 512-byte rows: cheap; a random
   gather of the transposed table would cost several times more) and transpose them in
   cache-sized blocks;
2. form the 15 products ``s^i t^j`` once, and the derivative bases (``i s^(i-1) t^j`` ...) by
   one gather and one scaling of those products;
3. one contraction per output row (value, d/ds, d/dt, d2/ds2, d2/dsdt, d2/dt2): the monomials
   are held in the evaluation order :data:`SLOTS`, in which each row reads a contiguous slice;
4. normal, K and H in the local frame and in (s, t) (both invariant under the change of
   parameters); the chain rule to the level-0 (u, v), the factors and one rotation per group
   of vectors to world coordinates, written straight into the chunk's columns of the outputs
   (the points are evaluated in the caller's order: scattering 23 output rows would cost more
   than all of the above).

**Chunks in world coordinates.** A chunk whose pieces all have Q = I and all factors 1 (regular
faces only: :func:`framed_pieces` is False for all) skips the frame: it transposes the first 48
columns only, and its rotation ``I local`` is ``local + 0.0`` bit for bit (the contraction sums
from +0, so a -0 becomes +0, and ``0 x`` is a zero for finite x), while the factors 1 and rho = 1
change nothing; a chunk with a non-finite local value (0 x inf would be NaN) takes the rotation.
The results are those of the framed route, bit for bit. Points are evaluated in the caller's
order, so a chunk of points spread over regular and eigen pieces (random points on a mesh with
extraordinary vertices) takes the framed route for all: sorting the points by route would need
the 23 output rows scattered back, which costs more than the frame (docs/exact_evaluation.md).
"""

import numpy as np

from .box_spline import MONOMIALS

__all__ = ["CHUNK_POINTS", "SLOTS", "PERM", "PIECE_COLUMNS", "OFFSET", "FRAME", "FACTORS", "Workspace",
           "evaluate_pieces", "framed_pieces", "n_outputs", "unit_piece"]

CHUNK_POINTS = 4096
"""Points evaluated at once (the chunk's buffers, about 7 MB, stay in cache; 2048 and 4096 measured alike)."""
_TRANSPOSE_BLOCK = 64  # points per transposed block (64: 32 kB in, 32 kB out; measured fastest)
PIECE_COLUMNS = 64
"""Columns of a piece: 15 monomials x 3 local coordinates (slot-major), the offset (3), the
frame Q (9, row-major: world_i = sum_j Q[i, j] local_j), the factors g0, g1, g2, rho, kappa
(5) and 2 unused (0)."""
OFFSET = slice(45, 48)
FRAME = slice(48, 57)
FACTORS = slice(57, 62)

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


def unit_piece(count):
    """(count, 64) pieces with zero coefficients and offset, Q = I and all factors 1."""
    pieces = np.zeros((count, PIECE_COLUMNS))
    pieces[:, FRAME] = np.eye(3).ravel()
    pieces[:, FACTORS] = 1.0
    return pieces


def framed_pieces(pieces):
    """(U,) bool: the pieces (U, 64) whose frame is not I or a factor not 1 (eigen pieces)."""
    return (pieces[:, FRAME] != np.eye(3).ravel()).any(axis=1) | (pieces[:, FACTORS] != 1.0).any(axis=1)


class Workspace:
    """Preallocated buffers for chunks of P points and derivative order ``order``."""

    def __init__(self, P, order):
        rows = (1, 3, 6)[order]
        self.P, self.order, self.rows = P, order, rows
        self.gathered = np.empty((P, PIECE_COLUMNS))
        self.mono = np.empty((PIECE_COLUMNS, P))
        self.W = np.empty((15, P))
        self.D = np.empty((_SRC.size, P))
        self.res = np.empty((rows, 3, P))
        self.vec = np.empty((3, 3, P))  # local vectors before their rotation
        self.tmp = np.empty((12, P))
        self.nl = np.empty((3, P))  # local unit normal
        self.hj = np.empty((4, 3, P))
        self.ones = np.ones(P)  # rho, kappa and the factors of a chunk in world coordinates
        self._eye = None

    def eye(self):
        """(3, 3, P) identity frames (made on first use)."""
        if self._eye is None:
            self._eye = np.zeros((3, 3, self.P))
            for i in range(3):
                self._eye[i, i] = 1.0
        return self._eye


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


def _rotate(Q, local, rho, g, out):
    """out (v, 3, P) = g Q diag(1, 1, rho) local (v, 3, P); ``local`` is overwritten. The factor
    comes last: where g overflows (second derivatives within about 2^-880 of a vertex of high
    valence, beyond the float range) the world coordinates become infinities of their signs."""
    local[:, 2] *= rho
    np.einsum("ijp,vjp->vip", Q, local, out=out)
    out *= g


def _world(ws, Q, local, rho, g, out):
    """:func:`_rotate`, or for the unit normal (``rho`` None) ``out = Q local`` (both (3, P));
    for a chunk in world coordinates (``Q`` None: Q = I, rho = g = 1) ``local + 0.0``, the same
    bits (module docstring), where ``local`` is finite."""
    if Q is None:
        if np.isfinite(np.add.reduce(local, axis=None)):  # inf or NaN also where the sum overflows: then rotate
            np.add(local, 0.0, out=out)
            return
        Q = ws.eye()
    if rho is None:
        np.einsum("ijp,jp->ip", Q, local, out=out)
    else:
        _rotate(Q, local, rho, g, out)


def evaluate_pieces(ws, pieces, idx, s, t, J, out, framed=None):
    """Evaluate the pieces ``pieces[idx]`` at (s, t) into ``out``.

    Parameters
    ----------
    ws : Workspace
        Of size P = ``idx.size``.
    pieces : (U, 64) float64
        Pieces (:data:`PIECE_COLUMNS`, module docstring): monomial coefficients slot-major
        (``[slot * 3 + coordinate]``, slots in :data:`SLOTS` order), offset, frame, factors.
    idx : (P,) int64
        Piece of each point.
    s, t : (P,) float64
    J : tuple of four (P,) float64, or None
        d(s, t)/d(u, v) entries (J00, J01, J10, J11) up to the factors g1 / g0 (the scale of
        the piece's parameters); None for the identity.
    out : (n_outputs(order), P) float64
        Written: position (3), then for order >= 1 du, dv (3 each), for order 2 duu, duv, dvv
        (3 each), then the unit normal (3), and for order 2 K and H. Each row contiguous.
    framed : (U,) bool, optional
        :func:`framed_pieces` of ``pieces``: a chunk none of whose pieces is framed skips the
        frame (module docstring; same results). None: every chunk takes the frame.
    """
    P, order, B = ws.P, ws.order, out
    g = ws.gathered
    np.take(pieces, idx, axis=0, out=g, mode="clip")
    world = framed is not None and not np.take(framed, idx, mode="clip").any()
    cols = OFFSET.stop if world else PIECE_COLUMNS
    mono = ws.mono
    for a in range(0, P, _TRANSPOSE_BLOCK):
        b = min(a + _TRANSPOSE_BLOCK, P)
        np.copyto(mono[:cols, a:b], g[a:b, :cols].T)
    coef = mono[:45].reshape(15, 3, P)
    if world:
        Q, g0 = None, ws.ones
        g1 = g2 = rho = kappa = g0
    else:
        Q = mono[FRAME].reshape(3, 3, P)
        g0, g1, g2, rho, kappa = mono[FACTORS]
    W = ws.W
    _powers(W, s, t)
    vec = ws.vec
    np.einsum("mp,mcp->cp", W, coef, out=vec[0])
    _world(ws, Q, vec[:1], rho, g0, B[0:3][None])
    B[0:3] += mono[OFFSET]
    if order == 0:
        return
    D, res = ws.D, ws.res
    np.take(W, _SRC, axis=0, out=D, mode="clip")
    D *= _FACT
    for r in range(1, ws.rows):
        lo, hi = _SLICE[r]
        np.einsum("mp,mcp->cp", D[_BOUNDS[r - 1]:_BOUNDS[r]], coef[lo:hi], out=res[r])
    nl, w = ws.nl, ws.tmp
    D2 = _local_normal(res[1], res[2], rho, nl, w)
    if order == 2:
        _curvatures(res, rho, kappa, nl, D2, w, B[21], B[22])
    # the world normal: Q times the local one
    _world(ws, Q, nl, None, None, B[3 * ws.rows:3 * ws.rows + 3])
    xs, xt = res[1], res[2]
    if J is None:
        vec[0] = xs
        vec[1] = xt
    else:
        J00, J01, J10, J11 = J
        # (s, t) = J (u, v) + const: x_u = x_s J00 + x_t J10, x_v = x_s J01 + x_t J11
        np.multiply(xs, J00, out=vec[0])
        vec[0] += np.multiply(xt, J10, out=vec[2])
        np.multiply(xs, J01, out=vec[1])
        vec[1] += np.multiply(xt, J11, out=vec[2])
    _world(ws, Q, vec[:2], rho, g1, B[3:9].reshape(2, 3, P))
    if order == 2:
        if J is None:
            vec[:] = res[3:6]
        else:
            _hessian(res[3], res[4], res[5], J, vec, ws.hj)
        _world(ws, Q, vec, rho, g2, B[9:18].reshape(3, 3, P))


def _hessian(xss, xst, xtt, J, vec, hj):
    """vec = (x_uu, x_uv, x_vv) = J^T H J (local, all (3, P)); hj (4, 3, P) scratch."""
    J00, J01, J10, J11 = J
    # formed as J (H J) with the small exact entries of J (integers times powers of 2)
    a0, b0, a1, b1 = hj
    np.multiply(xss, J00, out=a0)  # (H J)[0, 0]
    a0 += np.multiply(xst, J10, out=vec[2])
    np.multiply(xst, J00, out=b0)  # (H J)[1, 0]
    b0 += np.multiply(xtt, J10, out=vec[2])
    np.multiply(xss, J01, out=a1)  # (H J)[0, 1]
    a1 += np.multiply(xst, J11, out=vec[2])
    np.multiply(xst, J01, out=b1)  # (H J)[1, 1]
    b1 += np.multiply(xtt, J11, out=vec[2])
    np.multiply(a0, J00, out=vec[0])
    vec[0] += np.multiply(b0, J10, out=a0)
    np.multiply(a1, J00, out=vec[1])
    vec[1] += np.multiply(b1, J10, out=a0)
    np.multiply(a1, J01, out=vec[2])
    vec[2] += np.multiply(b1, J11, out=a0)


def _local_normal(xs, xt, rho, nl, w):
    """Unit normal of the scaled local surface into ``nl``; returns its length D (a view of w).

    With x_s = (a, rho alpha), x_t = (b, rho beta) (the true local derivatives over g1):
    x_s x x_t = (rho m0, rho m1, n2) with m0 = a1 beta - alpha b1, m1 = alpha b0 - a0 beta,
    n2 = a0 b1 - a1 b0; nl holds (m0, m1, n2) scaled by (rho, rho, 1) / D and w[0:3]
    (m0, m1, n2) / D (what the second fundamental form needs)."""
    a0, a1, al = xs
    b0, b1, be = xt
    m, D = w[0:3], w[3]
    np.multiply(a1, be, out=m[0])
    m[0] -= np.multiply(al, b1, out=D)
    np.multiply(al, b0, out=m[1])
    m[1] -= np.multiply(a0, be, out=D)
    np.multiply(a0, b1, out=m[2])
    m[2] -= np.multiply(a1, b0, out=D)
    np.einsum("cp,cp->p", m[:2], m[:2], out=D)
    D *= rho
    D *= rho
    D += np.multiply(m[2], m[2], out=nl[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        np.sqrt(D, out=D)
        m /= D
    np.multiply(m[:2], rho, out=nl[:2])
    nl[2] = m[2]
    return D


def _curvatures(res, rho, kappa, nl, D, w, K, H):
    """K and H from the scaled fundamental forms (module docstring):

    E = a.a + (rho alpha)^2 (F, G alike), L = (x_ss . (m0, m1, n2)) / D (M, N alike); then
    K = kappa^2 (L N - M^2) / (E G - F^2), H = -kappa (E N - 2 F M + G L) / (2 (E G - F^2))."""
    xs, xt = res[1], res[2]
    m = w[0:3]
    E, Fm, G, x, ra, rb = w[3], w[4], w[5], w[6], w[7], w[8]  # D (w[3]) is no longer needed
    np.multiply(xs[2], rho, out=ra)
    np.multiply(xt[2], rho, out=rb)
    np.einsum("cp,cp->p", xs[:2], xs[:2], out=E)
    E += np.multiply(ra, ra, out=x)
    np.einsum("cp,cp->p", xs[:2], xt[:2], out=Fm)
    Fm += np.multiply(ra, rb, out=x)
    np.einsum("cp,cp->p", xt[:2], xt[:2], out=G)
    G += np.multiply(rb, rb, out=x)
    L, M, N = w[9], w[10], w[11]
    for r, out in zip(res[3:6], (L, M, N)):
        np.einsum("cp,cp->p", r, m, out=out)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        np.multiply(E, G, out=x)
        x -= np.multiply(Fm, Fm, out=ra)  # E G - F^2
        np.multiply(L, N, out=K)
        K -= np.multiply(M, M, out=ra)
        K /= x
        K *= kappa
        K *= kappa
        np.multiply(E, N, out=H)
        Fm *= M
        Fm *= 2.0
        H -= Fm
        H += np.multiply(G, L, out=ra)
        x *= -2.0
        H /= x
        H *= kappa
