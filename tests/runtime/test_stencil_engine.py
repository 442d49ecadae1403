"""bclss_runtime.stencil_engine: stencil blocks of one level, against Loop's rules written
out by hand from the faces (docs/stencils.md), and the engine's own contract: the blocks
cover every output row once, ``apply_blocks`` equals the CSR operator bit for bit, every
stencil is affine (weights sum to 1)."""

import numpy as np
import pytest

from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.refinement import level_from_connectivity
from bclss_runtime.stencil_engine import (
    apply_blocks,
    chunks,
    csr_from_blocks,
    modified_groups,
    subdivision_blocks,
    vertex_blocks,
)
from bclss_runtime.stencils import loop_beta, loop_kappa

from .synthetic_meshes import grid


def _level(V, F):
    return level_from_connectivity(mesh_connectivity(V, F))


def _neighbours(F, n):
    nb = [set() for _ in range(n)]
    for a, b, c in F.tolist():
        nb[a] |= {b, c}
        nb[b] |= {a, c}
        nb[c] |= {a, b}
    return nb


def _edge_faces(F):
    out = {}
    for a, b, c in F.tolist():
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            out.setdefault((min(x, y), max(x, y)), []).append(z)
    return out


def _loop_by_hand(V, F):
    """One Loop step: (vertex points (n,3), {edge (i, j): edge point})."""
    n = len(V)
    nb, ef = _neighbours(F, n), _edge_faces(F)
    bnd_nb = {}
    for (i, j), opp in ef.items():
        if len(opp) == 1:
            bnd_nb.setdefault(i, []).append(j)
            bnd_nb.setdefault(j, []).append(i)
    P = np.empty((n, 3))
    for v in range(n):
        if v in bnd_nb:
            a, b = bnd_nb[v]
            P[v] = 0.75 * V[v] + 0.125 * (V[a] + V[b])
        else:
            k, beta = len(nb[v]), float(loop_beta(len(nb[v])))
            P[v] = (1 - k * beta) * V[v] + beta * V[sorted(nb[v])].sum(axis=0)
    E = {}
    for (i, j), opp in ef.items():
        E[i, j] = (0.5 * (V[i] + V[j]) if len(opp) == 1
                   else 0.375 * (V[i] + V[j]) + 0.125 * (V[opp[0]] + V[opp[1]]))
    return P, E


@pytest.mark.parametrize("mesh", ["bunny", "grid"])
def test_loop_step_equals_the_rules_by_hand(bunny, mesh):
    V, F = bunny if mesh == "bunny" else grid(5, 4)
    V = np.asarray(V, dtype=float)
    lev = _level(V, F)
    out = apply_blocks(subdivision_blocks(lev, "loop"), V, lev.n + lev.edges.shape[1])
    P, E = _loop_by_hand(V, F)
    # measured: 2.2e-16 of max |V| (the sums run in another order)
    np.testing.assert_allclose(out[: lev.n], P, rtol=0, atol=5e-16 * np.abs(V).max())
    got = {tuple(e): out[lev.n + k] for k, e in enumerate(lev.edges.T.tolist())}
    assert set(got) == set(E)
    np.testing.assert_allclose(np.array([got[e] for e in E]), np.array(list(E.values())), rtol=0,
                               atol=5e-16 * np.abs(V).max())


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_blocks_cover_every_row_once_and_match_the_csr_operator(bunny, scheme):
    V, F = bunny
    lev = _level(V, F)
    n_out = lev.n + lev.edges.shape[1]
    hits = np.zeros(n_out, dtype=np.int64)
    for rows, cols, w in subdivision_blocks(lev, scheme):
        np.add.at(hits, np.arange(n_out)[rows], 1)
        wsum = w.sum(axis=0)
        np.testing.assert_allclose(wsum, 1.0, rtol=0, atol=1e-15)  # affine; measured 3.3e-16
    assert (hits == 1).all()
    S = csr_from_blocks(subdivision_blocks(lev, scheme), n_out, lev.n)
    np.testing.assert_array_equal(S @ V, apply_blocks(subdivision_blocks(lev, scheme), V, n_out))


def test_limit_blocks_are_the_kappa_stencil(bunny):
    V, F = bunny
    lev = _level(V, F)
    L = apply_blocks(vertex_blocks(lev, limit=True), V, lev.n)
    nb = _neighbours(F, len(V))
    k = np.array([len(s) for s in nb])
    kap = np.array([float(loop_kappa(x)) for x in k])
    ref = (1 - k * kap)[:, None] * V + kap[:, None] * np.array([V[sorted(s)].sum(axis=0) for s in nb])
    np.testing.assert_allclose(L, ref, rtol=0, atol=5e-16 * np.abs(V).max())  # measured 2.2e-16


def test_modified_groups_and_chunks(bunny):
    V, F = bunny
    lev = _level(V, F)
    valence = np.bincount(F.ravel(), minlength=len(V))
    mods = dict(modified_groups(lev))
    assert sorted(np.concatenate([g[0] for g in mods.values()]).tolist()) == \
        np.flatnonzero((valence >= 5) & (valence != 6)).tolist()
    assert all(k >= 5 and k != 6 for k in mods)
    assert list(chunks(10, 4)) == [(0, 4), (4, 8), (8, 10)] and list(chunks(0, 4)) == []


def _padded_cases():
    from bclss_runtime.bundled import bundled_mesh

    from .synthetic_meshes import cone, icosphere, sector_net

    V, F = bundled_mesh()
    flat = np.array(V, dtype=float)
    flat[:, 2] = -0.0  # planar, signed zeros
    flat[::3, :2] = -0.0
    return {"bunny": (V, F), "bunny flat, signed zeros": (flat, F), "grid (boundary)": grid(6, 5),
            "icosphere": icosphere(2), "cone9": cone(9), "sector7": sector_net(7, 3)[:2]}


@pytest.mark.parametrize("name", list(_padded_cases()))
@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_padded_blocks_equal_the_group_blocks_bit_for_bit(name, scheme):
    """A small level 0 is applied as padded blocks (vertex points, BCLSS spokes) made from
    the CSR rings; the per-group blocks (checked above against the rules and the CSR
    operator) give the same bits, signed zeros included."""
    from bclss_runtime.stencil_engine import padded_level

    V, F = _padded_cases()[name]
    V = np.asarray(V, dtype=float)
    lev = _level(V, F)
    assert padded_level(lev)
    n_out = lev.n + lev.edges.shape[1]
    got = apply_blocks(subdivision_blocks(lev, scheme, padded=True), V, n_out, pad=True)
    ref = apply_blocks(subdivision_blocks(lev, scheme), V, n_out)
    assert got.tobytes() == ref.tobytes()


def test_padded_level_only_for_small_even_levels():
    from bclss_runtime.stencil_engine import SMALL_LEVEL, padded_level

    from .synthetic_meshes import cone, icosphere

    assert not padded_level(_level(*cone(300)))  # one valence far above the rest
    V, F = icosphere(int(np.ceil(np.log(SMALL_LEVEL / 10) / np.log(4))))
    assert V.shape[0] > SMALL_LEVEL and not padded_level(_level(V, F))
