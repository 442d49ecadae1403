"""Runtime subdivision against the generator's 2-ring subdivision matrix A (exact, sympy)."""

import numpy as np
import pytest

from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.subdivision import subdivision_matrix
from generator.local_net import two_ring_matrix
from tests.runtime.synthetic_meshes import sector_net

SCHEMES = ["bclss", "loop"]


@pytest.mark.parametrize("n", [5, 7, 8])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_two_ring_block_equals_generator_matrix(n, scheme):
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
    block = S[rows].toarray()
    assert np.abs(np.delete(block, cols, axis=1)).max() == 0.0  # nothing outside the 2-ring
    # the generator's A is the reference; measured: 8.3e-17 at most (n = 5, 7, 8, both schemes)
    A = two_ring_matrix(n, scheme)
    np.testing.assert_allclose(block[:, cols], A, rtol=0, atol=3e-16)


