"""``bclss evaluate``: the exact limit surface at random parameters of a mesh file.

docs/exact_evaluation.md. The samples are uniform over the interior faces (each face equally
likely) and uniform inside each triangle; faces with a boundary corner are skipped (exact
evaluation supports interior faces only) and counted in the report.
"""

import os

import numpy as np

__all__ = ["add_evaluate_command", "sample_parameters"]

FIELDS = ("face", "u", "v", "position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature",
          "mean_curvature", "level")


def sample_parameters(faces, count, seed=None):
    """Random (face, u, v): faces uniformly from ``faces``, points uniformly in the triangle.

    Parameters
    ----------
    faces : (q,) int64 array
        Candidate face ids (q >= 1).
    count : int
    seed : int or None

    Returns
    -------
    face : (count,) int64
    u, v : (count,) float64
        ``u, v >= 0, u + v <= 1``.
    """
    rng = np.random.default_rng(seed)
    f = faces[rng.integers(0, faces.size, count)]
    u, v = rng.random(count), rng.random(count)
    over = u + v > 1
    u[over], v[over] = 1 - u[over], 1 - v[over]
    return f, u, v


def _cmd_evaluate(args):
    from .atomic_write import atomic_output, check_output_path
    from .correction_commands import _read
    from .errors import MeshError, UsageError
    from .evaluation import evaluate

    out = check_output_path(args.output, {".npz"}, error=UsageError)
    mesh = _read(args)
    interior = np.flatnonzero(~np.asarray(mesh.connectivity.is_boundary_vertex)[mesh.F].any(axis=1))
    if interior.size == 0:
        raise MeshError(f"{os.fspath(args.mesh)}: every face has a corner on the boundary; exact evaluation "
                        "needs faces with three interior corners")
    f, u, v = sample_parameters(interior, args.samples, args.seed)
    e = evaluate(mesh, None, f, u, v, scheme=args.scheme, tables=args.tables, max_faces=args.max_faces)
    data = {"face": f, "u": u, "v": v}
    data.update({k: getattr(e, k) for k in FIELDS[3:]})
    with atomic_output(out, error=UsageError) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
    skipped = mesh.n_faces - interior.size
    K = e.gauss_curvature
    ok = np.isfinite(K)
    print(f"{out}: {args.samples} points on {interior.size} faces ({args.scheme}"
          + (f"; {skipped} boundary faces skipped" if skipped else "") + "); Gauss curvature > 0 at "
          f"{int((K[ok] > 0).sum())}, < 0 at {int((K[ok] < 0).sum())}; levels used: "
          + ", ".join(f"{lv}: {c}" for lv, c in enumerate(np.bincount(e.level)) if c))
    return 0


def add_evaluate_command(sub, common):
    """Register ``bclss evaluate`` on the subcommand set ``sub``."""
    from .correction_commands import add_mesh_options
    from .parameters import SCHEMES, argparse_type, check_int

    p = sub.add_parser("evaluate", parents=[common],
                       help="the exact limit surface (positions, derivatives, normals, curvatures) at "
                            "random parameters, to an .npz file")
    add_mesh_options(p)
    p.add_argument("-o", "--output", required=True, help="output file (.npz): " + ", ".join(FIELDS))
    p.add_argument("--samples", type=argparse_type(check_int, "--samples", 1), required=True,
                   help="number of random points (uniform over interior faces, then in the triangle)")
    p.add_argument("--seed", type=argparse_type(check_int, "--seed", 0), default=None,
                   help="random seed (default: fresh entropy)")
    p.add_argument("--scheme", choices=SCHEMES, default="bclss", help="bclss (default) or loop")
    p.set_defaults(func=_cmd_evaluate)
