"""Eigenfunctions psi_i = phi v_i on one spline ring, evaluated exactly.

SPEC section 4. The spline ring of level m covers, per sector, the region between
ring 1 and ring 2 of level m. For the BCLSS its triangles next to ring 1 are *not*
box-spline patches of their 12-point nets (their refinement uses the modified spoke
rule: the trap of SPEC section 4), so we apply one more subdivision step: the
(15n+1) x (6n+1) matrix maps the spline-ring net Abar v_i / lambda_i to the level-(m+1)
rings 0..5, and the region 2 <= X + Y <= 4 (level-(m+1) sector lattice coordinates) is
covered per sector by 12 genuine box-spline patches (7 up, 5 down) whose 12-point nets
lie in rings 1..5. The same route is exact for Loop.

Derivatives are with respect to the level-(m+1) lattice coordinates (X, Y) of the
sector; derivatives in level-m coordinates carry a factor 2 per order.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from bclss_runtime.box_spline import OFFSETS, down_triangle_offsets, evaluate_basis

from .box_spline import box_spline_coefficients_float
from .eigen_tables import to_float
from .eigenstructure import eigenstructure
from .local_net import canonical, point_index, subdivision_matrix_float

__all__ = [
    "ring_triangles",
    "naive_ring_triangles",
    "refined_ring_net",
    "RingEvaluator",
    "ring_evaluator",
    "sample_points",
]


def _net_indices(n, kind, X, Y, sector):
    """Vector indices of the 12-point net of one triangle (level-(m+1) numbering)."""
    offs = OFFSETS if kind == "up" else down_triangle_offsets()
    return np.array([point_index(n, *canonical(n, X + a, Y + b, sector)) for a, b in offs])


def ring_triangles(n, sector=0):
    """The 12 box-spline triangles of one sector of the spline ring.

    Returns
    -------
    tris : list of (kind, X, Y)
        ``kind`` is "up" (corners (X,Y), (X+1,Y), (X,Y+1)) or "down" (corners
        (X+1,Y), (X+1,Y+1), (X,Y+1)); 2 <= X+Y <= 4 on the triangle, X, Y >= 0.
    nets : (12, 12) int64 array
        Row t: indices into the level-(m+1) rings 0..5 vector of the net of triangle t.
    """
    tris = [("up", X, s - X) for s in (2, 3) for X in range(s + 1)]
    tris += [("down", X, s - X) for s in (1, 2) for X in range(s + 1)]
    nets = np.array([_net_indices(n, k, X, Y, sector) for k, X, Y in tris], dtype=np.int64)
    return tris, nets


def naive_ring_triangles(n, sector=0):
    """The 3 triangles of the level-m spline ring with their nets in rings 0..3.

    Box-spline patches of these nets are exact for Loop only (a test contrasts them
    with the exact evaluation for the BCLSS).
    """
    tris = [("up", 1, 0), ("up", 0, 1), ("down", 0, 0)]
    nets = np.array([_net_indices(n, k, X, Y, sector) for k, X, Y in tris], dtype=np.int64)
    return tris, nets


@lru_cache(maxsize=64)
def refined_ring_net(n, scheme):
    """Level-(m+1) rings 0..5 of the eigenvectors: (15n+1, m) float64.

    ``subdivision(rings 0..3 -> rings 0..5) @ (Abar v_i / lambda_i)``.
    """
    E = eigenstructure(n, scheme)
    ring = to_float(E.right_ring)
    S = subdivision_matrix_float(n, scheme, 5, 3)
    return S @ ring, to_float(E.leading)


def sample_points(k):
    """Sample grid of one triangle: (u, v) = (i/k, j/k), i + j <= k; (N, 2) float64."""
    return np.array([(i / k, j / k) for i in range(k + 1) for j in range(k + 1 - i)])


@dataclass
class RingEvaluator:
    """Evaluates psi_0..psi_{m-1} and their derivatives on the 12 triangles of a sector.

    Attributes
    ----------
    n : int
    scheme : str
    tris : list of (kind, X, Y)
    nets : (12, 12) int64
    values : (12, 12, m) float64
        Net values of each triangle for each mode.
    eigenvalues : (m,) float64
    coeffs : (12, 15) float64
        Box-spline coefficient table.
    """

    n: int
    scheme: str
    tris: list
    nets: np.ndarray
    values: np.ndarray
    eigenvalues: np.ndarray
    coeffs: np.ndarray

    def evaluate(self, tri, x1, x2):
        """Derivatives of all modes at points of triangles.

        Parameters
        ----------
        tri : (k,) int array
            Triangle index 0..11 of each point.
        x1, x2 : (k,) float arrays
            Offsets from the triangle's (X, Y) in lattice coordinates (up: x1, x2 >= 0,
            x1 + x2 <= 1; down: x1, x2 <= 1, x1 + x2 >= 1).

        Returns
        -------
        d : (6, k, m) float64
            [value, d/dX, d/dY, d2/dX2, d2/dXdY, d2/dY2] of psi_i at each point.
        """
        tri = np.asarray(tri, dtype=np.int64)
        x1 = np.asarray(x1, dtype=np.float64)
        x2 = np.asarray(x2, dtype=np.float64)
        down = np.array([self.tris[t][0] == "down" for t in range(len(self.tris))])[tri]
        u = np.where(down, 1 - x1, x1)
        v = np.where(down, 1 - x2, x2)
        B = evaluate_basis(self.coeffs, u, v)  # (6, k, 12)
        d = np.einsum("rkj,kjm->rkm", B, self.values[tri])
        d[1:3, down] *= -1
        return d


@lru_cache(maxsize=64)
def ring_evaluator(n, scheme, sector=0):
    """:class:`RingEvaluator` of sector ``sector`` (cached)."""
    U, lam = refined_ring_net(n, scheme)
    tris, nets = ring_triangles(n, sector)
    return RingEvaluator(n, scheme, tris, nets, U[nets], lam, box_spline_coefficients_float())
