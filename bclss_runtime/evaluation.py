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
  subdividing the neighbourhood of such faces (:mod:`bclss_runtime.evaluation_levels`): its
  point is mapped to one of the four children (children ``4f .. 4f+3``) until it lies on a
  face of the first two kinds. One step suffices for Loop
  when two extraordinary vertices are not adjacent, two in general; the BCLSS needs at most
  one more for faces next to an extraordinary vertex's 1-ring (at most three in all).

Faces with a boundary corner are refused (ParameterError naming the face): the crease rules'
limit is not implemented here.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import ParameterError
from .evaluation_levels import Levels as _Levels
from .evaluation_kernels import (CHUNK_POINTS, OFFSET, PERM, Workspace, evaluate_pieces, framed_pieces, n_outputs,
                                 unit_piece)
from .evaluation_patches import (BOUNDARY, EIGEN, MAX_DEPTH, REFINE, REGULAR, box_spline_coefficients, eigen_mono,
                                 eigen_patch, ev_frame, face_coefficients, face_frames, face_nets, regular_nets,
                                 distinct_values, spline_ring_pieces)
from .mesh import as_mesh
from .parameters import check_int, check_scheme, resolve_tables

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
        Refuse to isolate faces by subdividing beyond this many faces (default
        :data:`~bclss_runtime.parameters.MAX_FACES`); what is refined is the isolation region
        (the faces that need it and two rings of faces around them), up to 4^3 times its faces.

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
    (their neighbourhood only, one to three steps, only as deep as some point needs; the point
    follows its face's children ``4f .. 4f+3``). Cost per point does not depend on how near it
    is to an extraordinary vertex.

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
    # every point's piece, parameters (s, t) on it and d(s, t)/d(u, v), in the caller's order
    depth, f, s, t, J = _route(levels, face, u, v)
    piece = np.empty(face.size, dtype=np.int64)
    tab, vertex = [], []
    for dep in np.unique(depth).tolist():
        at = np.flatnonzero(depth == dep) if dep or depth.any() else np.arange(face.size)
        _level_pieces(levels, tables, derivatives, dep, at, f[at], s, t, J, piece, tab, vertex)
    pieces = np.concatenate(tab) if tab else unit_piece(1)  # (all at vertices)
    framed = framed_pieces(pieces)  # chunks of regular pieces only skip the eigen frame (same results)
    out = np.empty((n_outputs(derivatives), face.size))  # component-major rows (see evaluate_pieces)
    ws = None
    for a, b in _chunks(face.size):
        if ws is None or ws.P != b - a:
            ws = Workspace(b - a, derivatives)
        evaluate_pieces(ws, pieces, piece[a:b], s[a:b], t[a:b], J[:, a:b] if derivatives else None, out[:, a:b],
                        framed)
    for rows, position, normal in vertex:
        out[:, rows] = np.nan
        out[0:3, rows] = position
        if derivatives:
            r = 3 * (1, 3, 6)[derivatives]
            out[r:r + 3, rows] = normal
    return _result(out, depth, derivatives)


def _lattice(D):
    """Tables of the level-D lattice triangles of a face (``4^D``, up and down), by index.

    ``lut[i, j, up]`` is the index of the triangle with corner (i, j); for every depth d <= D
    and triangle (flattened as ``d * 4^D + index``) the triangle's ancestor at level d has
    ``path`` (the child digits, base 4: it is face ``4^d f + path`` of level d), ``corner``
    (2, .) its level-d lattice corner, ``R`` (4, .) and ``c`` (2, .) the map (s, t) = R (x, y) + c
    from the local lattice coordinates ``(x, y) = 2^d (u, v) - corner`` to the parameters of
    that face, and ``J`` (4, .) = 2^d R, d(s, t)/d(u, v). Built by following each triangle's
    centroid through ``_CHILD_J``, ``_CHILD_SHIFT``: R has entries 0, +-1 and c is integer,
    so the map rounds once in each of its two sums."""
    n = 1 << D
    lut = np.full((n, n, 2), -1, dtype=np.int64)
    tris = [(i, j, up) for i in range(n) for j in range(n - i) for up in (1, 0) if up or i + j <= n - 2]
    T = len(tris)
    path, corner = np.zeros((D + 1, T), dtype=np.int64), np.zeros((2, D + 1, T))
    R, c, J = np.zeros((4, D + 1, T)), np.zeros((2, D + 1, T)), np.zeros((4, D + 1, T))
    for k, (i, j, up) in enumerate(tris):
        lut[i, j, up] = k
        off = 1.0 / 3.0 if up else 2.0 / 3.0
        u, v = (i + off) / n, (j + off) / n
        s, t, A, b, p = u, v, np.eye(2), np.zeros(2), 0
        for d in range(D + 1):
            if d:
                ch = 0 if 1.0 - s - t >= 0.5 else 1 if s >= 0.5 else 2 if t >= 0.5 else 3
                s, t = _CHILD_J[ch] @ np.array([s, t]) + _CHILD_SHIFT[ch]
                A, b, p = _CHILD_J[ch] @ A, _CHILD_J[ch] @ b + _CHILD_SHIFT[ch], 4 * p + ch
            m = 1 << d
            ij = np.floor(np.array([u, v]) * m)
            path[d, k], corner[:, d, k] = p, ij
            R[:, d, k], c[:, d, k], J[:, d, k] = (A / m).ravel(), A @ ij / m + b, A.ravel()
    return lut, T, path.ravel(), corner.reshape(2, -1), R.reshape(4, -1), c.reshape(2, -1), J.reshape(4, -1)


_LATTICE = []


def _route(levels, face, u, v):
    """Level, face, parameters (s, t) where each point evaluates (all (k,)) and d(s, t)/d(u, v)
    as (4, k) entries J00, J01, J10, J11.

    The point's level-MAX_LEVELS lattice triangle names its child face at every depth
    (:func:`_lattice`); the depth is the first at which that face evaluates directly."""
    k = face.size
    depth = np.zeros(k, dtype=np.int64)
    todo = np.flatnonzero(levels.kinds(0)[0][face] == REFINE)
    if todo.size == 0:
        J = np.zeros((4, k))
        J[0] = J[3] = 1.0
        return depth, face, u, v, J
    D = MAX_LEVELS
    if not _LATTICE:
        _LATTICE.append(_lattice(D))
    lut, T, path, corner, R, c, Jt = _LATTICE[0]
    n = 1 << D
    X, Y = np.ldexp(u, D), np.ldexp(v, D)
    i, j = np.floor(X), np.floor(Y)
    over = i + j >= n  # on the edge u + v = 1: the up triangle below
    i = np.where(over & (i > 0), i - 1, i)
    j = np.where(over & (i + j >= n), j - 1, j)
    up = ((X - i) + (Y - j) <= 1.0) | (i + j >= n - 1)
    tau = lut[i.astype(np.int64), j.astype(np.int64), up.view(np.int8)]
    tt, f0 = tau[todo], face[todo]
    uf, rank = distinct_values(f0, face.max() + 1)
    levels.isolate(uf)  # levels >= 1: the refinement of these faces' neighbourhood
    f0 = levels.region_of[f0]
    if uf.size * T <= tt.size:  # many points per face: the depth of every (face, lattice triangle)
        grid = _depths(levels, np.repeat(levels.region_of[uf], T), np.tile(np.arange(T), uf.size), path, T, D)
        depth[todo] = grid[rank * T + tt]
    else:
        depth[todo] = _depths(levels, f0, tt, path, T, D)
    key = depth * T + tau
    f = face.copy()  # level 0: the mesh's faces; deeper: the isolation region's
    f[todo] = (levels.region_of[face[todo]] << (2 * depth[todo])) + path[key[todo]]
    x = np.ldexp(u, depth)
    x -= corner[0][key]
    y = np.ldexp(v, depth)
    y -= corner[1][key]
    s = R[0][key] * x + R[1][key] * y + c[0][key]
    t = R[2][key] * x + R[3][key] * y + c[1][key]
    np.clip(s, 0.0, 1.0, out=s)
    np.clip(t, 0.0, 1.0, out=t)
    return depth, f, s, t, np.take(Jt, key, axis=1)


def _depths(levels, f0, tt, path, T, D):
    """Isolation depth (1..D) of level-0 faces f0 (REFINE) at lattice triangles tt (both (k,)):
    the first level at which the triangle's ancestor face evaluates directly."""
    depth = np.zeros(f0.size, dtype=np.int64)
    todo = np.arange(f0.size)
    for dep in range(1, D + 1):
        kind = levels.kinds(dep)[0][(f0 << (2 * dep)) + path[dep * T + tt]]
        if (kind == BOUNDARY).any():  # internal: children of interior faces are interior
            raise RuntimeError("exact evaluation reached a boundary face")
        done = kind != REFINE
        if dep == D and not done.all():  # internal: three steps always isolate a face
            raise RuntimeError(f"exact evaluation: a point not isolated after {D} steps")
        depth[todo[done]] = dep
        keep = ~done
        if not keep.any():
            break
        todo, tt, f0 = todo[keep], tt[keep], f0[keep]
    return depth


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
        uf, inv = distinct_values(f[reg], lev.faces.shape[0])
        net = regular_nets(lev, lev.faces[uf])  # (q, 12)
        C = box_spline_coefficients(tables)[:, PERM]
        mono = unit_piece(uf.size)  # world coordinates: Q = I, factors 1
        # the net relative to its first point (the offset): the derivative coefficients are
        # sums of differences (~ the edge length h), not of positions (rounding ~ 1e-16 |V| / h);
        # one (15, 12) x (12, 3) product per face (a stacked matmul: the same BLAS call for every
        # face, so a face's coefficients do not depend on the batch, unlike one large product)
        X = lev.V[net]  # (q, 12, 3)
        mono[:, OFFSET] = X[:, 0]
        X -= X[:, :1]
        mono[:, :45] = np.matmul(C.T, X).reshape(uf.size, 45)
        piece[rows if reg.size == f.size else rows[reg]] = inv + _base(tab)
        tab.append(mono)
    ev = np.flatnonzero(kind == EIGEN)
    if ev.size:
        corner = corner_all[f[ev]]
        valence = lev.valence[lev.faces[f[ev], corner]]
        for n in np.unique(valence).tolist():
            w = valence == n
            _eigen(lev, tables, levels.scheme, order, rows[ev[w]], f[ev[w]], s, t, J, dep == 0, corner_all, n, piece,
                   tab, vertex)


def _base(tab):
    return sum(x.shape[0] for x in tab)


def _eigen(lev, tables, scheme, order, rows, f, s, t, J, identity, corner_of, n, piece, tab, vertex):
    patch = eigen_patch(tables, n, scheme)
    uf, inv = distinct_values(f, lev.faces.shape[0])
    coef_f, p0_f = face_coefficients(patch, lev, face_nets(lev, lev.faces[uf], corner_of[uf], n))
    Q, local, offset, planar = face_frames(coef_f, p0_f)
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
    m, up, i, j, stb, sign = spline_ring_pieces(a[w], b[w])
    pieces, pidx = eigen_mono(patch, local, offset, Q, planar, inv[w], m, up, i, j)
    rw = rows[w]
    piece[rw] = pidx + _base(tab)
    tab.append(pieces)
    s[rw], t[rw] = stb
    if order:  # d(s', t')/d(u, v) = 2^(m+2) sign Js J; the kernel takes it without 2^(m+2), which
        # is in the pieces' factors g1, g2 (exact: small integers times a power of 2)
        K = np.take(Js, w, axis=1) * sign
        if identity:
            J[:, rw] = K
        else:
            J00, J01, J10, J11 = np.take(J, rw, axis=1)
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
