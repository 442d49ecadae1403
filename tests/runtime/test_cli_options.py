"""Every option of ``bclss`` run end to end, each against an independent result.

The independent truth for the mesh options is the bundled bunny itself: its OBJ rewritten
with two adjacent triangles merged into one quad (whose fan triangulation gives them back)
and an extra vertex no face uses. ``--triangulate --drop-unreferenced`` on that file must
give exactly what the plain bunny gives. ``--tables`` points at a copy of the shipped file,
``--max-faces`` at a limit just above what the command needs (and just below it, refused).
The library called directly on the bunny is the reference for what the commands print and
write; written meshes are re-read and re-classified.
"""

import json
import shutil

import numpy as np
import pytest

from bclss_runtime.bundled import bundled_mesh, data_path
from bclss_runtime.classification import CLASS_NAMES, HYBRID, classify
from bclss_runtime.cli import main
from bclss_runtime.correction import correct_mesh
from bclss_runtime.mesh_io import read_mesh
from bclss_runtime.subdivision import subdivide

BUNNY = str(data_path("bunny.obj"))


@pytest.fixture(scope="module")
def quad_bunny(tmp_path_factory):
    """(path, tables copy): the bunny with faces 0 and its neighbour across edge (F[0][0], F[0][2]) as one
    quad, and one unreferenced vertex at the end."""
    V, F = bundled_mesh()
    a, b, c = F[0]
    # the face (a, c, d) across edge c -> a: fan-triangulating (a, b, c, d) gives (a, b, c), (a, c, d)
    j = next(k for k in range(len(F)) if k and any((F[k][i], F[k][(i + 1) % 3]) == (a, c) for i in range(3)))
    r = list(F[j]).index(a)
    d = F[j][(r + 2) % 3]
    assert (F[j][(r + 1) % 3]) == c
    folder = tmp_path_factory.mktemp("quad")
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V] + ["v 9 9 9"]
    lines.append(f"f {a + 1} {b + 1} {c + 1} {d + 1}")
    lines += [f"f {p + 1} {q + 1} {s + 1}" for k, (p, q, s) in enumerate(F) if k not in (0, j)]
    path = folder / "quad_bunny.obj"
    path.write_text("\n".join(lines) + "\n")
    tables = folder / "tables_copy.h5"
    from bclss_runtime.table_file import load_tables

    shutil.copyfile(load_tables().path, tables)
    return str(path), str(tables)


def _same_mesh_up_to_face_order(V, F, V0, F0):
    """Same vertex array and the same set of (rotation-normalised) faces."""
    np.testing.assert_array_equal(V, V0)
    norm = lambda G: sorted(tuple(np.roll(f, -int(np.argmin(f)))) for f in np.asarray(G).tolist())  # noqa: E731
    assert norm(F) == norm(F0)


def test_info_triangulate_drop_unreferenced_tables_max_faces(quad_bunny, capsys):
    path, tables = quad_bunny
    assert main(["info", BUNNY]) == 0
    plain = capsys.readouterr().out.splitlines()[1:]  # after the "mesh: <path>" line
    assert main(["info", path, "--triangulate", "--drop-unreferenced", "--tables", tables, "--max-faces", "902"]) == 0
    cap = capsys.readouterr()
    assert cap.out.splitlines()[1:] == plain
    assert "dropped 1 unreferenced" in cap.err and "fan-triangulated 1 polygon" in cap.err
    assert main(["info", path]) == 2  # the quad needs --triangulate
    assert "--triangulate" in capsys.readouterr().err


def test_info_of_a_table_file(quad_bunny, capsys):
    """``bclss info --tables FILE`` prints that file's summary (valences, digest)."""
    from bclss_runtime.table_file import load_tables

    _, tables = quad_bunny
    assert main(["info", "--tables", tables]) == 0
    out = capsys.readouterr().out
    assert out.strip() == load_tables(tables).summary().strip() and tables in out


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_subdivide_scheme_and_mesh_options(quad_bunny, tmp_path, scheme):
    path, tables = quad_bunny
    out = tmp_path / "s.obj"
    assert main(["subdivide", path, "-o", str(out), "--levels", "1", "--scheme", scheme, "--triangulate",
                 "--drop-unreferenced", "--tables", tables, "--max-faces", "3608"]) == 0
    V1, F1 = read_mesh(out)
    V, F = bundled_mesh()
    Vr, Fr = subdivide(V, F, 1, scheme)
    # the quad's two triangles come first in the file: the same mesh up to vertex / face order,
    # compared through sorted vertex rows and the faces mapped onto them
    key = lambda W: np.lexsort(W.T[::-1])  # noqa: E731
    ia, ib = key(V1), key(Vr)
    # measured: the OBJ round trip keeps every bit (repr of float64)
    np.testing.assert_array_equal(V1[ia], Vr[ib])
    inv_a, inv_b = np.empty_like(ia), np.empty_like(ib)
    inv_a[ia], inv_b[ib] = np.arange(len(ia)), np.arange(len(ib))
    _same_mesh_up_to_face_order(V1[ia], inv_a[F1], Vr[ib], inv_b[Fr])
    assert main(["subdivide", path, "-o", str(tmp_path / "t.obj"), "--triangulate", "--max-faces", "3607"]) == 2


def test_classify_mesh_options_and_scheme_bclss(quad_bunny, capsys):
    path, tables = quad_bunny
    assert main(["classify", path, "--triangulate", "--drop-unreferenced", "--tables", tables,
                 "--max-faces", "1000", "--scheme", "bclss", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["vertices"]
    ref = classify(*bundled_mesh(), scheme="bclss")
    assert [r["vertex"] for r in rows] == ref.vertex.tolist()
    assert [r["class"] for r in rows] == [CLASS_NAMES[c] for c in ref.code]
    np.testing.assert_array_equal([r["r"] for r in rows], np.where(np.isnan(ref.r), None, ref.r).tolist())


@pytest.mark.parametrize("target, bounds", [("nearest", "chart"), ("hyperbolic", "chart")])
def test_correct_target_bounds_and_mesh_options(quad_bunny, tmp_path, capsys, target, bounds):
    """The report equals correct_mesh on the plain bunny with the same options; the written
    mesh re-classifies as reported (no hybrid left; with target hyperbolic every corrected
    vertex is hyperbolic)."""
    path, tables = quad_bunny
    out = tmp_path / "c.obj"
    assert main(["correct", path, "-o", str(out), "--target", target, "--bounds", bounds, "--triangulate",
                 "--drop-unreferenced", "--tables", tables, "--max-faces", "14432", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    res = correct_mesh(*bundled_mesh(), target=target, bounds=bounds)
    assert rep["level"] == res.level and rep["corrected"] == res.vertex.tolist() and rep["corrected"]
    V, F = read_mesh(out)
    after = classify(V, F)
    assert not (after.code == HYBRID).any()
    if target == "hyperbolic":
        rows = np.searchsorted(after.vertex, res.vertex)
        assert (after.code[rows] == 0).all()
    # two isolation steps on 902 faces need 14432: one below is refused before any work
    assert main(["correct", BUNNY, "-o", str(tmp_path / "d.obj"), "--max-faces", "14431"]) == 2
    assert "14,431" in capsys.readouterr().err and not (tmp_path / "d.obj").exists()


def _png(path):
    import matplotlib.image as mpimg

    return mpimg.imread(path)


def test_figure_mesh_options_eps_and_tables(quad_bunny, tmp_path):
    """The figure of the quad file with --triangulate --drop-unreferenced is the plain bunny's,
    pixel for pixel; --eps reaches the symmetric correction (another eps, other pixels)."""
    pytest.importorskip("matplotlib")
    path, tables = quad_bunny
    a, b, c = tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"
    assert main(["figure", BUNNY, "-o", str(a), "--levels", "1", "--vertex", "15", "--eps", "1e-3"]) == 0
    assert main(["figure", path, "-o", str(b), "--levels", "1", "--vertex", "15", "--eps", "1e-3", "--triangulate",
                 "--drop-unreferenced", "--tables", tables, "--max-faces", "100000"]) == 0
    assert main(["figure", BUNNY, "-o", str(c), "--levels", "1", "--vertex", "15", "--eps", "0.5"]) == 0
    ia, ib, ic = _png(a), _png(b), _png(c)
    assert np.array_equal(ia, ib)
    assert ia.shape == ic.shape and not np.array_equal(ia, ic)
    assert main(["figure", BUNNY, "-o", str(tmp_path / "d.png"), "--levels", "1", "--max-faces", "3000"]) == 2


def test_figure3_tables_and_max_faces(quad_bunny, tmp_path):
    pytest.importorskip("matplotlib")
    _, tables = quad_bunny
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["figure3", "-o", str(a), "--levels", "2"]) == 0
    assert main(["figure3", "-o", str(b), "--levels", "2", "--tables", tables, "--max-faces", "100000"]) == 0
    assert np.array_equal(_png(a), _png(b))


def test_figure3_refuses_beyond_max_faces(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert main(["figure3", "-o", str(tmp_path / "c.png"), "--levels", "2", "--max-faces", "10"]) == 2
    assert "10" in capsys.readouterr().err and not (tmp_path / "c.png").exists()


def test_demo_options_reach_the_corrections_and_the_figure(quad_bunny, tmp_path):
    """demo --eps E --view V --vertex X --tables T --max-faces N: its meshes are correct_mesh's
    on the bunny (eps reaching the symmetric one) and its figure is ``bclss figure`` with
    the same options, pixel for pixel."""
    pytest.importorskip("matplotlib")
    _, tables = quad_bunny
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--levels", "1", "--eps", "1e-3", "--view", "30,10", "--vertex", "15",
                 "--tables", tables, "--max-faces", "100000"]) == 0
    V, F = bundled_mesh()
    for method, opts in (("symmetric", {"eps": 1e-3}), ("optimize", {})):
        res = correct_mesh(V, F, method=method, **opts)
        Vw, Fw = read_mesh(out / f"bunny_{method}.obj")
        np.testing.assert_array_equal(Vw, res.V)
        np.testing.assert_array_equal(Fw, res.F)
    fig = tmp_path / "fig.png"
    assert main(["figure", BUNNY, "-o", str(fig), "--levels", "1", "--eps", "1e-3", "--view", "30,10",
                 "--vertex", "15"]) == 0
    assert np.array_equal(_png(out / "bunny_curvature.png"), _png(fig))


def _records(folder):
    from bclss_runtime.batch_records import RECORDS_JSONL

    return [json.loads(line) for line in (folder / RECORDS_JSONL).read_text().splitlines()]


@pytest.mark.parametrize("argv, options", [
    (["--task", "correct", "--method", "optimize", "--target", "elliptic", "--bounds", "chart_free",
      "--isolation-steps", "2", "--max-faces", "14432"],
     {"method": "optimize", "target": "elliptic", "bounds": "chart_free", "isolation_steps": 2, "max_faces": 14432}),
    (["--method", "symmetric", "-b", "2", "--target", "hyperbolic", "--bounds", "chart"],
     {"method": "symmetric", "b": 2, "target": "hyperbolic", "bounds": "chart"}),
])
def test_batch_correction_options_reach_the_library(quad_bunny, tmp_path, argv, options):
    """Each flag arrives: the record and the written mesh are correct_mesh's with the same options."""
    _, tables = quad_bunny
    out = tmp_path / "out"
    assert main(["batch", BUNNY, "-o", str(out), "--serial", "--quiet", "--tables", tables, *argv]) == 0
    (rec,) = _records(out)
    res = correct_mesh(*bundled_mesh(), **options)
    assert rec["status"] == "done" and rec["settings"]["options"] == options
    assert (rec["level"], rec["corrected"], rec["after"]) == (res.level, res.vertex.tolist(), res.after.counts())
    V, F = read_mesh(out / "bunny.obj")
    np.testing.assert_array_equal(V, res.V)
    np.testing.assert_array_equal(F, res.F)


def test_batch_target_nearest_and_force(tmp_path, capsys):
    """A second run skips what the first did; --force redoes it (with its own settings)."""
    out = tmp_path / "out"
    argv = ["batch", BUNNY, "-o", str(out), "--serial", "--quiet", "--target", "nearest", "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    second = json.loads(capsys.readouterr().out)
    assert main([*argv, "--force"]) == 0
    forced = json.loads(capsys.readouterr().out)
    assert (first["done"], second["done"], second["skipped"], forced["done"]) == (1, 0, 1, 1)
    res = correct_mesh(*bundled_mesh(), target="nearest")
    assert _records(out)[-1]["corrected"] == res.vertex.tolist()


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_batch_classify_scheme(tmp_path, scheme):
    out = tmp_path / "out"
    assert main(["batch", BUNNY, "-o", str(out), "--serial", "--quiet", "--task", "classify", "--scheme", scheme]) == 0
    (rec,) = _records(out)
    assert rec["before"] == classify(*bundled_mesh(), scheme=scheme).counts() and rec["output"] is None
    assert main(["batch", BUNNY, "-o", str(tmp_path / "x"), "--scheme", scheme]) == 2  # --scheme is classify's


@pytest.mark.slow
def test_batch_scheduler_runs_on_a_dask_cluster(tmp_path):
    """--scheduler ADDRESS: the records of a run on a local Dask cluster are the serial run's."""
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main(["batch", BUNNY, "-o", str(tmp_path / "d"), "--quiet", "--scheduler", cluster.scheduler_address]) == 0
    assert main(["batch", BUNNY, "-o", str(tmp_path / "s"), "--quiet", "--serial"]) == 0
    (d,), (s,) = _records(tmp_path / "d"), _records(tmp_path / "s")
    assert d["pid"] != s["pid"]  # it ran elsewhere
    assert {k: d[k] for k in ("status", "level", "corrected", "before", "after")} == \
        {k: s[k] for k in ("status", "level", "corrected", "before", "after")}
    assert (tmp_path / "d" / "bunny.obj").read_bytes() == (tmp_path / "s" / "bunny.obj").read_bytes()
