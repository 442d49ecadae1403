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
                                 eigen_patch, eigen_pieces, ev_frame, evaluate_monomials, face_coefficients,
                                 face_nets, regular_nets)
from .mesh import as_mesh
from .parameters import check_int, check_scheme, resolve_tables
from .rings import modified_vertices

__all__ = ["evaluate", "LimitEvaluation", "CHUNK_POINTS", "MAX_LEVELS"]

CHUNK_POINTS = 1 << 15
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
    At an extraordinary vertex itself (u = v = 0 at that corner, or nearer than 2^-1000) the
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

    def __init__(self, mesh, scheme):
        from .subdivision import Refiner

        conn = mesh.connectivity
        self.scheme = scheme
        self.modifies = scheme == "bclss"
        nv = mesh.n_vertices
        mod = modified_vertices(conn) if self.modifies else np.zeros(nv, dtype=bool)
        self.levels = [LevelData(mesh.F, mesh.V, np.asarray(conn.valence), np.asarray(conn.is_boundary_vertex),
                                 np.asarray(conn.ring_offsets), np.asarray(conn.ring), mod)]
        self._refiner = Refiner(conn, scheme)
        self._V = mesh.V

    def get(self, depth):
        while len(self.levels) <= depth:
            ref = self._refiner
            self._V = ref.step(self._V)
            mod = np.zeros(self._V.shape[0], dtype=bool)
            if self.modifies:
                mod[ref.tracked] = True
            self.levels.append(LevelData.from_groups(ref.faces, self._V, ref.lev.groups, mod))
        return self.levels[depth]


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


def evaluate(V, F, face, u, v, derivatives=2, scheme="bclss", tables=None):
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
        names the index of the first offending point and its face.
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
    levels = _Levels(mesh, scheme)
    k = face.size
    rows = 1 + (2 if derivatives >= 1 else 0) + (3 if derivatives == 2 else 0)
    d = np.full((rows, k, 3), np.nan)
    normal = np.full((k, 3), np.nan) if derivatives >= 1 else None
    level = np.zeros(k, dtype=np.int64)
    for s in range(0, k, CHUNK_POINTS):
        idx = np.arange(s, min(s + CHUNK_POINTS, k))
        _evaluate_chunk(levels, tables, scheme, derivatives, idx, face[idx], u[idx], v[idx], d, normal, level)
    return _result(d, normal, level, derivatives)


def _evaluate_chunk(levels, tables, scheme, order, idx, f, s, t, d, normal, level):
    J = np.broadcast_to(np.eye(2), (idx.size, 2, 2)).copy()  # d(s, t)/d(u, v) of the level-0 face
    for depth in range(MAX_LEVELS + 1):
        lev = levels.get(depth)
        uf, inv = np.unique(f, return_inverse=True)
        kind_f, corner_f = classify_faces(lev, uf, levels.modifies)
        kind, corner = kind_f[inv], corner_f[inv]
        if (kind == BOUNDARY).any():  # internal: children of interior faces are interior
            raise RuntimeError("exact evaluation reached a boundary face")
        level[idx[kind != REFINE]] = depth
        reg = np.flatnonzero(kind == REGULAR)
        if reg.size:
            net = regular_nets(lev, lev.faces[f[reg]])
            mono = np.matmul(lev.V[net].transpose(0, 2, 1), np.asarray(tables.dataset("bclss/box_spline/coefficients")))
            _store(d, normal, idx[reg], mono, np.stack([s[reg], t[reg]], axis=1), J[reg], None, order)
        ev = np.flatnonzero(kind == EIGEN)
        if ev.size:
            _eigen(lev, tables, scheme, order, idx, f, s, t, J, ev, corner, d, normal)
        ref = np.flatnonzero(kind == REFINE)
        if ref.size == 0:
            return
        if depth == MAX_LEVELS:  # internal: three steps always isolate an interior face
            raise RuntimeError(f"exact evaluation: face {int(f[ref[0]])} not isolated after {MAX_LEVELS} steps")
        idx, f, s, t, J = idx[ref], f[ref], s[ref], t[ref], J[ref]
        w0 = 1.0 - s - t
        c = np.where(w0 >= 0.5, 0, np.where(s >= 0.5, 1, np.where(t >= 0.5, 2, 3)))
        Jc = _CHILD_J[c]
        st = np.einsum("pij,pj->pi", Jc, np.stack([s, t], axis=1)) + _CHILD_SHIFT[c]
        st = np.clip(st, 0.0, 1.0)
        s, t = st[:, 0], st[:, 1]
        J = np.matmul(Jc, J)
        f = 4 * f + c


def _eigen(lev, tables, scheme, order, idx, f, s, t, J, ev, corner, d, normal):
    F = lev.faces
    p0_at = F[f[ev], corner[ev]]
    valences = lev.valence[p0_at]
    for n in np.unique(valences).tolist():
        sel = ev[valences == n]
        patch = eigen_patch(tables, n, scheme)
        uf, inv = np.unique(f[sel], return_inverse=True)
        cf = corner[sel][np.unique(f[sel], return_index=True)[1]]
        coef_f, p0_f = face_coefficients(patch, lev, face_nets(lev, F[uf], cf, n))
        coef, p0 = coef_f[inv], p0_f[inv]
        Js, shift = ev_frame(corner[sel])
        ab = np.einsum("pij,pj->pi", Js, np.stack([s[sel], t[sel]], axis=1)) + shift
        ab = np.clip(ab, 0.0, 1.0)
        a, b = ab[:, 0], ab[:, 1]
        at_vertex = a + b < 2.0 ** -MAX_DEPTH
        if at_vertex.any():
            w = np.flatnonzero(at_vertex)
            d[0, idx[sel[w]]] = p0[w] + coef[w, :, 0]
            if normal is not None:
                nv = np.cross(coef[w, :, 4], coef[w, :, 5])
                normal[idx[sel[w]]] = nv / np.linalg.norm(nv, axis=1, keepdims=True)
        w = np.flatnonzero(~at_vertex)
        if w.size == 0:
            continue
        mono, st, scale = eigen_pieces(patch, coef[w], a[w], b[w])
        Jt = scale[:, None, None] * np.matmul(Js[w], J[sel[w]])
        _store(d, normal, idx[sel[w]], mono, st, Jt, p0[w], order)


def _store(d, normal, rows, mono, st, J, offset, order):
    """Evaluate pieces and store derivatives with respect to the level-0 (u, v)."""
    out = evaluate_monomials(mono, st, order)
    d[0, rows] = out[0] if offset is None else out[0] + offset
    if order >= 1:
        xs, xt = out[1], out[2]
        # (s, t) = J (u, v) + const: x_u = x_s J00 + x_t J10, x_v = x_s J01 + x_t J11
        d[1, rows] = xs * J[:, 0, 0, None] + xt * J[:, 1, 0, None]
        d[2, rows] = xs * J[:, 0, 1, None] + xt * J[:, 1, 1, None]
        if order == 2:
            H = np.stack([np.stack([out[3], out[4]], axis=1), np.stack([out[4], out[5]], axis=1)], axis=1)
            HJ = np.einsum("pijc,pjb->pibc", H, J)  # H J first: no overflow of J J at large depth
            JHJ = np.einsum("pia,pibc->pabc", J, HJ)
            d[3, rows], d[4, rows], d[5, rows] = JHJ[:, 0, 0], JHJ[:, 0, 1], JHJ[:, 1, 1]
        nv = np.cross(d[1, rows], d[2, rows])
        with np.errstate(invalid="ignore", divide="ignore"):
            normal[rows] = nv / np.linalg.norm(nv, axis=1, keepdims=True)


def _result(d, normal, level, order):
    position = d[0]
    if order == 0:
        return LimitEvaluation(position, None, None, None, None, None, None, None, None, level)
    du, dv = d[1], d[2]
    if order == 1:
        return LimitEvaluation(position, du, dv, None, None, None, normal, None, None, level)
    duu, duv, dvv = d[3], d[4], d[5]
    E = np.einsum("pc,pc->p", du, du)
    Fm = np.einsum("pc,pc->p", du, dv)
    G = np.einsum("pc,pc->p", dv, dv)
    L = np.einsum("pc,pc->p", duu, normal)
    M = np.einsum("pc,pc->p", duv, normal)
    N = np.einsum("pc,pc->p", dvv, normal)
    with np.errstate(invalid="ignore", divide="ignore"):
        det = E * G - Fm * Fm
        K = (L * N - M * M) / det
        H = -(E * N - 2 * Fm * M + G * L) / (2 * det)
    return LimitEvaluation(position, du, dv, duu, duv, dvv, normal, K, H, level)
