"""Shape classification of the extraordinary vertices of a mesh (docs/classification.md).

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
sampled chart decided); the interpolated boundaries of the shipped tables can misjudge a
vertex within about 4.5e-5 of them (at their kinks; tables/SCHEMA.md, "Accuracy"), see
:attr:`Classification.near_boundary`.

The coefficients are taken where they are exact: at level 0 when the vertex's own spoke
rule acts on all its spokes, else on the level-1 1-ring computed from the level-0 1-ring
(:mod:`bclss_runtime.eigencoefficients`); ``level`` says which. The mathematics:
docs/classification.md.
``certified`` (:mod:`bclss_runtime.certification`): the class is a theorem of the tables'
proven cell bounds, the vertex's rounding errors accounted for.
"""

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .cell_bounds import cell_bounds
from .certification import certify_classes, merged_proof
from .chart_bounds import has_chart
from .eigencoefficients import (
    polar_coordinates,
    ring_major_first_step,
    ring_major_matmul,
    ring_major_normal_components,
)
from .errors import MeshError, ParameterError, TableError
from .mesh import validated_rings
from .parameters import check_scheme, resolve_tables
from .rings import gather_rings, modified_vertices
from .row_copy import put_rows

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
    "classify_topology",
    "classify_polar",
]

HYPERBOLIC, HYBRID, ELLIPTIC, FLAT, DEGENERATE, UNSUPPORTED = range(6)
CLASS_NAMES = ("hyperbolic", "hybrid", "elliptic", "flat", "degenerate", "unsupported")
"""Class names by code; codes 0..2 are the chart values of docs/eigenfunctions_and_charts.md."""
DECIDED_BY = ("none", "chart-free bounds", "chart boundaries", "sampled chart")
_CHUNK = 8192  # vertices classified at once: bounds the temporaries (~100 bytes per ring entry)
NEAR_BOUNDARY = 5e-5
"""Margins below this are within the accuracy of the stored chart boundaries: linear
interpolation of r_lo / r_hi errs by up to 4.2e-5 at their kinks, sampling by < 3.3e-6
(root attributes ``max_r_lo_interpolation_error`` etc. of the shipped tables)."""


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
        BCLSS-modified vertices, docs/classification.md).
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
    note : (k,) object array of str
        Why a vertex is unsupported, degenerate or flat ("" otherwise). Python strings
        (object dtype), not a fixed-width unicode array: that would cost ~200 bytes a
        row on meshes where nearly every vertex is listed.
    certified : (k,) bool
        The class (elliptic or hyperbolic) is proven: (r, theta) with its error bounds lies
        in the proven region of the tables' cell bounds (False otherwise, and without them).
    r_error, theta_error : (k,) float64
        Bounds on |r - r*| and the angle between theta and theta* (the exact coordinates of
        the input ring); NaN where the valence has no proven cells. The three are computed
        on first access (:func:`bclss_runtime.certification.certify_classes`).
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
    _proof: object = field(default=None, repr=False)  # (valence -> CellBounds, R), for certified

    @cached_property
    def _certification(self):
        elliptic, hyperbolic, r_error, theta_error = certify_classes(self.valence, self.level, self.d, self.h,
                                                                     self.r, self.theta, self._proof)
        certified = ((self.code == ELLIPTIC) & elliptic) | ((self.code == HYPERBOLIC) & hyperbolic)
        return certified, r_error, theta_error

    certified = property(lambda self: self._certification[0], doc="(k,) bool (class docstring)")
    r_error = property(lambda self: self._certification[1], doc="(k,) float64 (class docstring)")
    theta_error = property(lambda self: self._certification[2], doc="(k,) float64 (class docstring)")

    def __len__(self):
        return int(self.vertex.size)

    def updated(self, rows, part):
        """This classification with rows ``rows`` replaced by ``part``'s (the vertices
        ``self.vertex[rows]`` classified again, on a mesh whose other rings are unchanged)."""
        fields = {k: getattr(self, k).copy() for k in self.__dataclass_fields__ if k != "_proof"}
        for k, a in fields.items():
            a[rows] = getattr(part, k)
        return Classification(**fields, _proof=merged_proof(self._proof, part._proof))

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
        if self.vertex.size == 0:  # nothing listed: every given vertex is absent
            ok = np.zeros(vertices.shape, dtype=bool)
        else:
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
    docs/classification.md and docs/eigenfunctions_and_charts.md; decision order in the module docstring.
    """
    r = np.asarray(r, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    rlo, rhi = bounds.boundaries_at(theta)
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


def classify(V, F=None, tables=None, scheme="bclss", require_charts=True):
    """Classify the non-regular vertices of a triangle mesh.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
        Vertex positions; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise (omit when ``V`` is a Mesh).
    tables : Tables, str or os.PathLike, optional
        Default: :func:`~bclss_runtime.table_file.load_tables` (the embedded tables,
        loaded once per process); a path is loaded.
    scheme : {"bclss", "loop"}
        Table group (and subdivision rules) to use.
    require_charts : bool
        True (default): a table file without any shape chart for ``scheme`` (made by
        ``bclss-tables generate --no-charts``) raises TableError. False: such a file
        gives eigencoefficients only, every vertex "unsupported" with a note.

    Returns
    -------
    result : Classification
        One row per vertex that is not regular (interior valence != 6 or boundary
        valence != 4), ascending by vertex id.

    Raises
    ------
    MeshError
        Invalid mesh.
    ParameterError
        Unknown ``scheme``, or ``tables`` of a wrong type.
    TableError
        Unreadable tables, or tables without charts (see ``require_charts``).

    Notes
    -----
    docs/classification.md (d = W p, normal, h, r, theta, exactness) and section 5 (chart).
    Per valence, in chunks of vertices: the rings taken ring-major (from plain arrays on
    the numpy path straight from the fan walk, :class:`~bclss_runtime.corner_fans.FanRings`)
    and multiplied block by block (bit-identical to one product per ring;
    :mod:`bclss_runtime.eigencoefficients`).

    Examples
    --------
    The bundled bunny with the shipped tables: 20 hybrid vertices, and the 36 of
    valence 3 or 4 reported as unsupported rather than dropped.

    >>> from bclss_runtime.bundled import bundled_mesh
    >>> V, F = bundled_mesh()
    >>> c = classify(V, F)
    >>> c.counts()["hybrid"], c.counts()["unsupported"]
    (20, 36)
    """
    check_scheme(scheme)
    V, topo = validated_rings(V, F)
    tables = resolve_tables(tables)
    if require_charts:
        check_has_charts(tables, scheme)
    return classify_topology(V, topo, tables, scheme)


def check_has_charts(tables, scheme="bclss"):
    """Raise TableError if ``tables`` carries no shape chart at all for ``scheme``."""
    if not tables.has_charts(scheme):
        raise TableError(
            f"{tables.path} has no shape charts ({scheme}), so no vertex can be classified; it was "
            "made with 'bclss-tables generate --no-charts'. Use the embedded tables (omit --tables) or "
            "make a file with charts: bclss-tables generate --valence 3-64 -o FILE")


def classify_topology(V, topo, tables, scheme="bclss", vertices=None):
    """:func:`classify` on an already validated mesh.

    Parameters
    ----------
    V : (n,3) float64 array
    topo : MeshConnectivity or RingTopology
        Must hold the rings of every interior vertex of valence >= 5, != 6.
    tables : Tables
    scheme : {"bclss", "loop"}
    vertices : (k,) int64 array, optional
        Only these non-regular vertices (strictly ascending); default all.

    Returns
    -------
    result : Classification

    Raises
    ------
    ParameterError
        ``vertices`` is not a strictly ascending 1-D array of vertex ids in range.
    """
    val = np.asarray(topo.valence)
    bnd = np.asarray(topo.is_boundary_vertex)
    if vertices is None:
        listed = np.flatnonzero(np.where(bnd, val != 4, val != 6))
    else:
        listed = _checked_subset(vertices, val.size)
    k = listed.size
    lval = val[listed]
    lbnd = bnd[listed]
    level = np.zeros(k, np.int8)
    exact_all = np.zeros(k, bool)
    d = np.empty((k, 6, 3))
    normal = np.empty((k, 3))
    h = np.empty((k, 3))
    r = np.empty(k)
    theta = np.empty(k)
    code = np.full(k, UNSUPPORTED, np.int8)
    margin = np.full(k, np.nan)
    decided = np.zeros(k, np.int8)
    note = np.full(k, "", dtype=object)
    note[lbnd] = "boundary vertex"
    done = np.zeros(k, bool)
    out = dict(level=level, exact=exact_all, d=d, normal=normal, h=h, r=r, theta=theta,
               code=code, margin=margin, decided=decided, note=note)
    modified = np.zeros(val.size, bool) if scheme == "loop" else modified_vertices(topo)
    interior34 = ~lbnd & (lval < 5)
    for v in np.flatnonzero(np.bincount(lval[interior34])).tolist():
        note[interior34 & (lval == v)] = f"valence {v}: no index-2 modes"
    have = set(tables.valences(scheme))
    inner = ~lbnd & (lval >= 5) & (lval != 6)
    proven = {}  # valence -> CellBounds, for Classification.certified
    for n, sel in _rows_by_valence(np.where(inner, lval, 0)):
        if n not in have:
            note[sel] = f"valence {n} not in the tables"
            continue
        W = np.asarray(tables.get(n, scheme, "W"), dtype=np.float64)
        bounds = tables.chart_bounds(n, scheme) if has_chart(tables, n, scheme) else None
        cells = cell_bounds(tables, n, scheme) if bounds is not None else None
        wscale = np.linalg.norm(W[3:6], 2)
        if cells is not None:
            proven[n] = cells
        start = 0
        for verts, ring in _interior_rings(topo, n, listed[sel], vertices is None):
            rows = sel[start:start + verts.size]
            start += verts.size
            _classify_rows(rows, verts, ring, V, modified, W, wscale, bounds, scheme, out)
        done[sel] = True
    proof = (proven, np.float64(max(V.max(), -V.min()))) if proven else None  # R: certification
    if not done.all():
        rest = np.flatnonzero(~done)
        for a, w in ((d, 18), (normal, 3), (h, 3)):
            put_rows(a, rest, _NAN_ROWS[:w], w)
        r[rest] = np.nan
        theta[rest] = np.nan
    return Classification(
        vertex=listed.astype(np.int64),
        valence=lval.astype(np.int64),
        boundary=lbnd.copy(),
        level=level,
        exact_at_level0=exact_all,
        d=d,
        normal=normal,
        h=h,
        r=r,
        theta=theta,
        code=code,
        margin=margin,
        decided_by=decided,
        note=note,
        _proof=proof,
    )


_NAN_ROWS = np.full(18, np.nan)


def _rows_by_valence(key):
    """(n, rows) for every n > 0 in ``key``: the rows with that key, ascending (one stable
    radix sort of the keys instead of a pass per valence)."""
    count = np.bincount(key)
    if count.size <= 1:
        return
    order = np.argsort(key.astype(np.uint8) if count.size <= 256 else key, kind="stable")
    ends = np.cumsum(count).tolist()
    for n in np.flatnonzero(count[1:]).tolist():
        yield n + 1, order[ends[n]:ends[n + 1]]


def _interior_rings(topo, n, verts, all_listed):
    """(verts, ring) pieces of at most _CHUNK vertices, ``ring`` (n, G) ring-major.

    From a :class:`~bclss_runtime.corner_fans.FanRings` (plain arrays on the numpy path) the
    rings come straight from the walked fans, the same vertices in the same order when all
    listed vertices are classified; otherwise they are gathered from the CSR rings.
    """
    if all_listed and hasattr(topo, "interior_rings"):
        yield from topo.interior_rings(n, _CHUNK)
        return
    for start in range(0, verts.size, _CHUNK):
        piece = verts[start:start + _CHUNK]
        yield piece, gather_rings(topo, piece, n, ring_major=True)


def _classify_rows(rows, verts, ring, V, modified, W, wscale, bounds, scheme, out):
    """Classify the vertices ``verts`` (rows ``rows`` of the result) in ``out``.

    ``ring`` (n, G) holds their rings ring-major (:mod:`bclss_runtime.eigencoefficients`);
    a vertex with a spoke to another BCLSS-modified vertex is classified on its level-1
    ring. ``wscale`` is ``|W[3:6]|_2``. Every value equals what the per-ring functions
    (first_step_rings, ring_coefficients, oriented_normal_components) give.
    """
    n = ring.shape[0]
    closed = np.empty((n + 1, verts.size), dtype=np.int64)  # ring-major [v, p_1..p_n]
    closed[0] = verts
    closed[1:] = ring
    loop_spokes = np.take(modified, closed[1:])  # (n, G)
    exact = ~loop_spokes.any(axis=0)
    X = np.take(V, closed, axis=0)  # (n+1, G, 3): X[i, g] = p_i of vertex g
    del closed
    ne = np.flatnonzero(~exact)
    if 2 * ne.size > exact.size:  # most rings: transform all, restore the exact ones
        ex = np.flatnonzero(exact)
        X1 = ring_major_first_step(X, loop_spokes, scheme)
        X1[:, ex] = X[:, ex]
        X = X1
    elif ne.size:
        X[:, ne] = ring_major_first_step(X[:, ne], loop_spokes[:, ne], scheme)
    dg = ring_major_matmul(W, X).transpose(1, 0, 2)  # ring_major_coefficients, as a view (no copy)
    nrm, hg, degenerate, flat = ring_major_normal_components(dg, X, W, wscale)
    del X
    rg, thg = polar_coordinates(hg)
    ok = ~degenerate & ~flat
    if bounds is None:  # eigencoefficients only (require_charts=False): the class needs a chart
        cg = np.where(degenerate, DEGENERATE, UNSUPPORTED).astype(np.int8)
        mg = np.full(rg.shape, np.nan)
        dec = np.zeros(rg.shape, np.int8)
        out["note"][rows] = f"valence {n}: tables have no shape chart"
        flat = np.zeros_like(flat)
    elif ok.all():
        cg, mg, dec = classify_polar(rg, thg, bounds)
    else:
        cg = np.where(degenerate, DEGENERATE, FLAT).astype(np.int8)
        mg = np.full(rg.shape, np.nan)
        dec = np.zeros(rg.shape, np.int8)
        if ok.any():
            cg[ok], mg[ok], dec[ok] = classify_polar(rg[ok], thg[ok], bounds)
    out["note"][rows[degenerate]] = "degenerate tangent plane (d1 x d2 = 0)"
    out["note"][rows[flat]] = "flat: h = 0"
    out["level"][rows] = ~exact
    out["exact"][rows] = exact
    put_rows(out["d"], rows, np.ascontiguousarray(dg), 18)
    put_rows(out["normal"], rows, np.ascontiguousarray(nrm), 3)
    put_rows(out["h"], rows, np.ascontiguousarray(hg), 3)
    out["r"][rows] = rg
    out["theta"][rows] = thg
    out["code"][rows] = cg
    out["margin"][rows] = mg
    out["decided"][rows] = dec


def _checked_subset(vertices, n_vertices):
    """``vertices`` as an int64 array; ParameterError unless 1-D, in range, strictly ascending."""
    listed = np.asarray(vertices)
    if listed.size == 0:
        return np.zeros(0, dtype=np.int64)
    if listed.ndim != 1 or not np.issubdtype(listed.dtype, np.integer):
        raise ParameterError(f"vertices must be a 1-D array of vertex ids, got shape {listed.shape}, "
                             f"dtype {listed.dtype}")
    listed = listed.astype(np.int64)
    out = (listed < 0) | (listed >= n_vertices)
    if out.any():
        raise ParameterError(f"vertices: id {int(listed[out][0])} is out of range (0..{n_vertices - 1})")
    bad = np.flatnonzero(np.diff(listed) <= 0)
    if bad.size:
        i = int(bad[0])
        raise ParameterError(f"vertices must be strictly ascending (unique), got {int(listed[i])} "
                             f"before {int(listed[i + 1])} at position {i}")
    return listed
