"""The correction pipeline: one entry for both methods, one result protocol.

:func:`correct_mesh` runs the local optimisation (``method="optimize"``, the default;
:func:`~bclss_runtime.local_optimisation.correct_optimize`) or the symmetric correction
``S_{a,b}`` (``method="symmetric"``; :func:`~bclss_runtime.symmetric_correction.correct_symmetric`)
on a mesh and returns the method's result. Both results follow one protocol:

* ``V (N,3)``, ``F (M,3)``: the corrected control mesh, ``level`` subdivision steps
  below the input (old vertex ids are kept);
* ``vertex``: the corrected vertices; ``uncorrectable`` and ``uncorrectable_reason``:
  the hybrid vertices left as they are, and why;
* ``method`` and ``summary()``: a one-line report;

and :func:`report` turns one into a JSON-ready dict (with the largest predicted move of a
limit point relative to the bounding-box diagonal, :func:`relative_limit_move`).
The mathematics: docs/corrections.md.
"""

import numpy as np

from .errors import ParameterError
from .parameters import METHODS, check_choice

__all__ = ["correct_mesh", "relative_limit_move", "report", "LARGE_MOVE"]

LARGE_MOVE = 0.01
"""A predicted limit-point move above this fraction of the bounding-box diagonal is
reported as large (the CLI warns and suggests ``--eps``)."""

_SYMMETRIC_ONLY = ("a", "b", "eps")
_OPTIMIZE_ONLY = ("isolation_steps", "improve")


def correct_mesh(V, F=None, method="optimize", tables=None, **options):
    """Correct the hybrid vertices of a mesh with one of the two methods.

    Parameters
    ----------
    V : (n,3) array_like, or Mesh
    F : (m,3) array_like of int
        Omit when ``V`` is a Mesh.
    method : {"optimize", "symmetric"}
    tables : Tables or path, optional
    **options
        The method's parameters: ``target``, ``margin``, ``bounds``, ``max_faces`` for
        both; ``a``, ``b``, ``eps`` for ``symmetric``; ``isolation_steps``, ``improve``,
        ``which`` for ``optimize``. For ``optimize``, ``target`` may name a class
        (``"nearest"``, ``"elliptic"``, ``"hyperbolic"``, passed on as ``which``) or a
        target rule (``"min_norm"``, ``"paper"``).

    Returns
    -------
    result : OptimizedCorrection or SymmetricCorrection

    Raises
    ------
    ParameterError
        Unknown method, or an option of the other method (e.g. ``eps`` with
        ``optimize``, which keeps the limit points and takes no tolerance).
    """
    check_choice(method, "method", METHODS)
    options = {k: v for k, v in options.items() if v is not None}
    wrong = _OPTIMIZE_ONLY if method == "symmetric" else _SYMMETRIC_ONLY
    bad = [k for k in options if k in wrong]
    if bad:
        other = "optimize" if method == "symmetric" else "symmetric"
        why = (" (optimize keeps the limit points of the extraordinary vertices and takes no tolerance)"
               if "eps" in bad else "")
        raise ParameterError(f"{', '.join(bad)} applies to method {other!r} only, not {method!r}{why}")
    if method == "symmetric":
        from .symmetric_correction import correct_symmetric

        return correct_symmetric(V, F, tables=tables, **options)
    from .local_optimisation import correct_optimize

    if options.get("target") in ("nearest", "elliptic", "hyperbolic"):
        options["which"] = options.pop("target")
    return correct_optimize(V, F, tables=tables, **options)


def relative_limit_move(result, V0):
    """Largest predicted move of a limit point over the input's bounding-box diagonal.

    Symmetric correction: the closed-form bound of docs/corrections.md; local
    optimisation: 0 (d0 is kept) where the solve was exact, else the ring change.
    """
    V0 = np.asarray(V0, dtype=np.float64)
    diag = float(np.linalg.norm(V0.max(axis=0) - V0.min(axis=0)))
    if result.method == "symmetric":
        move = float(result.displacement_bound.max()) if result.vertex.size else 0.0
    else:
        loose = ~result.exact | result.dropped_d0
        move = float(result.ring_change[loose].max()) if loose.any() else 0.0
    return move / diag if diag > 0 else 0.0


def report(result, V0):
    """JSON-ready dict of a correction result (the CLI's ``--json``).

    ``certified_after``: how many corrected vertices have a proven class afterwards
    (:attr:`bclss_runtime.classification.Classification.certified` of ``result.after``).
    """
    out = {
        "method": result.method,
        "level": int(result.level),
        "corrected": [int(v) for v in result.vertex],
        "uncorrectable": [{"vertex": int(v), "reason": str(r)}
                          for v, r in zip(result.uncorrectable, result.uncorrectable_reason)],
        "vertices": int(result.V.shape[0]),
        "faces": int(result.F.shape[0]),
        "max_relative_limit_move": relative_limit_move(result, V0),
        "summary": result.summary(),
    }
    if result.method == "symmetric":
        out.update(a=int(result.a), b=int(result.b))
        near = result.classification.near_boundary
    else:
        out.update(exact=int(result.exact.sum()), non_hybrid_after=int(result.success.sum()))
        near = result.before.near_boundary
    cls = result.classification if result.method == "symmetric" else result.before
    out["near_boundary"] = [int(v) for v in cls.vertex[near]]
    after = result.after
    fixed = np.isin(after.vertex, result.vertex)
    out["certified_after"] = int(after.certified[fixed].sum())  # corrected vertices with a proven class
    return out
