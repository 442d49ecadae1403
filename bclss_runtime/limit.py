"""Limit positions, limit normals and a Gauss-curvature estimate.

Exactness. A vertex's limit point and tangents are left-eigenvector stencils on its
1-ring (docs/eigenstructure.md: w0 = Loop's kappa stencil, w1, w2 = cos/sin on the ring), valid
when the 1-ring evolves by the vertex's own rules. For Loop that holds at every vertex.
For the BCLSS it fails at level 0 wherever a vertex's 1-ring contains an extraordinary
vertex (valence >= 5, != 6) whose modified spoke rule reaches outside it, or where two
extraordinary vertices are adjacent (their shared spoke takes Loop's rule). So for
``scheme="bclss"`` the stencils are applied after one BCLSS step, to the old vertices,
which are then pairwise non-adjacent; the index-0 and index-1 Fourier blocks of the BCLSS
equal Loop's, so the same stencils are exact there. Boundary vertices follow the crease
rules (their limit is that of a uniform cubic B-spline boundary curve).

Scale. Tangents are rescaled by powers of two before their cross product (exact in
floating point), and so are the positions before the face normals that orient boundary
normals, so normals are right at every finite scale (1e-300 .. 1e300), not only where the
products neither overflow nor underflow.
"""

import numpy as np

from .eigencoefficients import ROUNDING
from .mesh import as_mesh
from .parameters import check_scheme
from .refinement import RefinementLevel, child_faces, level_from_connectivity, refine
from .stencil_engine import CHUNK, apply_blocks, modified_groups, subdivision_blocks, vertex_blocks

__all__ = ["limit_positions", "limit_normals", "gauss_curvature"]


def exact_level(lev, V, scheme):
    """(level, positions, n): a level on which the 1-ring stencils of ``lev``'s vertices are exact.

    ``lev`` itself, or for the BCLSS with modified vertices one step further, restricted
    to the groups of ``lev``'s own (old) vertices (module docstring).
    """
    n = lev.n
    if scheme != "bclss" or not modified_groups(lev):
        return lev, V, n
    V1 = apply_blocks(subdivision_blocks(lev, "bclss"), V, n + lev.edges.shape[1])
    lev1 = refine(lev, child_faces(lev))
    groups = {}
    for key, (verts, ring, ring_e) in lev1.groups.items():
        old = verts < n
        if old.any():
            groups[key] = (verts[old], ring[:, old], ring_e[:, old])
    lev1 = RefinementLevel(lev1.n, lev1.faces, lev1.face_edges, lev1.edges, lev1.edge_half, groups)
    return lev1, V1, n


def _exact_level(V, F, scheme):
    check_scheme(scheme)
    mesh = as_mesh(V, F)
    return exact_level(level_from_connectivity(mesh.connectivity), mesh.V, scheme)


def limit_positions_on(lev, V, scheme):
    """:func:`limit_positions` of a level's vertices from its RefinementLevel (no validation)."""
    lev, Vl, n = exact_level(lev, V, scheme)
    return apply_blocks(vertex_blocks(lev, limit=True), Vl, n)


def limit_positions(V, F=None, scheme="bclss"):
    """Limit positions of the vertices of a control mesh.

    Parameters
    ----------
    V : (n,3) array_like
        Control points; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    scheme : {"bclss", "loop"}

    Returns
    -------
    L : (n,3) float64 array
        Limit point of each vertex. Interior vertex of valence k:
        ``(1 - k kappa_k) p + kappa_k sum(ring)``, ``kappa_k = 1/(3/(8 beta_k) + k)``;
        boundary vertex: ``2/3 p + 1/6 (b0 + b1)``.

    Raises
    ------
    MeshError
        Invalid mesh.

    Notes
    -----
    docs/eigenstructure.md and docs/stencils.md (w0). For the BCLSS the stencil is applied after one BCLSS step
    (module docstring), so the result is exact for both schemes. Subdividing k times,
    an interior vertex approaches its limit point by the factor mu_n = lambda_n**2 per
    step exactly (from level 1 on for the BCLSS).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> limit_positions(V, F, "loop").shape
    (4, 3)
    """
    lev, Vl, n = _exact_level(V, F, scheme)
    return apply_blocks(vertex_blocks(lev, limit=True), Vl, n)


def _hoppe_across(k):
    """Boundary 'across' tangent weights on the k neighbours p_0..p_{k-1} and on p.

    Hoppe et al. (1994), Piecewise smooth surface reconstruction, with the sign chosen
    to point into the surface. Returns (ring weights (k,), centre weight).
    """
    faces = k - 1
    if faces == 1:
        w = np.array([1.0, 1.0])
        return w, -2.0
    if faces == 2:
        return np.array([0.0, 1.0, 0.0]), -1.0
    theta = np.pi / faces
    w = np.empty(k)
    w[0] = w[-1] = np.sin(theta)
    w[1:-1] = (2.0 * np.cos(theta) - 2.0) * np.sin(np.arange(1, k - 1) * theta)
    return -w, 0.0


def limit_normals(V, F=None, scheme="bclss"):
    """Unit limit normals at the vertices of a control mesh.

    Parameters
    ----------
    V : (n,3) array_like
        Control points; never modified.
    F : (m,3) array_like of int
        Faces, counter-clockwise.
    scheme : {"bclss", "loop"}

    Returns
    -------
    N : (n,3) float64 array
        Unit normal of the limit surface at each vertex's limit point, oriented like the
        faces (outward for a counter-clockwise closed mesh). A row is NaN where the
        tangents are parallel or vanish (degenerate limit surface there): where
        ``|t1 x t2| <= 1e-12 |t1| |t2| + 2 (nu_1 |t2| + nu_2 |t1| + nu_1 nu_2)``, with
        ``nu_i = ROUNDING (k+1) |w_i|_1 R`` the rounding error tangent i may carry
        (k+1 terms of weights w_i on a ring of size R = max |p|_inf;
        :data:`bclss_runtime.eigencoefficients.ROUNDING`), so a tangent that is only
        rounding noise gives NaN, not an arbitrary direction.

    Raises
    ------
    MeshError
        Invalid mesh.

    Notes
    -----
    docs/eigenstructure.md (w1, w2; section 6 uses d1 x d2). Interior vertex of valence k with
    counter-clockwise ring p_1..p_k: ``t1 = sum_j cos(2 pi j/k) p_j``,
    ``t2 = sum_j sin(2 pi j/k) p_j``, ``N = t1 x t2 / |t1 x t2|`` (exact, see the module
    docstring). Boundary vertex with ring p_0..p_{k-1} from boundary neighbour to
    boundary neighbour: ``t_along = p_0 - p_{k-1}`` (exact for the crease rules) and
    Hoppe et al.'s (1994) ``t_across`` (a standard rule, not exact for the crease
    scheme), ``N = t_along x t_across``, flipped if it disagrees with the area-weighted
    face normals around the vertex.
    """
    lev, Vl, n = _exact_level(V, F, scheme)
    t1 = np.full((n, 3), np.nan)
    t2 = np.full((n, 3), np.nan)
    terms = np.zeros((n, 2))  # per tangent (k+1) |w|_1; with the ring's size R: nu = ROUNDING terms R
    size = np.zeros(n)
    boundary = []
    for (k, b), (verts, ring, _) in lev.groups.items():
        if b:
            wa, wc = _hoppe_across(k)
            c_along = np.zeros(k)
            c_along[0], c_along[-1] = 1.0, -1.0
            cw = (c_along, 0.0), (wa, wc)
            boundary.append(verts)
        else:
            phi = 2.0 * np.pi * np.arange(k) / k
            cw = (np.cos(phi), 0.0), (np.sin(phi), 0.0)
        step = max(1, CHUNK // k)
        for s in range(0, verts.size, step):
            v, r = verts[s : s + step], ring[:, s : s + step]
            P = Vl[r]  # (k,G,3)
            size[v] = np.maximum(np.abs(P).max(axis=(0, 2)), np.abs(Vl[v]).max(axis=1))
            for i, (out, (w, wc)) in enumerate(zip((t1, t2), cw)):
                out[v] = np.tensordot(w, P, axes=(0, 0)) + wc * Vl[v]
                terms[v, i] = (k + 1) * (np.abs(w).sum() + abs(wc))
    (t1, e1), (t2, e2) = _binary_normalised(t1), _binary_normalised(t2)
    # in t1's and t2's units (R scaled first: exact, so the same bits at every scale)
    nu1 = ROUNDING * terms[:, 0] * np.ldexp(size, -e1)
    nu2 = ROUNDING * terms[:, 1] * np.ldexp(size, -e2)
    N = np.cross(t1, t2)
    if boundary:
        bv = np.concatenate(boundary)
        FL = lev.faces
        Vs = _binary_normalised(Vl.reshape(1, -1))[0].reshape(Vl.shape)  # no under/overflow below
        fn = np.cross(Vs[FL[:, 1]] - Vs[FL[:, 0]], Vs[FL[:, 2]] - Vs[FL[:, 0]])
        area_n = np.stack(
            [np.bincount(FL.ravel(), np.repeat(fn[:, c], 3), minlength=lev.n)[:n] for c in range(3)],
            axis=1,
        )
        flip = np.einsum("ij,ij->i", N[bv], area_n[bv]) < 0
        N[bv[flip]] *= -1.0
    norm = np.linalg.norm(N, axis=1)
    a1, a2 = np.linalg.norm(t1, axis=1), np.linalg.norm(t2, axis=1)
    scale = np.sqrt(a1 * a2)
    with np.errstate(invalid="ignore", divide="ignore"):
        # beyond the relative test: |t1 x t2| above the rounding error the tangents carry
        degenerate = ~(norm > 1e-12 * scale**2 + 2.0 * (nu1 * a2 + nu2 * a1 + nu1 * nu2))
        N = N / norm[:, None]
    N[degenerate] = np.nan
    return N


def _binary_normalised(t):
    """(rows of ``t`` scaled by 2**-e to a largest entry in [0.5, 1) (exact), e per row)."""
    with np.errstate(invalid="ignore"):
        m = np.max(np.abs(t), axis=1)
    _, e = np.frexp(np.where(np.isfinite(m) & (m > 0), m, 1.0))
    return np.ldexp(t, -e[:, None]), e


def gauss_curvature(V, F=None):
    """Discrete Gauss curvature: angle defect over mixed Voronoi area.

    Parameters
    ----------
    V : (n,3) array_like
        Vertex positions, e.g. the limit positions of a mesh subdivided k levels:
        ``Vk, Fk = subdivide(V, F, k); K = gauss_curvature(limit_positions(Vk, Fk), Fk)``.
    F : (m,3) array_like of int
        Faces.

    Returns
    -------
    K : (n,) float64 array
        ``(2 pi - sum of corner angles) / A_mixed`` at interior vertices; NaN at boundary
        vertices (the angle defect there is geodesic, not Gauss, curvature).

    Raises
    ------
    MeshError
        Invalid mesh.

    Notes
    -----
    Meyer, Desbrun, Schroeder, Barr (2003), *Discrete differential-geometry operators
    for triangulated 2-manifolds*: mixed area = Voronoi area for non-obtuse triangles,
    else half (obtuse corner) or a quarter (other corners) of the triangle's area.
    ``sum(K * A_mixed) = 2 pi chi`` on a closed mesh (Gauss-Bonnet). Accuracy O(h^2) on
    the smooth, regular parts of a subdivided limit surface; good for colour maps, not
    the exact curvature of the limit surface (docs/eigenfunctions_and_charts.md classifies shape exactly).
    """
    mesh = as_mesh(V, F)
    return gauss_curvature_on(mesh.V, mesh.F, mesh.connectivity.is_boundary_vertex)


def gauss_curvature_on(V, Fa, is_boundary):
    """:func:`gauss_curvature` of arrays the library built itself (no validation)."""
    n = V.shape[0]
    P = V[Fa]  # (m,3,3)
    e_next = np.roll(P, -1, axis=1) - P  # corner k -> k+1
    e_prev = np.roll(P, 1, axis=1) - P  # corner k -> k-1
    cross = np.linalg.norm(np.cross(e_next, e_prev), axis=2)  # (m,3), 2 * area each
    dot = np.einsum("fkc,fkc->fk", e_next, e_prev)
    angle = np.arctan2(cross, dot)
    area = 0.5 * cross[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = dot / cross
    len2_next = np.einsum("fkc,fkc->fk", e_next, e_next)  # |corner k -> k+1|^2
    # Voronoi part at corner k: (|k,k+1|^2 cot(angle k+2) + |k,k-1|^2 cot(angle k+1)) / 8
    voronoi = (len2_next * np.roll(cot, -2, axis=1) + np.roll(len2_next, 1, axis=1) * np.roll(cot, -1, axis=1)) / 8.0
    obtuse = dot < 0
    any_obtuse = obtuse.any(axis=1)
    mixed = np.where(
        any_obtuse[:, None], np.where(obtuse, area[:, None] / 2.0, area[:, None] / 4.0), voronoi
    )
    angle_sum = np.bincount(Fa.ravel(), angle.ravel(), minlength=n)
    a_mixed = np.bincount(Fa.ravel(), mixed.ravel(), minlength=n)
    with np.errstate(divide="ignore", invalid="ignore"):
        K = (2.0 * np.pi - angle_sum) / a_mixed
    K[is_boundary] = np.nan
    return K
