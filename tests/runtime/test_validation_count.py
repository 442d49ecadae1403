"""A mesh is validated once: each level's connectivity is built at most once.

Counts the calls of :func:`bclss_runtime.connectivity.build` (the one place where
topology is derived from a face list) during whole pipelines.
"""

import numpy as np
import pytest

from bclss_runtime import connectivity


@pytest.fixture
def builds(monkeypatch):
    calls = []
    real = connectivity.build

    def counting(F, n, rings_only=False):
        calls.append((F.shape[0], rings_only))
        return real(F, n, rings_only)

    monkeypatch.setattr(connectivity, "build", counting)
    return calls


def test_correct_symmetric_builds_level0_once(builds):
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.symmetric_correction import correct_symmetric

    V, F = bundled_mesh()
    builds.clear()
    res = correct_symmetric(V, F, a=0, b=1)
    assert res.vertex.size > 0
    assert builds == [(F.shape[0], False)]  # the input only; level 1 comes by index arithmetic
    builds.clear()
    correct_symmetric(V, F, eps=1e-4, b=2)
    assert len(builds) == 1


def test_correct_optimize_and_limits_build_once(builds):
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.limit import limit_normals, limit_positions
    from bclss_runtime.local_optimisation import correct_optimize

    V, F = bundled_mesh()
    for f in (correct_optimize, limit_positions, limit_normals):
        builds.clear()
        f(V, F)
        assert len(builds) == 1, f.__name__


def test_cli_correct_symmetric_builds_once(builds, tmp_path):
    from bclss_runtime.bundled import data_path
    from bclss_runtime.cli import main

    builds.clear()
    out = tmp_path / "c.obj"
    assert main(["correct", str(data_path("bunny.obj")), "-o", str(out), "--method", "symmetric"]) == 0
    assert len(builds) == 1  # reading validates; correcting and writing reuse it
    assert out.exists()


def test_cli_figure_levels3_builds_at_most_four(builds, tmp_path):
    pytest.importorskip("matplotlib")
    from bclss_runtime.bundled import data_path
    from bclss_runtime.cli import main

    builds.clear()
    out = tmp_path / "f.png"
    assert main(["figure", str(data_path("bunny.obj")), "-o", str(out), "--levels", "3"]) == 0
    assert len(builds) <= 4, builds
    assert out.stat().st_size > 0


def test_a_mesh_object_is_not_validated_again(builds):
    from bclss_runtime.bundled import bundled_mesh
    from bclss_runtime.classification import classify
    from bclss_runtime.mesh import Mesh
    from bclss_runtime.subdivision import subdivide

    mesh = Mesh(*bundled_mesh())
    builds.clear()
    classify(mesh)
    V2, F2 = subdivide(mesh, levels=2)
    np.testing.assert_array_equal(F2.shape, (16 * mesh.n_faces, 3))
    assert builds == []
