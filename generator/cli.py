"""The ``bclss-tables`` command: generate the table file, reproduce Table 1, draw charts.

Thin layer over the generator modules. Argument errors and :class:`BclssError` exit
with status 2 before any file is touched; a write that fails (disk full, ...) exits with
status 1 naming the target file; so does a closed standard output (``| head``), quietly.
``bclss-tables chart`` reads the tables and draws with :mod:`bclss_runtime.chart_figure`
(matplotlib only; sympy is imported only with ``--from-scratch``).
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


def check_output(path, suffixes=None, create_parents=True):
    """Refuse an output path that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
    suffixes : sequence of str, optional
        Accepted suffixes (lower case, with the dot).
    create_parents : bool
        The writer creates missing folders (True), or the folder must exist (False).

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    UsageError
        ``path`` is a folder, has an unsupported suffix, its folder is missing (when
        ``create_parents`` is False) or not a folder, or cannot be written into.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path} is a folder, not a file")
    if suffixes and path.suffix.lower() not in suffixes:
        raise UsageError(f"{path}: unsupported file type {path.suffix!r}; use one of {', '.join(suffixes)}")
    parent = path.absolute().parent
    if not create_parents and not parent.exists():
        raise UsageError(f"{path}: folder {parent} does not exist")
    while not parent.exists():  # the writer creates missing folders
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{path}: {parent} is not a folder")
    if os.statvfs(parent).f_flag & os.ST_RDONLY:
        raise UsageError(f"{path}: cannot write into {parent} (read-only file system)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{path}: cannot write into {parent} (no write permission)")
    return path


def _write_failed(target, exc):
    """Report a failed write naming the target (never the writer's temporary file)."""
    errno = getattr(exc, "errno", None)
    reason = os.strerror(errno) if errno else "the write failed"
    print(f"bclss-tables: error: cannot write {target}: {reason}", file=sys.stderr)
    return 1


def _cmd_generate(args):
    from .build_tables import build_datasets
    from .table_writer import write_tables

    valences = parse_valences(args.valence)
    out = check_output(args.output, (".h5", ".hdf5")) if args.output else default_output()
    if args.certify and (args.no_charts or args.scheduler):
        raise UsageError("--certify needs the charts and a local run (not with --no-charts or --scheduler)")
    command = _command(args, drop=("--certify",))  # its steps follow, each recorded as run alone
    t0 = time.perf_counter()
    if args.scheduler:
        from .distributed import build_datasets_distributed

        datasets, extra = build_datasets_distributed(valences, charts=not args.no_charts, progress=not args.quiet,
                                                     scheduler=args.scheduler)
    else:
        if args.workers is not None and args.workers < 1:
            raise UsageError(f"--workers must be >= 1, got {args.workers}")
        datasets, extra = build_datasets(valences, charts=not args.no_charts, progress=not args.quiet,
                                         workers=args.workers)
    try:
        digest = write_tables(out, datasets, command, extra_attrs=extra)
    except (OSError, RuntimeError) as exc:  # h5py reports a failed write on close as RuntimeError
        return _write_failed(out, exc)
    print(f"wrote {out} ({len(datasets)} datasets, valences {valences[0]}..{valences[-1]}, "
          f"{time.perf_counter() - t0:.1f} s, digest {digest[:16]})")
    if not args.certify:
        return 0
    # the shipped file's other two steps, each recorded in the file's command as if run alone
    proven = [n for n in valences if n >= 5 and n != 6]
    if not proven:
        return 0
    where = ["--tables", os.fspath(args.output)] if args.output else []
    workers = ["--workers", str(args.workers or os.cpu_count() or 1)]
    status = main(["certify", "--valence", _ranges(proven).replace(" ", ""), "--scheme", "both", "--loop-bounds"]
                  + workers + where)
    cells = [n for n in proven if n <= 24]
    if status or not cells:
        return status
    return main(["certify-cells", "--valence", _ranges(cells).replace(" ", "")] + workers + where)


def _command(args, drop=()):
    """The command line as run (recorded in the table file), without the arguments ``drop``."""
    return "bclss-tables " + " ".join(shlex.quote(a) for a in args.argv if a not in drop)


def _certify_target(args):
    """The table file ``certify`` / ``certify-cells`` add to, checked and loaded before any work."""
    from bclss_runtime.table_file import load_tables

    out = check_output(args.tables, (".h5", ".hdf5")) if args.tables else default_output()
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    return out, load_tables(out)  # refuses a damaged file


def _store(out, args, datasets, groups, what, t0, c0):
    """Write ``datasets`` into ``out`` in place of the digest ``groups``; report it."""
    from .certificate_tables import rewrite_with

    try:
        digest = rewrite_with(out, datasets, _command(args), groups=groups)
    except (OSError, RuntimeError) as exc:
        return _write_failed(out, exc)
    print(f"wrote {len(datasets)} {what} datasets to {out} ({time.perf_counter() - t0:.1f} s wall, "
          f"{time.process_time() - c0:.1f} s CPU in this process, digest {digest[:16]})")
    return 0


def _cmd_certify(args):
    from .certificate_tables import GROUP, certify_datasets

    valences = [n for n in parse_valences(args.valence, minimum=5) if n != 6]
    if not valences:  # else the file's certificates would be replaced by none
        raise UsageError("--valence: n = 6 is regular and has no shape chart")
    out, tables = _certify_target(args)
    schemes = ("bclss", "loop") if args.scheme == "both" else (args.scheme,)
    t0, c0 = time.perf_counter(), time.process_time()
    bounds = ("bclss", "loop") if args.loop_bounds else ("bclss",)
    datasets = certify_datasets(valences, schemes, tables.path, workers=args.workers, bounds=bounds, log=print)
    return _store(out, args, datasets, (GROUP,), "certificate", t0, c0)


def _cmd_certify_cells(args):
    from bclss_runtime.cell_bounds import BOUNDS_GROUP, PROOFS_GROUP

    from .cell_certificates import certify_cell_datasets

    valences = [n for n in parse_valences(args.valence, minimum=5) if n != 6]
    if not valences:
        raise UsageError("--valence: n = 6 is regular and has no shape chart")
    out, tables = _certify_target(args)
    missing = [n for n in valences if n not in tables.chart_valences("bclss")]
    if missing:
        raise UsageError(f"--valence: {out} has no BCLSS chart for n = {_ranges(missing)}")
    t0, c0 = time.perf_counter(), time.process_time()
    datasets = certify_cell_datasets(valences, tables.path, workers=args.workers, log=print)
    return _store(out, args, datasets, (BOUNDS_GROUP, PROOFS_GROUP), "cell-certificate", t0, c0)


def _cmd_verify_certificates(args):
    from bclss_runtime.table_file import load_tables

    from .cell_certificates import verify_cell_certificates
    from .certificate_tables import verify_certificates
    from .certificates import CertificateError

    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    tables = load_tables(args.tables)
    t0, w0 = time.process_time(), time.perf_counter()
    log = (lambda s: None) if args.quiet else print
    try:
        count = verify_certificates(tables, log=log)
        cells = verify_cell_certificates(tables, log=log, workers=args.workers)
    except CertificateError as exc:
        print(f"bclss-tables: certificate REJECTED: {exc}", file=sys.stderr)
        return 1
    if count == 0 and cells == 0:
        print(f"bclss-tables: {tables.path} holds no certificates (run bclss-tables certify)", file=sys.stderr)
        return 1
    also = f"; {cells} cell bounds verified too" if cells else ""
    print(f"{count} certified claims verified in {tables.path} ({time.perf_counter() - w0:.1f} s wall, "
          f"{time.process_time() - t0:.1f} s CPU in this process{also})")
    return 0


def _cmd_table1(args):
    from .table1 import format_table1, table1_from_scratch, table1_from_tables

    t0 = time.perf_counter()
    if args.certified:
        from bclss_runtime.table_file import load_tables

        from .table1 import format_certified_table1

        print(format_certified_table1(load_tables(args.tables)))
        return 0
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


class _FreshCharts:
    """Charts computed now by the generator, read like a table file: ``get(n, scheme, name)``."""

    def __init__(self):
        self._charts = {}

    def get(self, n, scheme, name):
        if (n, scheme) not in self._charts:
            from .chart_tables import K_MAIN
            from .shape_chart import valence_chart

            self._charts[n, scheme] = valence_chart(n, scheme, k=K_MAIN)
        return getattr(self._charts[n, scheme], name)


def _cmd_chart(args):
    # bclss_runtime.chart_figure imports matplotlib only when drawing; no sympy unless --from-scratch
    from bclss_runtime.chart_figure import IMAGE_SUFFIXES, write_chart_figure

    valences = parse_valences(args.valence, minimum=5)
    out = check_output(args.output, IMAGE_SUFFIXES, create_parents=False)
    valences = [n for n in valences if n != 6]  # a range such as 5-14 skips the regular valence
    if not valences:
        raise UsageError("--valence: n = 6 is regular and has no shape chart")
    if args.from_scratch:
        source = _FreshCharts()
    else:
        from bclss_runtime.table_file import load_tables

        source = load_tables(args.tables)
    try:
        width, height = write_chart_figure(source, valences, out, scheme=args.scheme, dpi=args.dpi)
    except OSError as exc:
        return _write_failed(out, exc)
    if out.suffix.lower() in _VECTOR_SUFFIXES:
        size = f"{width / args.dpi:g} x {height / args.dpi:g} in"
    else:
        size = f"{width} x {height} px"
    print(f"wrote {out} ({size}; {args.scheme} charts of valence {_ranges(valences)})")
    return 0


_VECTOR_SUFFIXES = (".pdf", ".svg", ".eps", ".ps")


def _ranges(values):
    """Sorted valences as text: ``[5, 7, 8, 9]`` -> ``"5, 7-9"``."""
    runs = [[values[0], values[0]]]
    for v in values[1:]:
        if v == runs[-1][1] + 1:
            runs[-1][1] = v
        else:
            runs.append([v, v])
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs)


def _dpi(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 20 <= value <= 600:  # 600 dpi: 12k x 14k pixels for all 59 charts
        raise argparse.ArgumentTypeError(f"{text} outside 20..600")
    return value


def _version():
    import bclss_runtime
    from bclss_runtime.table_file import FORMAT_VERSION

    v = getattr(bclss_runtime, "__version__", None)  # the package's own constant, as `bclss --version`
    if v is None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("bclss")
        except PackageNotFoundError:  # running from a checkout that is not installed
            v = "(not installed)"
    return f"bclss-tables {v} (writes table format_version {FORMAT_VERSION})"


def build_parser():
    parser = argparse.ArgumentParser(prog="bclss-tables", description="Generate the bclss tables.")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write the HDF5 table file")
    g.add_argument("--valence", default="3-64", help="valences, e.g. 3-64 or 5,7-14 (default 3-64)")
    g.add_argument("-o", "--output", default=None, help="output file (default tables/bclss_tables.h5)")
    g.add_argument("--no-charts", action="store_true", help="eigen part only")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--certify", action="store_true",
                   help="then prove and store the certificates as the shipped file has them: certify --scheme "
                        "both --loop-bounds and certify-cells, with the same workers (about 15 minutes in all)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: the cores)")
    where.add_argument("--scheduler", default=None,
                       help="address of a running Dask scheduler (tcp://HOST:8786): one task per valence "
                            "on its workers (needs bclss[distributed]); the file's digest equals a local run's")
    g.set_defaults(func=_cmd_generate)
    t = sub.add_parser("table1", help="reproduce the paper's Table 1 (r_min / r_max, n = 5, 7..14)")
    t.add_argument("--from-tables", action="store_true", help="read the shipped tables instead (fast)")
    t.add_argument("--tables", default=None, help="table file for --from-tables (default: embedded)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--certified", action="store_true",
                   help="print the proven enclosures stored by bclss-tables certify beside the paper")
    t.set_defaults(func=_cmd_table1)
    k = sub.add_parser("certify", help="prove r_min / r_max (n = 5, 7..24, where not 0 or 1), regularity, "
                                       "structure and the monotone-row flags; store the certificates in the table file")
    k.add_argument("--valence", default="5-64", help="valences (default 5-64; enclosures for 5..24 only; the file's "
                                                     "certificates are replaced, so give them all)")
    k.add_argument("--scheme", choices=("bclss", "loop", "both"), default="both")
    k.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    k.add_argument("--loop-bounds", action="store_true",
                   help="also enclose Loop's r_min / r_max (default: Loop gets regularity and structure only)")
    k.add_argument("--tables", default=None, help="table file to add them to (default tables/bclss_tables.h5)")
    k.set_defaults(func=_cmd_certify)
    kc = sub.add_parser("certify-cells", help="prove per-cell chart boundaries (lower bounds of r_lo, upper "
                                              "bounds of r_hi per theta cell); store them in the table file")
    kc.add_argument("--valence", default="5,7-24",
                    help="BCLSS valences (default 5,7-24: where r_lo or r_hi is not trivial)")
    kc.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    kc.add_argument("--tables", default=None, help="table file to add them to (default tables/bclss_tables.h5)")
    kc.set_defaults(func=_cmd_certify_cells)
    vc = sub.add_parser("verify-certificates", help="re-prove every stored certificate (no search)")
    vc.add_argument("--tables", default=None, help="table file (default: embedded)")
    vc.add_argument("--quiet", action="store_true", help="summary line only")
    vc.add_argument("--workers", type=int, default=1,
                    help="processes for the cell certificates, one valence each (default 1)")
    vc.set_defaults(func=_cmd_verify_certificates)
    c = sub.add_parser("chart", help="draw shape charts (polar: radius r, angle theta)")
    c.add_argument("--valence", required=True,
                   help="valence, range or list, e.g. 7, 5-14 or 5,7-14 (one valence: large chart with r_lo, r_hi)")
    c.add_argument("-o", "--output", required=True, help="image file (.png, .pdf, .svg, ...)")
    c.add_argument("--dpi", type=_dpi, default=120, help="resolution in dots per inch, 20..600 (default 120)")
    c.add_argument("--scheme", choices=("bclss", "loop"), default="bclss")
    c.add_argument("--from-scratch", action="store_true", help="recompute instead of reading the tables")
    c.add_argument("--tables", default=None, help="table file (default: embedded)")
    c.set_defaults(func=_cmd_chart)
    return parser



def main(argv=None):
    """Entry point of ``bclss-tables``; returns the exit status.

    Notes
    -----
    Exit status 2: bad arguments or input (:class:`BclssError`); 1: a failed write, or
    standard output closed early (``bclss-tables table1 | head -1``: no traceback).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.argv = argv
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at exit
        return status
    except BclssError as exc:
        print(f"bclss-tables: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away; point stdout at devnull so the flush at exit stays quiet
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # stdout is not a real file (e.g. captured)
            pass
        return 1
    except KeyboardInterrupt:
        print("bclss-tables: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
