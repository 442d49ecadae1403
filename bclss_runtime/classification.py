"""Shape classification of the extraordinary vertices of a mesh (SPEC section 6).

:func:`classify` reports every vertex that is not regular (interior valence != 6, or
boundary valence != 4), never silently skipping one: interior BCLSS-modified vertices
(valence >= 5, != 6) with chart data get elliptic / hyperbolic / hybrid, or flat
(``h = 0``) or degenerate (tangent plane undefined); valences 3 and 4, boundary vertices
and valences without tables are "unsupported", with the reason in ``note``.

Decision order for ``(r, theta)`` (:func:`classify_polar`): the chart-free bounds first
(``r < r_min`` elliptic, ``r > r_max`` hyperbolic), then the interpolated chart
boundaries (``r < r_lo(theta)`` elliptic, ``r > r_hi(theta)`` hyperbolic), and in
between hybrid when the chart rows are monotone, else the sampled chart cell. ``margin``
is the distance in r to the boundary that decided (``r_lo - r`` for elliptic,
``r - r_hi`` for hyperbolic, ``min(r - r_lo, r_hi - r)`` for hybrid; NaN where the
sampled chart decided); a sampled boundary can misjudge a vertex within about 1e-5 of it,
see :attr:`Classification.near_boundary`.

The coefficients are taken where they are exact: at level 0 when the vertex's own spoke
rule acts on all its spokes, else on the level-1 1-ring computed from the level-0 1-ring
(:mod:`bclss_runtime.eigencoefficients`); ``level`` says which.
"""

from dataclasses import dataclass

import numpy as np

from .chart_bounds import chart_bounds, has_chart
from .eigencoefficients import (
    first_step_rings,
    oriented_normal_components,
    polar_coordinates,
    ring_coefficients,
    ring_groups,
)
from .errors import MeshError
from .mesh import mesh_connectivity
from .stencils import is_bclss_modified
from .table_file import load_tables

__all__ = [
    "HYPERBOLIC",
    "HYBRID",
    "ELLIPTIC",
    "FLAT",
    "DEGENERATE",
    "UNSUPPORTED",
    "CLASS_NAMES",
    "DECIDED_BY",
    "NEAR_BOUNDARY",
    "Classification",
    "classify",
    "classify_polar",
]

HYPERBOLIC, HYBRID, ELLIPTIC, FLAT, DEGENERATE, UNSUPPORTED = range(6)
CLASS_NAMES = ("hyperbolic", "hybrid", "elliptic", "flat", "degenerate", "unsupported")
"""Class names by code; codes 0..2 are the chart values of SPEC section 5."""
DECIDED_BY = ("none", "chart-free bounds", "chart boundaries", "sampled chart")
NEAR_BOUNDARY = 1e-5
"""Margins below this are within the accuracy of the stored chart boundaries."""


@dataclass(frozen=True, eq=False)
class Classification:
    """Classes of the non-regular vertices of a mesh; all arrays have length k.

    Attributes
    ----------
    vertex : (k,) int64
        Vertex ids, ascending.
    valence : (k,) int64
    boundary : (k,) bool
    level : (k,) int8
        0: d from the level-0 1-ring; 1: from the level-1 1-ring (a spoke joins two
        BCLSS-modified vertices, SPEC section 6).
    exact_at_level0 : (k,) bool
        No 1-ring neighbour is BCLSS-modified (False for unsupported vertices).
    d : (k,6,3) float64
        Eigencoefficients at ``level`` (NaN for unsupported vertices).
    normal : (k,3) float64
        Oriented unit normal (``h3 >= 0``); NaN where undefined.
    h : (k,3) float64
        ``(h3, h4, h5)``.
    r, theta : (k,) float64
        Polar chart coordinates.
    code : (k,) int8
        Index into :data:`CLASS_NAMES`.
    margin : (k,) float64
        Distance in r to the deciding boundary (module docstring); NaN if none.
    decided_by : (k,) int8
        Index into :data:`DECIDED_BY`.
    note : (k,) str
        Why a vertex is unsupported, degenerate or flat ("" otherwise).
    """

    vertex: np.ndarray
    valence: np.ndarray
    boundary: np.ndarray
    level: np.ndarray
    exact_at_level0: np.ndarray
    d: np.ndarray
    normal: np.ndarray
    h: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    code: np.ndarray
    margin: np.ndarray
    decided_by: np.ndarray
    note: np.ndarray

    def __len__(self):
        return int(self.vertex.size)

    @property
    def names(self):
        """(k,) str array of class names."""
        return np.asarray(CLASS_NAMES)[self.code]

    @property
    def near_boundary(self):
        """(k,) bool: decided with a margin below :data:`NEAR_BOUNDARY`."""
        with np.errstate(invalid="ignore"):
            return self.margin < NEAR_BOUNDARY

    def counts(self):
        """Dict class name -> number of vertices (every class listed)."""
        c = np.bincount(self.code, minlength=len(CLASS_NAMES))
        return {name: int(c[i]) for i, name in enumerate(CLASS_NAMES)}

    def of(self, vertices):
        """Row indices of the given vertex ids; raises MeshError if one is not listed."""
        vertices = np.asarray(vertices, dtype=np.int64)
        pos = np.searchsorted(self.vertex, vertices)
        ok = (pos < self.vertex.size) & (self.vertex[np.minimum(pos, self.vertex.size - 1)] == vertices)
        if not ok.all():
            raise MeshError(f"vertex {int(vertices[~ok][0])} is regular or absent: not classified")
        return pos


def classify_polar(r, theta, bounds, use_bounds=True):
    """Class of polar chart coordinates for one valence.

    Parameters
    ----------
    r, theta : (k,) array_like of float
    bounds : ChartBounds
    use_bounds : bool
        Try the chart-free bounds first (the default); False decides with
        ``r_lo``/``r_hi`` (and the chart) alone, for comparison.

    Returns
    -------
    code : (k,) int8 array
        HYPERBOLIC, HYBRID or ELLIPTIC.
    margin : (k,) float64 array
    decided_by : (k,) int8 array

    Notes
    -----
    SPEC sections 5-6; decision order in the module docstring.
    """
    r = np.asarray(r, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    rlo = bounds.r_lo_at(theta)
    rhi = bounds.r_hi_at(theta)
    code = np.full(r.shape, HYBRID, dtype=np.int8)
    decided = np.full(r.shape, 2, dtype=np.int8)
    margin = np.minimum(r - rlo, rhi - r)
    ell = r < rlo
    hyp = (r > rhi) & ~ell
    code[ell], margin[ell] = ELLIPTIC, (rlo - r)[ell]
    code[hyp], margin[hyp] = HYPERBOLIC, (r - rhi)[hyp]
    if use_bounds:
        decided[(r < bounds.r_min) | (r > bounds.r_max)] = 1
    if not bounds.rows_monotone:
        mid = ~ell & ~hyp
        if mid.any():
            code[mid] = bounds.chart_at(r[mid], theta[mid])
            decided[mid] = 3
            margin[mid] = np.nan
    return code, margin, decided


def _empty(k):
    return dict(
        level=np.zeros(k, np.int8),
        exact=np.zeros(k, bool),
        d=np.full((k, 6, 3), np.nan),
        normal=np.full((k, 3), np.nan),
        h=np.full((k, 3), np.nan),
        r=np.full(k, np.nan),
        theta=np.full(k, np.nan),
        code=np.full(k, UNSUPPORTED, np.int8),
        margin=np.full(k, np.nan),
        decided=np.zeros(k, np.int8),
        note=np.full(k, "", dtype="<U48"),
    )


def classify(V, F, tables=None, scheme="bclss"):
    """Classify the non-regular vertices of a triangle mesh.

    Parameters
    ----------
    V : (n,3) array_like
        Vertex positions; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    tables : Tables, optional
        Default: :func:`~bclss_runtime.table_file.load_tables` (the embedded tables).
    scheme : {"bclss", "loop"}
        Table group (and subdivision rules) to use.

    Returns
    -------
    result : Classification
        One row per vertex that is not regular (interior valence != 6 or boundary
        valence != 4), ascending by vertex id.

    Raises
    ------
    MeshError
        Invalid mesh.
    TableError
        Unreadable tables.

    Notes
    -----
    SPEC section 6 (d = W p, normal, h, r, theta, exactness) and section 5 (chart).
    One einsum per valence group.

    Examples
    --------
    >>> from bclss_runtime.bundled import bundled_mesh
    >>> V, F = bundled_mesh()
    >>> c = classify(V, F)
    >>> sorted(c.counts())[:2]
    ['degenerate', 'elliptic']
    """
    if scheme not in ("bclss", "loop"):
        raise ValueError(f"scheme must be 'bclss' or 'loop', got {scheme!r}")
    conn = mesh_connectivity(V, F)
    V = np.asarray(V, dtype=np.float64)
    tables = load_tables() if tables is None else tables
    val = np.asarray(conn.valence)
    bnd = np.asarray(conn.is_boundary_vertex)
    listed = np.flatnonzero(np.where(bnd, val != 4, val != 6))
    k = listed.size
    out = _empty(k)
    out["note"][bnd[listed]] = "boundary vertex"
    interior34 = ~bnd[listed] & (val[listed] < 5)
    out["note"][interior34] = [f"valence {v}: no index-2 modes" for v in val[listed][interior34]]
    have = set(tables.valences(scheme))
    for n, grp in ring_groups(conn, scheme).items():
        if n == 6 or n < 5:
            continue
        rows = np.searchsorted(listed, grp.vertex)
        if n not in have:
            out["note"][rows] = f"valence {n} not in the tables"
            continue
        if not has_chart(tables, n, scheme):
            out["note"][rows] = f"valence {n}: tables have no shape chart"
            continue
        W = tables.get(n, scheme, "W")
        bounds = chart_bounds(tables, n, scheme)
        P = V[grp.closed_rings()]
        exact = grp.exact_at_level0
        if not exact.all():
            P = P.copy()
            P[~exact] = first_step_rings(P[~exact], grp.loop_spokes[~exact], scheme)
        d = ring_coefficients(P, W)
        nrm, h, degenerate, flat = oriented_normal_components(d, P, W)
        r, theta = polar_coordinates(h)
        ok = ~degenerate & ~flat
        code = np.where(degenerate, DEGENERATE, FLAT).astype(np.int8)
        margin = np.full(r.shape, np.nan)
        decided = np.zeros(r.shape, np.int8)
        if ok.any():
            code[ok], margin[ok], decided[ok] = classify_polar(r[ok], theta[ok], bounds)
        note = np.full(r.shape, "", dtype="<U48")
        note[degenerate] = "degenerate tangent plane (d1 x d2 = 0)"
        note[flat] = "flat: h = 0"
        for key, value in (("level", (~exact).astype(np.int8)), ("exact", exact), ("d", d),
                           ("normal", nrm), ("h", h), ("r", r), ("theta", theta), ("code", code),
                           ("margin", margin), ("decided", decided), ("note", note)):
            out[key][rows] = value
    return Classification(
        vertex=listed.astype(np.int64),
        valence=val[listed].astype(np.int64),
        boundary=bnd[listed].copy(),
        level=out["level"],
        exact_at_level0=out["exact"],
        d=out["d"],
        normal=out["normal"],
        h=out["h"],
        r=out["r"],
        theta=out["theta"],
        code=out["code"],
        margin=out["margin"],
        decided_by=out["decided"],
        note=out["note"],
    )


def modified_vertices(conn):
    """(n,) bool: interior vertices of valence >= 5, != 6 (those the BCLSS modifies)."""
    return ~np.asarray(conn.is_boundary_vertex) & np.asarray(is_bclss_modified(conn.valence))
