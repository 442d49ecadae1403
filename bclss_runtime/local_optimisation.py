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

Neighbouring vertices. d = W p is exact only when no spoke joins two BCLSS-modified
vertices (SPEC section 6). If the input has such an edge, the mesh is first *isolated
by one BCLSS subdivision step* (``result.level = 1``): afterwards every d is exact and
two extraordinary 1-rings share at most one vertex (the midpoint of the old edge), where
on the input mesh two adjacent vertices would share four unknowns (both centres and two
common neighbours), which makes two adjacent valence-5 systems over-determined even
without their d0 rows. We chose isolation over a joint solve on the input net for that
reason; the joint solve is then done on the level-1 net. On meshes where most
vertices are extraordinary and adjacent (random hulls, the bundled bunny) the level-1
clusters are still over-determined (Sum 6 rows > unknowns); those clusters get the
least-squares solution and ``exact = False`` (d0..d2 then move slightly). Pass
``isolation_steps=2`` for disjoint 1-rings, where every solve is exact. On a net without adjacent
extraordinary vertices nothing is subdivided, and rings may share one (q-type) or two
(r-type) vertices (paper 4.3).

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
    Classification,
    classify,
    modified_vertices,
)
from .mesh import mesh_connectivity
from .subdivision import subdivide
from .symmetric_correction import DEFAULT_MARGIN, total_scale_factor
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
    """Best target over candidate half-planes ``cand`` (k,M); returns (dist2, h', code)."""
    k, M = cand.shape
    flat_c = cand.ravel()
    r_e = (bounds.r_lo_at(flat_c) - margin).reshape(k, M)
    r_h = (bounds.r_hi_at(flat_c) + margin).reshape(k, M)
    c = np.cos(th[:, None] - cand)
    const = (ru[:, None] * np.sin(th[:, None] - cand)) ** 2
    best = np.full(k, np.inf)
    bx3 = np.zeros(k)
    bxr = np.zeros(k)
    bth = th.copy()
    bsign = np.ones(k)
    bcode = np.full(k, -1, dtype=np.int8)
    wedges = []
    with np.errstate(invalid="ignore", divide="ignore"):
        if which in ("nearest", "elliptic"):
            phi = np.arctan(sq * r_e / (1.0 - r_e))
            wedges.append((ELLIPTIC, np.zeros_like(phi), phi, r_e > 0))
        if which in ("nearest", "hyperbolic"):
            phi = np.arctan(sq * r_h / (1.0 - r_h))
            wedges.append((HYPERBOLIC, phi, np.full_like(phi, 0.5 * np.pi), r_h < 1))
    for sign in (1.0, -1.0):
        y3 = sign * u3[:, None] * np.ones((1, M))
        yr = sign * ru[:, None] * c
        for code, pa, pb, valid in wedges:
            ea3, ear, eb3, ebr = np.cos(pa), np.sin(pa), np.cos(pb), np.sin(pb)
            inside = (ea3 * yr - ear * y3 >= 0) & (y3 * ebr - yr * eb3 >= 0)
            ta = np.maximum(0.0, y3 * ea3 + yr * ear)
            tb = np.maximum(0.0, y3 * eb3 + yr * ebr)
            da = (y3 - ta * ea3) ** 2 + (yr - ta * ear) ** 2
            db = (y3 - tb * eb3) ** 2 + (yr - tb * ebr) ** 2
            use_a = da <= db
            x3 = np.where(inside, y3, np.where(use_a, ta * ea3, tb * eb3))
            xr = np.where(inside, yr, np.where(use_a, ta * ear, tb * ebr))
            dist = np.where(inside, 0.0, np.minimum(da, db)) + const
            ok = valid & (np.hypot(x3, xr) > 1e-300) & (xr >= 0)
            dist = np.where(ok, dist, np.inf)
            j = np.argmin(dist, axis=1)
            rows = np.arange(k)
            dj = dist[rows, j]
            better = dj < best
            best = np.where(better, dj, best)
            bx3 = np.where(better, x3[rows, j], bx3)
            bxr = np.where(better, xr[rows, j], bxr)
            bth = np.where(better, cand[rows, j], bth)
            bsign = np.where(better, sign, bsign)
            bcode = np.where(better, code, bcode)
    return best, bx3, bxr, bth, bsign, bcode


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
    k = h.shape[0]
    s3, s4 = np.sqrt(g3), np.sqrt(g4)
    u3 = s3 * h[:, 0]
    ru = s4 * np.hypot(h[:, 1], h[:, 2])
    sq = np.sqrt(g4 / g3)
    grid = np.arange(_COARSE) * (2 * np.pi / _COARSE)
    cand = np.concatenate([np.broadcast_to(grid, (k, _COARSE)), theta[:, None]], axis=1)
    res = _wedge_best(u3, ru, theta, cand, bounds, sq, margin, which)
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
        BCLSS steps applied before correcting (0, or 1 when the input was isolated
        by one step; ``isolation_steps``).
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
                     which="nearest", improve=True, bounds="chart", isolation_steps=None):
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
    margin : float
        Safety margin in r.
    which : {"nearest", "elliptic", "hyperbolic"}
        Class to aim for.
    improve : bool
        ``target="paper"`` only: apply the scaling improvement.
    bounds : {"chart", "chart_free"}
        ``target="paper"`` only: where alpha_T comes from.
    isolation_steps : int, optional
        BCLSS steps applied before correcting. Default: 1 if two BCLSS-modified
        vertices are adjacent, else 0. With 2, all extraordinary 1-rings are disjoint
        and every vertex is solved alone, exactly (the result is 16 times larger).

    Returns
    -------
    result : OptimizedCorrection

    Raises
    ------
    MeshError
        Invalid mesh.
    ValueError
        Bad parameters.

    Notes
    -----
    SPEC section 8; paper section 4. Adjacency handling and the joint solve: module
    docstring.
    """
    if target not in OPTIMIZE_TARGETS:
        raise ValueError(f"target must be one of {OPTIMIZE_TARGETS}, got {target!r}")
    if bounds not in ("chart", "chart_free"):
        raise ValueError(f"bounds must be 'chart' or 'chart_free', got {bounds!r}")
    tables = load_tables() if tables is None else tables
    conn = mesh_connectivity(V, F)
    mod = modified_vertices(conn)
    E = np.asarray(conn.edges)
    level = 0
    Vw = np.array(V, dtype=np.float64)
    Fw = np.array(conn.faces, dtype=np.int64)
    if isolation_steps is None:
        isolation_steps = int((mod[E[:, 0]] & mod[E[:, 1]]).any())
    if isinstance(isolation_steps, bool) or not isinstance(isolation_steps, (int, np.integer)) or isolation_steps < 0:
        raise ValueError(f"isolation_steps must be an integer >= 0, got {isolation_steps!r}")
    if isolation_steps:
        Vw, Fw = subdivide(Vw, Fw, int(isolation_steps), "bclss")
        conn = mesh_connectivity(Vw, Fw)
        mod = modified_vertices(conn)
        level = int(isolation_steps)
    before = classify(Vw, Fw, tables)
    N = Vw.shape[0]
    off = np.asarray(conn.ring_offsets)
    ring_all = np.asarray(conn.ring)

    # targets for the hybrid vertices, per valence
    hyb = np.flatnonzero(before.code == HYBRID)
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

    # constrained vertices: hybrid ones, then BCLSS vertices whose ring touches a moving one
    tabled = np.isin(before.valence, tables.valences("bclss"))
    cand_rows = np.flatnonzero(np.isin(before.code, (HYPERBOLIC, HYBRID, ELLIPTIC, FLAT, DEGENERATE))
                               & tabled & mod[before.vertex])
    def closed_of(rows):
        out = []
        for n in np.unique(before.valence[rows]):
            v = before.vertex[rows[before.valence[rows] == n]]
            out.append(np.concatenate([v[:, None], ring_all[off[v][:, None] + np.arange(int(n))]], axis=1).ravel())
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    moving = np.zeros(N, dtype=bool)
    moving[closed_of(hyb)] = True
    others = np.setdiff1d(cand_rows, hyb)
    touch = np.zeros(others.size, dtype=bool)
    for n in np.unique(before.valence[others]):
        sel = np.flatnonzero(before.valence[others] == n)
        v = before.vertex[others[sel]]
        closed = np.concatenate([v[:, None], ring_all[off[v][:, None] + np.arange(int(n))]], axis=1)
        touch[sel] = moving[closed].any(axis=1)
    # participants move their whole 1-rings too, except vertices pinned by the 1-ring of a
    # BCLSS vertex outside the system (which therefore stays exactly as it was)
    moving[closed_of(others[touch])] = True
    moving[closed_of(others[~touch])] = False
    crow = np.concatenate([hyb, others[touch]])  # rows of `before` that carry constraints
    nh = hyb.size
    nc = crow.size
    cverts = before.vertex[crow]
    cval = before.valence[crow]
    col_of = np.full(N, -1, dtype=np.int64)
    mv = np.flatnonzero(moving)
    col_of[mv] = np.arange(mv.size)
    # triplets: constraint (c, i) x ring position j -> column
    trip_c, trip_i, trip_col, trip_w = [], [], [], []
    rhs = np.zeros((nc, 6, 3))
    rhs[:nh, 3:6] = (ht - before.h[hyb])[:, :, None] * before.normal[hyb][:, None, :]
    for n in np.unique(cval):
        n = int(n)
        sel = np.flatnonzero(cval == n)
        W = tables.get(n, "bclss", "W")
        closed = np.concatenate([cverts[sel, None], ring_all[off[cverts[sel]][:, None] + np.arange(n)]], axis=1)
        cols = col_of[closed]  # (G, n+1)
        g, j = np.nonzero(cols >= 0)
        for i in range(6):
            trip_c.append(sel[g])
            trip_i.append(np.full(g.size, i))
            trip_col.append(cols[g, j])
            trip_w.append(W[i, j])
    if nc:
        tc = np.concatenate(trip_c)
        ti = np.concatenate(trip_i)
        tcol = np.concatenate(trip_col)
        tw = np.concatenate(trip_w)
    else:
        tc = ti = tcol = np.zeros(0, np.int64)
        tw = np.zeros(0)
    # clusters: components of the bipartite graph constraint-vertex <-> column
    inc = sp.coo_matrix((np.ones(tc.size), (tc, tcol)), shape=(nc, mv.size)).tocsr()
    inc.data[:] = 1.0
    adj = (inc @ inc.T).tocsr()
    n_cl, label = connected_components(adj, directed=False) if nc else (0, np.zeros(0, np.int64))
    size = np.bincount(label, minlength=n_cl)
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
        closed = np.concatenate([cverts[sel, None], ring_all[off[cverts[sel]][:, None] + np.arange(n)]], axis=1)
        dV[col_of[closed]] += dp  # isolated: no column is shared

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

    Vout = Vw.copy()
    Vout[mv] += dV
    after = classify(Vout, Fw, tables)
    change = np.zeros(nh)
    for n in np.unique(cval[:nh]):
        sel = np.flatnonzero(cval[:nh] == n)
        closed = np.concatenate([cverts[sel, None], ring_all[off[cverts[sel]][:, None] + np.arange(int(n))]], axis=1)
        change[sel] = np.sqrt(((Vout[closed] - Vw[closed]) ** 2).sum(axis=(1, 2)))
    arow = after.of(hverts)
    success = np.isin(after.code[arow], (ELLIPTIC, HYPERBOLIC))
    return OptimizedCorrection(
        V=Vout, F=Fw, level=level, before=before, after=after, vertex=hverts,
        valence=before.valence[hyb], h=before.h[hyb], h_target=ht, target=tcode,
        ring_change=change, cluster=cluster, dropped_d0=dropped, exact=exact,
        success=success, uncorrectable=uncorrectable,
    )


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
