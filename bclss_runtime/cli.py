"""The ``bclss`` command: a thin layer over :mod:`bclss_runtime`.

Every subcommand is a function ``_cmd_<name>(args) -> int`` registered in
:func:`build_parser`. :class:`~bclss_runtime.errors.BclssError` (bad mesh, bad table
file, bad argument, unusable output path, missing optional package) is caught in
:func:`main`, printed, and turned into exit status 2; anything else keeps its traceback.
A closed standard output (``bclss info | head``) ends the command quietly.
"""

import argparse
import os
import sys

from .errors import BclssError

__all__ = ["main", "build_parser"]


def _cmd_info(args):
    if args.mesh is None:
        from .parameters import resolve_tables

        print(resolve_tables(args.tables).summary())
        return 0
    from .correction_commands import _read
    from .mesh_info import connectivity_summary

    mesh = _read(args)
    print(f"mesh: {os.fspath(args.mesh)}\n" + connectivity_summary(mesh.connectivity))
    return 0


def _cmd_subdivide(args):
    from .correction_commands import _read
    from .mesh_io import check_mesh_output, write_mesh
    from .parameters import check_output_size
    from .subdivision import subdivide

    check_mesh_output(args.output)
    mesh = _read(args)
    check_output_size(mesh.n_faces, args.levels, args.max_faces)
    V, F = subdivide(mesh, levels=args.levels, scheme=args.scheme, max_faces=args.max_faces)
    write_mesh(args.output, V, F, validate=False)
    print(f"{args.output}: {V.shape[0]} vertices, {F.shape[0]} faces "
          f"({args.scheme}, {args.levels} level{'s' if args.levels != 1 else ''})")
    return 0


def build_parser():
    """Return the argparse parser of ``bclss``."""
    from . import __version__
    from .correction_commands import add_correction_commands, add_mesh_options
    from .parameters import MAX_FACES, SCHEMES, argparse_type, check_int

    parser = argparse.ArgumentParser(
        prog="bclss",
        description="Loop / BCLSS subdivision with curvature control (Ginkel & Umlauf 2006).",
    )
    parser.add_argument("--version", action="version", version=f"bclss {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--tables", default=None, help="table file (default: the embedded one)")
    common.add_argument("--max-faces", type=argparse_type(check_int, "--max-faces", 1), default=None,
                        help=f"refuse to refine beyond this many faces (default {MAX_FACES:,})")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", parents=[common], help="summarise the loaded tables, or a mesh file")
    p.add_argument("mesh", nargs="?", default=None, help="mesh file (OBJ/PLY/OFF/STL); omit for the tables")
    p.add_argument("--triangulate", action="store_true", help="fan-triangulate polygons")
    p.add_argument("--drop-unreferenced", action="store_true", help="drop vertices no face uses")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("subdivide", parents=[common], help="subdivide a mesh file (OBJ/PLY/OFF/STL)")
    add_mesh_options(p)
    p.add_argument("-o", "--output", required=True, help="output mesh file (format from its extension)")
    p.add_argument("--levels", type=argparse_type(check_int, "--levels", 0), default=1,
                   help="number of subdivision steps (default 1)")
    p.add_argument("--scheme", choices=SCHEMES, default="bclss",
                   help="bclss (default) or loop (Loop 1987 weights)")
    p.set_defaults(func=_cmd_subdivide)

    add_correction_commands(sub, common)
    from .evaluation_command import add_evaluate_command

    add_evaluate_command(sub, common)
    from .batch_commands import add_batch_command

    add_batch_command(sub, common)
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
    except BrokenPipeError:  # the reader of our output went away (| head)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
