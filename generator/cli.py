"""The ``bclss-tables`` command: generate the table file, reproduce Table 1, draw charts.

Thin layer over the generator modules. Argument errors and :class:`BclssError` exit
with status 2 before any file is touched.
"""

import argparse
import shlex
import sys
import time
from pathlib import Path

from bclss_runtime.errors import BclssError

__all__ = ["main", "parse_valences", "default_output"]

MIN_VALENCE, MAX_VALENCE = 3, 512


class UsageError(BclssError, ValueError):
    """A command-line argument is malformed."""


def parse_valences(text, minimum=MIN_VALENCE):
    """Parse ``"7"``, ``"3-64"`` or ``"5,7-14"`` into a sorted list of valences.

    Raises
    ------
    UsageError
        Malformed text, an empty or reversed range, or a valence below ``minimum``.
    """
    out = set()
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise UsageError(f"--valence: {part!r} is not a valence or range like 3-64") from None
        if b < a:
            raise UsageError(f"--valence: range {part!r} is empty (start > end)")
        if a < minimum or b > MAX_VALENCE:
            raise UsageError(f"--valence: {part!r} outside {minimum}..{MAX_VALENCE}")
        out.update(range(a, b + 1))
    return sorted(out)


def default_output():
    """tables/bclss_tables.h5 of the source checkout this generator runs from."""
    root = Path(__file__).resolve().parent.parent
    if (root / "tables" / "SCHEMA.md").is_file():
        return root / "tables" / "bclss_tables.h5"
    raise UsageError("not running from a source checkout: give the output file with -o")


def _cmd_generate(args):
    from .build_tables import build_datasets
    from .table_writer import write_tables

    valences = parse_valences(args.valence)
    out = Path(args.output) if args.output else default_output()
    command = "bclss-tables " + " ".join(shlex.quote(a) for a in args.argv)
    t0 = time.perf_counter()
    datasets, extra = build_datasets(valences, charts=not args.no_charts, progress=not args.quiet)
    digest = write_tables(out, datasets, command, extra_attrs=extra)
    print(f"wrote {out} ({len(datasets)} datasets, valences {valences[0]}..{valences[-1]}, "
          f"{time.perf_counter() - t0:.1f} s, digest {digest[:16]})")
    return 0


def build_parser():
    parser = argparse.ArgumentParser(prog="bclss-tables", description="Generate the bclss tables.")
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write the HDF5 table file")
    g.add_argument("--valence", default="3-64", help="valences, e.g. 3-64 or 5,7-14 (default 3-64)")
    g.add_argument("-o", "--output", default=None, help="output file (default tables/bclss_tables.h5)")
    g.add_argument("--no-charts", action="store_true", help="eigen part only")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_generate)
    return parser



def main(argv=None):
    """Entry point of ``bclss-tables``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args) or 0)
    except BclssError as exc:
        print(f"bclss-tables: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
