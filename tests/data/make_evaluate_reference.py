"""Write ``evaluate_reference.npz``: ``evaluate``'s outputs at 10,000 fixed points of the bunny.

Regression data for the speed-up of exact evaluation (issue 16): the faster evaluation must
reproduce these arrays to rounding (``tests/runtime/test_evaluation_reference.py``). They were
written by the runtime as of commit 40fb97a (before the speed-up), with

    python tests/data/make_evaluate_reference.py

The points: 10,000 (face, u, v) from ``numpy.random.default_rng(16)``, uniform on the faces of
the bundled bunny, of which the first 300 are on edges or corners (u, v in {0, 1} or u + v = 1)
and the next 100 within 2^-40 .. 2^-10 of a face corner (deep spline rings). Both schemes, all
fields of ``LimitEvaluation`` (derivatives=2).
"""

from pathlib import Path

import numpy as np

from bclss_runtime.bundled import bundled_mesh
from bclss_runtime.evaluation import evaluate

FIELDS = ("position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature", "mean_curvature", "level")
N = 10_000


def reference_points():
    """(face, u, v) of the reference: (10000,) int64, float64, float64."""
    V, F = bundled_mesh("bunny")
    rng = np.random.default_rng(16)
    f = rng.integers(0, F.shape[0], N)
    u, v = rng.random(N), rng.random(N)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    corner = rng.integers(0, 6, 300)
    u[:300] = np.array([0.0, 1.0, 0.0, 0.5, 0.0, 0.25])[corner]
    v[:300] = np.array([0.0, 0.0, 1.0, 0.5, 0.5, 0.0])[corner]
    eps = np.ldexp(1.0, -rng.integers(10, 41, 100))
    u[300:400], v[300:400] = eps * rng.random(100), eps * rng.random(100)
    return f, u, v


def reference_outputs():
    """Dict ``<scheme>_<field>`` -> array, plus the points ``face``, ``u``, ``v``."""
    V, F = bundled_mesh("bunny")
    f, u, v = reference_points()
    out = {"face": f, "u": u, "v": v}
    for scheme in ("bclss", "loop"):
        e = evaluate(V, F, f, u, v, derivatives=2, scheme=scheme)
        for name in FIELDS:
            out[f"{scheme}_{name}"] = np.ascontiguousarray(getattr(e, name))
    return out


if __name__ == "__main__":
    path = Path(__file__).with_name("evaluate_reference.npz")
    np.savez_compressed(path, **reference_outputs())
    print(f"wrote {path}")
