"""The ``bclss classify / correct / figure / demo`` subcommands (registered by :mod:`.cli`)."""

import json
import os
from typing import NamedTuple

import numpy as np

from .errors import ParameterError

__all__ = ["add_correction_commands", "correct_mesh", "classification_rows"]

_METHODS = ("symmetric", "optimize")


def classification_rows(cls):
    """List of dicts (one per vertex) of a Classification, JSON-ready."""
    out = []
    for i in range(len(cls)):
        def f(x):
            return None if not np.isfinite(x) else float(x)

        out.append({
            "vertex": int(cls.vertex[i]), "valence": int(cls.valence[i]),
            "class": str(cls.names[i]), "r": f(cls.r[i]), "theta": f(cls.theta[i]),
            "margin": f(cls.margin[i]), "level": int(cls.level[i]),
            "exact_at_level0": bool(cls.exact_at_level0[i]), "note": str(cls.note[i]),
        })
    return out


def _corrections(mesh, tables, eps):
    """Both methods on one mesh: dict method -> result (eps goes to symmetric only)."""
    from .correction import correct_mesh

    return {m: correct_mesh(mesh, method=m, tables=tables, eps=eps if m == "symmetric" else None)
            for m in _METHODS}


def _hybrid_count(result):
    """Hybrid vertices before and after a correction, counted exactly (docs/classification.md)."""
    from .classification import HYBRID

    before = result.classification if result.method == "symmetric" else result.before
    return int((before.code == HYBRID).sum()), int((result.after.code == HYBRID).sum())


def _cmd_classify(args):
    from .classification import classify
    from .mesh_io import read_mesh
    from .table_file import load_tables

    V, F = read_mesh(args.mesh)
    cls = classify(V, F, load_tables(args.tables))
    if args.json:
        print(json.dumps({"counts": cls.counts(), "vertices": classification_rows(cls)}, indent=1))
        return 0
    print(f"{'vertex':>7} {'n':>3} {'class':<12} {'r':>8} {'theta':>8} {'margin':>9} lvl note")
    for row in classification_rows(cls):
        def g(x, w=8):
            return f"{'-':>{w}}" if x is None else f"{x:{w}.4f}"

        print(f"{row['vertex']:>7} {row['valence']:>3} {row['class']:<12} {g(row['r'])} "
              f"{g(row['theta'])} {g(row['margin'], 9)} {row['level']:>3} {row['note']}")
    print("counts: " + ", ".join(f"{k} {v}" for k, v in cls.counts().items()))
    return 0


def _cmd_correct(args):
    from .mesh_io import read_mesh, write_mesh
    from .table_file import load_tables

    if args.method == "optimize" and args.eps is not None:  # checked before the mesh is read
        raise ParameterError("--eps applies to --method symmetric only (optimize keeps the limit points "
                             "and takes no tolerance)")
    V, F = read_mesh(args.mesh)
    c = correct_mesh(V, F, args.method, args.eps, load_tables(args.tables))
    write_mesh(args.output, c.V, c.F)
    print(f"{args.output}: {c.V.shape[0]} vertices, {c.F.shape[0]} faces; {c.summary}")
    return 0


def _figure(V, F, path, levels, corrected):
    """Draw before / after panels; ``corrected`` from :func:`_corrections`."""
    from .curvature_figure import curvature_figure, limit_curvature

    panels = [("BCLSS limit surface (before)",) + limit_curvature(V, F, levels) + (np.zeros(0, np.int64),)]
    for method, c in corrected.items():
        L, Fk, K = limit_curvature(c.V, c.F, max(levels - c.level, 0))
        panels.append((f"after {method}", L, Fk, K, c.vertex))
    curvature_figure(panels, path)


def _cmd_figure(args):
    from .mesh_io import read_mesh
    from .table_file import load_tables

    V, F = read_mesh(args.mesh)
    _figure(V, F, args.output, args.levels, _corrections(V, F, load_tables(args.tables), args.eps))
    print(f"{args.output}: Gauss curvature before / after symmetric / after optimize")
    return 0


def _cmd_demo(args):
    from .bundled import bundled_mesh
    from .mesh_io import write_mesh
    from .table_file import load_tables

    tables = load_tables(args.tables)
    os.makedirs(args.output, exist_ok=True)
    V, F = bundled_mesh("bunny")
    print(f"bundled bunny: {V.shape[0]} vertices, {F.shape[0]} faces")
    print(f"hybrid vertices before: {_hybrid_count(V, F, tables)}")
    corrected = _corrections(V, F, tables, args.eps)
    for method, c in corrected.items():
        out = os.path.join(args.output, f"bunny_{method}.obj")
        write_mesh(out, c.V, c.F)
        print(f"{c.summary}\n  -> {out}; hybrid vertices after {method}: {_hybrid_count(c.V, c.F, tables)}")
    fig = os.path.join(args.output, "bunny_curvature.png")
    _figure(V, F, fig, args.levels, corrected)
    print(f"figure: {fig}")
    return 0


def non_negative_int(text):
    """argparse type: an integer >= 0 (subdivision levels)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text):
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def add_correction_commands(sub):
    """Register classify, correct, figure and demo on an argparse subparsers object."""
    tables_help = "table file (default: the embedded one)"
    p = sub.add_parser("classify", help="classify the extraordinary vertices of a mesh")
    p.add_argument("mesh", help="input mesh file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--tables", default=None, help=tables_help)
    p.set_defaults(func=_cmd_classify)

    p = sub.add_parser("correct", help="correct hybrid vertices (symmetric S_{a,b} or local optimisation)")
    p.add_argument("mesh", help="input mesh file")
    p.add_argument("-o", "--output", required=True, help="output mesh file")
    p.add_argument("--method", choices=_METHODS, default="optimize")
    p.add_argument("--eps", type=_positive_float, default=None,
                   help="--method symmetric only: tolerance on the limit-point displacement (chooses a)")
    p.add_argument("--tables", default=None, help=tables_help)
    p.set_defaults(func=_cmd_correct)

    for name, helptext in (("figure", "Gauss curvature of the limit surface before/after correction (PNG)"),
                           ("demo", "classify and correct the bundled bunny; write meshes and figure")):
        p = sub.add_parser(name, help=helptext)
        if name == "figure":
            p.add_argument("mesh", help="input mesh file")
        p.add_argument("-o", "--output", required=True,
                       help="output PNG" if name == "figure" else "output directory")
        p.add_argument("--levels", type=non_negative_int, default=3,
                       help="subdivision levels of the drawn surface (default 3)")
        p.add_argument("--eps", type=_positive_float, default=None, help="symmetric: displacement tolerance")
        p.add_argument("--tables", default=None, help=tables_help)
        p.set_defaults(func=_cmd_figure if name == "figure" else _cmd_demo)
