"""Mesh constructions and independent topology for the fuzz suite (numpy only).

Nothing here calls bclss: the builders make oriented manifold triangle meshes from
scratch (icosahedral spheres, tori, grids, tubes, fans / bipyramids), the modifiers
perturb them (random edge flips that keep the manifold, face subsets repaired into
manifolds with boundary), and the topology helpers (edges, valences, boundary, fans)
are plain set logic, so that the tests can predict what bclss must return.
:func:`reference_loop_step` is a straightforward, loop-free-of-cleverness Loop (1987)
step written from the rules in README.md, the reference for the ``loop`` scheme and for
every BCLSS row that is not a modified spoke.
"""

import numpy as np

__all__ = [
    "icosphere", "torus", "grid", "tube", "bipyramid", "fan_disc", "tetrahedron", "octahedron",
    "flip_edges", "face_subset", "union", "drop_unreferenced",
    "unique_edges", "neighbours", "valences", "boundary_edges", "boundary_vertices",
    "non_regular_vertices", "bclss_modified", "fans_at", "reference_loop_step", "loop_beta",
]


# ---------------------------------------------------------------- builders

def tetrahedron():
    V = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    return V, _outward(V, F)


def octahedron():
    V = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return V, _outward(V, F)


def _outward(V, F):
    """Reorient faces of a star-shaped closed mesh (about the origin) outward."""
    F = np.array(F, dtype=np.int64)
    P = V[F]
    n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    flip = np.einsum("ij,ij->i", n, P.mean(axis=1)) < 0
    F[flip] = F[flip][:, ::-1]
    return F


def icosphere(level=0):
    """Unit icosahedral sphere: the icosahedron, midpoint-split ``level`` times."""
    t = (1 + 5**0.5) / 2
    V = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
         [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    V = [np.array(v, dtype=float) / np.linalg.norm(v) for v in V]
    for _ in range(level):
        mid, out = {}, []

        def m(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = V[a] + V[b]
                V.append(p / np.linalg.norm(p))
                mid[key] = len(V) - 1
            return mid[key]

        for a, b, c in F:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            out += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        F = out
    V = np.array(V)
    return V, _outward(V, F)


def _quad_grid_faces(nu, nv, wrap_u, wrap_v):
    cu = nu if wrap_u else nu + 1
    cv = nv if wrap_v else nv + 1
    vid = np.arange(cu * cv).reshape(cu, cv)
    faces = []
    for i in range(nu):
        for j in range(nv):
            a, b = vid[i, j], vid[(i + 1) % cu, j]
            c, d = vid[(i + 1) % cu, (j + 1) % cv], vid[i, (j + 1) % cv]
            faces += [[a, b, c], [a, c, d]]
    return np.array(faces, dtype=np.int64)


def torus(nu=6, nv=4, R=2.0, r=0.7):
    """Closed torus (genus 1), ``2 nu nv`` faces, every vertex of valence 6."""
    u = 2 * np.pi * np.arange(nu) / nu
    v = 2 * np.pi * np.arange(nv) / nv
    U, W = np.meshgrid(u, v, indexing="ij")
    V = np.stack([(R + r * np.cos(W)) * np.cos(U), (R + r * np.cos(W)) * np.sin(U), r * np.sin(W)], -1)
    return V.reshape(-1, 3), _quad_grid_faces(nu, nv, True, True)


def grid(nx=4, ny=3):
    """Open wavy grid (one boundary loop), counter-clockwise seen from +z."""
    x, y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), 0.3 * np.sin(x.ravel() + 2 * y.ravel())], axis=1)
    return V, _quad_grid_faces(nx, ny, False, False)


def tube(nu=6, nv=3):
    """Open cylinder, two boundary loops."""
    u = 2 * np.pi * np.arange(nu) / nu
    U, Z = np.meshgrid(u, np.arange(nv + 1.0), indexing="ij")
    V = np.stack([np.cos(U), np.sin(U), 0.8 * Z], -1).reshape(-1, 3)
    return V, _quad_grid_faces(nu, nv, True, False)


def bipyramid(n=7, height=1.0):
    """Closed: two apexes of valence n over an n-gon (the high-valence fan)."""
    phi = 2 * np.pi * np.arange(n) / n
    V = np.vstack([[0.0, 0.0, height], np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1),
                   [0.0, 0.0, -height]])
    j = np.arange(n)
    top = np.stack([np.zeros(n, np.int64), 1 + j, 1 + (j + 1) % n], 1)
    bottom = np.stack([np.full(n, n + 1), 1 + (j + 1) % n, 1 + j], 1)
    return V, np.vstack([top, bottom]).astype(np.int64)


def fan_disc(n=7, rings=2, bump=0.3):
    """Open disc: a valence-n centre and ``rings`` rings of a regular lattice around it."""
    from tests.runtime.synthetic_meshes import sector_net

    return sector_net(n, rings, bump)[:2]


def union(*meshes, spacing=10.0):
    """Disjoint union, each part shifted along x by ``spacing``."""
    Vs, Fs, off = [], [], 0
    for i, (V, F) in enumerate(meshes):
        Vs.append(np.asarray(V, float) + [spacing * i, 0.0, 0.0])
        Fs.append(np.asarray(F, np.int64) + off)
        off += len(V)
    return np.vstack(Vs), np.vstack(Fs)


def flip_edges(F, rng, count):
    """Up to ``count`` random interior edge flips that keep an oriented manifold.

    Edge (a, b) between faces (a, b, c) and (b, a, d) becomes (c, d): faces
    (a, d, c) and (d, b, c). Refused when c == d, c-d is already an edge, or a or b
    would drop below valence 3. Each step draws one edge uniformly from the interior
    edges, listed by their half-edge ``(a, b)``, ``a < b``, in face-and-corner order
    (``rng.integers`` once per step, refused or not).

    Numpy arrays per step; ``tests/fuzz/test_meshes.py`` checks that it makes the same
    flips as the plain dictionary form it replaces (which rebuilt every half-edge and
    neighbour set in Python per step).
    """
    F = np.array(F, dtype=np.int64)
    n = int(F.max()) + 1 if F.size else 0
    for _ in range(count):
        tail, head = F.ravel(), F[:, [1, 2, 0]].ravel()  # half-edge 3 f + k: F[f, k] -> F[f, k+1]
        key = tail * n + head
        order = np.argsort(key)
        skey = key[order]
        twin_key = head * n + tail
        pos = np.minimum(np.searchsorted(skey, twin_key), skey.size - 1)
        has_twin = skey[pos] == twin_key
        interior = np.flatnonzero((tail < head) & has_twin)
        if not interior.size:
            break
        h1 = int(interior[int(rng.integers(interior.size))])
        h2 = int(order[pos[h1]])
        f1, f2 = h1 // 3, h2 // 3
        a, b = int(tail[h1]), int(head[h1])
        c, d = int(F[f1, (h1 % 3 + 2) % 3]), int(F[f2, (h2 % 3 + 2) % 3])
        if c == d or _is_edge(skey, c * n + d, d * n + c) or _valence(F, a) <= 3 or _valence(F, b) <= 3:
            continue
        F[f1], F[f2] = (a, d, c), (d, b, c)
    return F


def _is_edge(skey, k1, k2):
    i = np.searchsorted(skey, [k1, k2])
    return bool(np.any((i < skey.size) & (skey[np.minimum(i, skey.size - 1)] == [k1, k2])))


def _valence(F, v):
    """Distinct neighbours of v."""
    around = F[(F == v).any(axis=1)]
    return np.unique(around[around != v]).size


def fans_at(F, v, faces=None):
    """The faces around vertex v grouped into edge-connected fans (list of lists);
    ``faces``: the faces incident to v, if known."""
    faces = [f for f in range(len(F)) if v in F[f]] if faces is None else faces
    parent = {f: f for f in faces}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    by_edge = {}
    for f in faces:
        for w in F[f]:
            if w != v:
                by_edge.setdefault(int(w), []).append(f)
    for fs in by_edge.values():
        for g in fs[1:]:
            parent[find(g)] = find(fs[0])
    groups = {}
    for f in faces:
        groups.setdefault(find(f), []).append(f)
    return list(groups.values())


def drop_unreferenced(V, F):
    used = np.zeros(len(V), bool)
    used[np.asarray(F).ravel()] = True
    new = np.cumsum(used) - 1
    return np.asarray(V)[used], new[np.asarray(F)]


def face_subset(V, F, keep):
    """Faces ``keep`` (bool mask) repaired into a manifold: at every bow-tie vertex only
    its largest fan stays. Returns (V, F) without unreferenced vertices, or None if
    nothing is left."""
    F = np.asarray(F)[np.asarray(keep, bool)]
    while len(F):
        incident = {}
        for f, tri in enumerate(F.tolist()):
            for v in tri:
                incident.setdefault(v, []).append(f)
        drop = set()
        for v, faces in incident.items():
            fans = fans_at(F, v, faces)
            if len(fans) > 1:
                fans.sort(key=len)
                drop |= {f for fan in fans[:-1] for f in fan}
                break
        if not drop:
            break
        F = np.delete(F, sorted(drop), axis=0)
    if not len(F):
        return None
    return drop_unreferenced(V, F)


# ---------------------------------------------------------------- topology

def unique_edges(F):
    """(E,2) sorted unique edges (i < j), lexicographic."""
    F = np.asarray(F, dtype=np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def neighbours(F):
    nb = {}
    for a, b, c in np.asarray(F).tolist():
        for x, y in ((a, b), (b, c), (c, a)):
            nb.setdefault(x, set()).add(y)
            nb.setdefault(y, set()).add(x)
    return nb


def valences(F, n):
    nb = neighbours(F)
    return np.array([len(nb.get(v, ())) for v in range(n)], dtype=np.int64)


def boundary_edges(F):
    """Directed half-edges without a twin, as a set of (tail, head)."""
    half = set()
    for a, b, c in np.asarray(F).tolist():
        half |= {(a, b), (b, c), (c, a)}
    return {(a, b) for (a, b) in half if (b, a) not in half}


def boundary_vertices(F, n):
    bv = np.zeros(n, bool)
    for a, b in boundary_edges(F):
        bv[a] = bv[b] = True
    return bv


def non_regular_vertices(F, n):
    """Vertices classify must list: interior valence != 6, boundary valence != 4."""
    val, bv = valences(F, n), boundary_vertices(F, n)
    return np.flatnonzero(np.where(bv, val != 4, val != 6))


def bclss_modified(F, n):
    """Interior vertices of valence >= 5, != 6 (README, Decisions: BCLSS)."""
    val, bv = valences(F, n), boundary_vertices(F, n)
    return ~bv & (val >= 5) & (val != 6)


def loop_beta(k):
    """Loop's 1987 weight (README, Decisions)."""
    return (5 / 8 - (3 / 8 + np.cos(2 * np.pi / k) / 4) ** 2) / k


def reference_loop_step(V, F):
    """One Loop step from the README's rules, in bclss's output order.

    Returns
    -------
    V1 : (n + E, 3) float64, F1 : (4m, 3) int64, edges : (E, 2) int64
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    edges = unique_edges(F)
    eid = {tuple(e): i for i, e in enumerate(edges.tolist())}
    opp = {}
    for a, b, c in F.tolist():
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            opp.setdefault((min(x, y), max(x, y)), []).append(z)
    bnd = boundary_edges(F)
    bnb = {}
    for a, b in bnd:
        bnb.setdefault(a, []).append(b)
        bnb.setdefault(b, []).append(a)
    nb = neighbours(F)
    out = np.empty((n + len(edges), 3))
    for v in range(n):
        if v in bnb:
            b0, b1 = bnb[v]
            out[v] = 0.75 * V[v] + 0.125 * (V[b0] + V[b1])
        else:
            ring = sorted(nb[v])
            k = len(ring)
            beta = loop_beta(k)
            out[v] = (1 - k * beta) * V[v] + beta * V[ring].sum(axis=0)
    for i, (a, b) in enumerate(edges.tolist()):
        o = opp[(a, b)]
        if len(o) == 1:
            out[n + i] = 0.5 * (V[a] + V[b])
        else:
            out[n + i] = 0.375 * (V[a] + V[b]) + 0.125 * (V[o[0]] + V[o[1]])
    F1 = []
    for a, b, c in F.tolist():
        m0 = n + eid[(min(a, b), max(a, b))]
        m1 = n + eid[(min(b, c), max(b, c))]
        m2 = n + eid[(min(c, a), max(c, a))]
        F1 += [[a, m0, m2], [b, m1, m0], [c, m2, m1], [m0, m1, m2]]
    return out, np.array(F1, dtype=np.int64), edges
