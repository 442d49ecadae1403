"""Malformed meshes through every public function that takes ``(V, F)``.

Each must raise :class:`~bclss_runtime.errors.MeshError` whose message names the culprit
(the vertex, face or edge at fault, or the array with the wrong shape or dtype), leave
its inputs unchanged, and write no file. Exceptions, by documentation: ``coerce_mesh``
checks arrays, not topology; ``remove_unreferenced_vertices`` repairs unreferenced
vertices (its result is checked); both check arrays only, not topology.
"""

import os
import tempfile

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bclss_runtime.classification import classify
from bclss_runtime.limit import gauss_curvature, limit_normals, limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.mesh import coerce_mesh, mesh_connectivity, remove_unreferenced_vertices, validate_mesh, validated_rings
from bclss_runtime.mesh_io import write_mesh
from bclss_runtime.subdivision import subdivide, subdivision_matrix
from bclss_runtime.symmetric_correction import apply_correction_stencil, correct_symmetric

from . import meshes as M
from .invariants import defect, expect_ok, expect_typed_error, names_culprit, record_correct
from .isolation import run_isolated, shipped_tables
from .strategies import INVALID_KINDS, budget, invalid_meshes

pytestmark = pytest.mark.fuzz


def _write_obj(V, F, folder):
    write_mesh(os.path.join(folder, "out.obj"), V, F)


CALLS = {
    "subdivide": lambda V, F: subdivide(V, F, levels=1),
    "subdivision_matrix": lambda V, F: subdivision_matrix(V, F),
    "limit_positions": lambda V, F: limit_positions(V, F),
    "limit_normals": lambda V, F: limit_normals(V, F, scheme="loop"),
    "gauss_curvature": gauss_curvature,
    "classify": lambda V, F: classify(V, F, tables=shipped_tables()),
    "correct_symmetric": lambda V, F: correct_symmetric(V, F, tables=shipped_tables()),
    "correct_optimize": lambda V, F: correct_optimize(V, F, tables=shipped_tables()),
    "apply_correction_stencil": lambda V, F: apply_correction_stencil(V, F, [0], [1.0]),
    "validate_mesh": validate_mesh,
    "mesh_connectivity": mesh_connectivity,
    "validated_rings": validated_rings,
    "coerce_mesh": coerce_mesh,
    "remove_unreferenced_vertices": remove_unreferenced_vertices,
    "write_mesh": None,  # below: needs a folder
}


def _culprit_text(culprits):
    parts = [f"{k} {sorted(v)[:4]}" for k, v in culprits.items() if v]
    return " or ".join(parts)


# every kind in CI, one case each (each case goes through all 15 functions)
_PER_KIND = budget(1, 40)


@pytest.mark.parametrize("kind", INVALID_KINDS)
@_PER_KIND
@given(data=st.data())
def test_invalid_mesh(kind, data):
    case = data.draw(invalid_meshes(kinds=(kind,)), label="case")
    shipped_tables()  # loaded in this process, shared by the children
    for name in CALLS:
        _judge(name, case)


def _judge(name, case):
    where = f"{name}(V, F) with {case!r}"
    culprits = {k: set(v) for k, v in case.culprits.items() if v}
    if name in ("coerce_mesh", "remove_unreferenced_vertices") and case.topological:  # documented: arrays only
        expect_ok(run_isolated(CALLS[name], case.V, case.F), where, key=f"{name}-valid")
        record_correct()
        return
    if name == "remove_unreferenced_vertices" and case.kind == "unreferenced vertex":
        V, F, kept = expect_ok(run_isolated(remove_unreferenced_vertices, case.V, case.F), where,
                               key="remove-unreferenced")
        u = sorted(culprits["vertex"])[0]
        Vr, Fr = M.drop_unreferenced(case.V, case.F)
        if not (np.array_equal(V, Vr) and np.array_equal(F, Fr) and u not in kept and len(kept) == len(Vr)):
            defect("remove-unreferenced", f"{where}: did not drop exactly vertex {u} and renumber")
        record_correct()
        return
    if name == "write_mesh":
        with tempfile.TemporaryDirectory() as folder:
            out = run_isolated(_write_obj, case.V, case.F, folder)
            left = os.listdir(folder)
            path = os.path.join(folder, "out.obj")
        if left:
            defect("invalid-mesh-file-left", f"{where}: left {left} in the output folder")
        expect_typed_error(out, where, key="invalid-mesh", error_names=("MeshError",),
                           culprit=lambda msg: names_culprit(msg, culprits) and path in msg,
                           culprit_text=f"{_culprit_text(culprits)} and the file {path}")
        return
    expect_typed_error(run_isolated(CALLS[name], case.V, case.F), where, key="invalid-mesh",
                       error_names=("MeshError",), culprit=lambda msg: names_culprit(msg, culprits),
                       culprit_text=_culprit_text(culprits))
