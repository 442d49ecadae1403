"""The symmetric correction ``S_{a,b}`` of hybrid vertices (docs/corrections.md, paper section 3).

The correction stencil ``p0 <- alpha p0 + (1 - alpha)/n sum p_i`` scales d3 by alpha and
leaves d1, d2, d4, d5 unchanged (it moves p0 only, and ``p0 - mean(p_i)`` is the only
1-ring quantity it changes). ``S_{a,b}``: (1) one BCLSS step; (2) classify (exact now,
docs/classification.md); (3) a more steps; (4) apply the stencil with ``alpha = alpha_T^(1/b)``
to the vertices found hybrid; (5) b - 1 more times: one step, then the stencil;
(6) continue with the plain BCLSS (``subdivide(result.V, result.F, k)``).

Safety margin. The total factor ``alpha_T`` is chosen so that the corrected vertex lands
at ``r' = r_lo(theta) - margin`` (elliptic) or ``r' = r_hi(theta) + margin``
(hyperbolic), with ``r_min``/``r_max`` in place of ``r_lo``/``r_hi`` for
``bounds="chart_free"``; ``r' = rho/(rho + alpha_T h3)`` and theta is unchanged.
The default ``margin = 0.02`` (absolute, in r) is about 40 % of the narrowest hybrid
band of the paper's Table 1 (n = 7: 0.404..0.455) and far above the accuracy of the
stored boundaries (sampling < 3.3e-6, linear interpolation up to 4.2e-5 at their kinks):
the paper (Fig. 2) notes that artifacts can remain at the exact
bound. ``target="nearest"`` picks the reachable class needing the smaller
``|log alpha_T|``; a vertex where neither is reachable (e.g. ``h3 = 0``, or the margin
leaves no room) is reported in ``uncorrectable``.

Error control. With ``delta = p0 - mean(p_i)`` after step (1), the limit point moves by
``mu^a (1 - n kappa)(alpha - 1) sum_{i<b} (alpha mu)^i delta`` (the sum, not the paper's
0/0-prone closed form). Given ``eps`` and no ``a``, the smallest ``a >= 0`` for which
every corrected vertex's bound is below ``eps`` is used.
"""

from dataclasses import dataclass

import numpy as np

from .classification import ELLIPTIC, HYBRID, HYPERBOLIC, Classification, check_has_charts, classify_topology
from .correction_report import uncorrectable_reasons
from .errors import BclssError, MeshError, ParameterError
from .mesh import as_mesh
from .parameters import (
    BOUNDS,
    DEFAULT_MARGIN,
    TARGETS,
    check_choice,
    check_int,
    check_margin,
    check_output_size,
    check_positive,
    resolve_tables,
)
from .rings import closed_rings
from .stencils import loop_kappa, subdominant_eigenvalue
from .subdivision import Refiner

__all__ = [
    "SymmetricCorrection",
    "total_scale_factor",
    "limit_displacement",
    "apply_correction_stencil",
    "correct_symmetric",
]

_MAX_A = 8


def total_scale_factor(h, theta, bounds, target="nearest", margin=DEFAULT_MARGIN, use_chart=True):
    """Total factor ``alpha_T`` on h3 that makes a vertex elliptic or hyperbolic.

    Parameters
    ----------
    h : (k,3) float64 array
        Oriented ``(h3, h4, h5)``, ``h3 >= 0``.
    theta : (k,) float64 array
    bounds : ChartBounds
        Of the vertices' valence.
    target : {"nearest", "elliptic", "hyperbolic"}
    margin : float
        Safety margin in r (module docstring), >= 0.
    use_chart : bool
        True: ``r_lo(theta)``/``r_hi(theta)``; False: the chart-free ``r_min``/``r_max``.

    Returns
    -------
    alpha_T : (k,) float64 array
        > 0; NaN where the target class is not reachable.
    target_code : (k,) int8 array
        ELLIPTIC or HYPERBOLIC, -1 where unreachable.

    Raises
    ------
    ParameterError
        Unknown ``target`` or a ``margin`` that is not a finite number >= 0.

    Notes
    -----
    docs/corrections.md: ``r' = rho/(rho + alpha_T h3)``; solving for ``r' = r_target`` gives
    ``alpha_T = rho (1 - r_target)/(r_target h3)``.
    """
    check_choice(target, "target", TARGETS)
    check_margin(margin)
    h = np.asarray(h, dtype=np.float64)
    rho = np.hypot(h[:, 1], h[:, 2])
    h3 = h[:, 0]
    if use_chart:
        r_e = bounds.r_lo_at(theta) - margin
        r_h = bounds.r_hi_at(theta) + margin
    else:
        r_e = np.full(h3.shape, bounds.r_min - margin)
        r_h = np.full(h3.shape, bounds.r_max + margin)
    usable = (h3 > 0) & (rho > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        a_e = np.where(usable & (r_e > 0), rho * (1 - r_e) / (r_e * h3), np.nan)
        a_h = np.where(usable & (r_h < 1), rho * (1 - r_h) / (r_h * h3), np.nan)
        if target == "elliptic":
            a_h = np.full_like(a_h, np.nan)
        elif target == "hyperbolic":
            a_e = np.full_like(a_e, np.nan)
        cost_e = np.where(np.isfinite(a_e), np.abs(np.log(a_e)), np.inf)
        cost_h = np.where(np.isfinite(a_h), np.abs(np.log(a_h)), np.inf)
    pick_e = cost_e <= cost_h
    alpha = np.where(pick_e, a_e, a_h)
    code = np.where(pick_e, ELLIPTIC, HYPERBOLIC).astype(np.int8)
    code[~np.isfinite(alpha)] = -1
    return alpha, code


def limit_displacement(delta, n, alpha, a, b):
    """Limit-point displacement of ``S_{a,b}`` at a corrected vertex.

    Parameters
    ----------
    delta : (k,3) float64 array
        ``p0 - mean(p_i)`` after step (1).
    n : (k,) int array
        Valences.
    alpha : (k,) float64 array
        Per-application factor ``alpha_T^(1/b)``.
    a, b : int

    Returns
    -------
    D : (k,3) float64 array
        ``mu^a (1 - n kappa)(alpha - 1) sum_{i<b} (alpha mu)^i delta``.

    Notes
    -----
    docs/corrections.md (telescoping sum; paper section 3.2).
    """
    n = np.asarray(n)
    mu = subdominant_eigenvalue(n) ** 2
    s = np.zeros(np.shape(alpha))
    for i in range(int(b)):
        s = s + (alpha * mu) ** i
    f = mu**a * (1.0 - n * loop_kappa(n)) * (alpha - 1.0) * s
    return f[:, None] * np.asarray(delta, dtype=np.float64)


def apply_correction_stencil(V, F, vertices, alpha):
    """Apply ``p0 <- alpha p0 + (1 - alpha)/n sum p_i`` at some interior vertices.

    Parameters
    ----------
    V : (N,3) array_like
        Never modified.
    F : (m,3) array_like of int
    vertices : (k,) int array
        Interior vertices, pairwise non-adjacent (their 1-ring means use the old
        positions in any case).
    alpha : (k,) float64 array

    Returns
    -------
    V_new : (N,3) float64 array
    delta : (k,3) float64 array
        ``p0 - mean(p_i)`` before the stencil.

    Raises
    ------
    MeshError
        Invalid mesh, or a listed vertex that is out of range or on the boundary (the
        message names it).

    Notes
    -----
    docs/corrections.md, paper Fig. 1. Vectorised per valence.
    """
    mesh = as_mesh(V, F)
    vertices, alpha = _stencil_arguments(vertices, alpha)
    out = (vertices < 0) | (vertices >= mesh.n_vertices)
    if out.any():
        v = int(vertices[out][0])
        raise MeshError(f"vertex {v} is out of range: the mesh has {mesh.n_vertices} vertices", vertex=v)
    on_boundary = np.asarray(mesh.connectivity.is_boundary_vertex)[vertices]
    if on_boundary.any():
        v = int(vertices[on_boundary][0])
        raise MeshError(f"vertex {v} is a boundary vertex: the correction stencil needs interior vertices",
                        vertex=v)
    V = np.array(mesh.V)
    delta = stencil_in_place(V, mesh.connectivity, vertices, alpha)
    return V, delta


def _stencil_arguments(vertices, alpha):
    """``vertices`` as a 1-D int64 array and ``alpha`` as finite float64 of the same length."""
    try:
        v = np.asarray(vertices)
        a = np.asarray(alpha)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"vertices and alpha must be arrays: {exc}") from None
    if v.ndim > 1 or (v.size and v.dtype.kind not in "iu"):
        raise ParameterError(f"vertices must be a 1-D array of integer vertex ids, got {v.dtype} {v.shape}")
    if a.ndim > 1 or a.dtype.kind not in "iuf" or a.size != v.size:
        raise ParameterError(f"alpha must be {v.size} real numbers (one per vertex), got {a.dtype} {a.shape}")
    a = np.asarray(a, dtype=np.float64).reshape(-1)
    if not np.isfinite(a).all():
        raise ParameterError(f"alpha must be finite, got {a[~np.isfinite(a)][0]}")
    return np.asarray(v, dtype=np.int64).reshape(-1), a


def ring_means(V, topo, vertices):
    """Mean of each vertex's 1-ring, (k,3), from ``topo``'s rings (interior vertices)."""
    val = np.asarray(topo.valence)[vertices]
    mean = np.empty((vertices.size, 3))
    for n in np.unique(val):
        sel = np.flatnonzero(val == n)
        closed = closed_rings(topo, vertices[sel], n)
        mean[sel] = V[closed[:, 1:]].mean(axis=1)
    return mean


def stencil_in_place(V, topo, vertices, alpha):
    """Apply the correction stencil to ``V`` in place; returns delta (k,3) before it."""
    mean = ring_means(V, topo, vertices)
    p0 = V[vertices]
    V[vertices] = alpha[:, None] * p0 + (1.0 - alpha[:, None]) * mean
    return p0 - mean


@dataclass(frozen=True, eq=False)
class SymmetricCorrection:
    """Result of :func:`correct_symmetric`.

    Attributes
    ----------
    V : (N,3) float64 array
        Control points after the last correction (level ``level``); subdividing them
        with the plain BCLSS is step (6).
    F : (M,3) int64 array
    level : int
        Subdivision steps from the input: ``1 + a + max(b, 1) - 1``.
    a, b : int
    classification : Classification
        Of the level-1 mesh (step 2).
    after : Classification
        Of the result mesh (level ``level``, exact there).
    vertex : (k,) int64 array
        Corrected vertices (ids are kept by subdivision: old vertices come first).
    valence : (k,) int64 array
    target : (k,) int8 array
        ELLIPTIC or HYPERBOLIC.
    alpha_T, alpha : (k,) float64 arrays
        Total factor and per-application factor ``alpha_T^(1/b)``.
    delta : (k,3) float64 array
        ``p0 - mean(p_i)`` after step (1).
    limit_displacement : (k,3) float64 array
        Predicted move of the vertex's limit point (docs/corrections.md).
    displacement_bound : (k,) float64 array
        Its norm.
    uncorrectable : (u,) int64 array
        Hybrid vertices where no class was reachable (left as they are).
    uncorrectable_reason : (u,) object array of str
        Why, per uncorrectable vertex.
    """

    V: np.ndarray
    F: np.ndarray
    level: int
    a: int
    b: int
    classification: Classification
    after: Classification
    vertex: np.ndarray
    valence: np.ndarray
    target: np.ndarray
    alpha_T: np.ndarray
    alpha: np.ndarray
    delta: np.ndarray
    limit_displacement: np.ndarray
    displacement_bound: np.ndarray
    uncorrectable: np.ndarray
    uncorrectable_reason: np.ndarray

    method = "symmetric"

    def summary(self):
        """One-line report: parameters, counts, largest predicted move, level."""
        move = self.displacement_bound.max() if self.vertex.size else 0.0
        return (f"symmetric S_(a={self.a},b={self.b}): {self.vertex.size} corrected, "
                f"{self.uncorrectable.size} uncorrectable, max predicted limit displacement "
                f"{move:.3g} (mesh units), level {self.level}")


def correct_symmetric(V, F=None, a=None, b=1, eps=None, target="nearest", tables=None,
                      margin=DEFAULT_MARGIN, bounds="chart", max_faces=None):
    """Correct hybrid vertices with the symmetric algorithm ``S_{a,b}``.

    Parameters
    ----------
    V : (n,3) array_like
        Control points; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    a : int >= 0, optional
        Delay (extra steps before the first correction). Default: the smallest a with
        every displacement bound below ``eps``, or 0 without ``eps``.
    b : int >= 0
        Number of applications (b = 0: no correction, ``S_{a,0}`` is plain BCLSS).
    eps : float > 0, optional
        Tolerance on the limit-point displacement (used when ``a`` is None; with an
        explicit ``a`` a bound above ``eps`` raises).
    target : {"nearest", "elliptic", "hyperbolic"}
    tables : Tables or path, optional
    margin : float
        Safety margin in r (module docstring).
    bounds : {"chart", "chart_free"}
        ``r_lo(theta)``/``r_hi(theta)`` (smaller changes) or ``r_min``/``r_max``.
    max_faces : int, optional
        Refuse an output above this many faces (default
        :data:`~bclss_runtime.parameters.MAX_FACES`), checked before refining.

    Returns
    -------
    result : SymmetricCorrection

    Raises
    ------
    MeshError
        Invalid mesh.
    BclssError
        ``eps`` needs ``a`` > 8 (the mesh would grow by 4**9), or an explicit ``a``
        violates ``eps``.
    ParameterError
        Bad parameters (also a ValueError); the message names the parameter.

    Notes
    -----
    docs/corrections.md; paper section 3 (algorithm, bounds 3.1, error 3.2).
    """
    b = check_int(b, "b", 0)
    if a is not None:
        a = check_int(a, "a", 0)
    if eps is not None:
        eps = check_positive(eps, "eps")
    check_choice(bounds, "bounds", BOUNDS)
    check_choice(target, "target", TARGETS)
    check_margin(margin)
    mesh = as_mesh(V, F)
    tables = resolve_tables(tables)
    check_has_charts(tables)
    if a is not None:  # refuse before the first step when the size is known already
        check_output_size(mesh.n_faces, a + max(b, 1), max_faces,
                          f"the symmetric correction S_(a={a},b={b}) (1 + a + max(b, 1) - 1 steps)")
    else:
        check_output_size(mesh.n_faces, max(b, 1), max_faces,
                          f"the symmetric correction with b = {b} (at least max(b, 1) steps)")
    ref = Refiner(mesh.connectivity, "bclss")
    V1 = ref.step(mesh.V)  # step (1)
    topo1 = ref.rings()
    cls = classify_topology(V1, topo1, tables)  # step (2): exact at level 1
    hyb = np.flatnonzero(cls.code == HYBRID)
    alpha_T = np.full(hyb.size, np.nan)
    tcode = np.full(hyb.size, -1, dtype=np.int8)
    for n in np.unique(cls.valence[hyb]):
        sel = np.flatnonzero(cls.valence[hyb] == n)
        rows = hyb[sel]
        alpha_T[sel], tcode[sel] = total_scale_factor(
            cls.h[rows], cls.theta[rows], tables.chart_bounds(int(n)), target, margin,
            use_chart=(bounds == "chart"))
    good = tcode >= 0
    rows = hyb[good]
    verts = cls.vertex[rows]
    nval = cls.valence[rows]
    alpha_T, tcode = alpha_T[good], tcode[good]
    alpha = alpha_T ** (1.0 / b) if b > 0 else np.ones_like(alpha_T)
    delta = V1[verts] - ring_means(V1, topo1, verts)
    if b == 0 or verts.size == 0:
        a = 0 if a is None else a
    elif a is None:
        a = 0
        if eps is not None:
            c0 = np.linalg.norm(limit_displacement(delta, nval, alpha, 0, b), axis=1).max()
            mu_max = float((subdominant_eigenvalue(nval) ** 2).max())
            while c0 * mu_max**a >= eps:
                a += 1
                if a > _MAX_A:
                    raise BclssError(f"eps = {eps:g} needs a > {_MAX_A} delay steps")
            while a > 0 and np.linalg.norm(limit_displacement(delta, nval, alpha, a - 1, b), axis=1).max() < eps:
                a -= 1
    D = limit_displacement(delta, nval, alpha, a, b) if b > 0 else np.zeros((verts.size, 3))
    bound = np.linalg.norm(D, axis=1)
    if eps is not None and bound.size and bound.max() >= eps:
        raise BclssError(f"a = {a} gives a limit displacement {bound.max():.3g} >= eps = {eps:g}")
    level = 1 + a + max(b, 1) - 1
    check_output_size(mesh.n_faces, level, max_faces,
                      f"the symmetric correction S_(a={a},b={b}) (1 + a + max(b, 1) - 1 steps)")
    Vc = V1
    for _ in range(a):  # step (3)
        Vc = ref.step(Vc, final=ref.level + 1 == level)
    for i in range(b):  # steps (4), (5)
        if i:
            Vc = ref.step(Vc, final=ref.level + 1 == level)
        if verts.size:
            if Vc is V1:
                Vc = V1.copy()
            stencil_in_place(Vc, ref.rings(), verts, alpha)
    unc_rows = hyb[~good]
    after = classify_topology(Vc, ref.rings(), tables)
    return SymmetricCorrection(
        V=Vc, F=ref.faces, level=level, a=int(a), b=b, classification=cls, after=after, vertex=verts,
        valence=nval, target=tcode, alpha_T=alpha_T, alpha=alpha, delta=delta,
        limit_displacement=D, displacement_bound=bound,
        uncorrectable=cls.vertex[unc_rows],
        uncorrectable_reason=uncorrectable_reasons(cls, unc_rows, tables, margin, bounds),
    )
