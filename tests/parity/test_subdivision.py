"""Runtime subdivision against the generator's 2-ring subdivision matrix A (exact, sympy)."""

import numpy as np
import pytest

from generator.local_net import two_ring_matrix
from tests.runtime.synthetic_meshes import two_ring_block

SCHEMES = ["bclss", "loop"]


@pytest.mark.parametrize("n", [5, 7, 8])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_two_ring_block_equals_generator_matrix(n, scheme):
    block, cols = two_ring_block(n, scheme)
    assert np.abs(np.delete(block, cols, axis=1)).max() == 0.0  # nothing outside the 2-ring
    # the generator's A is the reference; measured: 8.3e-17 at most (n = 5, 7, 8, both schemes)
    A = two_ring_matrix(n, scheme)
    np.testing.assert_allclose(block[:, cols], A, rtol=0, atol=3e-16)


