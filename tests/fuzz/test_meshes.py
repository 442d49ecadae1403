"""The fuzz suite's mesh modifiers against their plain forms.

``meshes.flip_edges`` works on numpy arrays per step; the reference below is its earlier
dictionary form (the one the fuzz cases were drawn with). Same faces for the same seed on
every base family, sizes and flip counts up to past the point where the mesh runs out of
allowed flips, so the fuzz suite draws the same meshes as before.
"""

import numpy as np
import pytest

from . import meshes as M


def flip_edges_reference(F, rng, count):
    """The plain form of ``meshes.flip_edges`` (its code before it was vectorised): every
    half-edge and neighbour set rebuilt in Python dictionaries per step."""
    F = np.array(F, dtype=np.int64)
    for _ in range(count):
        half = {}
        for f, (a, b, c) in enumerate(F):
            half[(a, b)], half[(b, c)], half[(c, a)] = (f, c), (f, a), (f, b)
        interior = [(a, b) for (a, b) in half if a < b and (b, a) in half]
        if not interior:
            break
        a, b = interior[int(rng.integers(len(interior)))]
        f1, c = half[(a, b)]
        f2, d = half[(b, a)]
        nb = M.neighbours(F)
        if c == d or d in nb[c] or len(nb[a]) <= 3 or len(nb[b]) <= 3:
            continue
        F[f1], F[f2] = (a, d, c), (d, b, c)
    return F


BASES = [M.tetrahedron(), M.octahedron(), M.icosphere(0), M.icosphere(2), M.torus(3, 3), M.torus(8, 6),
         M.grid(1, 1), M.grid(8, 6), M.tube(3, 1), M.tube(8, 4), M.bipyramid(3), M.bipyramid(40),
         M.fan_disc(5, 3), M.fan_disc(60, 1)]


@pytest.mark.parametrize("k", range(len(BASES)))
@pytest.mark.parametrize("count", [1, 7, 40, 300])
def test_flip_edges_makes_the_reference_flips(k, count):
    V, F = BASES[k]
    for seed in range(3):
        got = M.flip_edges(F, np.random.default_rng(seed), count)
        ref = flip_edges_reference(F, np.random.default_rng(seed), count)
        assert got.dtype == ref.dtype and np.array_equal(got, ref), (k, count, seed)


def test_flip_edges_on_the_bunny_changes_valences_and_keeps_the_input():
    from bclss_runtime.bundled import bundled_mesh

    V, F = bundled_mesh()
    F0 = F.copy()
    got = M.flip_edges(F, np.random.default_rng(5), 200)
    assert np.array_equal(got, flip_edges_reference(F, np.random.default_rng(5), 200))
    assert np.array_equal(F, F0)  # a copy is flipped
    assert not np.array_equal(M.valences(got, len(V)), M.valences(F, len(V)))
