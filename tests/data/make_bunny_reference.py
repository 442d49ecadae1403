"""Write ``bunny_reference.npz``: the outputs of every public function on the bundled bunny.

Regression data for the topology redesign (one validated topology carried through every
stage): the redesigned runtime must reproduce these arrays bit for bit. They were written
by the runtime as of commit 1de5c4d (before the redesign), with

    python tests/data/make_bunny_reference.py

Re-running it after the redesign must leave the file's contents unchanged (the test
``tests/runtime/test_reference_outputs.py`` compares them).
"""

from pathlib import Path

import numpy as np

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.classification import classify
from bclss_runtime.limit import gauss_curvature, limit_normals, limit_positions
from bclss_runtime.local_optimisation import correct_optimize
from bclss_runtime.subdivision import subdivide, subdivision_matrix
from bclss_runtime.symmetric_correction import correct_symmetric
from bclss_runtime.table_file import load_tables

FIELDS = ("vertex", "valence", "boundary", "level", "exact_at_level0", "d", "normal", "h", "r",
          "theta", "code", "margin", "decided_by")


def digest(a):
    """SHA-256 of an array's dtype, shape and C-order bytes (for arrays too big to store)."""
    import hashlib

    a = np.ascontiguousarray(a)
    return hashlib.sha256(a.dtype.str.encode() + repr(a.shape).encode() + a.tobytes()).hexdigest()


def reference_outputs():
    """Dict name -> array of the public functions' outputs on the bunny."""
    tables = load_tables()
    V, F = bundled_mesh()
    out = {}
    for scheme in ("bclss", "loop"):
        for levels in (1, 2):
            Vs, Fs = subdivide(V, F, levels, scheme)
            out[f"subdivide_{scheme}_{levels}_V"], out[f"subdivide_{scheme}_{levels}_F"] = Vs, Fs
        S, F1 = subdivision_matrix(V, F, scheme)
        S = S.tocsr()
        out[f"S_{scheme}_indptr"], out[f"S_{scheme}_indices"] = S.indptr.astype(np.int64), S.indices.astype(np.int64)
        out[f"S_{scheme}_data"], out[f"S_{scheme}_F"] = S.data, F1
        out[f"limit_positions_{scheme}"] = limit_positions(V, F, scheme)
        out[f"limit_normals_{scheme}"] = limit_normals(V, F, scheme)
        cls = classify(V, F, tables, scheme)
        for name in FIELDS:
            out[f"classify_{scheme}_{name}"] = getattr(cls, name)
    out["gauss_curvature"] = gauss_curvature(V, F)
    for b in (1, 2):
        res = correct_symmetric(V, F, a=0, b=b, tables=tables)
        out[f"symmetric_b{b}_V"], out[f"symmetric_b{b}_F"] = res.V, res.F
        out[f"symmetric_b{b}_vertex"], out[f"symmetric_b{b}_alpha_T"] = res.vertex, res.alpha_T
        out[f"symmetric_b{b}_displacement"] = res.limit_displacement
    res = correct_symmetric(V, F, eps=1e-4, b=2, tables=tables)
    out["symmetric_eps_V_head"], out["symmetric_eps_a"] = res.V[:2000], np.array(res.a)
    out["symmetric_eps_V_sha256"] = np.array(digest(res.V))
    for steps in ("auto", 1):
        res = correct_optimize(V, F, tables=tables, isolation_steps=steps)
        out[f"optimize_{steps}_V"], out[f"optimize_{steps}_F"] = res.V, res.F
        out[f"optimize_{steps}_vertex"], out[f"optimize_{steps}_h_target"] = res.vertex, res.h_target
        out[f"optimize_{steps}_level"] = np.array(res.level)
    res = correct_optimize(V, F, tables=tables, target="paper")
    out["optimize_paper_V"] = res.V
    for k in [k for k in out if k.endswith("_F")]:  # faces: index arithmetic, a digest suffices
        out[k + "_sha256"] = np.array(digest(out.pop(k)))
    return out


if __name__ == "__main__":
    path = Path(__file__).with_name("bunny_reference.npz")
    np.savez_compressed(path, **reference_outputs())
    print(path, path.stat().st_size, "bytes")
