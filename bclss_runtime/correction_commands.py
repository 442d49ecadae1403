"""The ``bclss classify / correct / figure / demo`` subcommands (registered by :mod:`.cli`).

A thin layer: each command reads its mesh once into a validated
:class:`~bclss_runtime.mesh.Mesh`, calls the library
(:func:`~bclss_runtime.classification.classify`,
:func:`~bclss_runtime.correction.correct_mesh`, :mod:`~bclss_runtime.curvature_figure`)
and prints what the library returns. Output paths are checked before any work.
"""

import json
import os
import sys

import numpy as np

from .parameters import (
    BOUNDS,
    DEFAULT_MARGIN,
    METHODS,
    TARGETS,
    argparse_type,
    check_int,
    check_margin,
    check_output_size,
    check_positive,
    isolation_steps_type,
)

__all__ = ["add_correction_commands", "add_correction_options", "classification_rows"]

_FIELDS = ("vertex", "valence", "boundary", "level", "exact_at_level0", "d", "normal", "h", "r", "theta",
           "code", "margin", "decided_by", "note", "certified", "r_error", "theta_error")


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def classification_rows(cls):
    """List of dicts (one per listed vertex) with every field of a Classification, JSON-ready.

    Angles in radians; ``class`` and ``decided_by`` as names; ``near_boundary`` added;
    ``certified`` (the class is proven, docs/certified_bounds.md) with the error bounds
    ``r_error``, ``theta_error`` (None where the tables hold no cell bounds for the valence).
    """
    from .classification import CLASS_NAMES, DECIDED_BY

    near = cls.near_boundary
    out = []
    for i in range(len(cls)):
        out.append({
            "vertex": int(cls.vertex[i]), "valence": int(cls.valence[i]), "boundary": bool(cls.boundary[i]),
            "class": CLASS_NAMES[int(cls.code[i])], "r": _num(cls.r[i]), "theta": _num(cls.theta[i]),
            "margin": _num(cls.margin[i]), "near_boundary": bool(near[i]),
            "decided_by": DECIDED_BY[int(cls.decided_by[i])], "level": int(cls.level[i]),
            "exact_at_level0": bool(cls.exact_at_level0[i]),
            "h": [_num(x) for x in cls.h[i]], "normal": [_num(x) for x in cls.normal[i]],
            "d": [[_num(x) for x in row] for row in cls.d[i]], "note": str(cls.note[i]),
            "certified": bool(cls.certified[i]), "r_error": _num(cls.r_error[i]),
            "theta_error": _num(cls.theta_error[i]),
        })
    return out


def check_png_output(path):
    """UsageError naming ``path`` unless a PNG can be written there (checked before any work)."""
    from .atomic_write import check_output_path
    from .errors import UsageError

    return check_output_path(path, {".png"}, error=UsageError)


def _read(args):
    from .mesh_io import read_mesh_file

    mf = read_mesh_file(args.mesh, triangulate=args.triangulate, drop_unreferenced=args.drop_unreferenced)
    if mf.n_dropped:
        print(f"{args.mesh}: dropped {mf.n_dropped} unreferenced vertices; vertex ids are renumbered "
              "(ids below are of the mesh as read, without them)", file=sys.stderr)
    if mf.n_triangulated:
        print(f"{args.mesh}: fan-triangulated {mf.n_triangulated} polygons", file=sys.stderr)
    return mf.mesh


def _cmd_classify(args):
    from .classification import CLASS_NAMES, classify

    mesh = _read(args)
    cls = classify(mesh, tables=args.tables, scheme=args.scheme)
    counts = cls.counts()
    if args.json:
        print(json.dumps({"mesh": os.fspath(args.mesh), "scheme": args.scheme, "counts": counts,
                          "near_boundary": int(cls.near_boundary.sum()), "certified": int(cls.certified.sum()),
                          "without_cell_bounds": _uncertifiable(cls),
                          "vertices": classification_rows(cls)}, indent=1))
        return 0
    print(f"# {args.mesh}: {len(cls)} non-regular vertices ({args.scheme}). Columns: vertex id (0-based), "
          "valence n, class, r = rho/(rho + h3) in [0, 1], theta = atan2(h5, h4) in degrees, margin = distance "
          "in r to the deciding chart boundary, lvl = level of the 1-ring used (0 input, 1 after one BCLSS "
          f"step), * = within {_near():g} of a boundary (decided within the tables' accuracy), cert = the class "
          "is proven (yes) or not (-): (r, theta) with its rounding-error bound lies in the proven cell bounds")
    print(f"{'vertex':>7} {'n':>3} {'class':<12} {'r':>8} {'theta':>8} {'margin':>9} lvl cert note")
    near = cls.near_boundary
    for i in range(len(cls)):
        def g(x, w=8, deg=False):
            x = float(x)
            return f"{'-':>{w}}" if not np.isfinite(x) else f"{np.degrees(x) if deg else x:{w}.4f}"

        mark = "*" if near[i] else " "
        cert = "yes" if cls.certified[i] else "-"
        print(f"{int(cls.vertex[i]):>7} {int(cls.valence[i]):>3} {CLASS_NAMES[cls.code[i]]:<12} {g(cls.r[i])} "
              f"{g(cls.theta[i], deg=True)} {g(cls.margin[i], 9)}{mark}{int(cls.level[i]):>3} {cert:>4} {cls.note[i]}")
    decided = int(_decided(cls).sum())
    missing = _uncertifiable(cls)
    print("summary: " + ", ".join(f"{k} {v}" for k, v in counts.items())
          + f"; near a boundary {int(near.sum())}; certified {int(cls.certified.sum())} of {decided} elliptic or "
          f"hyperbolic" + (f" (no proven cell bounds for n = {', '.join(map(str, missing))})" if missing else ""))
    return 0


def _decided(cls):
    """(k,) bool: the elliptic and hyperbolic rows (the classes ``certified`` can prove)."""
    from .classification import ELLIPTIC, HYPERBOLIC

    return np.isin(cls.code, (HYPERBOLIC, ELLIPTIC))


def _uncertifiable(cls):
    """Valences of elliptic / hyperbolic vertices for which the tables hold no proven cell bounds."""
    return sorted({int(n) for n in cls.valence[_decided(cls) & np.isnan(cls.r_error)]})


def _near():
    from .classification import NEAR_BOUNDARY

    return NEAR_BOUNDARY


def _correction_options(args):
    opts = dict(target=args.target, margin=args.margin, bounds=args.bounds, max_faces=args.max_faces)
    if args.method == "symmetric":
        opts.update(a=args.a, b=1 if args.b is None else args.b, eps=args.eps)
    else:
        opts.update(isolation_steps="auto" if args.isolation_steps is None else args.isolation_steps)
    return opts


def _check_method_options(args):
    from .errors import ParameterError

    if args.method == "optimize":
        bad = [f for f, v in (("-a", args.a), ("-b", args.b), ("--eps", args.eps)) if v is not None]
        if bad:
            raise ParameterError(f"{', '.join(bad)} applies to --method symmetric only (optimize keeps the limit "
                                 "points and tangent planes and takes no tolerance)")
    elif args.isolation_steps is not None:
        raise ParameterError("--isolation-steps applies to --method optimize only")


def _cmd_correct(args):
    from .correction import LARGE_MOVE, correct_mesh, report
    from .mesh_io import check_mesh_output, write_mesh

    _check_method_options(args)
    check_mesh_output(args.output)
    mesh = _read(args)
    res = correct_mesh(mesh, method=args.method, tables=args.tables, **_correction_options(args))
    write_mesh(args.output, res.V, res.F, validate=False)
    rep = report(res, mesh.V)
    rep["output"] = os.fspath(args.output)
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(f"{args.output}: {rep['vertices']} vertices, {rep['faces']} faces (level {rep['level']}); "
              f"{res.summary()}; {rep['certified_after']} of {len(rep['corrected'])} corrected certified after")
        for u in rep["uncorrectable"]:
            print(f"  uncorrectable vertex {u['vertex']}: {u['reason']}")
        if rep["near_boundary"]:
            print(f"  decided within the tables' accuracy of a chart boundary: vertices "
                  f"{', '.join(map(str, rep['near_boundary']))}")
        print(f"  largest predicted limit-point move: {rep['max_relative_limit_move']:.3g} of the "
              "bounding-box diagonal")
    if rep["max_relative_limit_move"] > LARGE_MOVE:
        hint = ("give a tolerance with --eps (it chooses the delay a), or use --method optimize, which keeps "
                "the limit points" if args.method == "symmetric"
                else "some solves were not exact (their limit points moved); use --isolation-steps auto")
        print(f"bclss: warning: a limit point moves by {rep['max_relative_limit_move']:.3g} of the "
              f"bounding-box diagonal (> {LARGE_MOVE:g}); {hint}", file=sys.stderr)
    return 0


def _cmd_figure(args):
    from .curvature_figure import correction_figure
    from .errors import require

    check_png_output(args.output)  # before any work: the output path, then the package
    require("matplotlib", "figures", "drawing figures")
    mesh = _read(args)
    check_output_size(mesh.F.shape[0], args.levels, args.max_faces, what="the drawn limit surface")
    corrected = _corrections(mesh, args)
    correction_figure(mesh, corrected, args.output, levels=args.levels, view=args.view, vertex=args.vertex,
                      tables=args.tables, max_faces=args.max_faces)
    print(f"{args.output}: Gauss curvature of the limit surface before / after each correction")
    return 0


def _corrections(mesh, args):
    """Both methods on one mesh: dict method -> result (eps goes to symmetric only)."""
    from .correction import correct_mesh

    return {m: correct_mesh(mesh, method=m, tables=args.tables, eps=args.eps if m == "symmetric" else None,
                            max_faces=args.max_faces)
            for m in METHODS}


def _hybrid_counts(result):
    """Hybrid vertices before and after a correction, both classified exactly."""
    from .classification import HYBRID

    before = result.classification if result.method == "symmetric" else result.before
    return int((before.code == HYBRID).sum()), int((result.after.code == HYBRID).sum())


def _cmd_demo(args):
    from .atomic_write import check_output_dir
    from .correction import relative_limit_move
    from .bundled import bundled_mesh
    from .curvature_figure import correction_figure
    from .errors import UsageError, require
    from .mesh import Mesh
    from .mesh_io import write_mesh

    check_output_dir(args.output, error=UsageError)  # before any work: the path, then the package
    require("matplotlib", "figures", "drawing figures")
    mesh = Mesh(*bundled_mesh("bunny"))
    print(f"bundled bunny: {mesh.n_vertices} vertices, {mesh.n_faces} faces")
    check_output_size(mesh.F.shape[0], args.levels, args.max_faces, what="the drawn limit surface")
    corrected = _corrections(mesh, args)
    os.makedirs(args.output, exist_ok=True)
    for method, res in corrected.items():
        out = os.path.join(args.output, f"bunny_{method}.obj")
        write_mesh(out, res.V, res.F, validate=False)
        before, after = _hybrid_counts(res)
        move = relative_limit_move(res, mesh.V)
        print(f"{res.summary()}\n  -> {out}; hybrid vertices {before} -> {after}; largest predicted "
              f"limit-point move {move:.2g} of the bounding-box diagonal")
    fig = os.path.join(args.output, "bunny_curvature.png")
    correction_figure(mesh, corrected, fig, levels=args.levels, view=args.view, vertex=args.vertex,
                      tables=args.tables, max_faces=args.max_faces)
    print(f"figure: {fig}")
    return 0


def _cmd_figure3(args):
    from .errors import require
    from .overlap_figure import PAIR, overlap_figure

    check_png_output(args.output)  # before any work: the path, then the package
    require("matplotlib", "figures", "drawing figures")
    res = overlap_figure(args.output, levels=args.levels, tables=args.tables, max_faces=args.max_faces)
    before = dict(zip(res.before.vertex.tolist(), res.before.names.tolist()))
    after = dict(zip(res.after.vertex.tolist(), res.after.names.tolist()))
    print(f"{args.output}: paper Figure 3, vertices {PAIR[0]} (n = 5) and {PAIR[1]} (n = 7) with overlapping "
          f"1-rings: {before[PAIR[0]]} / {before[PAIR[1]]} -> {after[PAIR[0]]} / {after[PAIR[1]]} "
          f"({res.summary()}; d0 rows dropped: {bool(res.dropped_d0.any())})")
    return 0


def _view(text):
    import argparse

    try:
        azim, elev = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be AZIM,ELEV in degrees, got {text!r}") from None
    return azim, elev


def add_mesh_options(p):
    """The options every command that reads a mesh file has."""
    p.add_argument("mesh", help="input mesh file (OBJ, PLY, OFF, STL)")
    p.add_argument("--triangulate", action="store_true",
                   help="fan-triangulate polygons (default: a polygon is an error naming it)")
    p.add_argument("--drop-unreferenced", action="store_true",
                   help="drop vertices no face uses, renumbering the others (default: an error naming them)")


def add_correction_options(p, unset=False):
    """The options of ``bclss correct`` (also ``bclss batch``'s).

    ``unset=True`` gives every option the default None, so that a caller can tell which
    ones were given (the library's defaults then apply).
    """
    def default(value):
        return None if unset else value

    p.add_argument("--method", choices=METHODS, default=default("optimize"),
                   help="optimize: local optimisation of the 1-rings, keeps limit points and tangent planes "
                        "(default); symmetric: the S_{a,b} tuning of the centre")
    p.add_argument("--target", choices=TARGETS, default=default("nearest"),
                   help="class to aim for; nearest: the reachable one needing the smaller change (default)")
    p.add_argument("--bounds", choices=BOUNDS, default=default("chart"),
                   help="chart: the boundaries r_lo(theta), r_hi(theta) (smaller changes, default); "
                        "chart_free: r_min, r_max")
    p.add_argument("--margin", type=argparse_type(check_margin), default=default(DEFAULT_MARGIN),
                   help=f"safety margin in r beyond the boundary (default {DEFAULT_MARGIN})")
    p.add_argument("-a", type=argparse_type(check_int, "-a", 0), default=None,
                   help="symmetric: delay, BCLSS steps before the first correction (default: 0, or the "
                        "smallest meeting --eps)")
    p.add_argument("-b", type=argparse_type(check_int, "-b", 0), default=None,
                   help="symmetric: number of applications of the correction stencil (default 1)")
    p.add_argument("--eps", type=argparse_type(check_positive, "--eps"), default=None,
                   help="symmetric: tolerance on the limit-point displacement; chooses a (default: none)")
    p.add_argument("--isolation-steps", type=isolation_steps_type, default=None,
                   help="optimize: BCLSS steps before correcting: auto (the fewest that make every solve "
                        "exact, default), 0, 1, 2 or 3")


def add_correction_commands(sub, common):
    """Register classify, correct, figure and demo on an argparse subparsers object.

    ``common`` is a parent parser with the options every command shares (--tables, ...).
    """
    from .parameters import SCHEMES

    levels = argparse_type(check_int, "--levels", 0)
    p = sub.add_parser("classify", parents=[common], help="classify the extraordinary vertices of a mesh")
    add_mesh_options(p)
    p.add_argument("--scheme", choices=SCHEMES, default="bclss", help="table group to use (default bclss)")
    p.add_argument("--json", action="store_true", help="print every field as JSON (angles in radians)")
    p.set_defaults(func=_cmd_classify)

    p = sub.add_parser("correct", parents=[common],
                       help="correct hybrid vertices (local optimisation or symmetric S_{a,b})")
    add_mesh_options(p)
    p.add_argument("-o", "--output", required=True, help="output mesh file (format from its extension)")
    add_correction_options(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_correct)

    for name, helptext in (("figure", "Gauss curvature of the limit surface before/after correction (PNG)"),
                           ("demo", "classify and correct the bundled bunny; write meshes and figure")):
        p = sub.add_parser(name, parents=[common], help=helptext)
        if name == "figure":
            add_mesh_options(p)
        p.add_argument("-o", "--output", required=True,
                       help="output PNG" if name == "figure" else "output directory (created; files are replaced)")
        p.add_argument("--levels", type=levels, default=3,
                       help="subdivision levels of the drawn surface (default 3)")
        p.add_argument("--eps", type=argparse_type(check_positive, "--eps"), default=None,
                       help="symmetric: displacement tolerance (default: none)")
        p.add_argument("--view", type=_view, default=None,
                       help="view direction AZIM,ELEV in degrees (default: the model's front)")
        p.add_argument("--vertex", type=argparse_type(check_int, "--vertex", 0), default=None,
                       help="zoom on this corrected vertex (default: a few of the corrected vertices)")
        p.set_defaults(func=_cmd_figure if name == "figure" else _cmd_demo)

    p = sub.add_parser("figure3", parents=[common],
                       help="the paper's Figure 3: valence 5 and 7 with overlapping 1-rings, before/after "
                            "the local optimisation (PNG)")
    p.add_argument("-o", "--output", required=True, help="output PNG")
    p.add_argument("--levels", type=levels, default=4, help="subdivision levels of the drawn surface (default 4)")
    p.set_defaults(func=_cmd_figure3)
