"""Plain-Python reference readings of mesh files and mesh faults, for the I/O tests.

Deliberately simple (a loop over lines, dicts of edges): the independent truth the
vectorised readers of bclss_runtime are compared with. Nothing here imports them.
"""

import math
from collections import defaultdict

import numpy as np


def reference_obj(path):
    """Positions and face *position* indices of an OBJ file, line by line.

    Returns
    -------
    V : (n,3) float64 array
    faces : list of lists of 0-based vertex indices
    face_lines : list of int
        1-based line number of each ``f`` statement.
    vertex_lines : list of int
    """
    V, faces, face_lines, vertex_lines = [], [], [], []
    text = open(path, "rb").read().decode("utf-8", "replace")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    starts = list(range(1, len(lines) + 1))
    if "\\" in text:  # join continued lines, keeping each statement's first line number
        joined, jstarts, pending, first = [], [], "", None
        for no, line in zip(starts, lines):
            first = no if first is None else first
            if line.endswith("\\"):
                pending += line[:-1] + " "
                continue
            joined.append(pending + line)
            jstarts.append(first)
            pending, first = "", None
        lines, starts = joined, jstarts
    for no, line in zip(starts, lines):
        s = line.lstrip()
        head = s[:2]
        if head not in ("v ", "v\t", "f ", "f\t"):
            continue
        words = s.split("#", 1)[0].split()
        if words[0] == "v":
            V.append([float(x) for x in words[1:4]])
            vertex_lines.append(no)
        else:
            idx = []
            for entry in words[1:]:
                i = int(entry.split("/")[0])
                idx.append(i - 1 if i > 0 else len(V) + i)
            faces.append(idx)
            face_lines.append(no)
    return np.array(V, dtype=np.float64).reshape(-1, 3), faces, face_lines, vertex_lines


def fan(faces):
    """Fan triangles ``(f0, fi, fi+1)`` of polygons, and the source face of each."""
    tris, src = [], []
    for j, f in enumerate(faces):
        if len(f) == 3:
            tris.append(f)
            src.append(j)
            continue
        for i in range(1, len(f) - 1):
            tris.append([f[0], f[i], f[i + 1]])
            src.append(j)
    return np.array(tris, dtype=np.int64).reshape(-1, 3), src


def boundary_edge_count(F):
    """Number of undirected edges used by exactly one triangle."""
    count = defaultdict(int)
    for a, b, c in np.asarray(F).tolist():
        for u, v in ((a, b), (b, c), (c, a)):
            count[(min(u, v), max(u, v))] += 1
    return sum(1 for k in count.values() if k == 1)


def boundary_loop_count(F):
    """Number of boundary loops (cycles of boundary half-edges, followed by hand)."""
    count = defaultdict(int)
    half = []
    for a, b, c in np.asarray(F).tolist():
        for u, v in ((a, b), (b, c), (c, a)):
            count[(min(u, v), max(u, v))] += 1
            half.append((u, v))
    nxt = {}
    for u, v in half:
        if count[(min(u, v), max(u, v))] == 1:
            nxt.setdefault(v, []).append(u)  # boundary runs opposite to the face edge
    seen, loops = set(), 0
    for start in list(nxt):
        if start in seen:
            continue
        loops += 1
        v = start
        while v not in seen:
            seen.add(v)
            v = nxt[v][0]
    return loops


def faces_at(F, v):
    return [f for f in np.asarray(F).tolist() if v in f]


def fan_count(F, v):
    """Number of edge-connected fans of triangles around vertex ``v``."""
    tris = faces_at(F, v)
    parent = list(range(len(tris)))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    by_edge = defaultdict(list)
    for i, t in enumerate(tris):
        for w in t:
            if w != v:
                by_edge[w].append(i)
    for members in by_edge.values():
        for i in members[1:]:
            parent[find(i)] = find(members[0])
    return len({find(i) for i in range(len(tris))})


def undirected_edge_uses(F, a, b):
    return sum(1 for t in np.asarray(F).tolist() for u, v in zip(t, t[1:] + t[:1]) if {u, v} == {a, b})


def directed_edge_uses(F, a, b):
    return sum(1 for t in np.asarray(F).tolist() for u, v in zip(t, t[1:] + t[:1]) if (u, v) == (a, b))


def fault_is_real(exc, V, faces, tris, src):
    """Whether the fault a MeshError names really is in the file (reference data).

    ``exc.vertex`` / ``exc.face`` / ``exc.edge`` are file positions (0-based), ``faces``
    the file's polygons, ``tris`` their fan triangles in file vertex numbers.
    """
    msg = str(exc)
    if "needs at least 3" in msg or "a face needs" in msg:
        return len(faces[exc.face]) < 3
    if "NaN or infinite" in msg:
        return not all(math.isfinite(x) for x in V[exc.vertex])
    if "degenerate (repeated vertex" in msg:
        return any(len(set(t)) < 3 for t, s in zip(tris.tolist(), src) if s == exc.face)
    if "non-manifold edge" in msg:
        return undirected_edge_uses(tris, *exc.edge) > 2
    if "inconsistent orientation" in msg:
        a, b = exc.edge
        return directed_edge_uses(tris, a, b) > 1 or directed_edge_uses(tris, b, a) > 1
    if "bow-tie" in msg:
        return fan_count(tris, exc.vertex) > 1
    if "degenerate interior vertex" in msg:
        return len(faces_at(tris, exc.vertex)) < 3
    raise AssertionError(f"unexpected kind of error: {msg}")
