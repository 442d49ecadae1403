"""The ``bclss`` command: a thin layer over :mod:`bclss_runtime`.

Every subcommand is a function ``_cmd_<name>(args) -> int`` registered in
:func:`build_parser`. :class:`~bclss_runtime.errors.BclssError` is caught in
:func:`main`, printed, and turned into exit status 2; anything else keeps its traceback.
"""

import argparse
import sys

from .errors import BclssError

__all__ = ["main", "build_parser"]


def _cmd_info(args):
    if args.mesh is None:
        from .table_file import load_tables

        tables = load_tables(args.tables)
        print(tables.summary())
        return 0
    from .mesh_info import mesh_summary  # provided by the mesh issue

    print(mesh_summary(args.mesh))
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
