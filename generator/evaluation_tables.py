"""The complete eigenbasis of the 2-ring matrix A, for exact evaluation of the limit surface.

docs/exact_evaluation.md; layout in tables/SCHEMA.md (``evaluation/``). Stam (1998) evaluates a
triangle next to an extraordinary vertex exactly: a point at distance about 2^-m from the
vertex lies on the spline ring of level m + 1, whose control net is ``Abar A^m P``; writing the
2-ring P in the eigenbasis of A turns ``A^m`` into powers of the eigenvalues. This module builds
that basis from the Fourier blocks of A (docs/eigenstructure.md), every vector a closed form in
``c = cos(2 pi k/n)``, ``C = cos(pi k/n)``, ``sigma_k`` and ``n beta`` evaluated at 40 digits,
never from a numeric eigensolver:

* index 0, on ``(p0, P, Q, R)`` (ring means): 1 -> (1, 1, 1, 1); mu0 = 5/8 - n beta ->
  (a, 1, x0, y0); 1/16 -> (0, 0, 1, 0); 1/8 -> (0, 0, 2, 1);
* index k != 0, on ``(P, Q, R)``: sigma_k -> (1, x_k, y_k); 1/16 -> (0, 1, 0);
  1/8 -> (0, 2 C, 1); real cos / sin members as in :mod:`generator.eigenstructure`;
* k = n/2 (n even): the r orbit decouples (C = 0): modes sigma (cos), 1/16 (cos) and 1/8 on
  the r orbit, ``r_j = (-1)^j`` (the "sin" member of the r orbit);
* n = 3 (both schemes are Loop there): mu0 = lambda^2 = 1/16 equals the block's 1/16 and the
  index-0 block is defective. Its basis is the Jordan chain v_b = (-3/2, 1, 0, -9),
  v_a = (A - I/16) v_b = (0, 0, -15/32, 0): ``A v_b = v_b/16 + v_a``, so
  ``A^m v_b = 16^-m v_b + m 16^(1-m) v_a``. No other valence of either scheme has a repeated
  eigenvalue inside one Fourier block except Loop's k = n/2, where sigma = 1/8 meets the
  decoupled r orbit's 1/8 with two independent eigenvectors (diagonalisable).

The coefficients of a 2-ring in this basis are Fourier analysis followed by the inverse of each
block's (3x3 or 4x4) eigenvector matrix. The tables keep only the columns of the n + 6 points
a triangle's surface depends on (docs/exact_evaluation.md): the other 2-ring points do not
change the surface over triangle (p0, p_1, p_2), so the runtime sets them to p0.
"""

import mpmath
import numpy as np

from .arithmetic import MP_DPS, mp_arithmetic
from .eigenfunctions import ring_triangles
from .eigen_tables import to_float
from .local_net import net_size, subdivision_rows
from .stencils import scheme_weights

__all__ = ["FACE_NET", "face_net_columns", "EigenBasis", "eigenbasis", "evaluation_datasets"]

FACE_NET = "[p0, p_1..p_n, r_n, q_1, r_1, q_2, r_2]"
"""Order of the n + 6 points of the triangle (p0, p_1, p_2) (SPEC names, 1-based)."""


def face_net_columns(n):
    """2-ring indices of the n + 6 points of triangle (p0, p_1, p_2), in :data:`FACE_NET` order."""
    p = list(range(n + 1))
    return np.array(p + [3 * n, 1 + n, 1 + 2 * n, 2 + n, 2 + 2 * n], dtype=np.int64)


class EigenBasis:
    """A complete (generalised) eigenbasis of A at one valence and scheme, in mpmath.

    Attributes
    ----------
    n : int
    scheme : str
    eigenvalues : list of mpf, (3n+1,)
    fourier_index : list of int, (3n+1,)
        min(k, n - k) of each mode.
    jordan : list of int, (3n+1,)
        -1, or the index j with ``A b_i = lambda_i b_i + b_j`` (a Jordan chain).
    right : mpmath.matrix, (3n+1, 3n+1)
        Column i is the basis vector b_i on the 2-ring (vector order of tables/SCHEMA.md).
    left : mpmath.matrix, (3n+1, 3n+1)
        The inverse of ``right``: row i gives the coefficient of b_i.
    """

    def __init__(self, n, scheme, eigenvalues, fourier_index, jordan, right, left):
        self.n, self.scheme = n, scheme
        self.eigenvalues, self.fourier_index, self.jordan = eigenvalues, fourier_index, jordan
        self.right, self.left = right, left


def eigenbasis(n, scheme):
    """The complete eigenbasis of A (module docstring), built block by block.

    Parameters
    ----------
    n : int
        Valence, >= 3.
    scheme : {"loop", "bclss"}

    Returns
    -------
    EigenBasis

    Notes
    -----
    Mode order: index 0 ``[1, mu0, 1/16, 1/8]`` (at n = 3 ``[1, v_b, v_a, 1/8]``), then for
    k = 1, 2, ... < n/2 ``[sigma cos, sigma sin, 1/16 cos, 1/16 sin, 1/8 cos, 1/8 sin]``, then for
    even n the k = n/2 modes ``[sigma, 1/16, 1/8]``. Mode 0 is all ones (its coefficient is the
    limit point), modes 4 and 5 are the index-1 sigma pair (their coefficients span the tangent
    plane, as d1, d2). Vectors are not normalised (P = 1, Q = 1 or R = 1 as listed).
    """
    ar = mp_arithmetic(MP_DPS)
    w = scheme_weights(n, scheme, ar)
    R8, R16 = ar.rational(1, 8), ar.rational(1, 16)
    size = net_size(n, 2)
    ang = [2 * mpmath.pi * (s + 1) / n for s in range(n)]  # p_{s+1}, q_{s+1}; r at + pi/n
    cols, lams, kidx, jordan = [], [], [], []
    rows_left = []  # (coefficient row over the 2-ring) for each mode

    def put(orbits, lam, k):
        """Append a mode from its (p0, p-orbit, q-orbit, r-orbit) values."""
        v = [orbits[0]] + list(orbits[1]) + list(orbits[2]) + list(orbits[3])
        cols.append(v)
        lams.append(lam)
        kidx.append(k)
        jordan.append(-1)

    # ---- index 0: (p0, P, Q, R) with P, Q, R the values on the whole orbit ----
    nb = n * w.beta
    mu0 = ar.rational(5, 8) - nb
    zero = [mpmath.mpf(0)] * n
    if n == 3:  # mu0 = 1/16 exactly (cos(2 pi/3) = -1/2): the defective block
        a = -nb / (1 - nb - R16)
        yb = -(a / 8 + ar.rational(3, 4)) / (R8 - R16)
        t = a / 16 + ar.rational(3, 4) + yb / 8  # (A - I/16) v_b = t e_Q
        E0 = mpmath.matrix([[1, a, 0, 0], [1, 1, 0, 0], [1, 0, t, 2], [1, yb, 0, 1]])
        block0 = [(mpmath.mpf(1), None), (R16, 2), (R16, None), (R8, None)]
    else:
        a = -nb / (1 - nb - mu0)
        y0 = (a / 8 + ar.rational(3, 4)) / (mu0 - R8)
        x0 = (a / 16 + ar.rational(3, 4) + y0 / 8) / (mu0 - R16)
        E0 = mpmath.matrix([[1, a, 0, 0], [1, 1, 0, 0], [1, x0, 1, 2], [1, y0, 0, 1]])
        block0 = [(mpmath.mpf(1), None), (mu0, None), (R16, None), (R8, None)]
    for e, (lam, chain) in enumerate(block0):
        p0v, P, Q, Rr = (E0[r, e] for r in range(4))
        put((p0v, [P] * n, [Q] * n, [Rr] * n), lam, 0)
        if chain is not None:
            jordan[-1] = chain
    E0inv = mpmath.inverse(E0)
    # analysis of index 0: (p0, mean p, mean q, mean r)
    mean_rows = []
    for orbit in range(4):
        row = [mpmath.mpf(0)] * size
        if orbit == 0:
            row[0] = mpmath.mpf(1)
        else:
            for s in range(n):
                row[1 + (orbit - 1) * n + s] = mpmath.mpf(1) / n
        mean_rows.append(row)
    for e in range(4):
        rows_left.append([mpmath.fsum(E0inv[e, o] * mean_rows[o][c] for o in range(4)) for c in range(size)])

    # ---- index k != 0 ----
    for k in range(1, n // 2 + 1):
        half = 2 * k == n
        sig = w.sigma[k]
        c, C = ar.cos_pi(2 * k, n), ar.cos_pi(k, n)
        if half:  # C = 0: the r orbit decouples
            y = mpmath.mpf(0)
        else:
            y = ar.rational(3, 4) * C / (sig - R8)
        x = (ar.rational(5, 8) + c / 8 + C * y / 8) / (sig - R16)
        Ek = mpmath.matrix([[1, 0, 0], [x, 1, 2 * C], [y, 0, 1]])  # columns: sigma, 1/16, 1/8
        Ekinv = mpmath.inverse(Ek)
        eig_k = [sig, R16, R8]
        trigs = (mpmath.cos, mpmath.sin)
        # analysis rows of the three orbits for each trig; scale 2/n (1/n at k = n/2)
        scale = mpmath.mpf(1) / n if half else mpmath.mpf(2) / n
        for e in range(3):
            for ti, trig in enumerate(trigs):
                if half:  # modes: sigma cos, 1/16 cos (p, q orbits), 1/8 on r ("sin" member)
                    if (e < 2 and ti == 1) or (e == 2 and ti == 0):
                        continue
                pv = [Ek[0, e] * trig(k * t) for t in ang]
                qv = [Ek[1, e] * trig(k * t) for t in ang]
                rv = [Ek[2, e] * trig(k * (t + mpmath.pi / n)) for t in ang]
                if half and e == 2:
                    pv, qv = list(zero), list(zero)
                put((mpmath.mpf(0), pv, qv, rv), eig_k[e], k)
                row = [mpmath.mpf(0)] * size
                for s in range(n):
                    tp = trig(k * ang[s])
                    tr = trig(k * (ang[s] + mpmath.pi / n))
                    if half:
                        # p, q orbits: (-1)^(s+1) analysis; r orbit: its own (-1)^(s+1)
                        if e < 2:
                            row[1 + s] = Ekinv[e, 0] * scale * tp
                            row[1 + n + s] = Ekinv[e, 1] * scale * tp
                        else:
                            row[1 + 2 * n + s] = scale * tr
                    else:
                        row[1 + s] = Ekinv[e, 0] * scale * tp
                        row[1 + n + s] = Ekinv[e, 1] * scale * tp
                        row[1 + 2 * n + s] = Ekinv[e, 2] * scale * tr
                rows_left.append(row)
    if len(cols) != size:
        raise ArithmeticError(f"n = {n}: built {len(cols)} modes, expected {size}")
    right = mpmath.matrix(size, size)
    left = mpmath.matrix(size, size)
    for i, v in enumerate(cols):
        for r in range(size):
            right[r, i] = v[r]
            left[i, r] = rows_left[i][r]
    # mode order of the docstring: index 0 first; sort the rest by k, keep the block order
    return EigenBasis(n, scheme, lams, kidx, jordan, right, left)


def _apply(rows, vecs, wanted=None):
    """rows (list of dict) applied to the columns of an mpmath matrix; rows ``wanted`` only."""
    idx = range(len(rows)) if wanted is None else wanted
    out = mpmath.matrix(len(idx), vecs.cols)
    for i, r in enumerate(idx):
        row = rows[r]
        for j in range(vecs.cols):
            out[i, j] = mpmath.fsum(wgt * vecs[c, j] for c, wgt in row.items())
    return out


def level2_nets(n, scheme, basis=None):
    """The box-spline nets of sector 0's 12 triangles for every basis vector.

    Returns
    -------
    points : (Q,) int64
        Indices (into level-2 rings 0..5, 15n+1) of the distinct net points.
    values : mpmath.matrix, (Q, 3n+1)
        ``S5 Abar b_i`` at those points.
    net_index : (12, 12) int64
        Rows of ``values`` forming each triangle's 12-point net.
    tris : list of (kind, X, Y)
    """
    basis = basis or eigenbasis(n, scheme)
    ar = mp_arithmetic(MP_DPS)
    tris, nets = ring_triangles(n, 0)
    points, inverse = np.unique(nets.ravel(), return_inverse=True)
    rows5 = subdivision_rows(n, scheme, 5, ar)
    needed = sorted({c for p in points for c in rows5[p]})  # level-1 rings 0..3 points they read
    ring3 = _apply(subdivision_rows(n, scheme, 3, ar), basis.right, needed)
    where = {c: r for r, c in enumerate(needed)}
    values = _apply([{where[c]: w for c, w in rows5[p].items()} for p in points], ring3)
    return points, values, inverse.reshape(nets.shape).astype(np.int64), tris


def evaluation_datasets(n, scheme):
    """The ``evaluation/`` datasets of one valence and scheme (tables/SCHEMA.md).

    Returns
    -------
    datasets : dict of str -> (numpy array, dict)
        Names relative to the valence group, all under ``evaluation/``.
    """
    B = eigenbasis(n, scheme)
    points, values, net_index, tris = level2_nets(n, scheme, B)
    cols = face_net_columns(n)
    left = to_float(B.left)[:, cols]
    K = 3 * n + 1
    modes = "modes: index 0 [1, mu0, 1/16, 1/8]; k = 1.. [sigma cos, sigma sin, 1/16 cos, 1/16 sin, 1/8 cos, 1/8 sin]"
    d = {
        "evaluation/eigenvalues": (to_float(B.eigenvalues), {"meaning": f"eigenvalue of each basis vector of A ({modes})"}),
        "evaluation/fourier_index": (np.array(B.fourier_index, dtype=np.int64), {"meaning": "min(k, n-k) of each mode"}),
        "evaluation/jordan": (
            np.array(B.jordan, dtype=np.int64),
            {"meaning": "-1, or j with A b_i = lambda_i b_i + b_j: A^m b_i = lambda^m b_i + m lambda^(m-1) b_j"},
        ),
        "evaluation/coefficients": (
            left,
            {"rows": f"modes 0..{K - 1}", "columns": f"face net {FACE_NET} (n + 6 points)",
             "meaning": "coefficients of a 2-ring in the eigenbasis, restricted to the points triangle "
                        "(p0, p_1, p_2) depends on; apply to the net minus p0"},
        ),
        "evaluation/net_values": (
            to_float(values),
            {"rows": "distinct level-2 points of sector 0's 12 triangles (rows 'net_points')",
             "columns": f"modes 0..{K - 1}", "meaning": "S5 Abar b_i: level-2 control values of each basis vector"},
        ),
        "evaluation/net_points": (points.astype(np.int64), {"meaning": "index of each row of net_values in level-2 rings 0..5"}),
        "evaluation/net_index": (
            net_index, {"rows": "triangle t", "columns": "OFFSETS order (up) or (1,1) - OFFSETS (down)",
                        "meaning": "rows of net_values forming each triangle's 12-point net"},
        ),
        "evaluation/triangles": (
            np.array([(0 if k == "up" else 1, X, Y) for k, X, Y in tris], dtype=np.int64),
            {"meaning": "(kind 0 up / 1 down, X, Y) in level-2 lattice coordinates of sector 0; 2 <= X+Y <= 4"},
        ),
    }
    return d
