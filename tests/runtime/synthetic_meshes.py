"""Small synthetic meshes for the runtime tests (built here, no files)."""

import numpy as np
import pytest


def icosphere(subdivisions=0, radius=1.0):
    """Icosahedral sphere (trimesh's construction), vertices on the sphere."""
    pytest.importorskip("trimesh")
    import trimesh

    t = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.array(t.vertices), np.array(t.faces, dtype=np.int64)


def sector_net(n, rings, bump=0.3):
    """A valence-n centre surrounded by ``rings`` regular rings (open disc).

    Points are (a, b, j), a >= 1, b >= 0, a + b <= rings, at a e1_j + b e2_j with
    e1_j at angle 2 pi j / n and e2_j = e1_{j+1}; faces counter-clockwise.

    Returns
    -------
    V : (N,3) float64, F : (M,3) int64, index : dict (a, b, j) -> vertex
    """
    index = {(0, 0, 0): 0}
    pts = [(0.0, 0.0, 0.0)]
    for k in range(1, rings + 1):
        for b in range(k):
            for j in range(n):
                a = k - b
                phi0, phi1 = 2 * np.pi * j / n, 2 * np.pi * (j + 1) / n
                x = a * np.cos(phi0) + b * np.cos(phi1)
                y = a * np.sin(phi0) + b * np.sin(phi1)
                index[(a, b, j)] = len(pts)
                pts.append((x, y, bump * np.cos(0.7 * x + 0.3) * np.sin(0.5 * y + 0.2)))

    def idx(a, b, j):
        j %= n
        if a == 0 and b == 0:
            return 0
        if a == 0:
            return index[(b, 0, (j + 1) % n)]
        return index[(a, b, j)]

    faces = []
    for j in range(n):
        for a in range(rings):
            for b in range(rings - a):
                faces.append((idx(a, b, j), idx(a + 1, b, j), idx(a, b + 1, j)))
                if a + b + 2 <= rings:
                    faces.append((idx(a + 1, b, j), idx(a + 1, b + 1, j), idx(a, b + 1, j)))
    return np.array(pts), np.array(faces, dtype=np.int64), idx


def cone(n, height=1.0):
    """Closed cone: apex of valence n over an n-gon, closed by a bottom centre (valence n)."""
    phi = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
    V = np.vstack([[0.0, 0.0, height], ring, [0.0, 0.0, -0.2 * height]])
    j = np.arange(n)
    top = np.stack([np.zeros(n, dtype=np.int64), 1 + j, 1 + (j + 1) % n], axis=1)
    bottom = np.stack([np.full(n, n + 1), 1 + (j + 1) % n, 1 + j], axis=1)
    return V, np.vstack([top, bottom]).astype(np.int64)


def grid(nx=4, ny=3):
    """Open planar grid of triangles with a wavy height (one boundary loop)."""
    x, y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(x.ravel() + 2 * y.ravel())], axis=1)
    vid = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = vid[:-1, :-1].ravel(), vid[1:, :-1].ravel()
    c, d = vid[1:, 1:].ravel(), vid[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F.astype(np.int64)


def torus(nu=40, nv=24, R=2.0, r=0.7):
    """Closed torus of ``2 nu nv`` triangles, every vertex of valence 6 (every face regular):
    the quads of the (nu, nv) angle grid split along the same diagonal."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = 2 * np.pi * i.ravel() / nu, 2 * np.pi * j.ravel() / nv
    V = np.stack([(R + r * np.cos(b)) * np.cos(a), (R + r * np.cos(b)) * np.sin(a), r * np.sin(b)], axis=1)
    p, q = i.ravel(), j.ravel()
    vid = lambda x, y: (x % nu) * nv + y % nv  # noqa: E731
    F = np.concatenate([np.stack([vid(p, q), vid(p + 1, q), vid(p + 1, q + 1)], 1),
                        np.stack([vid(p, q), vid(p + 1, q + 1), vid(p, q + 1)], 1)])
    return V, F.astype(np.int64)


def saddle_cone(n, height=1.0, wave=0.1):
    """:func:`cone` with the ring lifted by ``wave cos(2 phi)``: apex (0) and bottom (n + 1)
    get nonzero index-2 components (r > 0) instead of the pure-psi3 r = 0 of the cone."""
    V, F = cone(n, height)
    V[1:n + 1, 2] += wave * np.cos(2 * (2 * np.pi * np.arange(n) / n))
    return V, F


def two_ring_block(n, scheme):
    """Rows and columns of the subdivision matrix S of :func:`sector_net` (3 rings) that form
    the 2-ring map A: (block of S on the new 2-ring's rows, the old 2-ring's columns).

    The orders are SCHEMA's [p0, p_1..p_n, q_1..q_n, r_1..r_n] on both sides.
    """
    from bclss_runtime.mesh import mesh_connectivity
    from bclss_runtime.subdivision import subdivision_matrix

    V, F, idx = sector_net(n, 3)
    c = mesh_connectivity(V, F)
    S, _ = subdivision_matrix(V, F, scheme)
    edge_id = {tuple(e): k for k, e in enumerate(c.edges.tolist())}

    def edge(a, b):
        return c.n_vertices + edge_id[(min(a, b), max(a, b))]

    p = [idx(1, 0, j) for j in range(n)]
    q = [idx(2, 0, j) for j in range(n)]
    r = [idx(1, 1, j) for j in range(n)]
    cols = [0] + p + q + r
    rows = [0] + [edge(0, pj) for pj in p] + p + [edge(p[j], p[(j + 1) % n]) for j in range(n)]
    return S[rows].toarray(), cols


def flip_edges(F, rng, count):
    """Up to ``count`` random edge flips keeping an oriented manifold (tests/fuzz/meshes.py's
    rule: edge (a, b) of faces (a, b, c), (b, a, d) becomes (c, d), refused when c-d is an edge
    or a or b would drop below valence 3), with the half-edges kept up to date (that helper
    rebuilds them per flip: minutes for thousands of flips)."""
    F = np.array(F, dtype=np.int64)
    half = {}
    nb = {}
    for f, (a, b, c) in enumerate(F.tolist()):
        for x, y in ((a, b), (b, c), (c, a)):
            half[(x, y)] = f
            nb.setdefault(x, set()).add(y)
            nb.setdefault(y, set()).add(x)
    for _ in range(count):
        f, k = int(rng.integers(len(F))), int(rng.integers(3))
        a, b, c = (int(F[f, (k + i) % 3]) for i in range(3))
        g = half.get((b, a))
        if g is None:
            continue
        d = next(int(x) for x in F[g] if x != a and x != b)
        if c == d or d in nb[c] or len(nb[a]) <= 3 or len(nb[b]) <= 3:
            continue
        for x, y in ((a, b), (b, c), (c, a), (b, a), (a, d), (d, b)):
            del half[(x, y)]
        F[f], F[g] = (a, d, c), (d, b, c)
        for face, (x, y, z) in ((f, (a, d, c)), (g, (d, b, c))):
            half[(x, y)], half[(y, z)], half[(z, x)] = face, face, face
        nb[a].discard(b), nb[b].discard(a), nb[c].add(d), nb[d].add(c)
    return F
