"""The mesh commands of the CLI: ``bclss subdivide`` and ``bclss info MESH``."""

import numpy as np
import pytest

from bclss_runtime.bundled import data_path
from bclss_runtime.cli import main
from bclss_runtime.mesh_io import read_mesh
from bclss_runtime.subdivision import subdivide


@pytest.mark.parametrize("scheme", ["bclss", "loop"])
def test_subdivide_command(tmp_path, capsys, scheme):
    out = tmp_path / "bunny3.ply"
    assert main(["subdivide", str(data_path("bunny.obj")), "-o", str(out), "--levels", "2", "--scheme", scheme]) == 0
    V, F = read_mesh(out)
    V0, F0 = read_mesh(data_path("bunny.obj"))
    Ve, Fe = subdivide(V0, F0, 2, scheme)
    assert np.array_equal(V, Ve) and np.array_equal(F, Fe)
    assert "7218 vertices" in capsys.readouterr().out


def test_info_command(capsys):
    assert main(["info", str(data_path("bunny.obj"))]) == 0
    text = capsys.readouterr().out
    for line in ("vertices: 453", "faces: 902", "genus: 0", "boundary loops: 0",
                 "valence histogram (interior): 3: 2, 4: 34, 5: 134, 6: 154",
                 "extraordinary vertices (interior, valence != 6): 299 [0, 6, 8"):
        assert line in text


def test_info_open_mesh(tmp_path, capsys):
    from .synthetic_meshes import grid
    from bclss_runtime.mesh_io import write_mesh

    V, F = grid(3, 2)
    write_mesh(tmp_path / "g.off", V, F)
    assert main(["info", str(tmp_path / "g.off")]) == 0
    assert "boundary loops: 1 (lengths 10)" in capsys.readouterr().out


@pytest.mark.parametrize("argv_tail", [["info"], ["subdivide", "-o", "OUT.obj"]])
def test_bad_file_exits_2(tmp_path, capsys, argv_tail):
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    argv = [argv_tail[0], str(bad)] + [a.replace("OUT", str(tmp_path / "o")) for a in argv_tail[1:]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "bclss: error:" in err and "bad.off" in err and "triangular faces" in err
    assert not (tmp_path / "o.obj").exists()


def test_bad_levels_is_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["subdivide", str(data_path("bunny.obj")), "-o", "x.obj", "--levels", "-1"])
    assert exc.value.code == 2
