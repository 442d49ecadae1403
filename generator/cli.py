"""The ``bclss-tables`` command: generate the table file, reproduce Table 1, draw charts.

Thin layer over the generator modules. Argument errors and :class:`BclssError` exit
with status 2 before any file is touched.
"""

import argparse
import os
import shlex
import sys
import time
from pathlib import Path

from bclss_runtime.errors import BclssError, UsageError

__all__ = ["main", "parse_valences", "default_output"]

MIN_VALENCE, MAX_VALENCE = 3, 512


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


_IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


def check_output(path, suffixes=None):
    """Refuse an output path that cannot be written, before any work is done.

    Raises
    ------
    UsageError
        Unsupported suffix, or no writable folder to create the file in.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise UsageError(f"{path}: unsupported file type {path.suffix!r}; use one of {', '.join(suffixes)}")
    if path.is_dir():
        raise UsageError(f"{path} is a folder, not a file")
    parent = path.resolve().parent
    while not parent.exists():  # the writer creates missing folders
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise UsageError(f"{path}: cannot write into {parent}")
    return path


def _cmd_generate(args):
    from .build_tables import build_datasets
    from .table_writer import write_tables

    valences = parse_valences(args.valence)
    out = check_output(args.output, (".h5", ".hdf5")) if args.output else default_output()
    command = "bclss-tables " + " ".join(shlex.quote(a) for a in args.argv)
    t0 = time.perf_counter()
    datasets, extra = build_datasets(valences, charts=not args.no_charts, progress=not args.quiet)
    digest = write_tables(out, datasets, command, extra_attrs=extra)
    print(f"wrote {out} ({len(datasets)} datasets, valences {valences[0]}..{valences[-1]}, "
          f"{time.perf_counter() - t0:.1f} s, digest {digest[:16]})")
    return 0


def _cmd_table1(args):
    from .table1 import format_table1, table1_from_scratch, table1_from_tables

    t0 = time.perf_counter()
    if args.from_tables:
        from bclss_runtime.table_file import load_tables

        tables = load_tables(args.tables)
        rows = table1_from_tables(tables)
        source = f"read from {tables.path}"
    else:
        rows = table1_from_scratch(progress=not args.quiet)
        source = "recomputed from scratch (stencils -> eigenstructure -> eigenfunctions -> charts)"
    print(f"Table 1 of Ginkel & Umlauf (2006), BCLSS bounds, {source}:")
    print(format_table1(rows))
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


def _cmd_chart(args):
    from bclss_runtime.table_file import load_tables

    from .chart_plot import plot_charts
    from .chart_tables import CHART_VALENCES

    valences = parse_valences(args.valence, minimum=5)
    check_output(args.output, _IMAGE_SUFFIXES)
    if valences == [6]:
        raise UsageError("--valence: n = 6 is regular and has no shape chart")
    valences = CHART_VALENCES(valences)  # a range such as 5-14 skips the regular valence
    charts = []
    if args.from_scratch:
        from .shape_chart import valence_chart

        for n in valences:
            c = valence_chart(n, args.scheme)
            charts.append(dict(n=n, chart=c.chart, chart_r=c.chart_r, chart_theta=c.chart_theta,
                               r_min=c.r_min, r_max=c.r_max))
    else:
        tables = load_tables(args.tables)
        for n in valences:
            g = lambda name: tables.get(n, args.scheme, name)
            charts.append(dict(n=n, chart=g("chart"), chart_r=g("chart_r"), chart_theta=g("chart_theta"),
                               r_min=float(g("r_min")), r_max=float(g("r_max"))))
    plot_charts(charts, args.output, scheme=args.scheme)
    print(f"wrote {args.output}")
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
    t = sub.add_parser("table1", help="reproduce the paper's Table 1 (r_min / r_max, n = 5, 7..14)")
    t.add_argument("--from-tables", action="store_true", help="read the shipped tables instead (fast)")
    t.add_argument("--tables", default=None, help="table file for --from-tables (default: embedded)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_table1)
    c = sub.add_parser("chart", help="draw shape charts (polar: radius r, angle theta)")
    c.add_argument("--valence", required=True, help="valence or range, e.g. 7 or 5-14")
    c.add_argument("-o", "--output", required=True, help="image file (png, pdf, svg)")
    c.add_argument("--scheme", choices=("bclss", "loop"), default="bclss")
    c.add_argument("--from-scratch", action="store_true", help="recompute instead of reading the tables")
    c.add_argument("--tables", default=None, help="table file (default: embedded)")
    c.set_defaults(func=_cmd_chart)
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
