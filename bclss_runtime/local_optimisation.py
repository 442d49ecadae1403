"""Local optimisation of hybrid vertices (docs/corrections.md, paper section 4).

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
  refined twice locally, in the chart's fundamental domain (theta reduced by the chart's
  period and evenness, the result mapped back), so it does not depend on the ring's
  labelling or orientation. Since the class is invariant under ``h -> t h`` (t != 0), the
  antipodal half of the double cone is searched too. Including the vertex's own theta
  makes the result never worse than the paper's variant with the same margin.
* ``"paper"``: ``h' = (alpha_T h3, h4, h5)`` with ``alpha_T`` from section 7
  (:func:`~bclss_runtime.symmetric_correction.total_scale_factor`), then, with
  ``improve=True``, the paper's improvement 4.2 as corrected in docs/corrections.md:
  ``h' <- t* h'``, ``t* = (h^T G h')/(h'^T G h')`` (a scaling of the NEW components,
  which keeps the class; t* lies strictly between 1 and ``1/alpha_T``).

Exactness and isolation (default ``isolation_steps="auto"``). The issue asks that d0,
d1, d2 of every extraordinary vertex stay (to 1e-12 relative). On the input net that
fails in two ways: d = W p is exact only when no spoke joins two BCLSS-modified vertices
(docs/classification.md), and overlapping systems may have more rows than unknowns. Two adjacent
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

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .classification import (
    DEGENERATE,
    ELLIPTIC,
    FLAT,
    HYBRID,
    HYPERBOLIC,
    UNSUPPORTED,
    Classification,
    check_has_charts,
    classify_topology,
)
from .correction_report import uncorrectable_reasons
from .errors import ParameterError
from .joint_solve import solve_clusters
from .mesh import as_mesh
from .optimisation_targets import min_norm_targets, normal_metric, paper_targets
from .parameters import (
    BOUNDS,
    DEFAULT_MARGIN,
    OPTIMIZE_TARGETS,
    TARGETS,
    check_choice,
    check_int,
    check_margin,
    check_output_size,
    resolve_tables,
)
from .rings import closed_rings, modified_vertices
from .subdivision import Refiner

__all__ = ["OptimizedCorrection", "ring_displacement", "correct_optimize"]

_MAX_ISOLATION_STEPS = 3  # 64 times the faces; "auto" never needs more than 2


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
    docs/corrections.md (exact for n = 5, minimum norm for n > 5).
    """
    return np.einsum("ij,gjc->gic", np.asarray(W_pinv, dtype=np.float64), np.asarray(delta_d, dtype=np.float64))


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
    uncorrectable_reason : (u,) object array of str
        Why, per uncorrectable vertex.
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
    uncorrectable_reason: np.ndarray

    method = "optimize"

    def summary(self):
        """One-line report: counts, exactness, level."""
        return (f"optimize: {self.vertex.size} corrected "
                f"({int(self.success.sum())} non-hybrid after, {int(self.exact.sum())} exact), "
                f"{self.uncorrectable.size} uncorrectable, level {self.level}")


def correct_optimize(V, F=None, target="min_norm", tables=None, margin=DEFAULT_MARGIN,
                     which="nearest", improve=True, bounds="chart", isolation_steps="auto",
                     max_faces=None):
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
    max_faces : int, optional
        Refuse isolation steps that would make more faces than this (default
        :data:`~bclss_runtime.parameters.MAX_FACES`).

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
    docs/corrections.md; paper section 4. Adjacency handling and the joint solve: module
    docstring.
    """
    check_choice(target, "target", OPTIMIZE_TARGETS)
    check_choice(which, "which", TARGETS)
    check_margin(margin)
    check_choice(bounds, "bounds", BOUNDS)
    auto = isolation_steps is None or (isinstance(isolation_steps, str) and isolation_steps == "auto")
    if not auto:
        if isinstance(isolation_steps, str):
            raise ParameterError(f"isolation_steps must be 'auto' or an integer in 0..{_MAX_ISOLATION_STEPS}, "
                                 f"got {isolation_steps!r}")
        check_int(isolation_steps, "isolation_steps", 0, _MAX_ISOLATION_STEPS)
    mesh = as_mesh(V, F)
    tables = resolve_tables(tables)
    check_has_charts(tables)
    conn = mesh.connectivity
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
    check_output_size(mesh.n_faces, plan[-1], max_faces, "the local optimisation's isolation")
    opts = (target, margin, which, improve, bounds)
    if plan[0] == 0:
        res = _optimize_level(np.array(mesh.V), np.array(mesh.F), conn, 0, tables, opts,
                              require_exact=len(plan) > 1)
        if res is not None:
            return res
    # each level is one more step from the previous one, not a fresh subdivision
    ref = Refiner(conn, "bclss")
    Vw = mesh.V
    while ref.level < plan[-1]:
        Vw = ref.step(Vw, final=ref.level + 1 == plan[-1])
        if ref.level in plan:
            res = _optimize_level(Vw, ref.faces, ref.rings(), ref.level, tables, opts,
                                  require_exact=ref.level != plan[-1])
            if res is not None:
                return res
    raise AssertionError("unreachable: the last isolation level always returns")  # pragma: no cover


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
            out.append(closed_rings(topo, v, n).ravel())
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    # constrained vertices: hybrid ones, then BCLSS vertices whose ring touches a moving one
    moving = np.zeros(N, dtype=bool)
    moving[closed_of(hyb)] = True
    others = np.setdiff1d(cand_rows, hyb)
    touch = np.zeros(others.size, dtype=bool)
    for n in np.unique(before.valence[others]):
        sel = np.flatnonzero(before.valence[others] == n)
        touch[sel] = moving[closed_rings(topo, before.vertex[others[sel]], n)].any(axis=1)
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
        cols = col_of[closed_rings(topo, cverts[sel], n)]  # (G, n+1)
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
        b = tables.chart_bounds(n)
        g3, g4 = normal_metric(tables.get(n, "bclss", "W_pinv"))
        if target == "min_norm":
            ht[sel], tcode[sel] = min_norm_targets(before.h[rows], before.theta[rows], b, g3, g4, margin, which)
        else:
            ht[sel], tcode[sel] = paper_targets(before.h[rows], before.theta[rows], b, g3, g4, margin,
                                                which, improve, bounds == "chart")
    good = tcode >= 0
    uncorrectable = before.vertex[hyb[~good]]
    reasons = uncorrectable_reasons(before, hyb[~good], tables, margin, bounds)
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
        dV[col_of[closed_rings(topo, cverts[sel], n)]] += dp  # isolated: no column is shared

    # coupled clusters
    coupled = np.flatnonzero(size > 1)
    if coupled.size:
        cl_new = np.full(n_cl, -1, dtype=np.int64)
        cl_new[coupled] = np.arange(coupled.size)
        cluster = cl_new[label[:nh]]
        keep = cl_new[label[tc]] >= 0
        ec, ei, ecol, ew = tc[keep], ti[keep], tcol[keep], tw[keep]
        members = np.flatnonzero(cl_new[label] >= 0)
        dV_c, drop_c, exact_c = solve_clusters(ec, ei, ecol, ew, rhs, cl_new[label], coupled.size,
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
        closed = closed_rings(topo, cverts[sel], n)
        change[sel] = np.sqrt(((Vout[closed] - Vw[closed]) ** 2).sum(axis=(1, 2)))
    arow = after.of(hverts)
    success = np.isin(after.code[arow], (ELLIPTIC, HYPERBOLIC))
    return OptimizedCorrection(
        V=Vout, F=Fw, level=int(level), before=before, after=after, vertex=hverts,
        valence=before.valence[hyb], h=before.h[hyb], h_target=ht, target=tcode,
        ring_change=change, cluster=cluster, dropped_d0=dropped, exact=exact,
        success=success, uncorrectable=uncorrectable, uncorrectable_reason=reasons,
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
        closed = closed_rings(topo, before.vertex[rows], n)
        affected[rows] = hit[closed].any(axis=1)
    rows = np.flatnonzero(affected)
    part = classify_topology(Vout, topo, tables, vertices=before.vertex[rows])
    return before.updated(rows, part)


