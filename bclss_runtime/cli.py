"""The ``bclss`` command: a thin layer over :mod:`bclss_runtime`.

Every subcommand is a function ``_cmd_<name>(args) -> int`` registered in
:func:`build_parser`. :class:`~bclss_runtime.errors.BclssError` is caught in
:func:`main`, printed, and turned into exit status 2; anything else keeps its traceback.
"""

import argparse
import sys

from .correction_commands import non_negative_int
from .errors import BclssError

__all__ = ["main", "build_parser"]


def _cmd_info(args):
    if args.mesh is None:
        from .table_file import load_tables

        tables = load_tables(args.tables)
        print(tables.summary())
        return 0
    from .mesh_info import mesh_summary

    print(mesh_summary(args.mesh))
    return 0


def _cmd_subdivide(args):
    from .mesh_io import read_mesh, write_mesh
    from .subdivision import subdivide

    V, F = read_mesh(args.mesh)
    V, F = subdivide(V, F, levels=args.levels, scheme=args.scheme)
    write_mesh(args.output, V, F)
    print(f"{args.output}: {V.shape[0]} vertices, {F.shape[0]} faces "
          f"({args.scheme}, {args.levels} level{'s' if args.levels != 1 else ''})")
    return 0


def build_parser():
    """Return the argparse parser of ``bclss``."""
    parser = argparse.ArgumentParser(
        prog="bclss",
        description="Loop / BCLSS subdivision with curvature control (Ginkel & Umlauf 2006).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="summarise the loaded tables, or a mesh file")
    p.add_argument("mesh", nargs="?", default=None, help="mesh file (OBJ/PLY/OFF/STL); omit for the tables")
    p.add_argument("--tables", default=None, help="table file (default: the embedded one)")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("subdivide", help="subdivide a mesh file (OBJ/PLY/OFF/STL)")
    p.add_argument("mesh", help="input mesh file")
    p.add_argument("-o", "--output", required=True, help="output mesh file (format from its extension)")
    p.add_argument("--levels", type=non_negative_int, default=1, help="number of subdivision steps (default 1)")
    p.add_argument("--scheme", choices=("bclss", "loop"), default="bclss",
                   help="bclss (default) or loop (Loop 1987 weights)")
    p.set_defaults(func=_cmd_subdivide)

    from .correction_commands import add_correction_commands  # classify, correct, figure, demo

    add_correction_commands(sub)
    return parser


def main(argv=None):
    """Entry point of ``bclss``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BclssError as exc:
        print(f"bclss: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
