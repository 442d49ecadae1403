"""``bclss evaluate`` (bclss_runtime.evaluation_command): its options reach the reader and the
library, and its file holds what :func:`~bclss_runtime.evaluation.evaluate` gives."""

import shutil

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.cli import main
from bclss_runtime.evaluation import LimitEvaluation, evaluate
from bclss_runtime.evaluation_command import sample_parameters
from bclss_runtime.mesh_io import read_mesh_file, write_mesh


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """(bunny.obj, the bunny with face 0 and its neighbour as one quad plus an unused vertex)."""
    V, F = bundled_mesh()
    folder = tmp_path_factory.mktemp("evaluate")
    plain = folder / "bunny.obj"
    write_mesh(plain, V, F)
    a, b, c = F[0]
    # the face across c -> a runs a -> c: (a, c, d), so the quad (a, b, c, d) fans into both
    j = next(k for k in range(1, len(F)) if any((F[k][i], F[k][(i + 1) % 3]) == (a, c) for i in range(3)))
    d = F[j][(list(F[j]).index(a) + 2) % 3]
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + ["v 9 9 9", f"f {a + 1} {b + 1} {c + 1} {d + 1}"]
    lines += [f"f {p + 1} {q + 1} {s + 1}" for k, (p, q, s) in enumerate(F.tolist()) if k not in (0, j)]
    quad = folder / "quad.obj"
    quad.write_text("\n".join(lines) + "\n")
    return plain, quad


def _same_as_library(out, V, F, count, seed, scheme, tables=None):
    got = np.load(out)
    f, u, v = sample_parameters(np.arange(len(F)), count, seed)
    e = evaluate(V, F, f, u, v, scheme=scheme, tables=tables)
    assert isinstance(e, LimitEvaluation)
    assert np.array_equal(got["face"], f) and np.array_equal(got["u"], u) and np.array_equal(got["v"], v)
    for name in ("position", "du", "dv", "normal", "gauss_curvature", "mean_curvature", "level"):
        assert np.array_equal(got[name], getattr(e, name), equal_nan=name != "level"), name
    return e


def test_scheme_bclss_and_tables(files, tmp_path, capsys, shipped_tables):
    plain, _ = files
    copy = tmp_path / "tables_copy.h5"
    shutil.copyfile(shipped_tables.path, copy)
    out = tmp_path / "b.npz"
    assert main(["evaluate", str(plain), "--samples", "300", "--seed", "3", "--scheme", "bclss",
                 "--tables", str(copy), "-o", str(out)]) == 0
    assert "300 points on 902 faces (bclss)" in capsys.readouterr().out
    V, F = bundled_mesh()
    e = _same_as_library(out, V, F, 300, 3, "bclss")
    loop = evaluate(V, F, *sample_parameters(np.arange(len(F)), 300, 3), scheme="loop")
    assert np.abs(loop.position - e.position).max() > 1e-4  # the schemes differ: the option matters


def test_triangulate_and_drop_unreferenced(files, tmp_path, capsys):
    _, quad = files
    out = tmp_path / "q.npz"
    assert main(["evaluate", str(quad), "--samples", "200", "--seed", "5", "-o", str(out)]) == 2
    assert "--triangulate" in capsys.readouterr().err and not out.exists()
    assert main(["evaluate", str(quad), "--samples", "200", "--seed", "5", "--triangulate",
                 "--drop-unreferenced", "-o", str(out)]) == 0
    assert "902 faces" in capsys.readouterr().out
    m = read_mesh_file(quad, triangulate=True, drop_unreferenced=True)
    assert m.V.shape[0] == 453  # the unused vertex is gone
    _same_as_library(out, m.V, m.F, 200, 5, "bclss")


def test_max_faces_bounds_the_isolation(files, tmp_path, capsys):
    """The bunny's BCLSS faces with two extraordinary corners are isolated by three steps of
    their neighbourhood; with 20,000 samples every face that needs it has points, and the
    neighbourhood is the whole mesh (902 x 4^3 = 57,728 faces): refused below that, done at it."""
    plain, _ = files
    out = tmp_path / "m.npz"
    assert main(["evaluate", str(plain), "--samples", "20000", "--seed", "1", "--max-faces", "57727", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "3 levels would make 57,728 faces" in err and "limit of 57,727 faces" in err and not out.exists()
    assert main(["evaluate", str(plain), "--samples", "20000", "--seed", "1", "--max-faces", "57728", "-o", str(out)]) == 0
    V, F = bundled_mesh()
    assert _same_as_library(out, V, F, 20000, 1, "bclss").level.max() == 3
