"""The local control net around a valence-n vertex and its subdivision matrices.

SPEC section 1. Points of the net carry *sector lattice coordinates* (a, b, j): the
point a e1_j + b e2_j of sector j (0-based, j = 0..n-1), where e1_j points to p_{j+1}
(1-based SPEC names) and e2_j = e1_{j+1}; canonical coordinates have a >= 1, b >= 0,
so ring k = a + b holds the k n points (k - b, b, j), b = 0..k-1. The centre p0 is
ring 0. Away from the centre the lattice is regular (valence 6).

Vector order (documented in tables/SCHEMA.md): ring by ring; inside ring k by b, then by
sector j::

    index(a, b, j) = 1 + n k (k - 1) / 2 + b n + j,   k = a + b

so the 2-ring is [p0, p_1..p_n, q_1..q_n, r_1..r_n] with p_j = (1, 0), q_j = (2, 0),
r_j = (1, 1), and ring 3 is [(3,0)_j, (2,1)_j, (1,2)_j].

One subdivision step maps the point (A, B, j) of level m + 1 to the level-m position
(A/2, B/2, j): a vertex point when A, B are even, else the point of the edge whose
midpoint that is.
"""

from functools import lru_cache

import numpy as np
import scipy.sparse as sps
import sympy as sp

from .arithmetic import SYMPY, mp_arithmetic
from .stencils import scheme_weights

__all__ = [
    "CENTER",
    "ring_size",
    "net_size",
    "point_index",
    "ring_points",
    "canonical",
    "neighbours",
    "subdivision_rows",
    "subdivision_matrix_sympy",
    "subdivision_matrix_float",
    "two_ring_matrix",
    "spline_ring_matrix",
]

CENTER = (0, 0, 0)
_DIRECTIONS = ((1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1))  # ccw


def ring_size(n, k):
    """Number of points of ring k (1 for k = 0, else k n)."""
    return 1 if k == 0 else k * n


def net_size(n, rings):
    """Number of points of rings 0..rings: 1 + n rings (rings + 1) / 2."""
    return 1 + n * rings * (rings + 1) // 2


def point_index(n, a, b, j):
    """Vector index of the canonical point (a, b, j); 0 for the centre."""
    if a == 0 and b == 0:
        return 0
    k = a + b
    return 1 + n * k * (k - 1) // 2 + b * n + j


def ring_points(n, k):
    """Canonical points of ring k in vector order: list of (a, b, j)."""
    if k == 0:
        return [CENTER]
    return [(k - b, b, j) for b in range(k) for j in range(n)]


def canonical(n, a, b, j):
    """Canonical coordinates of a point given in the frame of sector j.

    Valid for points adjacent to a canonical non-centre point of sector j (the lattice
    is regular there): b < 0 moves to sector j - 1 as (-b, a + b), a < 0 to sector
    j + 1 as (a + b, -a), a = 0 to sector j + 1 as (b, 0).
    """
    for _ in range(3):
        if a == 0 and b == 0:
            return CENTER
        if b < 0:
            a, b, j = -b, a + b, j - 1
        elif a < 0:
            a, b, j = a + b, -a, j + 1
        elif a == 0:
            a, b, j = b, 0, j + 1
        else:
            return (a, b, j % n)
    raise ValueError(f"({a}, {b}) is not next to sector {j}")


def neighbours(n, p):
    """The neighbours of canonical point p, counter-clockwise.

    The centre has p_1..p_n; every other point its 6 lattice neighbours starting with
    direction e1 (the neighbours of p_j are p0, p_{j-1}, r_{j-1}, q_j, r_j, p_{j+1}
    up to a cyclic shift).
    """
    if p == CENTER:
        return [(1, 0, j) for j in range(n)]
    a, b, j = p
    return [canonical(n, a + da, b + db, j) for da, db in _DIRECTIONS]


def _edge_of(A, B, j):
    """Level-m endpoints (X, direction d) of the edge whose midpoint is (A/2, B/2, j)."""
    if A % 2 == 1 and B % 2 == 0:
        return ((A + 1) // 2, B // 2, j), (-1, 0)
    if A % 2 == 0 and B % 2 == 1:
        return (A // 2, (B - 1) // 2, j), (0, 1)
    return ((A + 1) // 2, (B - 1) // 2, j), (-1, 1)


def subdivision_rows(n, scheme, rings_out, ar):
    """Stencils of the level-(m+1) points of rings 0..rings_out over level-m points.

    Parameters
    ----------
    n : int
        Valence of the centre, n >= 3.
    scheme : {"loop", "bclss"}
    rings_out : int
        Last ring of the new level; the stencils reach level-m ring
        ``rings_out // 2 + 1`` (edge points of ring rings_out need the ring beyond).
    ar : Arithmetic

    Returns
    -------
    rows : list of dict
        ``rows[i]`` maps level-m vector index -> weight for new point i (vector order).

    Notes
    -----
    SPEC sections 1-2: Loop's vertex rule (centre: beta_n, others 1/16), edge rule 3/8,
    3/8, 1/8, 1/8; the BCLSS spoke rule e_j = 3/8 p0 + sum_i c_{i-j} p_i on the n spokes
    when the scheme modifies valence n.
    """
    w = scheme_weights(n, scheme, ar)
    R = ar.rational
    rows = []

    def add(row, p, weight):
        i = point_index(n, *p)
        row[i] = row.get(i, 0) + weight

    for k in range(rings_out + 1):
        for A, B, j in ring_points(n, k):
            row = {}
            if A % 2 == 0 and B % 2 == 0:
                X = canonical(n, A // 2, B // 2, j) if (A, B) != (0, 0) else CENTER
                if X == CENTER:
                    add(row, CENTER, 1 - n * w.beta)
                    for q in neighbours(n, CENTER):
                        add(row, q, w.beta)
                else:
                    add(row, X, R(5, 8))
                    for q in neighbours(n, X):
                        add(row, q, R(1, 16))
            elif (A, B) == (1, 0):  # spoke j: edge p0 p_j
                add(row, CENTER, R(3, 8))
                for i in range(n):
                    add(row, (1, 0, i), w.spoke[(i - j) % n])
            else:
                (xa, xb, xj), d = _edge_of(A, B, j)
                X = (xa, xb, xj)
                kdir = _DIRECTIONS.index(d)
                dp, dn = _DIRECTIONS[kdir - 1], _DIRECTIONS[(kdir + 1) % 6]
                Y = canonical(n, xa + d[0], xb + d[1], xj)
                O1 = canonical(n, xa + dp[0], xb + dp[1], xj)
                O2 = canonical(n, xa + dn[0], xb + dn[1], xj)
                add(row, canonical(n, *X), R(3, 8))
                add(row, Y, R(3, 8))
                add(row, O1, R(1, 8))
                add(row, O2, R(1, 8))
            rows.append(row)
    return rows


def _rings_in(rings_out):
    return rings_out // 2 + 1


def subdivision_matrix_sympy(n, scheme, rings_out=2, rings_in=None):
    """Exact sympy matrix mapping level-m rings 0..rings_in to level-(m+1) rings 0..rings_out.

    ``rings_out = rings_in = 2`` is A ((3n+1)^2); ``rings_out = 3, rings_in = 2`` is Abar
    ((6n+1) x (3n+1)); ``rings_out = 5, rings_in = 3`` maps spline-ring nets to the
    next level's rings 0..5 ((15n+1) x (6n+1)). Entries involve cos(2 pi m/n).
    """
    rings_in = _rings_in(rings_out) if rings_in is None else rings_in
    rows = subdivision_rows(n, scheme, rings_out, SYMPY)
    M = sp.zeros(len(rows), net_size(n, rings_in))
    for i, row in enumerate(rows):
        for c, wgt in row.items():
            M[i, c] = sp.nsimplify(wgt) if isinstance(wgt, int) else wgt
    return M


@lru_cache(maxsize=256)
def _float_csr(n, scheme, rings_out, rings_in):
    ar = mp_arithmetic()
    rows = subdivision_rows(n, scheme, rings_out, ar)
    indptr = [0]
    indices, data = [], []
    for row in rows:
        for c in sorted(row):
            indices.append(c)
            data.append(float(row[c]))
        indptr.append(len(indices))
    S = sps.csr_matrix(
        (np.array(data), np.array(indices, dtype=np.int64), np.array(indptr, dtype=np.int64)),
        shape=(len(rows), net_size(n, rings_in)),
    )
    S.sort_indices()
    return S


def subdivision_matrix_float(n, scheme, rings_out=2, rings_in=None):
    """The same matrix as float64 CSR (entries rounded once from 40-digit values).

    Returns
    -------
    S : scipy.sparse.csr_matrix, (net_size(n, rings_out), net_size(n, rings_in)) float64
    """
    rings_in = _rings_in(rings_out) if rings_in is None else rings_in
    return _float_csr(int(n), scheme, int(rings_out), int(rings_in)).copy()


def two_ring_matrix(n, scheme):
    """A: (3n+1, 3n+1) float64 ndarray, the 2-ring subdivision matrix (SPEC section 1)."""
    return subdivision_matrix_float(n, scheme, 2, 2).toarray()


def spline_ring_matrix(n, scheme):
    """Abar: (6n+1, 3n+1) float64 ndarray mapping a 2-ring to the next level's rings 0..3."""
    return subdivision_matrix_float(n, scheme, 3, 2).toarray()
