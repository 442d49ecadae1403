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
from .evaluation_patches import (BOUNDARY, EIGEN, MAX_DEPTH, REFINE, REGULAR, LevelData, classify_faces,
                                 eigen_mono, eigen_patch, ev_frame, evaluate_monomials, face_coefficients,
                                 face_nets, regular_nets, spline_ring_pieces)
from .mesh import as_mesh
from .parameters import check_int, check_output_size, check_scheme, resolve_tables
from .rings import modified_vertices

__all__ = ["evaluate", "LimitEvaluation", "CHUNK_POINTS", "MAX_LEVELS"]

CHUNK_POINTS = 1 << 13
"""Points evaluated at once (keeps the per-point temporaries in cache)."""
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
    bnd = np.asarray(conn.is_boundary_vertex)[mesh.F[face]].any(axis=1)
    if bnd.any():
        i = int(np.flatnonzero(bnd)[0])
        raise ParameterError(f"face[{i}] = {int(face[i])} has a corner on the boundary; exact evaluation "
                             "supports interior faces only (all three corners interior)")
    tables = resolve_tables(tables)
    levels = _Levels(mesh, scheme, max_faces)
    depth, f, st, J = _route(levels, face, u, v)
    k = face.size
    rows = (1, 3, 6)[derivatives]
    d = np.empty((rows, 3, k))  # component-major while filling: contiguous scatters
    normal = np.empty((3, k)) if derivatives >= 1 else None
    for dep in np.unique(depth).tolist():
        at = np.flatnonzero(depth == dep)
        _evaluate_level(levels, tables, scheme, derivatives, dep, at, f[at], st[:, at], J[at], d, normal)
    return _result(d, normal, depth, derivatives)


def _route(levels, face, u, v):
    """Level, face, parameters (2, k) and d(s, t)/d(u, v) (k, 2, 2) where each point evaluates."""
    k = face.size
    depth = np.zeros(k, dtype=np.int64)
    f = face.copy()
    st = np.stack([u, v])
    J = np.zeros((k, 2, 2))
    J[:, 0, 0] = J[:, 1, 1] = 1.0
    kind = levels.kinds(0)[0][f]
    todo = np.flatnonzero(kind == REFINE)
    if todo.size == 0:
        return depth, f, st, J
    # the points still to refine, compacted: face, s, t, J entries
    tf, s, t = f[todo], st[0, todo], st[1, todo]
    j00, j01, j10, j11 = np.ones(todo.size), np.zeros(todo.size), np.zeros(todo.size), np.ones(todo.size)
    for dep in range(1, MAX_LEVELS + 1):
        w0 = 1.0 - s - t
        c = np.where(w0 >= 0.5, 0, np.where(s >= 0.5, 1, np.where(t >= 0.5, 2, 3)))
        a00, a01, a10, a11 = (_CHILD_J[c, r, q] for r, q in ((0, 0), (0, 1), (1, 0), (1, 1)))
        s, t = (np.clip(a00 * s + a01 * t + _CHILD_SHIFT[c, 0], 0.0, 1.0),
                np.clip(a10 * s + a11 * t + _CHILD_SHIFT[c, 1], 0.0, 1.0))
        j00, j01, j10, j11 = a00 * j00 + a01 * j10, a00 * j01 + a01 * j11, a10 * j00 + a11 * j10, a10 * j01 + a11 * j11
        tf = 4 * tf + c
        kind = levels.kinds(dep)[0][tf]
        if (kind == BOUNDARY).any():  # internal: children of interior faces are interior
            raise RuntimeError("exact evaluation reached a boundary face")
        done = kind != REFINE
        if dep == MAX_LEVELS and not done.all():  # internal: three steps always isolate a face
            raise RuntimeError(f"exact evaluation: a point of face {int(face[todo[~done][0]])} not isolated")
        rows = todo[done]
        depth[rows], f[rows], st[0, rows], st[1, rows] = dep, tf[done], s[done], t[done]
        J[rows, 0, 0], J[rows, 0, 1], J[rows, 1, 0], J[rows, 1, 1] = j00[done], j01[done], j10[done], j11[done]
        keep = ~done
        if not keep.any():
            break
        todo, tf, s, t = todo[keep], tf[keep], s[keep], t[keep]
        j00, j01, j10, j11 = j00[keep], j01[keep], j10[keep], j11[keep]
    return depth, f, st, J


def _evaluate_level(levels, tables, scheme, order, dep, rows, f, st, J, d, normal):
    lev = levels.get(dep)
    kind_all, corner_all = levels.kinds(dep)
    kind, corner = kind_all[f], corner_all[f]
    reg = np.flatnonzero(kind == REGULAR)
    if reg.size:
        uf, inv = np.unique(f[reg], return_inverse=True)
        net = regular_nets(lev, lev.faces[uf])  # (q, 12)
        C = np.asarray(tables.dataset("bclss/box_spline/coefficients"))
        mono_f = np.einsum("km,qkc->qmc", C, lev.V[net]).reshape(-1, 45)  # (q, 15 * 3)
        for a, b in _chunks(reg.size):
            sel = slice(a, b)
            mono = np.ascontiguousarray(mono_f[inv[sel]].T).reshape(15, 3, -1)
            _store(d, normal, rows[reg[sel]], mono, st[:, reg[sel]],
                   None if dep == 0 else J[reg[sel]], None, order)
    ev = np.flatnonzero(kind == EIGEN)
    if ev.size:
        valence = lev.valence[lev.faces[f[ev], corner[ev]]]
        for n in np.unique(valence).tolist():
            _eigen(lev, tables, scheme, order, rows, f, st, J, corner, ev[valence == n], n, d, normal)


def _chunks(size):
    return ((a, min(a + CHUNK_POINTS, size)) for a in range(0, size, CHUNK_POINTS))


def _eigen(lev, tables, scheme, order, rows, f, st, J, corner, sel, n, d, normal):
    patch = eigen_patch(tables, n, scheme)
    uf, first, inv = np.unique(f[sel], return_index=True, return_inverse=True)
    coef_f, p0_f = face_coefficients(patch, lev, face_nets(lev, lev.faces[uf], corner[sel][first], n))
    Js, shift = ev_frame(corner[sel])
    a = np.clip(Js[:, 0, 0] * st[0, sel] + Js[:, 0, 1] * st[1, sel] + shift[:, 0], 0.0, 1.0)
    b = np.clip(Js[:, 1, 0] * st[0, sel] + Js[:, 1, 1] * st[1, sel] + shift[:, 1], 0.0, 1.0)
    at_vertex = a + b < 2.0 ** -MAX_DEPTH
    if at_vertex.any():
        w = np.flatnonzero(at_vertex)
        c = coef_f[:, :, inv[w]]  # (K, 3, p)
        d[0][:, rows[sel[w]]] = p0_f[inv[w]].T + c[0]
        d[1:, :, rows[sel[w]]] = np.nan
        if normal is not None:
            nv = np.cross(c[4].T, c[5].T)
            normal[:, rows[sel[w]]] = (nv / np.linalg.norm(nv, axis=1, keepdims=True)).T
    w = np.flatnonzero(~at_vertex)
    if w.size == 0:
        return
    m, up, i, j, stb, scale = spline_ring_pieces(a[w], b[w])
    pieces, piece = eigen_mono(patch, coef_f, inv[w], m, up, i, j)
    Jt = scale[:, None, None] * np.matmul(Js[w], J[sel[w]])
    for lo, hi in _chunks(w.size):
        c = slice(lo, hi)
        mono = np.ascontiguousarray(pieces[piece[c]].T).reshape(15, 3, -1)
        _store(d, normal, rows[sel[w[c]]], mono, stb[:, c], Jt[c], p0_f[inv[w[c]]], order)


def _store(d, normal, rows, mono, st, J, offset, order):
    """Evaluate pieces (15, 3, P) at st (2, P); store derivatives with respect to the level-0
    (u, v) (``J`` = d(s, t)/d(u, v), None for the identity)."""
    out = evaluate_monomials(mono, st, order)
    d[0][:, rows] = out[0] if offset is None else out[0] + offset.T
    if order == 0:
        return
    xs, xt = out[1], out[2]
    if J is None:
        xu, xv = xs, xt
    else:
        # (s, t) = J (u, v) + const: x_u = x_s J00 + x_t J10, x_v = x_s J01 + x_t J11
        J00, J01, J10, J11 = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
        xu = xs * J00 + xt * J10
        xv = xs * J01 + xt * J11
    d[1][:, rows], d[2][:, rows] = xu, xv
    if order == 2:
        xss, xst, xtt = out[3], out[4], out[5]
        if J is None:
            d[3][:, rows], d[4][:, rows], d[5][:, rows] = xss, xst, xtt
        else:  # J^T H J, each product formed as J (J H) so that large J with tiny H cannot overflow
            a0 = xss * J00 + xst * J10  # (H J)[0, 0]
            a1 = xss * J01 + xst * J11  # (H J)[0, 1]
            b0 = xst * J00 + xtt * J10  # (H J)[1, 0]
            b1 = xst * J01 + xtt * J11  # (H J)[1, 1]
            d[3][:, rows] = J00 * a0 + J10 * b0
            d[4][:, rows] = J00 * a1 + J10 * b1
            d[5][:, rows] = J01 * a1 + J11 * b1
    nv = np.stack([xu[1] * xv[2] - xu[2] * xv[1], xu[2] * xv[0] - xu[0] * xv[2], xu[0] * xv[1] - xu[1] * xv[0]])
    with np.errstate(invalid="ignore", divide="ignore"):
        normal[:, rows] = nv / np.sqrt(np.einsum("cp,cp->p", nv, nv))


def _result(d, normal, level, order):
    """The LimitEvaluation of component-major d (rows, 3, k): (k, 3) views, no copies."""
    rows = [d[r].T for r in range(d.shape[0])]
    position = rows[0]
    if order == 0:
        return LimitEvaluation(position, None, None, None, None, None, None, None, None, level)
    nrm = normal.T
    if order == 1:
        return LimitEvaluation(position, rows[1], rows[2], None, None, None, nrm, None, None, level)
    du, dv, duu, duv, dvv = d[1], d[2], d[3], d[4], d[5]
    E = np.einsum("cp,cp->p", du, du)
    Fm = np.einsum("cp,cp->p", du, dv)
    G = np.einsum("cp,cp->p", dv, dv)
    L = np.einsum("cp,cp->p", duu, normal)
    M = np.einsum("cp,cp->p", duv, normal)
    N = np.einsum("cp,cp->p", dvv, normal)
    with np.errstate(invalid="ignore", divide="ignore"):
        det = E * G - Fm * Fm
        K = (L * N - M * M) / det
        H = -(E * N - 2 * Fm * M + G * L) / (2 * det)
    return LimitEvaluation(position, rows[1], rows[2], rows[3], rows[4], rows[5], nrm, K, H, level)
