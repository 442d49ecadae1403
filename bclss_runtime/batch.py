"""Classify or correct many mesh files, in this process or on a Dask cluster.

:func:`run_batch` takes files, directories (searched recursively for ``.obj``, ``.ply``,
``.off`` and ``.stl`` files) and glob patterns, runs
:func:`~bclss_runtime.batch_task.run_job` on each mesh and writes the corrected meshes
under the output directory with the same names (a directory's files keep their path
below it), plus one record per input (:mod:`bclss_runtime.batch_records`).

Where it runs:

* ``serial=True``: one mesh after the other in this process, no Dask (also what runs,
  with a note on stderr, when Dask is not installed);
* ``workers=N``: a local Dask cluster of N single-threaded worker processes (default:
  one per core);
* ``scheduler=ADDRESS``: a running cluster (``dask scheduler`` and ``dask worker``
  processes). The workers must import the same bclss version with the same tables and
  see the input and output paths at the same place (a shared file system).

Faults: a bad mesh is a failed record, not the end of the batch. A worker that dies
mid-task (killed, out of memory) costs a re-run of its task on another worker: the Dask
scheduler re-runs the tasks of a lost worker, and records a task as failed
(``KilledWorker``) only after it has taken down ``distributed.scheduler.allowed-failures``
+ 1 workers (default 4). A second run of the same command skips the inputs whose record
says done with the same input hash, settings and output hash (``force=True`` redoes
them); records of an interrupted run are kept in a journal and count too.

The records and output meshes do not depend on where a mesh ran: the same bytes in and
the same settings give the same record (minus :data:`~bclss_runtime.batch_records.VOLATILE`
fields) and the same output bytes, serially, on a local cluster or on a remote one.
"""

import contextlib
import glob
import os
import sys
import uuid

from .batch_records import Journal, read_previous, write_records
from .batch_task import file_sha256, run_job
from .errors import OptionalDependencyError, ParameterError, UsageError, require
from .parameters import check_choice, check_int

__all__ = ["MESH_EXTENSIONS", "TASKS", "run_batch", "collect_inputs", "dask_client"]

MESH_EXTENSIONS = (".obj", ".ply", ".off", ".stl")
"""File extensions a directory or glob is searched for (any case)."""
TASKS = ("correct", "classify")
"""``correct``: write the corrected mesh; ``classify``: records only, no output mesh."""


def _is_mesh_file(name):
    return not os.path.basename(name).startswith(".") and os.path.splitext(name)[1].lower() in MESH_EXTENSIONS


def _inside(path, folder):
    return folder is not None and os.path.commonpath([path, folder]) == folder


def _scan(folder, skip):
    out = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and not _inside(os.path.join(root, d), skip))
        out += [os.path.join(root, f) for f in sorted(files) if _is_mesh_file(f)]
    return out


def _static_prefix(pattern):
    """The leading folders of a glob pattern that hold no wildcard."""
    parts, out = pattern.split(os.sep), []
    for part in parts[:-1]:
        if glob.has_magic(part):
            break
        out.append(part)
    if out == [""]:  # "/*.obj"
        return os.sep
    return os.sep.join(out) or "."


def collect_inputs(inputs, outdir=None):
    """The mesh files named by files, directories and glob patterns.

    Parameters
    ----------
    inputs : str, os.PathLike or sequence of them
    outdir : str, optional
        Files below it are not collected from directories and globs (a second run
        with the output directory inside an input directory does not read its outputs).

    Returns
    -------
    entries : list of (str, str)
        ``(absolute input path, output path relative to the output directory)`` in the
        order given: a file as ``basename``, a directory's files sorted with their path
        below the directory, a glob's matches sorted with their path below the pattern's
        fixed leading folders. Duplicates keep their first place. Hidden files and
        folders (names starting with ".") are not searched.

    Raises
    ------
    UsageError
        No inputs, a path that does not exist, a directory or glob without mesh files.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    inputs = [os.fspath(p) for p in inputs]
    if not inputs:
        raise UsageError("no inputs given")
    skip = os.path.abspath(outdir) if outdir is not None else None
    entries, seen = [], set()

    def add(path, base):
        path = os.path.abspath(path)
        if path not in seen:
            seen.add(path)
            entries.append((path, os.path.relpath(path, os.path.abspath(base)) if base else os.path.basename(path)))

    for arg in inputs:
        if os.path.isdir(arg):
            found = _scan(os.path.abspath(arg), skip)
            if not found:
                raise UsageError(f"{arg}: no mesh files ({', '.join(MESH_EXTENSIONS)}) in this directory")
            for f in found:
                add(f, arg)
        elif os.path.exists(arg):
            add(arg, None)
        elif glob.has_magic(arg):
            base = _static_prefix(arg)
            found = []
            for m in sorted(glob.glob(arg, recursive=True)):
                if os.path.isdir(m):
                    found += _scan(os.path.abspath(m), skip)
                elif _is_mesh_file(m) and not _inside(os.path.abspath(m), skip):
                    found.append(m)
            if not found:
                raise UsageError(f"{arg}: the pattern matches no mesh file ({', '.join(MESH_EXTENSIONS)})")
            for f in found:
                add(f, base)
        else:
            raise UsageError(f"{arg}: no such file or directory")
    return entries


def _probe_mesh():
    """The icosahedron (12 valence-5 vertices), outward oriented: a tiny mesh to check options on."""
    import numpy as np
    from scipy.spatial import ConvexHull

    g = (1 + 5**0.5) / 2
    V = np.array([(s1, s2 * g, 0) for s1 in (-1, 1) for s2 in (-1, 1)], dtype=float)
    V = np.concatenate([V, np.roll(V, 1, axis=1), np.roll(V, 2, axis=1)])
    F = ConvexHull(V).simplices.astype(np.int64)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = (n * V[F].mean(axis=1)).sum(axis=1) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F


def _check_options(task, options, tables):
    """Run the task once on the icosahedron: bad options fail here, before any file is touched."""
    if "tables" in options:
        raise ParameterError("give the table file as tables=, not in options")
    if task == "correct" and "max_faces" in options:  # the icosahedron's refinement says nothing about the inputs'
        check_int(options["max_faces"], "max_faces", 1)
        options = {k: v for k, v in options.items() if k != "max_faces"}
    V, F = _probe_mesh()
    try:
        if task == "classify":
            from .classification import classify

            classify(V, F, tables=tables, **options)
        else:
            from .correction import correct_mesh

            correct_mesh(V, F, tables=tables, **options)
    except TypeError as exc:
        raise ParameterError(f"an option does not apply to task {task!r}: {exc}") from None


def _tables_path(tables):
    from .table_file import Tables

    if tables is None:
        return None
    if isinstance(tables, Tables):
        tables = tables.path
    if not isinstance(tables, (str, os.PathLike)) or not os.path.isfile(tables):
        raise ParameterError(f"tables must be None or the path of a table file the workers can read, got {tables!r}")
    return os.path.abspath(tables)


def _worker_info(tables):
    """On a worker: its bclss version and the content digest of its tables (loads them once)."""
    from . import __version__
    from .table_file import load_tables

    return __version__, load_tables(tables).attrs.get("content_digest")


@contextlib.contextmanager
def dask_client(scheduler=None, workers=None):
    """A ``distributed.Client`` on a running scheduler or on a new local cluster.

    Parameters
    ----------
    scheduler : str or distributed.Client, optional
        Address (``tcp://host:8786``) of a running scheduler, or a client (used as it
        is, not closed).
    workers : int, optional
        Without ``scheduler``: worker processes of the local cluster, one thread each
        (default: the number of cores).

    Yields
    ------
    client : distributed.Client

    Raises
    ------
    OptionalDependencyError
        Dask's ``distributed`` is not installed (``pip install 'bclss[distributed]'``).
    UsageError
        No scheduler answers at the address.

    Notes
    -----
    The local cluster's workers are started with the ``spawn`` method: a script that
    calls this must guard its top level with ``if __name__ == "__main__":``. They run
    one BLAS thread each (Dask's default) and without Dask's default
    ``MALLOC_TRIM_THRESHOLD_=65536``: that setting makes glibc map and unmap every
    large array, which cost the workers about 3x the page faults and 25 % more CPU time
    per mesh (measured on 30 meshes of 10 k - 100 k faces).
    """
    distributed = require("distributed", "distributed", "running on a Dask cluster")
    if isinstance(scheduler, distributed.Client):
        yield scheduler
        return
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            yield client
        return
    import dask

    n = workers or os.cpu_count() or 1
    env = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), "MALLOC_TRIM_THRESHOLD_": None}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": env}):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        yield client


def _check_workers(client, tables, digest):
    from . import __version__

    try:
        info = client.run(_worker_info, tables)
    except ImportError as exc:
        raise UsageError(f"the Dask workers cannot import bclss_runtime ({exc}); install bclss[distributed] "
                         "where they run") from None
    if not info:
        print("bclss batch: no Dask worker is connected yet; the meshes wait for one", file=sys.stderr)
    for address, (version, theirs) in sorted(info.items()):
        if version != __version__ or theirs != digest:
            raise UsageError(f"Dask worker {address} has bclss {version} with tables {theirs}; this process "
                             f"has bclss {__version__} with tables {digest}: install the same everywhere")


def _run_serial(jobs):
    for i, job in jobs:
        yield i, run_job(job)


def _run_dask(jobs, client, tables, digest):
    from distributed import as_completed

    from .batch_task import failed_record

    _check_workers(client, tables, digest)
    run = uuid.uuid4().hex[:12]
    keys = [f"bclss-batch-{run}-{i}" for i, _ in jobs]
    futures = client.map(run_job, [job for _, job in jobs], key=keys, pure=False)
    where = {f.key: (i, job) for f, (i, job) in zip(futures, jobs)}
    try:
        for fut in as_completed(futures):
            i, job = where[fut.key]
            try:
                rec = fut.result()
            except Exception as exc:  # KilledWorker: the mesh took down its workers; or a lost task
                rec = failed_record(job, exc)
            fut.release()
            yield i, rec
    finally:
        client.cancel(futures)


class _NoBar:
    def update(self, n=1):
        pass

    def close(self):
        pass


def _bar(total, initial, enabled):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="mesh", desc="bclss batch", file=sys.stderr, smoothing=0.1)


def _still_done(prev, job):
    """True if an earlier record covers this job: same settings, input bytes and output bytes."""
    if prev is None or prev.get("status") not in ("done", "skipped"):
        return False
    if prev.get("settings") != job["settings"] or prev.get("output") != job["output"]:
        return False
    try:
        if file_sha256(job["input"]) != prev.get("input_sha256"):
            return False
        return job["output"] is None or file_sha256(job["output"]) == prev.get("output_sha256")
    except OSError:
        return False


def _mode(serial, workers, scheduler):
    if serial and (workers is not None or scheduler is not None):
        raise ParameterError("serial=True runs in this process: give neither workers nor scheduler")
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers (a local cluster) or scheduler (a running one), not both")
    if workers is not None:
        check_int(workers, "workers", 1)
    if serial:
        return "serial"
    try:
        import distributed  # noqa: F401
    except ImportError:
        if scheduler is not None:
            raise OptionalDependencyError("running on a Dask cluster needs distributed, which is not installed: "
                                          "pip install 'bclss[distributed]'") from None
        print("bclss batch: note: Dask is not installed (pip install 'bclss[distributed]'); running the "
              "meshes one after the other in this process", file=sys.stderr)
        return "serial"
    return "dask"


def _jobs(entries, outdir, task, tables, settings):
    jobs, outputs = [], {}
    for path, rel in entries:
        out = os.path.join(outdir, rel) if task == "correct" else None
        if out is not None:
            if out in outputs:
                raise UsageError(f"{path} and {outputs[out]} would both be written to {out}; give them "
                                 "in separate directories or batches")
            if os.path.abspath(out) == path:
                raise UsageError(f"{path}: the output would replace the input; choose another output directory")
            outputs[out] = path
        jobs.append({"input": path, "output": out, "tables": tables, "settings": settings})
    return jobs


def run_batch(inputs, outdir, *, task="correct", options=None, tables=None, workers=None, scheduler=None,
              serial=False, force=False, progress=True):
    """Classify or correct every mesh of ``inputs``; write outputs and records in ``outdir``.

    Parameters
    ----------
    inputs : str, os.PathLike or sequence of them
        Mesh files, directories (searched recursively) and glob patterns
        (:func:`collect_inputs`).
    outdir : str or os.PathLike
        Created if missing. Receives the corrected meshes (same relative names, same
        formats), ``bclss-batch.jsonl`` and ``bclss-batch.csv``.
    task : {"correct", "classify"}
    options : dict, optional
        Keyword arguments of :func:`~bclss_runtime.correction.correct_mesh` (``method``,
        ``target``, ``bounds``, ``margin``, ``a``, ``b``, ``eps``, ``isolation_steps``,
        ``max_faces``) or of :func:`~bclss_runtime.classification.classify`
        (``scheme``); None values are dropped. Checked once on a tiny mesh first.
    tables : str, os.PathLike or Tables, optional
        Table file (every worker must read it at the same path); default: the embedded
        tables.
    workers : int, optional
        Worker processes of a local Dask cluster (default: one per core).
    scheduler : str or distributed.Client, optional
        Address of a running Dask scheduler (or a client) instead of a local cluster.
    serial : bool
        Run in this process without Dask.
    force : bool
        Redo inputs an earlier run in ``outdir`` has done.
    progress : bool
        Show a progress bar on stderr (needs tqdm).

    Returns
    -------
    records : list of dict
        One per input, in input order (:data:`~bclss_runtime.batch_records.FIELDS`).

    Raises
    ------
    ParameterError
        Bad task, options, tables or mode arguments (before any file is written).
    UsageError
        Missing inputs, an output directory that cannot be made, two inputs with the
        same output path, an output that would replace its input, workers that do not
        match this process, no scheduler at ``scheduler``.
    TableError
        The table file cannot be used.
    OptionalDependencyError
        ``scheduler`` given without Dask installed.

    Notes
    -----
    A bad mesh never raises: its record says ``failed`` with the error.
    With a local cluster, the calling script must guard its top level with
    ``if __name__ == "__main__":`` (the workers are spawned processes).
    """
    from . import __version__
    from .parameters import resolve_tables

    check_choice(task, "task", TASKS)
    mode = _mode(serial, workers, scheduler)
    options = {k: v for k, v in dict(options or {}).items() if v is not None}
    tables_path = _tables_path(tables)
    loaded = resolve_tables(tables_path)
    _check_options(task, options, loaded)
    digest = loaded.attrs.get("content_digest")
    outdir = os.path.abspath(os.fspath(outdir))
    entries = collect_inputs(inputs, outdir)
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{outdir}: cannot create the output directory: {exc.strerror or exc}") from None
    if not os.access(outdir, os.W_OK):
        raise UsageError(f"{outdir}: the output directory is not writable")
    settings = {"task": task, "options": dict(sorted(options.items())), "tables_digest": digest,
                "version": __version__}
    jobs = _jobs(entries, outdir, task, tables_path, settings)
    previous = {} if force else read_previous(outdir)
    records = [None] * len(jobs)
    pending = []
    for i, job in enumerate(jobs):
        prev = previous.get(job["input"])
        if _still_done(prev, job):
            records[i] = {**prev, "status": "skipped"}
        else:
            pending.append((i, job))
    bar = _bar(len(jobs), len(jobs) - len(pending), progress)
    try:
        with Journal(outdir) as journal, contextlib.ExitStack() as stack:
            if not pending:
                results = iter(())
            elif mode == "serial":
                results = _run_serial(pending)
            else:
                client = stack.enter_context(dask_client(scheduler, workers))
                results = stack.enter_context(contextlib.closing(_run_dask(pending, client, tables_path, digest)))
            for i, rec in results:
                records[i] = rec
                journal.add(rec)
                bar.update()
        write_records(outdir, records)
        journal.discard()
    finally:
        bar.close()
    return records
