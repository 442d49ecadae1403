"""Exact evaluation of the limit surface at any parameter of any face (Loop and BCLSS).

``evaluate(V, F, face, u, v)`` returns limit positions, first and second derivatives,
normals, Gauss and mean curvature at the points ``(1 - u - v) a + u b + v c`` of faces
``(a, b, c)`` of the control mesh, vectorised over any number of points. Exact means: no
approximation beyond float64 rounding (docs/exact_evaluation.md):

* a face whose three corners are interior and regular evaluates as the quartic box spline
  of its 12-point net (Stam 1998; :mod:`bclss_runtime.box_spline`);
* a face with one extraordinary corner p0 evaluates through the complete eigenbasis of the
  2-ring subdivision matrix (tables ``evaluation/``): a point at distance about 2^-m from
  p0 lies on the spline ring of level m + 1, whose net is ``Abar A^m P``; in the eigenbasis
  ``A^m`` is a power of each eigenvalue (and ``m lambda^(m-1)`` on the one Jordan chain, at
  valence 3), so the cost does not grow with m;
* any other interior face (two or three extraordinary corners; for the BCLSS also a face
  reached by the modified spoke rule of a nearby extraordinary vertex) is isolated by
  subdividing: its point is mapped to one of the four children (:class:`Refiner`, children
  ``4f .. 4f+3``) until it lies on a face of the first two kinds. One step suffices for Loop
  when two extraordinary vertices are not adjacent, two in general; the BCLSS needs at most
  one more for faces next to an extraordinary vertex's 1-ring (at most three in all).

Faces with a boundary corner are refused (ParameterError naming the face): the crease rules'
limit is not implemented here.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import ParameterError
from .evaluation_kernels import CHUNK_POINTS, PERM, PIECE_COLUMNS, Workspace, evaluate_pieces, n_outputs
from .evaluation_patches import (BOUNDARY, EIGEN, MAX_DEPTH, REFINE, REGULAR, LevelData, classify_faces,
                                 eigen_mono, eigen_patch, ev_frame, face_coefficients, face_nets, regular_nets,
                                 spline_ring_pieces)
from .mesh import as_mesh
from .parameters import check_int, check_output_size, check_scheme, resolve_tables
from .rings import modified_vertices

__all__ = ["evaluate", "LimitEvaluation", "CHUNK_POINTS", "MAX_LEVELS"]

MAX_LEVELS = 4
"""Subdivision steps allowed for isolation (three are always enough)."""
PARAMETER_TOLERANCE = 1e-12
"""(u, v) up to this far outside the triangle are accepted and clamped onto it."""

_CHILD_J = np.array([[[2, 0], [0, 2]], [[0, 2], [-2, -2]], [[-2, -2], [2, 0]], [[2, 2], [-2, 0]]], dtype=np.float64)
_CHILD_SHIFT = np.array([[0, 0], [0, 2], [2, 0], [-1, 1]], dtype=np.float64)


@dataclass(frozen=True)
class LimitEvaluation:
    """The limit surface at k parameters.

    Attributes
    ----------
    position : (k,3) float64
        Like all (k,3) arrays here, a column-major (Fortran-ordered) array: each coordinate
        is contiguous.
    du, dv : (k,3) float64 or None
        First derivatives with respect to the face parameters u, v (``derivatives >= 1``).
    duu, duv, dvv : (k,3) float64 or None
        Second derivatives (``derivatives == 2``).
    normal : (k,3) float64 or None
        Unit normal ``du x dv / |du x dv|`` oriented like the faces (``derivatives >= 1``).
    gauss_curvature, mean_curvature : (k,) float64 or None
        K = k1 k2 and H = (k1 + k2)/2 (``derivatives == 2``); H > 0 where the surface bends away
        from its normal, e.g. H = 1/R on a sphere with outward normals.
    level : (k,) int64
        Subdivision steps taken before the point's face evaluated directly (0..3).

    Notes
    -----
    At an extraordinary vertex itself (u = v = 0 at that corner, or nearer than 2^-900) the
    parametrisation is singular: the position is the limit point, the normal that of the
    tangent plane (the eigen-coefficients d1 x d2), and derivatives and curvatures are NaN.
    """

    position: np.ndarray
    du: Optional[np.ndarray]
    dv: Optional[np.ndarray]
    duu: Optional[np.ndarray]
    duv: Optional[np.ndarray]
    dvv: Optional[np.ndarray]
    normal: Optional[np.ndarray]
    gauss_curvature: Optional[np.ndarray]
    mean_curvature: Optional[np.ndarray]
    level: np.ndarray


class _Levels:
    """Level data of the mesh and its refinements, built on demand."""

    def __init__(self, mesh, scheme, max_faces=None):
        from .subdivision import Refiner

        self.max_faces = max_faces
        conn = mesh.connectivity
        self.scheme = scheme
        self.modifies = scheme == "bclss"
        nv = mesh.n_vertices
        mod = modified_vertices(conn) if self.modifies else np.zeros(nv, dtype=bool)
        self.levels = [LevelData(mesh.F, mesh.V, np.asarray(conn.valence), np.asarray(conn.is_boundary_vertex),
                                 np.asarray(conn.ring_offsets), np.asarray(conn.ring), mod)]
        self._refiner = Refiner(conn, scheme)
        self._V = mesh.V
        self._kinds = []

    def get(self, depth):
        while len(self.levels) <= depth:
            check_output_size(self.levels[0].faces.shape[0], len(self.levels), self.max_faces,
                              what="isolating faces for exact evaluation: subdivision")
            ref = self._refiner
            self._V = ref.step(self._V)
            mod = np.zeros(self._V.shape[0], dtype=bool)
            if self.modifies:
                mod[ref.tracked] = True
            self.levels.append(LevelData.from_groups(ref.faces, self._V, ref.lev.groups, mod))
        return self.levels[depth]

    def kinds(self, depth):
        """(kind, corner) of every face of level ``depth`` (classify_faces), computed once."""
        while len(self._kinds) <= depth:
            lev = self.get(len(self._kinds))
            self._kinds.append(classify_faces(lev, np.arange(lev.faces.shape[0]), self.modifies))
        return self._kinds[depth]


def _points(mesh, face, u, v):
    """Checked (face, u, v) as 1-D arrays of equal length."""
    try:
        face = np.atleast_1d(np.asarray(face))
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"face, u, v must be numbers or arrays of numbers: {exc}") from None
    if face.dtype.kind not in "iu":
        raise ParameterError(f"face must hold integer face indices, got dtype {face.dtype}")
    if face.ndim != 1 or u.ndim != 1 or v.ndim != 1:
        raise ParameterError(f"face, u, v must be scalars or 1-D arrays, got shapes {face.shape}, {u.shape}, {v.shape}")
    try:
        face, u, v = np.broadcast_arrays(face, u, v)
    except ValueError:
        raise ParameterError(f"face, u, v have lengths {face.size}, {u.size}, {v.size}; they must be equal "
                             "(or 1)") from None
    m = mesh.n_faces
    bad = (face < 0) | (face >= m)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"face[{i}] = {int(face[i])} is not a face of the mesh (faces 0..{m - 1})")
    for name, x in (("u", u), ("v", v)):
        bad = ~np.isfinite(x)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(f"{name}[{i}] is {x[i]}; parameters must be finite")
    tol = PARAMETER_TOLERANCE
    bad = (u < -tol) | (v < -tol) | (u + v > 1 + tol)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"(u, v)[{i}] = ({u[i]!r}, {v[i]!r}) lies outside the triangle u, v >= 0, "
                             f"u + v <= 1 (face {int(face[i])})")
    u = np.clip(u, 0.0, 1.0)
    v = np.clip(v, 0.0, 1.0)
    over = u + v > 1
    if over.any():
        t = u[over] + v[over]
        u, v = u.copy(), v.copy()
        u[over] /= t
        v[over] /= t
    return face.astype(np.int64), u, v


def evaluate(V, F, face, u, v, derivatives=2, scheme="bclss", tables=None, max_faces=None):
    """Limit surface of a control mesh at points given by face and parameters.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
        Control points (validated once; never modified).
    F : (m,3) array_like of int, or None
        Faces, counter-clockwise; None when ``V`` is a :class:`~bclss_runtime.mesh.Mesh`.
    face : int or (k,) array_like of int
        Face of each point.
    u, v : float or (k,) array_like of float
        Parameters: the point ``(1 - u - v) F[face, 0] + u F[face, 1] + v F[face, 2]`` of the
        control triangle (u, v >= 0, u + v <= 1; up to 1e-12 outside is clamped).
    derivatives : {0, 1, 2}
        Highest derivative order wanted (2: also normals and curvatures; 1: normals too).
    scheme : {"bclss", "loop"}
    tables : Tables, path or None
        Table file with the ``evaluation/`` datasets (default: the embedded tables).
    max_faces : int, optional
        Refuse to isolate faces by subdividing the mesh beyond this many faces (default
        :data:`~bclss_runtime.parameters.MAX_FACES`); the whole mesh is refined, up to 4^3 times
        its faces.

    Returns
    -------
    LimitEvaluation
        Arrays of length k (see its attributes); derivatives with respect to (u, v).

    Raises
    ------
    MeshError
        Invalid mesh.
    ParameterError
        Bad ``face`` (not an integer, out of range), non-finite or out-of-triangle (u, v), unknown
        scheme or derivative order, or a face with a boundary corner (not supported); the message
        names the index of the first offending point and its face. Also when isolating would
        subdivide beyond ``max_faces``.
    UnsupportedValenceError
        An extraordinary corner whose valence the tables lack (they cover 3..64).
    TableError
        The tables lack the ``evaluation/`` datasets (an older file: regenerate it).

    Notes
    -----
    docs/exact_evaluation.md. Direct evaluation on faces with at most one extraordinary
    corner; other faces are first subdivided with :class:`~bclss_runtime.subdivision.Refiner`
    (whole mesh, one to three steps, only as deep as some point needs; the point follows its
    face's children ``4f .. 4f+3``). Cost per point does not depend on how near it is to an
    extraordinary vertex.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1],
    ...               [5, 2, 1], [5, 3, 2], [5, 4, 3], [5, 1, 4]])
    >>> e = evaluate(V, F, [0, 0], [0.0, 0.25], [0.0, 0.25], scheme="loop")
    >>> e.position.shape, bool(e.gauss_curvature[1] > 0)
    ((2, 3), True)
    """
    check_scheme(scheme)
    derivatives = check_int(derivatives, "derivatives", 0, 2)
    mesh = as_mesh(V, F)
    face, u, v = _points(mesh, face, u, v)
    conn = mesh.connectivity
    bnd = np.asarray(conn.is_boundary_vertex)[mesh.F].any(axis=1)[face]
    if bnd.any():
        i = int(np.flatnonzero(bnd)[0])
        raise ParameterError(f"face[{i}] = {int(face[i])} has a corner on the boundary; exact evaluation "
                             "supports interior faces only (all three corners interior)")
    tables = resolve_tables(tables)
    levels = _Levels(mesh, scheme, max_faces)
    depth, f, s, t = _route(levels, face, u, v)
    # every point's piece, parameters (s, t) on it and d(s, t)/d(u, v), in the caller's order
    J = _jacobians(depth, f)
    piece = np.empty(face.size, dtype=np.int64)
    tab, vertex = [], []
    for dep in np.unique(depth).tolist():
        at = np.flatnonzero(depth == dep) if dep or depth.any() else np.arange(face.size)
        _level_pieces(levels, tables, derivatives, dep, at, f[at], s, t, J, piece, tab, vertex)
    pieces = np.concatenate(tab) if tab else np.zeros((1, PIECE_COLUMNS))  # (all at vertices)
    out = np.empty((n_outputs(derivatives), face.size))  # component-major rows (see evaluate_pieces)
    ws = None
    for a, b in _chunks(face.size):
        if ws is None or ws.P != b - a:
            ws = Workspace(b - a, derivatives)
        evaluate_pieces(ws, pieces, piece[a:b], s[a:b], t[a:b], J[:, a:b] if derivatives else None, out[:, a:b])
    for rows, position, normal in vertex:
        out[:, rows] = np.nan
        out[0:3, rows] = position
        if derivatives:
            r = 3 * (1, 3, 6)[derivatives]
            out[r:r + 3, rows] = normal
    return _result(out, depth, derivatives)


def _child(s, t):
    """Child (0..3) of the points (s, t) and their parameters on it (children ``4f + c``)."""
    g0, g1, g2 = (1.0 - s - t) >= 0.5, s >= 0.5, t >= 0.5
    c = np.where(g0, 0, np.where(g1, 1, np.where(g2, 2, 3)))
    # _CHILD_J[c] (s, t) + _CHILD_SHIFT[c], with the same roundings: 2 s, 2 t, 2 - 2 (s + t),
    # 2 (s + t) - 1 and 1 - 2 s are all its rows give (scaling by 2 is exact)
    s2, t2 = s * 2.0, t * 2.0
    sig = s + t
    sig *= 2.0
    two = 2.0 - sig
    sig -= 1.0
    one = 1.0 - s2
    s_new = np.where(g0, s2, np.where(g1, t2, np.where(g2, two, sig)))
    t_new = np.where(g0, t2, np.where(g1, two, np.where(g2, s2, one)))
    np.clip(s_new, 0.0, 1.0, out=s_new)
    np.clip(t_new, 0.0, 1.0, out=t_new)
    return c, s_new, t_new


def _route(levels, face, u, v):
    """Level, face and parameters (s, t) where each point evaluates (all (k,)).

    The Jacobian d(s, t)/d(u, v) is a function of the face reached (:func:`_jacobians`)."""
    depth = np.zeros(face.size, dtype=np.int64)
    kind = levels.kinds(0)[0][face]
    todo = np.flatnonzero(kind == REFINE)
    if todo.size == 0:
        return depth, face, u, v
    f, s, t = face.copy(), u.copy(), v.copy()
    # the points still to refine, compacted
    tf, ts, tt = face[todo], u[todo], v[todo]
    for dep in range(1, MAX_LEVELS + 1):
        c, ts, tt = _child(ts, tt)
        tf = 4 * tf + c
        kind = levels.kinds(dep)[0][tf]
        if (kind == BOUNDARY).any():  # internal: children of interior faces are interior
            raise RuntimeError("exact evaluation reached a boundary face")
        done = kind != REFINE
        if dep == MAX_LEVELS and not done.all():  # internal: three steps always isolate a face
            raise RuntimeError(f"exact evaluation: a point of face {int(face[todo[~done][0]])} not isolated")
        if done.all():
            depth[todo], f[todo], s[todo], t[todo] = dep, tf, ts, tt
            break
        rows = todo[done]
        depth[rows], f[rows], s[rows], t[rows] = dep, tf[done], ts[done], tt[done]
        keep = ~done
        todo, tf, ts, tt = todo[keep], tf[keep], ts[keep], tt[keep]
    return depth, f, s, t


_JACOBIANS = [np.eye(2).reshape(4, 1)]


def _jacobians(depth, f):
    """(4, k) d(s, t)/d(u, v) entries J00, J01, J10, J11 of the points on level-``depth`` faces f.

    The face ``4^d f0 + path`` was reached through the children named by the base-4 digits of
    ``path``; the Jacobian, a product of ``_CHILD_J`` (exact: small integers), is tabulated for
    every (d, path), ``4^0 + .. + 4^MAX_LEVELS`` entries."""
    while len(_JACOBIANS) <= MAX_LEVELS:
        prev = _JACOBIANS[-1].T.reshape(-1, 2, 2)  # child c of path p is path 4 p + c: J = _CHILD_J[c] @ J_p
        _JACOBIANS.append(np.einsum("crq,pqs->pcrs", _CHILD_J, prev).reshape(-1, 4).T.copy())
    tab = np.concatenate(_JACOBIANS, axis=1)
    first = np.cumsum([0] + [4 ** d for d in range(MAX_LEVELS)])
    return tab[:, first[depth] + (f & ((1 << (2 * depth)) - 1))]


def _chunks(size):
    return ((a, min(a + CHUNK_POINTS, size)) for a in range(0, size, CHUNK_POINTS))


def _level_pieces(levels, tables, order, dep, rows, f, s, t, J, piece, tab, vertex):
    """Pieces of the points ``rows`` (on level-``dep`` faces f): appended to ``tab``; the points'
    ``piece``, and for eigen pieces their ``s``, ``t``, ``J``, set in place; points at an
    extraordinary vertex appended to ``vertex`` as (rows, position (3, p), normal (3, p))."""
    lev = levels.get(dep)
    kind_all, corner_all = levels.kinds(dep)
    kind = kind_all[f]
    reg = np.flatnonzero(kind == REGULAR)
    if reg.size:
        uf, inv = _compact(f[reg], lev.faces.shape[0])
        net = regular_nets(lev, lev.faces[uf])  # (q, 12)
        C = np.asarray(tables.dataset("bclss/box_spline/coefficients"))[:, PERM]
        mono = np.zeros((uf.size, PIECE_COLUMNS // 3, 3))  # slot order; offset (slot 15) 0
        np.einsum("km,qkc->qmc", C, lev.V[net], out=mono[:, :15])
        piece[rows if reg.size == f.size else rows[reg]] = inv + _base(tab)
        tab.append(mono.reshape(uf.size, PIECE_COLUMNS))
    ev = np.flatnonzero(kind == EIGEN)
    if ev.size:
        corner = corner_all[f[ev]]
        valence = lev.valence[lev.faces[f[ev], corner]]
        for n in np.unique(valence).tolist():
            w = valence == n
            _eigen(lev, tables, levels.scheme, order, rows[ev[w]], f[ev[w]], s, t, J, corner_all, n, piece, tab,
                   vertex)


def _compact(f, size):
    """Distinct values of f (in 0..size-1), sorted, and the position of each f among them
    (``np.unique(f, return_inverse=True)`` without sorting the points)."""
    seen = np.zeros(size, dtype=bool)
    seen[f] = True
    uf = np.flatnonzero(seen)
    rank = np.empty(size, dtype=np.int64)
    rank[uf] = np.arange(uf.size)
    return uf, rank[f]


def _base(tab):
    return sum(x.shape[0] for x in tab)


def _eigen(lev, tables, scheme, order, rows, f, s, t, J, corner_of, n, piece, tab, vertex):
    patch = eigen_patch(tables, n, scheme)
    uf, inv = _compact(f, lev.faces.shape[0])
    coef_f, p0_f = face_coefficients(patch, lev, face_nets(lev, lev.faces[uf], corner_of[uf], n))
    a, b, Js = ev_frame(corner_of[f], s[rows], t[rows])
    at_vertex = a + b < 2.0 ** -MAX_DEPTH
    if at_vertex.any():
        w = np.flatnonzero(at_vertex)
        c = coef_f[:, :, inv[w]]  # (K, 3, p)
        nv = np.cross(c[4].T, c[5].T)
        vertex.append((rows[w], p0_f[inv[w]].T + c[0], (nv / np.linalg.norm(nv, axis=1, keepdims=True)).T))
        piece[rows[w]] = 0
        s[rows[w]] = t[rows[w]] = 0.0
        J[:, rows[w]] = 0.0
    w = np.flatnonzero(~at_vertex)
    if w.size == 0:
        return
    m, up, i, j, stb, scale = spline_ring_pieces(a[w], b[w])
    pieces, pidx = eigen_mono(patch, coef_f, p0_f, inv[w], m, up, i, j)
    rw = rows[w]
    piece[rw] = pidx + _base(tab)
    tab.append(pieces)
    s[rw], t[rw] = stb
    if order:  # d(s', t')/d(u, v) = scale Js J (exact: small integers times a power of 2)
        K = Js[:, w] * scale
        J00, J01, J10, J11 = J[:, rw]
        J[:, rw] = np.stack([K[0] * J00 + K[1] * J10, K[0] * J01 + K[1] * J11,
                             K[2] * J00 + K[3] * J10, K[2] * J01 + K[3] * J11])


def _result(out, level, order):
    """The LimitEvaluation of the component-major block (rows, k): (k, 3) views, no copies."""
    r = [out[3 * i:3 * i + 3].T for i in range((1, 3, 6)[order])]
    if order == 0:
        return LimitEvaluation(r[0], None, None, None, None, None, None, None, None, level)
    if order == 1:
        return LimitEvaluation(r[0], r[1], r[2], None, None, None, out[9:12].T, None, None, level)
    return LimitEvaluation(r[0], r[1], r[2], r[3], r[4], r[5], out[18:21].T, out[21], out[22], level)
