"""The ``bclss batch`` subcommand (registered by :mod:`.cli`): many meshes at once.

``bclss batch INPUT... -o OUTDIR`` runs :func:`bclss_runtime.batch.run_batch`: the
``correct`` options of ``bclss correct`` (or ``--task classify``), on a local Dask
cluster (``--workers N``, default one worker per core), on a running one
(``--scheduler ADDRESS``) or in this process (``--serial``). It prints the summary and
where the records are; the exit status is 0 when every mesh is done or skipped, 1 when
some failed (their records say why), 2 for a usage error before any work.
"""

import json
import sys

from .parameters import (
    SCHEMES,
    argparse_type,
    check_int,
)

__all__ = ["add_batch_command", "batch_options"]

_SYMMETRIC_FLAGS = (("-a", "a"), ("-b", "b"), ("--eps", "eps"))
_CORRECT_FLAGS = (("--method", "method"), ("--target", "target"), ("--bounds", "bounds"),
                  ("--margin", "margin"), *_SYMMETRIC_FLAGS, ("--isolation-steps", "isolation_steps"))


def batch_options(args):
    """The task's keyword arguments from parsed ``bclss batch`` arguments.

    Returns
    -------
    options : dict
        For :func:`~bclss_runtime.correction.correct_mesh` (task ``correct``) or
        :func:`~bclss_runtime.classification.classify` (task ``classify``); flags left
        out are left out (the library's defaults apply).

    Raises
    ------
    ParameterError
        A flag of the other task or of the other correction method.
    """
    from .errors import ParameterError

    given = lambda pairs: [flag for flag, name in pairs if getattr(args, name) is not None]
    if args.task == "classify":
        bad = given(_CORRECT_FLAGS)
        if bad:
            raise ParameterError(f"{', '.join(bad)} applies to --task correct only")
        return {"scheme": args.scheme}
    if args.scheme is not None:
        raise ParameterError("--scheme applies to --task classify only (corrections use the BCLSS tables)")
    method = args.method or "optimize"
    if method == "optimize" and given(_SYMMETRIC_FLAGS):
        raise ParameterError(f"{', '.join(given(_SYMMETRIC_FLAGS))} applies to --method symmetric only (optimize "
                             "keeps the limit points and tangent planes and takes no tolerance)")
    if method == "symmetric" and args.isolation_steps is not None:
        raise ParameterError("--isolation-steps applies to --method optimize only")
    return {name: getattr(args, name) for _, name in _CORRECT_FLAGS} | {"method": method,
                                                                       "max_faces": args.max_faces}


def _cmd_batch(args):
    from .batch import run_batch
    from .batch_records import RECORDS_CSV, RECORDS_JSONL, format_summary, summarize

    records = run_batch(args.inputs, args.output, task=args.task, options=batch_options(args), tables=args.tables,
                        workers=args.workers, scheduler=args.scheduler, serial=args.serial, force=args.force,
                        progress=not args.quiet)
    summary = summarize(records)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_summary(summary, args.task))
        print(f"records: {args.output}/{RECORDS_JSONL}, {args.output}/{RECORDS_CSV}")
        for r in records:
            if r["status"] == "failed":
                print(f"  failed: {r['input']}: {r['error_class']}: {r['error_message']}", file=sys.stderr)
    return 1 if summary["failed"] else 0


def add_batch_command(sub, common):
    """Register ``batch`` on an argparse subparsers object.

    ``common`` is the parent parser with the options every command shares (--tables,
    --max-faces).
    """
    from .batch import MESH_EXTENSIONS, TASKS

    p = sub.add_parser("batch", parents=[common],
                       help="classify or correct many mesh files, on this machine or a Dask cluster")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help=f"mesh files, directories (searched recursively for {' '.join(MESH_EXTENSIONS)}) or "
                        "glob patterns (quote them: 'lib/**/*.obj')")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="output directory: corrected meshes under the inputs' names, bclss-batch.jsonl and "
                        "bclss-batch.csv (one record per input)")
    p.add_argument("--task", choices=TASKS, default="correct",
                   help="correct (default): write corrected meshes; classify: records only")
    from .correction_commands import add_correction_options

    add_correction_options(p, unset=True)  # None: tells which were given (batch_options)
    p.add_argument("--scheme", choices=SCHEMES, default=None, help="classify: table group (default bclss)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=argparse_type(check_int, "--workers", 1), default=None, metavar="N",
                       help="local Dask cluster of N worker processes (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="running Dask scheduler, e.g. tcp://HOST:8786 (workers must see the same paths)")
    where.add_argument("--serial", action="store_true", help="one mesh after the other in this process, no Dask")
    p.add_argument("--force", action="store_true", help="redo inputs an earlier run into OUTDIR has done")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_batch)
