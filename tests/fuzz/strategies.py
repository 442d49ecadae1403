"""Hypothesis strategies of the fuzz suite: meshes, array layouts, scales, invalid meshes.

Size: ``BCLSS_FUZZ=full`` selects the ``fuzz-full`` profile (thousands of cases, fans up to
valence 1000, larger meshes); anything else the ``fuzz-ci`` profile (a minute or two on
two cores). The profiles are registered in ``tests/fuzz/conftest.py``; :data:`FUZZ` is
the selected one, to decorate tests with (``@FUZZ``) without touching the global
hypothesis settings of the other test modules.
"""

import os
from dataclasses import dataclass, field

import numpy as np
from hypothesis import assume, settings
from hypothesis.errors import InvalidArgument
from hypothesis import strategies as st

from . import meshes as M

__all__ = ["FULL", "PROFILE", "FUZZ", "budget", "MeshCase", "valid_meshes", "array_layouts", "InvalidCase",
           "invalid_meshes", "power_of_two_scales", "decimal_scales", "MAX_FAN"]

FULL = os.environ.get("BCLSS_FUZZ", "").strip().lower() == "full"
PROFILE = "fuzz-full" if FULL else "fuzz-ci"
try:
    FUZZ = settings.get_profile(PROFILE)  # registered by tests/fuzz/conftest.py
except InvalidArgument:  # imported outside pytest (a script exploring the strategies)
    FUZZ = settings(deadline=None)


def budget(ci, full):
    """Settings of a test drawing ``ci`` examples in CI and ``full`` with BCLSS_FUZZ=full
    (for parametrized tests, whose cases multiply)."""
    return settings(FUZZ, max_examples=full if FULL else ci)


MAX_FAN = 1000 if FULL else 80
"""Largest fan valence drawn (the tables stop at 64; above, vertices are unsupported)."""
_SIZE = 3 if FULL else 2  # icosphere level, torus / grid resolution scale


@dataclass
class MeshCase:
    """A valid oriented manifold mesh and what the tests may rely on.

    Attributes
    ----------
    V : (n,3) float64, F : (m,3) int64
    name : str
        How it was built (shown in failure messages).
    closed : bool
    generic : bool
        Geometry without folds or zero-area faces: limit normals are defined everywhere.
    convex : bool
        A perturbed convex sphere, centred at ``centre``: normals point away from it.
    centre : (3,) float64
    plane_normal : (3,) float64 or None
        Every vertex lies in the plane with this normal (flattened): so does the limit
        surface, whose normals are this one (up to sign) or undefined.
    """

    V: np.ndarray
    F: np.ndarray
    name: str
    closed: bool
    generic: bool = True
    convex: bool = False
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    plane_normal: np.ndarray = None

    def __repr__(self):  # hypothesis prints this for a falsifying example
        return f"MeshCase({self.name}: {len(self.V)} vertices, {len(self.F)} faces)"

    def _repr_pretty_(self, p, cycle):  # hypothesis's printer prefers this to __repr__
        p.text(repr(self))


def _rotation(draw):
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    if np.linalg.norm(q) < 1e-3:
        return np.eye(3)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _edge_lengths(V, F):
    """(median, shortest) edge length."""
    e = M.unique_edges(F)
    lengths = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
    return float(np.median(lengths)), float(lengths.min())


def _base(draw, family):
    """(V, F, closed, convex, label) of one family."""
    if family == "icosphere":
        level = draw(st.integers(0, _SIZE - 1))
        V, F = M.icosphere(level)
        return V, F, True, True, f"icosphere({level})"
    if family == "torus":
        nu, nv = draw(st.integers(3, 4 * _SIZE)), draw(st.integers(3, 3 * _SIZE))
        V, F = M.torus(nu, nv)
        return V, F, True, False, f"torus({nu},{nv})"
    if family == "grid":
        nx, ny = draw(st.integers(1, 4 * _SIZE)), draw(st.integers(1, 3 * _SIZE))
        V, F = M.grid(nx, ny)
        return V, F, False, False, f"grid({nx},{ny})"
    if family == "tube":
        nu, nv = draw(st.integers(3, 4 * _SIZE)), draw(st.integers(1, 2 * _SIZE))
        V, F = M.tube(nu, nv)
        return V, F, False, False, f"tube({nu},{nv})"
    if family == "bipyramid":
        n = draw(st.one_of(st.integers(3, 16), st.integers(17, MAX_FAN)))
        V, F = M.bipyramid(n)
        return V, F, True, True, f"bipyramid({n})"
    if family == "fan_disc":
        n = draw(st.one_of(st.integers(3, 16), st.integers(17, MAX_FAN)))
        rings = draw(st.integers(1, 3 if n <= 16 else 1))
        V, F = M.fan_disc(n, rings)
        return V, F, False, False, f"fan_disc({n},{rings})"
    if family == "tetrahedron":
        V, F = M.tetrahedron()
        return V, F, True, True, "tetrahedron"
    if family == "bunny":
        from bclss_runtime.bundled import bundled_mesh  # the shipped mesh: 20 hybrid vertices

        V, F = bundled_mesh()
        return V, F, True, False, "bunny"
    V, F = M.octahedron()
    return V, F, True, True, "octahedron"


FAMILIES = ("icosphere", "torus", "grid", "tube", "bipyramid", "fan_disc", "tetrahedron", "octahedron", "bunny")


@st.composite
def valid_meshes(draw, families=FAMILIES, allow_flips=True, allow_subsets=True, allow_union=True,
                 allow_degenerate=False, allow_planar=False, noise=0.15):
    """A random valid oriented manifold triangle mesh (:class:`MeshCase`).

    A base shape, then optionally: random edge flips (new valences, folds), a random
    face subset repaired into a manifold (open meshes, holes), a second component
    (possibly inside out: orientation is per component), zero-area faces (two vertices
    moved onto each other), flattening into a plane, a noise of up to ``noise`` edge
    lengths, a rotation, a shift.
    """
    family = draw(st.sampled_from(families))
    V, F, closed, convex, label = _base(draw, family)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    generic = True
    parts = [label]
    if allow_flips and draw(st.booleans()):
        count = draw(st.integers(1, max(1, min(40, len(F) // 4))))
        F = M.flip_edges(F, rng, count)
        parts.append(f"{count} flips")
        generic = convex = False  # a flip on a sphere makes a fold
    if allow_subsets and len(F) > 4 and draw(st.booleans()):
        keep = rng.random(len(F)) < draw(st.floats(0.3, 0.95))
        sub = M.face_subset(V, F, keep)
        if sub is not None and len(sub[1]) >= 1:
            V, F = sub
            closed = not M.boundary_edges(F)
            convex = convex and closed
            parts.append(f"subset of {len(F)} faces")
    h, h_min = _edge_lengths(V, F)
    amp = draw(st.floats(0, noise)) * h
    V = V + amp * rng.uniform(-1, 1, V.shape)
    if amp > 0.25 * h_min:  # the noise may fold the shortest edges over
        generic = convex = False
    if allow_union and draw(st.integers(0, 4)) == 0:
        V2, F2, closed2, _, label2 = _base(draw, draw(st.sampled_from(("tetrahedron", "octahedron", "grid", "torus"))))
        inside_out = draw(st.booleans())
        if inside_out:
            F2 = F2[:, ::-1]
        V, F = M.union((V, F), (V2 * h, F2), spacing=4 * (np.ptp(V, axis=0).max() + h))
        closed, convex = closed and closed2, False
        parts.append(f"+ {'inside-out ' if inside_out else ''}{label2}")
    if allow_degenerate and draw(st.booleans()):
        a, b = M.unique_edges(F)[int(rng.integers(len(M.unique_edges(F))))]
        V = V.copy()
        V[b] = V[a]  # every face on edge (a, b) has zero area
        generic = convex = False
        parts.append(f"zero-area faces at edge ({a}, {b})")
    planar = allow_planar and draw(st.integers(0, 3)) == 0
    if planar:
        V = V.copy()
        V[:, 2] = 0.0  # overlapping faces and coincident vertices are possible: still a valid mesh
        generic = convex = False
        parts.append("flattened")
    R = _rotation(draw)
    shift = np.array(draw(st.lists(st.floats(-10, 10), min_size=3, max_size=3)))
    centre = shift if convex else np.zeros(3)
    V = V @ R.T + shift
    return MeshCase(np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64),
                    ", ".join(parts), closed, generic, convex, centre, R[:, 2].copy() if planar else None)


# ---------------------------------------------------------------- layouts


def _strided(a, draw):
    how = draw(st.sampled_from(("rows", "columns", "reversed")))
    if how == "rows":
        big = np.zeros((2 * a.shape[0], a.shape[1]), dtype=a.dtype)
        big[::2] = a
        return big[::2], "row-strided view"
    if how == "columns":
        big = np.zeros((a.shape[0], 2 * a.shape[1]), dtype=a.dtype)
        big[:, ::2] = a
        return big[:, ::2], "column-strided view"
    return a[::-1][::-1], "doubly reversed view"


@st.composite
def array_layouts(draw, V, F):
    """``(Vx, Fx, V_ref, F_ref, label)``: V and F in another dtype / layout / container.

    ``V_ref``, ``F_ref`` are the float64 / int64 C arrays holding the same numbers (what
    bclss must compute with: a float32 or integer V is rounded before, not by, bclss).
    """
    n = V.shape[0]
    vkind = draw(st.sampled_from(("float64", "float32", "int64", "int32", "float16") if n else ("float64",)))
    fkinds = ["int64", "int32", "uint64", "uint32", "int16", "uint16"] + (["int8", "uint8"] if n <= 127 else [])
    fkind = draw(st.sampled_from(fkinds))
    if vkind.startswith("int"):
        Vt = np.round(V * 8).astype(vkind)
    else:
        Vt = V.astype(vkind)
    Ft = F.astype(fkind)
    V_ref = Vt.astype(np.float64)
    F_ref = Ft.astype(np.int64)
    labels = [f"V {vkind}", f"F {fkind}"]
    out = []
    for name, a in (("V", Vt), ("F", Ft)):
        layout = draw(st.sampled_from(("C", "Fortran", "strided", "read-only", "list", "tuple of tuples")))
        if layout == "Fortran":
            a = np.asfortranarray(a)
        elif layout == "strided":
            a, how = _strided(a, draw)
            layout = how
        elif layout == "read-only":
            a = a.copy()
            a.setflags(write=False)
        elif layout == "list":
            a = a.tolist()
        elif layout == "tuple of tuples":
            a = tuple(tuple(r) for r in a.tolist())
        labels.append(f"{name} {layout}")
        out.append(a)
    return out[0], out[1], V_ref, F_ref, ", ".join(labels)


# ---------------------------------------------------------------- scales


def power_of_two_scales():
    """2**k, k in -996..996 (about 1.5e-300 .. 6.7e299): exact, so results must be identical."""
    return st.integers(-996, 996).map(lambda k: (float(2.0**k), f"2**{k}"))


def decimal_scales():
    """10**k, k in -300..300 (rounding: results agree to rounding)."""
    return st.integers(-300, 300).map(lambda k: (float(10.0**k), f"1e{k}"))


# ---------------------------------------------------------------- invalid meshes


@dataclass
class InvalidCase:
    """A malformed mesh and the culprits a MeshError may name.

    Attributes
    ----------
    V, F : the arrays (any type: wrong shapes and dtypes are part of the game)
    kind : str
    culprits : dict
        ``"vertex"``, ``"face"``: sets of ints; ``"edge"``: set of (i, j), i < j;
        ``"array"``: subset of {"V", "F"}. Naming any one of them is naming the culprit.
    topological : bool
        Only :func:`~bclss_runtime.mesh.mesh_connectivity` (not ``coerce_mesh``) must
        find it.
    """

    V: object
    F: object
    kind: str
    culprits: dict
    topological: bool = False
    base: str = ""

    def __repr__(self):
        shape = lambda a: getattr(a, "shape", type(a).__name__)  # noqa: E731
        return f"InvalidCase({self.kind} on {self.base}: V {shape(self.V)}, F {shape(self.F)}, culprits {self.culprits})"

    def _repr_pretty_(self, p, cycle):
        p.text(repr(self))


ARRAY_KINDS = ("V 2 columns", "V 4 columns", "V 1-D", "V 3-D", "V empty", "F 2 columns", "F quads",
               "F 1-D", "F empty", "F float with fractions", "F bool", "F complex", "F strings",
               "V complex", "V strings", "V None", "F None", "F ragged list", "V ragged list")
INDEX_KINDS = ("index out of range", "huge uint64 index", "negative index", "NaN coordinate",
               "inf coordinate", "unreferenced vertex", "degenerate face")
TOPOLOGY_KINDS = ("duplicate face", "flipped face", "non-manifold edge", "bow-tie vertex", "back-to-back faces")
INVALID_KINDS = ARRAY_KINDS + INDEX_KINDS + TOPOLOGY_KINDS


def _edges_of_face(f):
    a, b, c = (int(x) for x in f)
    return {tuple(sorted(e)) for e in ((a, b), (b, c), (c, a))}


def _unreferenced(F, n):
    used = np.zeros(n, bool)
    Fi = np.asarray(F, dtype=np.int64)
    ok = (Fi >= 0) & (Fi < n)
    used[Fi[ok]] = True
    return set(np.flatnonzero(~used).tolist())


@st.composite
def invalid_meshes(draw, kinds=INVALID_KINDS):
    """An :class:`InvalidCase` built from a small valid mesh."""
    case = draw(valid_meshes(allow_union=False, families=("icosphere", "torus", "grid", "tube", "bipyramid",
                                                          "fan_disc", "tetrahedron", "octahedron")))
    V, F = case.V.copy(), case.F.copy()
    n, m = len(V), len(F)
    kind = draw(st.sampled_from(kinds))
    f = draw(st.integers(0, m - 1))
    k = draw(st.integers(0, 2))
    v = draw(st.integers(0, n - 1))
    arr = {"array": {kind[0]}}
    out = lambda V2, F2, culprits, topo=False: InvalidCase(V2, F2, kind, culprits, topo, case.name)  # noqa: E731
    if kind in ARRAY_KINDS:
        table = {
            "V 2 columns": lambda: (V[:, :2], F), "V 4 columns": lambda: (np.hstack([V, V[:, :1]]), F),
            "V 1-D": lambda: (V.ravel(), F), "V 3-D": lambda: (V[None], F), "V empty": lambda: (V[:0], F),
            "F 2 columns": lambda: (V, F[:, :2]), "F quads": lambda: (V, np.hstack([F, F[:, :1]])),
            "F 1-D": lambda: (V, F.ravel()), "F empty": lambda: (V, F[:0]),
            "F float with fractions": lambda: (V, F + 0.5), "F bool": lambda: (V, F > 0),
            "F complex": lambda: (V, F + 0j), "F strings": lambda: (V, F.astype(str)),
            "V complex": lambda: (V + 1j, F), "V strings": lambda: (V.astype(str), F),
            "V None": lambda: (None, F), "F None": lambda: (V, None),
            "F ragged list": lambda: (V, F.tolist()[:-1] + [F[-1].tolist()[:2]]),
            "V ragged list": lambda: (V.tolist()[:-1] + [V[-1].tolist()[:2]], F),
        }
        V2, F2 = table[kind]()
        return out(V2, F2, arr)
    if kind == "index out of range":
        F[f, k] = n + draw(st.integers(0, 2**40))
        return out(V, F, {"face": {f}, "vertex": _unreferenced(F, n)})
    if kind == "huge uint64 index":
        F = F.astype(np.uint64)
        F[f, k] = np.uint64(2**64 - 1 - draw(st.integers(0, 2**20)))
        return out(V, F, {"face": {f}, "vertex": _unreferenced(F, n)})
    if kind == "negative index":
        F[f, k] = -draw(st.integers(1, 2**40))
        return out(V, F, {"face": {f}, "vertex": _unreferenced(F, n)})
    if kind in ("NaN coordinate", "inf coordinate"):
        V[v, k] = np.nan if kind.startswith("NaN") else draw(st.sampled_from((np.inf, -np.inf)))
        return out(V, F, {"vertex": {v}})
    if kind == "unreferenced vertex":
        F = np.where(F >= v, F + 1, F)
        V = np.insert(V, v, draw(st.sampled_from((V[v], [1e3, -1e3, 0.5]))), axis=0)
        return out(V, F, {"vertex": {v}})
    if kind == "degenerate face":
        F[f, (k + 1) % 3] = F[f, k]
        return out(V, F, {"face": {f}, "vertex": _unreferenced(F, n)})
    faces_g = {f}
    if kind == "duplicate face":
        F2 = np.vstack([F, np.roll(F[f], draw(st.integers(0, 2)))[None]])
        return out(V, F2, {"face": {f, m}, "edge": _edges_of_face(F[f]), "vertex": set(F[f].tolist())}, True)
    if kind == "flipped face":
        bnd = M.boundary_edges(F)
        interior = [g for g in range(m) if any((int(F[g][i]), int(F[g][(i + 1) % 3])) not in bnd for i in range(3))]
        assume(interior)  # a lone triangle flipped is still a valid mesh
        g = interior[f % len(interior)]
        F[g] = F[g][::-1]
        faces_g = {g}
        return out(V, F, {"face": faces_g, "edge": _edges_of_face(F[g]), "vertex": set(F[g].tolist())}, True)
    if kind == "non-manifold edge":
        e = M.unique_edges(F)
        bnd = {tuple(sorted(x)) for x in M.boundary_edges(F)}
        inner = [tuple(x) for x in e.tolist() if tuple(x) not in bnd]
        a, b = inner[f % len(inner)] if inner else tuple(e[f % len(e)].tolist())
        if not inner:  # an open strip: glue two new faces on the boundary edge
            V2 = np.vstack([V, V[a] + 1.0, V[b] + 2.0])
            F2 = np.vstack([F, [[a, b, n], [b, a, n + 1]]])
            return out(V2, F2, {"edge": {(a, b)}, "face": {m, m + 1}, "vertex": {a, b}}, True)
        V2 = np.vstack([V, V[a] + 1.0])
        F2 = np.vstack([F, [[a, b, n] if draw(st.booleans()) else [b, a, n]]])
        return out(V2, F2, {"edge": {(a, b)}, "face": {m}, "vertex": {a, b}}, True)
    if kind == "bow-tie vertex":
        V2, F2, _, _, _ = _base(draw, draw(st.sampled_from(("tetrahedron", "octahedron", "grid"))))
        u = draw(st.integers(0, len(V2) - 1))
        V2 = np.delete(V2, u, axis=0) + [10.0, 0, 0]
        F2 = np.where(F2 == u, -1, np.where(F2 > u, F2 - 1, F2)) + n
        F2 = np.where(F2 == n - 1, v, F2)
        return out(np.vstack([V, V2]), np.vstack([F, F2]), {"vertex": {v}}, True)
    # back-to-back faces: a separate pair (p, q, r), (p, r, q)
    p = n
    V2 = np.vstack([V, V[v] + [[5.0, 0, 0], [6, 0, 0], [5, 1, 0]]])
    F2 = np.vstack([F, [[p, p + 1, p + 2], [p, p + 2, p + 1]]])
    return out(V2, F2, {"vertex": {p, p + 1, p + 2}, "face": {m, m + 1},
                        "edge": {(p, p + 1), (p + 1, p + 2), (p, p + 2)}}, True)
