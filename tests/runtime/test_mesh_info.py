"""bclss_runtime.mesh_info: the summary ``bclss info`` prints, against counts made here."""

import numpy as np

from bclss_runtime.mesh import mesh_connectivity
from bclss_runtime.mesh_info import connectivity_summary, mesh_summary

from .synthetic_meshes import grid


def _fields(text):
    return dict(line.split(": ", 1) for line in text.splitlines() if ": " in line)


def test_bunny_summary(bunny):
    V, F = bunny
    edges = {tuple(sorted(e)) for f in F.tolist() for e in zip(f, f[1:] + f[:1])}
    valence = np.bincount(F.ravel(), minlength=len(V))  # closed: faces per vertex = valence
    s = _fields(connectivity_summary(mesh_connectivity(V, F)))
    assert (s["vertices"], s["edges"], s["faces"]) == (str(len(V)), str(len(edges)), str(len(F)))
    assert s["genus"] == str((2 - (len(V) - len(edges) + len(F))) // 2) == "0" and s["boundary loops"] == "0"
    hist = dict(item.split(": ") for item in s["valence histogram (interior)"].split(", "))
    assert {int(k): int(v) for k, v in hist.items()} == {int(k): int(c) for k, c in zip(*np.unique(valence, return_counts=True))}
    assert s["extraordinary vertices (interior, valence != 6)"].startswith(f"{int((valence != 6).sum())} [")


def test_open_grid_summary(tmp_path):
    from bclss_runtime.mesh_io import write_mesh

    V, F = grid(5, 4)
    write_mesh(tmp_path / "g.obj", V, F)
    s = _fields(mesh_summary(tmp_path / "g.obj"))
    uses = {}
    for f in F.tolist():
        for e in zip(f, f[1:] + f[:1]):
            uses[tuple(sorted(e))] = uses.get(tuple(sorted(e)), 0) + 1
    n_boundary = sum(1 for c in uses.values() if c == 1)  # one loop: as many boundary edges as its length
    assert s["boundary loops"] == f"1 (lengths {n_boundary})" and s["genus"] == "0" and s["faces"] == str(len(F))
