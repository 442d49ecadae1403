"""Local optimisation of hybrid vertices (SPEC section 8, paper section 4).

For a hybrid vertex with oriented normal ``nrm`` and normal components ``h`` a target
``h'`` in the non-hybrid region is chosen and the 1-ring moves by the minimum-norm
solution of ``W_n dp = [0, 0, 0, h' - h]^T nrm^T``: ``p' = p + W_n^+ (d' - W_n p)``.
d0 (limit point) and d1, d2 (tangent plane) stay; only normal components change, and
tangential changes never reduce ``|p' - p|`` (paper 4.2).

Targets (``target=``):

* ``"min_norm"`` (default, beyond the paper): the ``h'`` minimising
  ``|P (h' - h)|``, ``P = W_n^+[:, 3:6]``, over the non-hybrid region bounded by
  ``r_lo(theta) - margin`` (elliptic) and ``r_hi(theta) + margin`` (hyperbolic). With
  ``G = P^T P = diag(g3, g4, g4)`` (Fourier orthogonality) and
  ``u = G^(1/2) h`` the region is, in every half-plane of fixed theta', a wedge of polar
  angle ``tan(phi) = sqrt(g4/g3) r/(1 - r)``; the distance from u to each wedge is a 2-D
  projection. theta' is searched on a 360-point grid plus the vertex's own theta, then
  refined twice locally. Since the class is invariant under ``h -> t h`` (t != 0), the
  antipodal half of the double cone is searched too. Including the vertex's own theta
  makes the result never worse than the paper's variant with the same margin.
* ``"paper"``: ``h' = (alpha_T h3, h4, h5)`` with ``alpha_T`` from section 7
  (:func:`~bclss_runtime.symmetric_correction.total_scale_factor`), then, with
  ``improve=True``, the paper's improvement 4.2 as corrected in SPEC section 8:
  ``h' <- t* h'``, ``t* = (h^T G h')/(h'^T G h')`` (a scaling of the NEW components,
  which keeps the class; t* lies strictly between 1 and ``1/alpha_T``).

Exactness and isolation (default ``isolation_steps="auto"``). The issue asks that d0,
d1, d2 of every extraordinary vertex stay (to 1e-12 relative). On the input net that
fails in two ways: d = W p is exact only when no spoke joins two BCLSS-modified vertices
(SPEC section 6), and overlapping systems may have more rows than unknowns. Two adjacent
valence-5 vertices, for instance, share four unknowns (both centres, two common
neighbours); after one BCLSS step they share one (the old edge's midpoint), but where
most vertices are extraordinary and adjacent (random hulls, the bundled bunny) the
level-1 clusters are still over-determined: with every participating vertex held by 6
rows, a cluster of c level-0-adjacent vertices has about 6 c rows for about 5 c
unknowns. On the bundled bunny one step leaves 2 of 20 hybrid vertices' solves exact
(3 of 21 with the tests' Table 1 stand-in charts), every one with its d0 rows dropped,
so d0..d2 move by up to 5e-3 relative; on a 100k random hull about 1300 of 5000. After two steps every extraordinary 1-ring
is disjoint from every other and each W p = d' system is solved alone and exactly.

So ``"auto"`` takes the fewest steps, 0 (only if no two BCLSS-modified vertices are
adjacent), 1 or 2, after which every cluster's system holds exactly *with* its d0 rows:
a level is rejected at once if a cluster has more rows than unknowns (counted with all
hybrid vertices, before targets are computed), else after the solve if a cluster needed
its d0 rows dropped or was left with a residual. Level 2 always succeeds. Each level is
one more step from the previous one (:func:`~bclss_runtime.subdivision.subdivision_levels_tracking_rings`:
the 1-rings of the old vertices are carried by index arithmetic, the refined mesh is not
validated again). We preferred this to relaxing the participants (holding non-hybrid
neighbours only on d0..d2 and their class instead of all 6 rows): by the same count a
participant then brings 3 rows for roughly 3 free unknowns (its centre and the ring
vertices not pinned by further extraordinary vertices), so dense clusters stay
borderline, and its d3..d5 move, so its class has to be re-checked after the solve with
no guarantee; isolation is exact by construction and, because only the irregular
vertices are classified and solved, cheap even at 16 times the size. The price is a
finer output mesh (16x the faces at level 2).

``isolation_steps=0`` keeps the paper's setting on a net without adjacent extraordinary
vertices: rings may share one (q-type) or two (r-type) vertices (paper 4.3), and the
5-5 cases drop their d0 rows (the limit points then move) or are solved in the
least-squares sense, reported by ``dropped_d0`` and ``exact``. On a net with adjacent
BCLSS-modified vertices it raises ParameterError: their coefficients are exact only on
the level-1 rings, which a level-0 solve does not move consistently. An explicit 1
isolates adjacent vertices by one step, as before.

Joint minimum-norm solve. Unknowns: the displacements of every vertex of the closed
1-rings of the hybrid vertices (a shared vertex is one unknown, so it gets a single
position). Constraints: all 6 rows ``W_n dp = d' - d`` of each hybrid vertex, and
``W_n dp = 0`` (restricted to the moving vertices) for every other BCLSS vertex whose
1-ring contains a moving vertex (it "takes part with d' = d", paper 4.3). A hybrid
vertex whose system couples to no other is solved in one batched ``W^+`` product per
valence. Coupled clusters (connected components of the constraint graph) are solved
together: small ones as batched dense pseudo-inverses; if a cluster's stacked system is
rank-deficient its d0 rows are dropped (the limit points may then move, as in the
paper's n1 = n2 = 5 case) and, if still deficient, the least-squares minimum-norm
solution is used and the vertices are reported as not exact. Clusters above
``_DENSE_MAX_ROWS`` rows use sparse normal equations ``J J^T y = rhs``, ``dp = J^T y``
(SuperLU; d0 rows dropped, then a 1e-12 relative Tikhonov term, if singular).

The paper's own pairwise procedure (average the two separate solutions at a shared
vertex, then re-solve with that vertex fixed) is not implemented: the joint solve
satisfies the same constraints with a single position per shared vertex and a smaller
total change.
"""

from dataclasses import dataclass
from numbers import Real

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from .chart_bounds import chart_bounds
from .classification import (
    DEGENERATE,
    ELLIPTIC,
    FLAT,
    HYBRID,
    HYPERBOLIC,
    UNSUPPORTED,
    Classification,
    classify_topology,
    modified_vertices,
)
from .errors import ParameterError
from .mesh import mesh_connectivity
from .subdivision import subdivision_levels_tracking_rings
from .symmetric_correction import DEFAULT_MARGIN, TARGETS, total_scale_factor
from .table_file import load_tables

__all__ = [
    "OPTIMIZE_TARGETS",
    "OptimizedCorrection",
    "normal_metric",
    "min_norm_targets",
    "paper_targets",
    "ring_displacement",
    "correct_optimize",
]

OPTIMIZE_TARGETS = ("min_norm", "paper")
_DENSE_MAX_ROWS = 48
_RANK_RTOL = 1e-10
_COARSE = 360
_MAX_ISOLATION_STEPS = 3  # 64 times the faces; "auto" never needs more than 2


def normal_metric(W_pinv):
    """``(g3, g4)`` of ``G = P^T P``, ``P = W_pinv[:, 3:6]`` (G = diag(g3, g4, g4)).

    Parameters
    ----------
    W_pinv : (n+1, 6) float64 array

    Returns
    -------
    g3, g4 : float
    """
    P = np.asarray(W_pinv)[:, 3:6]
    G = P.T @ P
    return float(G[0, 0]), float(0.5 * (G[1, 1] + G[2, 2]))


def ring_displacement(W_pinv, delta_d):
    """Minimum-norm 1-ring change for a change of the eigencoefficients.

    Parameters
    ----------
    W_pinv : (n+1, 6) float64 array
    delta_d : (G, 6, 3) float64 array
        ``d' - W p``.

    Returns
    -------
    dp : (G, n+1, 3) float64 array
        ``W^+ (d' - W p)``; ``p' = p + dp``.

    Notes
    -----
    SPEC section 8 (exact for n = 5, minimum norm for n > 5).
    """
    return np.einsum("ij,gjc->gic", np.asarray(W_pinv, dtype=np.float64), np.asarray(delta_d, dtype=np.float64))


def _wedge_best(u3, ru, th, cand, bounds, sq, margin, which):
    """Best target over candidate half-planes; returns (dist2, x3, xr, theta', sign, code).

    ``cand`` is (M,) (one grid shared by all k vertices: the wedges are computed once)
    or (k, M). In the half-plane of theta' the vertex is the point
    ``y = sign (u3, ru cos(theta - theta'))`` at squared distance
    ``ru^2 sin^2(theta - theta')`` from it; the distance from y to a wedge between the
    rays ``e_a, e_b`` (polar angles in [0, pi/2]) is 0 inside, else
    ``|y|^2 - max(y.e_a, y.e_b, 0)^2``. Since ``|y|^2 + ru^2 sin^2 = |u|^2`` the total
    is ``|u|^2 - t^2`` outside. Only the minimiser's projection is formed.
    """
    k = u3.size
    shared = cand.ndim == 1
    flat_c = cand.ravel()
    r_e = (bounds.r_lo_at(flat_c) - margin).reshape(cand.shape)
    r_h = (bounds.r_hi_at(flat_c) + margin).reshape(cand.shape)
    cb = cand[None, :] if shared else cand
    delta = th[:, None] - cb
    c = np.cos(delta)
    const = (ru[:, None] * np.sin(delta)) ** 2
    U2 = (u3 * u3 + ru * ru)[:, None]
    rows = np.arange(k)
    best = np.full(k, np.inf)
    bj = np.zeros(k, dtype=np.int64)
    bsign = np.ones(k)
    bcode = np.full(k, -1, dtype=np.int8)
    bwedge = np.zeros(k, dtype=np.int64)
    wedges = []
    with np.errstate(invalid="ignore", divide="ignore"):
        if which in ("nearest", "elliptic"):
            phi = np.arctan(sq * r_e / (1.0 - r_e))
            wedges.append((ELLIPTIC, np.zeros_like(phi), phi, r_e > 0))
        if which in ("nearest", "hyperbolic"):
            phi = np.arctan(sq * r_h / (1.0 - r_h))
            wedges.append((HYPERBOLIC, phi, np.full_like(phi, 0.5 * np.pi), r_h < 1))
    wedges = [(code, pa, pb, valid, np.cos(pa), np.sin(pa), np.cos(pb), np.sin(pb))
              for code, pa, pb, valid in wedges]
    if shared:
        wedges = [(w[0],) + tuple(a[None, :] for a in w[1:]) for w in wedges]
    for sign in (1.0, -1.0):
        y3 = sign * u3[:, None]
        yr = sign * ru[:, None] * c
        for w_i, (code, pa, pb, valid, ea3, ear, eb3, ebr) in enumerate(wedges):
            inside = (ea3 * yr - ear * y3 >= 0) & (y3 * ebr - yr * eb3 >= 0)
            t = np.maximum(np.maximum(y3 * ea3 + yr * ear, y3 * eb3 + yr * ebr), 0.0)
            dist = np.where(inside, const, U2 - t * t)
            ok = valid & np.where(inside, U2 - const > 1e-300, t > 1e-300)
            dist = np.where(ok, dist, np.inf)
            j = np.argmin(dist, axis=1)
            dj = dist[rows, j]
            better = dj < best
            best = np.where(better, dj, best)
            bj = np.where(better, j, bj)
            bsign = np.where(better, sign, bsign)
            bcode = np.where(better, code, bcode)
            bwedge = np.where(better, w_i, bwedge)
    # the projection at the minimiser
    def pick(a):
        return a[0, bj] if shared else a[rows, bj]

    bth = cand[bj] if shared else cand[rows, bj]
    cj = c[rows, bj]
    y3 = bsign * u3
    yr = bsign * ru * cj
    x3 = np.zeros(k)
    xr = np.zeros(k)
    for w_i, (code, pa, pb, valid, ea3, ear, eb3, ebr) in enumerate(wedges):
        m = bwedge == w_i
        if not m.any():
            continue
        a3, ar, b3, br = (pick(a)[m] for a in (ea3, ear, eb3, ebr))
        Y3, YR = y3[m], yr[m]
        inside = (a3 * YR - ar * Y3 >= 0) & (Y3 * br - YR * b3 >= 0)
        ta = np.maximum(0.0, Y3 * a3 + YR * ar)
        tb = np.maximum(0.0, Y3 * b3 + YR * br)
        use_a = ta >= tb
        x3[m] = np.where(inside, Y3, np.where(use_a, ta * a3, tb * b3))
        xr[m] = np.where(inside, YR, np.where(use_a, ta * ar, tb * br))
    none = ~np.isfinite(best)
    bth = np.where(none, th, bth)
    return best, x3, xr, bth, bsign, bcode


def min_norm_targets(h, theta, bounds, g3, g4, margin=DEFAULT_MARGIN, which="nearest"):
    """Targets ``h'`` of least ``|P (h' - h)|`` in the non-hybrid region (module docstring).

    Parameters
    ----------
    h : (k,3) float64 array
        Oriented normal components (h3 >= 0).
    theta : (k,) float64 array
    bounds : ChartBounds
    g3, g4 : float
        :func:`normal_metric`.
    margin : float
        Safety margin in r.
    which : {"nearest", "elliptic", "hyperbolic"}
        Region searched.

    Returns
    -------
    h_target : (k,3) float64 array
        NaN where no target exists.
    code : (k,) int8 array
        ELLIPTIC, HYPERBOLIC, or -1 (none).

    Notes
    -----
    SPEC section 8 (default target).
    """
    h = np.asarray(h, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    s3, s4 = np.sqrt(g3), np.sqrt(g4)
    u3 = s3 * h[:, 0]
    ru = s4 * np.hypot(h[:, 1], h[:, 2])
    sq = np.sqrt(g4 / g3)
    grid = np.arange(_COARSE) * (2 * np.pi / _COARSE)
    res = _wedge_best(u3, ru, theta, grid, bounds, sq, margin, which)
    own = _wedge_best(u3, ru, theta, theta[:, None], bounds, sq, margin, which)
    better = own[0] < res[0]
    res = tuple(np.where(better, a, b) for a, b in zip(own, res))
    step = 2 * np.pi / _COARSE
    for _ in range(2):
        local = res[3][:, None] + np.linspace(-step, step, 17)[None, :]
        new = _wedge_best(u3, ru, theta, local, bounds, sq, margin, which)
        better = new[0] < res[0]
        res = tuple(np.where(better, a, b) for a, b in zip(new, res))
        step /= 8
    dist, x3, xr, th, sign, code = res
    out = np.stack([sign * x3 / s3, sign * xr / s4 * np.cos(th), sign * xr / s4 * np.sin(th)], axis=1)
    bad = ~np.isfinite(dist)
    out[bad] = np.nan
    code = np.asarray(code, dtype=np.int8)
    code[bad] = -1
    return out, code


def paper_targets(h, theta, bounds, g3, g4, margin=DEFAULT_MARGIN, which="nearest",
                  improve=True, use_chart=True):
    """The paper's targets ``h' = t* (alpha_T h3, h4, h5)`` (SPEC section 8).

    Parameters
    ----------
    h : (k,3) float64 array
    theta : (k,) float64 array
    bounds : ChartBounds
    g3, g4 : float
    margin : float
    which : {"nearest", "elliptic", "hyperbolic"}
    improve : bool
        Apply the scaling improvement (paper 4.2, SPEC's corrected formula); False gives
        the un-improved ``(alpha_T h3, h4, h5)``.
    use_chart : bool
        ``alpha_T`` from ``r_lo``/``r_hi`` (True) or from ``r_min``/``r_max``.

    Returns
    -------
    h_target : (k,3) float64 array
    code : (k,) int8 array
    """
    h = np.asarray(h, dtype=np.float64)
    alpha_T, code = total_scale_factor(h, theta, bounds, which, margin, use_chart)
    ht = h.copy()
    ht[:, 0] *= alpha_T
    if improve:
        g = np.array([g3, g4, g4])
        t = np.einsum("ki,i,ki->k", h, g, ht) / np.einsum("ki,i,ki->k", ht, g, ht)
        ht *= t[:, None]
    ht[code < 0] = np.nan
    return ht, code


@dataclass(frozen=True, eq=False)
class OptimizedCorrection:
    """Result of :func:`correct_optimize`; per-vertex arrays have length k.

    Attributes
    ----------
    V : (N,3) float64 array
        Corrected control points (a new array).
    F : (M,3) int64 array
    level : int
        BCLSS steps applied before correcting: with ``isolation_steps="auto"`` the
        fewest of 0, 1, 2 that is exact (2 on the bundled bunny), else
        ``isolation_steps`` itself (0..3).
    before, after : Classification
        Of the working mesh before and after the correction.
    vertex : (k,) int64 array
        Hybrid vertices that got a target.
    valence : (k,) int64 array
    h, h_target : (k,3) float64 arrays
    target : (k,) int8 array
        ELLIPTIC or HYPERBOLIC.
    ring_change : (k,) float64 array
        ``|p' - p|`` (Frobenius) over each vertex's closed 1-ring.
    cluster : (k,) int64 array
        Cluster id of coupled vertices, -1 for vertices solved alone.
    dropped_d0 : (k,) bool array
        The cluster's d0 rows were dropped (limit points may move).
    exact : (k,) bool array
        All constraints of the cluster hold (residual <= 1e-9 relative).
    success : (k,) bool array
        Non-hybrid afterwards.
    uncorrectable : (u,) int64 array
        Hybrid vertices without a reachable target.
    """

    V: np.ndarray
    F: np.ndarray
    level: int
    before: Classification
    after: Classification
    vertex: np.ndarray
    valence: np.ndarray
    h: np.ndarray
    h_target: np.ndarray
    target: np.ndarray
    ring_change: np.ndarray
    cluster: np.ndarray
    dropped_d0: np.ndarray
    exact: np.ndarray
    success: np.ndarray
    uncorrectable: np.ndarray


def correct_optimize(V, F, target="min_norm", tables=None, margin=DEFAULT_MARGIN,
                     which="nearest", improve=True, bounds="chart", isolation_steps="auto"):
    """Correct hybrid vertices by local optimisation of their 1-rings.

    Parameters
    ----------
    V : (n,3) array_like
        Control points; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    target : {"min_norm", "paper"}
        Target choice (module docstring).
    tables : Tables, optional
    margin : float >= 0
        Safety margin in r.
    which : {"nearest", "elliptic", "hyperbolic"}
        Class to aim for.
    improve : bool
        ``target="paper"`` only: apply the scaling improvement.
    bounds : {"chart", "chart_free"}
        ``target="paper"`` only: where alpha_T comes from.
    isolation_steps : "auto" or int in 0..3, optional
        BCLSS steps applied before correcting. ``"auto"`` (default; ``None`` is the
        same): the fewest steps (0, 1 or 2; 0 only if no two BCLSS-modified vertices
        are adjacent) after which every cluster's system holds exactly with its d0
        rows, so that d0, d1, d2 of every extraordinary vertex stay (module
        docstring). An integer forces that many steps; with 0 or 1 overlapping
        systems may be solved by dropping d0 rows or in the least-squares sense
        (``dropped_d0``, ``exact``), as in the paper's n1 = n2 = 5 case. With 2 all
        extraordinary 1-rings are disjoint and every vertex is solved alone, exactly
        (the result is 16 times larger). 0 is refused on a mesh where two
        BCLSS-modified vertices are adjacent: their coefficients are exact only on
        the level-1 rings, which the level-0 solve does not move consistently.

    Returns
    -------
    result : OptimizedCorrection

    Raises
    ------
    MeshError
        Invalid mesh.
    ParameterError
        Bad parameters (also a ValueError), or ``isolation_steps=0`` on a mesh with
        two adjacent BCLSS-modified vertices (the message names the first pair).

    Notes
    -----
    SPEC section 8; paper section 4. Adjacency handling and the joint solve: module
    docstring.
    """
    if not isinstance(target, str) or target not in OPTIMIZE_TARGETS:
        raise ParameterError(f"target must be one of {OPTIMIZE_TARGETS}, got {target!r}")
    if not isinstance(which, str) or which not in TARGETS:
        raise ParameterError(f"which must be one of {TARGETS}, got {which!r}")
    if isinstance(margin, (bool, np.bool_)) or not isinstance(margin, Real) or not 0 <= margin < np.inf:
        raise ParameterError(f"margin must be a finite number >= 0, got {margin!r}")
    if not isinstance(bounds, str) or bounds not in ("chart", "chart_free"):
        raise ParameterError(f"bounds must be 'chart' or 'chart_free', got {bounds!r}")
    auto = isolation_steps is None or (isinstance(isolation_steps, str) and isolation_steps == "auto")
    if not auto and (isinstance(isolation_steps, (bool, np.bool_))
                     or not isinstance(isolation_steps, (int, np.integer))
                     or not 0 <= isolation_steps <= _MAX_ISOLATION_STEPS):
        raise ParameterError(f"isolation_steps must be 'auto' or an integer in 0..{_MAX_ISOLATION_STEPS}, "
                             f"got {isolation_steps!r}")
    tables = load_tables() if tables is None else tables
    conn = mesh_connectivity(V, F)
    V0 = np.array(V, dtype=np.float64)
    mod = modified_vertices(conn)
    E = np.asarray(conn.edges)
    adjacent_pairs = E[mod[E[:, 0]] & mod[E[:, 1]]]
    if auto:
        plan = [1, 2] if adjacent_pairs.size else [0, 1, 2]
    else:
        plan = [int(isolation_steps)]
        if plan[0] == 0 and adjacent_pairs.size:
            a, b = (int(x) for x in adjacent_pairs[0])
            raise ParameterError(
                f"isolation_steps=0 needs no two BCLSS-modified vertices adjacent, but vertices {a} and {b} "
                f"are ({adjacent_pairs.shape[0]} such edges): their coefficients are exact only after one "
                "step; use isolation_steps='auto' or >= 1")
    opts = (target, margin, which, improve, bounds)
    if plan[0] == 0:
        res = _optimize_level(V0, np.array(conn.faces, dtype=np.int64), conn, 0, tables, opts,
                              require_exact=len(plan) > 1)
        if res is not None:
            return res
    # each level is one more step from the previous one, not a fresh subdivision
    for steps, Vw, Fw, topo in subdivision_levels_tracking_rings(conn, V0, plan[-1], "bclss"):
        if steps in plan:
            res = _optimize_level(Vw, Fw, topo, steps, tables, opts, require_exact=steps != plan[-1])
            if res is not None:
                return res
    raise AssertionError("unreachable: the last isolation level always returns")  # pragma: no cover


def _closed_rings(topo, verts, n):
    off = np.asarray(topo.ring_offsets)
    ring = np.asarray(topo.ring)
    return np.concatenate([verts[:, None], ring[off[verts][:, None] + np.arange(int(n))]], axis=1)


def _constraint_system(before, topo, mod, tables, hyb):
    """Unknowns, constraint triplets and clusters for the hybrid rows ``hyb``."""
    N = topo.valence.shape[0]
    tabled = np.isin(before.valence, tables.valences("bclss"))
    cand_rows = np.flatnonzero(np.isin(before.code, (HYPERBOLIC, HYBRID, ELLIPTIC, FLAT, DEGENERATE))
                               & tabled & mod[before.vertex])

    def closed_of(rows):
        out = []
        for n in np.unique(before.valence[rows]):
            v = before.vertex[rows[before.valence[rows] == n]]
            out.append(_closed_rings(topo, v, n).ravel())
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    # constrained vertices: hybrid ones, then BCLSS vertices whose ring touches a moving one
    moving = np.zeros(N, dtype=bool)
    moving[closed_of(hyb)] = True
    others = np.setdiff1d(cand_rows, hyb)
    touch = np.zeros(others.size, dtype=bool)
    for n in np.unique(before.valence[others]):
        sel = np.flatnonzero(before.valence[others] == n)
        touch[sel] = moving[_closed_rings(topo, before.vertex[others[sel]], n)].any(axis=1)
    # participants move their whole 1-rings too, except vertices pinned by the 1-ring of a
    # BCLSS vertex outside the system (which therefore stays exactly as it was)
    moving[closed_of(others[touch])] = True
    moving[closed_of(others[~touch])] = False
    crow = np.concatenate([hyb, others[touch]])  # rows of `before` that carry constraints
    nc = crow.size
    cverts = before.vertex[crow]
    cval = before.valence[crow]
    col_of = np.full(N, -1, dtype=np.int64)
    mv = np.flatnonzero(moving)
    col_of[mv] = np.arange(mv.size)
    # triplets: constraint (c, i) x ring position j -> column
    trip_c, trip_i, trip_col, trip_w = [], [], [], []
    for n in np.unique(cval):
        n = int(n)
        sel = np.flatnonzero(cval == n)
        W = tables.get(n, "bclss", "W")
        cols = col_of[_closed_rings(topo, cverts[sel], n)]  # (G, n+1)
        g, j = np.nonzero(cols >= 0)
        trip_c.append(np.repeat(sel[g], 6))
        trip_i.append(np.tile(np.arange(6), g.size))
        trip_col.append(np.repeat(cols[g, j], 6))
        trip_w.append(W[:, j].T.ravel())
    if nc:
        tc = np.concatenate(trip_c)
        ti = np.concatenate(trip_i)
        tcol = np.concatenate(trip_col)
        tw = np.concatenate(trip_w)
        # clusters: components of the bipartite graph constraint-vertex <-> column
        inc = sp.coo_matrix((np.ones(tc.size), (tc, tcol)), shape=(nc, mv.size)).tocsr()
        inc.data[:] = 1.0
        n_cl, label = connected_components((inc @ inc.T).tocsr(), directed=False)
    else:
        tc = ti = tcol = np.zeros(0, np.int64)
        tw = np.zeros(0)
        n_cl, label = 0, np.zeros(0, np.int64)
    size = np.bincount(label, minlength=n_cl)
    col_label = np.full(mv.size, -1, dtype=np.int64)
    col_label[tcol] = label[tc]
    n_cols = np.bincount(col_label[col_label >= 0], minlength=n_cl)
    return dict(cverts=cverts, cval=cval, col_of=col_of, mv=mv, tc=tc, ti=ti, tcol=tcol, tw=tw,
                n_cl=n_cl, label=label, size=size, n_cols=n_cols)


def _optimize_level(Vw, Fw, topo, level, tables, opts, require_exact):
    """Correct the working mesh ``(Vw, Fw)``; None if ``require_exact`` and it is not exact.

    With ``require_exact`` the row count is checked first (a cluster with more rows than
    unknowns cannot hold with its d0 rows), counted with every hybrid vertex, before any
    target is computed.
    """
    target, margin, which, improve, bounds = opts
    mod = modified_vertices(topo)
    before = classify_topology(Vw, topo, tables)
    hyb = np.flatnonzero(before.code == HYBRID)
    system = None
    if require_exact:
        system = _constraint_system(before, topo, mod, tables, hyb)
        if (6 * system["size"] > system["n_cols"]).any():
            return None

    # targets for the hybrid vertices, per valence
    ht = np.full((hyb.size, 3), np.nan)
    tcode = np.full(hyb.size, -1, dtype=np.int8)
    for n in np.unique(before.valence[hyb]):
        n = int(n)
        sel = np.flatnonzero(before.valence[hyb] == n)
        rows = hyb[sel]
        b = chart_bounds(tables, n)
        g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
        if target == "min_norm":
            ht[sel], tcode[sel] = min_norm_targets(before.h[rows], before.theta[rows], b, g3, g4, margin, which)
        else:
            ht[sel], tcode[sel] = paper_targets(before.h[rows], before.theta[rows], b, g3, g4, margin,
                                                which, improve, bounds == "chart")
    good = tcode >= 0
    uncorrectable = before.vertex[hyb[~good]]
    hyb, ht, tcode = hyb[good], ht[good], tcode[good]
    hverts = before.vertex[hyb]
    if system is None or not good.all():
        system = _constraint_system(before, topo, mod, tables, hyb)
    cverts, cval, col_of, mv = system["cverts"], system["cval"], system["col_of"], system["mv"]
    tc, ti, tcol, tw = system["tc"], system["ti"], system["tcol"], system["tw"]
    n_cl, label, size = system["n_cl"], system["label"], system["size"]
    nh = hyb.size
    nc = cverts.size
    rhs = np.zeros((nc, 6, 3))
    rhs[:nh, 3:6] = (ht - before.h[hyb])[:, :, None] * before.normal[hyb][:, None, :]
    dV = np.zeros((mv.size, 3))
    cluster = np.full(nh, -1, dtype=np.int64)
    dropped = np.zeros(nh, dtype=bool)
    exact = np.ones(nh, dtype=bool)

    # isolated hybrid vertices: one W^+ product per valence
    alone = size[label[:nh]] == 1
    for n in np.unique(cval[:nh][alone]):
        n = int(n)
        sel = np.flatnonzero(alone & (cval[:nh] == n))
        Wp = tables.get(n, "bclss", "W_pinv")
        dp = ring_displacement(Wp, rhs[sel])
        dV[col_of[_closed_rings(topo, cverts[sel], n)]] += dp  # isolated: no column is shared

    # coupled clusters
    coupled = np.flatnonzero(size > 1)
    if coupled.size:
        cl_new = np.full(n_cl, -1, dtype=np.int64)
        cl_new[coupled] = np.arange(coupled.size)
        cluster = cl_new[label[:nh]]
        keep = cl_new[label[tc]] >= 0
        ec, ei, ecol, ew = tc[keep], ti[keep], tcol[keep], tw[keep]
        members = np.flatnonzero(cl_new[label] >= 0)
        dV_c, drop_c, exact_c = _solve_clusters(ec, ei, ecol, ew, rhs, cl_new[label], coupled.size,
                                                members, mv.size)
        dV += dV_c
        dropped = np.where(cluster >= 0, drop_c[np.maximum(cluster, 0)], False)
        exact = np.where(cluster >= 0, exact_c[np.maximum(cluster, 0)], True)
        if require_exact and (dropped.any() or not exact.all()):
            return None

    Vout = Vw.copy()
    Vout[mv] += dV
    after = _reclassified(before, Vout, topo, tables, mv[np.any(dV != 0, axis=1)])
    change = np.zeros(nh)
    for n in np.unique(cval[:nh]):
        sel = np.flatnonzero(cval[:nh] == n)
        closed = _closed_rings(topo, cverts[sel], n)
        change[sel] = np.sqrt(((Vout[closed] - Vw[closed]) ** 2).sum(axis=(1, 2)))
    arow = after.of(hverts)
    success = np.isin(after.code[arow], (ELLIPTIC, HYPERBOLIC))
    return OptimizedCorrection(
        V=Vout, F=Fw, level=int(level), before=before, after=after, vertex=hverts,
        valence=before.valence[hyb], h=before.h[hyb], h_target=ht, target=tcode,
        ring_change=change, cluster=cluster, dropped_d0=dropped, exact=exact,
        success=success, uncorrectable=uncorrectable,
    )


def _reclassified(before, Vout, topo, tables, moved):
    """``before`` with the rows whose closed 1-ring contains a moved vertex recomputed.

    Equals :func:`classify` of the corrected mesh: a listed vertex's coefficients depend
    only on its closed 1-ring (on the working mesh no two BCLSS-modified vertices whose
    rings are used are adjacent, or the level-1 rings are formed from the same closed
    ring), and unsupported rows carry no coefficients.
    """
    hit = np.zeros(Vout.shape[0], dtype=bool)
    hit[moved] = True
    sup = np.flatnonzero(before.code != UNSUPPORTED)
    affected = np.zeros(len(before), dtype=bool)
    for n in np.unique(before.valence[sup]):
        rows = sup[before.valence[sup] == n]
        closed = _closed_rings(topo, before.vertex[rows], n)
        affected[rows] = hit[closed].any(axis=1)
    rows = np.flatnonzero(affected)
    part = classify_topology(Vout, topo, tables, vertices=before.vertex[rows])
    fields = {}
    for name in before.__dataclass_fields__:
        arr = getattr(before, name).copy()
        arr[rows] = getattr(part, name)
        fields[name] = arr
    return Classification(**fields)


def _solve_clusters(ec, ei, ecol, ew, rhs, cl_of_c, n_cl, members, n_cols):
    """Joint min-norm solves of the coupled clusters (module docstring).

    ``ec, ei, ecol, ew``: triplets (constraint vertex, row 0..5, column, weight) of the
    coupled clusters; ``rhs`` (nc,6,3); ``cl_of_c`` cluster of each constraint vertex
    (-1: not coupled); ``members`` the coupled constraint vertices.
    Returns (dV (n_cols,3), dropped (n_cl,), exact (n_cl,)).
    """
    dV = np.zeros((n_cols, 3))
    dropped = np.zeros(n_cl, dtype=bool)
    exact = np.ones(n_cl, dtype=bool)
    # local numbering of constraint vertices and columns inside each cluster
    m_cl = cl_of_c[members]
    order = np.argsort(m_cl, kind="stable")
    members = members[order]
    m_cl = m_cl[order]
    n_mem = np.bincount(m_cl, minlength=n_cl)
    first = np.concatenate([[0], np.cumsum(n_mem)[:-1]])
    local_c = np.full(cl_of_c.size, -1, dtype=np.int64)
    local_c[members] = np.arange(members.size) - first[m_cl]
    col_cl = np.full(n_cols, -1, dtype=np.int64)
    col_cl[ecol] = cl_of_c[ec]
    cols_used = np.flatnonzero(col_cl >= 0)
    o = np.argsort(col_cl[cols_used], kind="stable")
    cols_used = cols_used[o]
    n_colc = np.bincount(col_cl[cols_used], minlength=n_cl)
    cfirst = np.concatenate([[0], np.cumsum(n_colc)[:-1]])
    local_col = np.full(n_cols, -1, dtype=np.int64)
    local_col[cols_used] = np.arange(cols_used.size) - cfirst[col_cl[cols_used]]
    R = 6 * n_mem
    small = R <= _DENSE_MAX_ROWS
    # dense buckets by padded (rows, cols)
    rb = 12 * np.ceil(R / 12).astype(np.int64)
    cb = 8 * np.ceil(n_colc / 8).astype(np.int64)
    e_cl = cl_of_c[ec]
    for key in np.unique(rb[small] * 100000 + cb[small]):
        Rk, Ck = int(key // 100000), int(key % 100000)
        cls_k = np.flatnonzero(small & (rb == Rk) & (cb == Ck))
        slot = np.full(n_cl, -1, dtype=np.int64)
        slot[cls_k] = np.arange(cls_k.size)
        A = np.zeros((cls_k.size, Rk, Ck))
        B = np.zeros((cls_k.size, Rk, 3))
        sel = slot[e_cl] >= 0
        A[slot[e_cl[sel]], 6 * local_c[ec[sel]] + ei[sel], local_col[ecol[sel]]] = ew[sel]
        mk = members[slot[cl_of_c[members]] >= 0]
        B[slot[cl_of_c[mk]][:, None], 6 * local_c[mk][:, None] + np.arange(6)[None, :]] = rhs[mk]
        X, drop, ok = _batched_min_norm(A, B, R[cls_k])
        dropped[cls_k], exact[cls_k] = drop, ok
        cu = cols_used[slot[col_cl[cols_used]] >= 0]
        dV[cu] = X[slot[col_cl[cu]], local_col[cu]]
    big = np.flatnonzero(~small)
    if big.size:
        e_order = np.argsort(e_cl, kind="stable")
        e_start = np.searchsorted(e_cl[e_order], big)
        e_stop = np.searchsorted(e_cl[e_order], big, side="right")
        m_start = np.searchsorted(m_cl, big)
        m_stop = np.searchsorted(m_cl, big, side="right")
        c_start = np.searchsorted(col_cl[cols_used], big)
        c_stop = np.searchsorted(col_cl[cols_used], big, side="right")
    for q, c in enumerate(big):
        sel = e_order[e_start[q]:e_stop[q]]
        mk = members[m_start[q]:m_stop[q]]
        rows = 6 * local_c[ec[sel]] + ei[sel]
        J = sp.csr_matrix((ew[sel], (rows, local_col[ecol[sel]])), shape=(R[c], n_colc[c]))
        Bc = np.zeros((R[c], 3))
        Bc[(6 * local_c[mk])[:, None] + np.arange(6)[None, :]] = rhs[mk]
        X, drop, ok = _sparse_min_norm(J, Bc)
        dropped[c], exact[c] = drop, ok
        cu = cols_used[c_start[q]:c_stop[q]]
        dV[cu] = X[local_col[cu]]
    return dV, dropped, exact


def _batched_min_norm(A, B, nrows):
    """Min-norm solutions of a stack of systems; drop d0 rows where rank-deficient."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    tol = _RANK_RTOL * s[:, :1]
    rank = (s > tol).sum(axis=1)
    drop = rank < nrows
    if drop.any():
        A = A.copy()
        B = B.copy()
        A[drop, 0::6] = 0.0
        B[drop, 0::6] = 0.0
        U2, s2, Vt2 = np.linalg.svd(A[drop], full_matrices=False)
        U[drop], s[drop], Vt[drop] = U2, s2, Vt2
    tol = _RANK_RTOL * s[:, :1]
    sinv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    X = np.swapaxes(Vt, 1, 2) @ (sinv[:, :, None] * (np.swapaxes(U, 1, 2) @ B))
    res = np.linalg.norm(A @ X - B, axis=(1, 2))
    ok = res <= 1e-9 * np.maximum(np.linalg.norm(B, axis=(1, 2)), 1e-300)
    return X, drop, ok


def _sparse_min_norm(J, B):
    """Min-norm solution of a large sparse system via ``J J^T y = B``."""
    J = J.tocsr()
    dropped = False
    for attempt in range(3):
        if attempt == 1:
            keep = np.ones(J.shape[0])
            keep[0::6] = 0.0
            D = sp.diags(keep)
            J, B = (D @ J).tocsr(), B * keep[:, None]
            dropped = True
        N = (J @ J.T).tocsc()
        if attempt == 2:
            d = N.diagonal()
            N = (N + sp.diags(np.where(d > 0, 1e-12 * d.max(), 1.0))).tocsc()
        elif dropped:
            d = N.diagonal()
            N = (N + sp.diags(np.where(d > 0, 0.0, 1.0))).tocsc()  # dropped rows: identity
        try:
            y = spla.splu(N).solve(B)
        except RuntimeError:
            continue
        X = J.T @ y
        res = np.linalg.norm(J @ X - B)
        if np.isfinite(res) and res <= 1e-9 * max(np.linalg.norm(B), 1e-300):
            return X, dropped, True
        if attempt == 2:
            return X, dropped, False
    return np.zeros((J.shape[1], 3)), dropped, False
