"""One mesh of a batch: read, classify or correct, write, and say what happened.

:func:`run_job` is what :func:`bclss_runtime.batch.run_batch` runs for every input, in
the calling process (``serial=True``) or on a Dask worker. It never raises for a bad
mesh: any exception while handling the mesh (a :class:`~bclss_runtime.errors.BclssError`
or an unexpected one) becomes a record with ``status="failed"`` and the error's class and
message. Everything it returns is plain JSON-ready data (the fields are listed in
:mod:`bclss_runtime.batch_records`), and everything but the timing, memory and host
fields depends only on the input bytes and the settings, so the records of a serial run,
a local cluster and a remote cluster are equal.

Mesh files are read and written through :func:`read_input` and :func:`write_output`,
the only two places that call :mod:`bclss_runtime.mesh_io`.
"""

import hashlib
import os
import resource
import socket
import sys
import time
import traceback

import numpy as np

from .errors import BclssError, MeshError, TableError

__all__ = ["run_job", "read_input", "write_output", "file_sha256", "failed_record", "new_record"]

_CHUNK = 1 << 20


def read_input(path):
    """Read a mesh file into a validated :class:`~bclss_runtime.mesh.Mesh`.

    The batch's one call of the mesh reader: one validation, carried on as the Mesh.

    Raises
    ------
    MeshError
        As :func:`bclss_runtime.mesh_io.read_mesh`.
    """
    from . import mesh_io

    return mesh_io.read_mesh_file(path).mesh


def write_output(path, V, F):
    """Write a mesh the library produced, atomically (temporary name, then rename).

    The batch's one call of the mesh writer; the library's output needs no second
    validation.
    """
    from . import mesh_io

    mesh_io.write_mesh(path, V, F, validate=False)


def file_sha256(path):
    """SHA-256 of a file's bytes, as 64 hex digits (read in 1 MiB chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def _input_sha256(path):
    try:
        return file_sha256(path)
    except OSError as exc:
        raise MeshError(f"{path}: cannot read: {exc.strerror or exc}") from None


def new_record(job):
    """A record with every field present and nothing known yet but the job."""
    return {
        "input": job["input"], "input_sha256": None, "status": "failed",
        "task": job["settings"]["task"], "settings": job["settings"],
        "vertices": None, "faces": None, "before": None, "after": None, "near_boundary": None,
        "corrected": None, "uncorrectable": None, "uncorrectable_reason": None,
        "level": None, "max_relative_limit_move": None,
        "output": job["output"], "output_sha256": None, "output_vertices": None, "output_faces": None,
        "error_class": None, "error_message": None, "error_traceback": None,
        "seconds": None, "cpu_seconds": None, "peak_rss_mib": None, "peak_rss_scope": None,
        "host": socket.gethostname(), "pid": os.getpid(),
    }


def failed_record(job, exc, record=None):
    """The record of a mesh whose handling raised ``exc``.

    Parameters
    ----------
    job : dict
        As given to :func:`run_job`.
    exc : BaseException
    record : dict, optional
        What was known before the error (its hash, sizes); a new record otherwise.

    Returns
    -------
    record : dict
        ``status="failed"``, ``error_class`` the exception's class name and
        ``error_message`` its message; for an exception that is not a
        :class:`~bclss_runtime.errors.BclssError` (a bug, or the machine) also the last
        lines of its traceback. The output fields are cleared: nothing was written.
    """
    rec = new_record(job) if record is None else record
    rec.update(status="failed", error_class=type(exc).__name__, error_message=str(exc),
               output=None, output_sha256=None, output_vertices=None, output_faces=None)
    if not isinstance(exc, BclssError) and exc.__traceback__ is not None:
        rec["error_traceback"] = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)[-3:])
    return rec


def _reset_peak():
    """Reset this process's peak resident size (Linux); True if the peak is now the task's.

    Not done in a Dask worker running several tasks at once (their peaks would mix).
    """
    if not sys.platform.startswith("linux"):
        return False
    worker = sys.modules.get("distributed")
    if worker is not None:
        try:
            if worker.get_worker().state.nthreads > 1:
                return False
        except (ValueError, AttributeError):  # not inside a worker task
            pass
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # 5: reset the peak RSS (proc(5))
    except OSError:
        return False
    return True


def _peak_rss_mib():
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return float(rss) / (1024.0 if sys.platform.startswith("linux") else 1024.0 * 1024.0)


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _check_tables(job):
    from .table_file import load_tables

    settings = job["settings"]
    tables = load_tables(job["tables"])
    digest = tables.attrs.get("content_digest")
    if digest != settings["tables_digest"]:
        raise TableError(f"{tables.path}: this worker's tables have content digest {digest}, the batch was "
                         f"planned with {settings['tables_digest']}; install the same tables everywhere or "
                         "give --tables a file every worker can read")
    return tables


def _classify(rec, mesh, tables, options):
    from .classification import classify

    cls = classify(mesh, tables=tables, **options)
    rec.update(before=cls.counts(), near_boundary=int(cls.near_boundary.sum()))


def _correct(rec, mesh, tables, options, output):
    from .correction import correct_mesh, report

    res = correct_mesh(mesh, tables=tables, **options)
    rep = report(res, mesh.V)
    before = res.classification if res.method == "symmetric" else res.before
    rec.update(before=before.counts(), after=res.after.counts(), near_boundary=len(rep["near_boundary"]),
               corrected=rep["corrected"], uncorrectable=[u["vertex"] for u in rep["uncorrectable"]],
               uncorrectable_reason=[u["reason"] for u in rep["uncorrectable"]], level=rep["level"],
               max_relative_limit_move=_num(rep["max_relative_limit_move"]),
               output_vertices=rep["vertices"], output_faces=rep["faces"])
    os.makedirs(os.path.dirname(output), exist_ok=True)
    write_output(output, res.V, res.F)
    rec["output_sha256"] = file_sha256(output)


def run_job(job):
    """Handle one input mesh; never raises for a bad mesh.

    Parameters
    ----------
    job : dict
        ``input`` (absolute path), ``output`` (absolute path, or None for
        ``classify``), ``tables`` (table file path or None for the embedded one) and
        ``settings``: ``task`` ("correct" or "classify"), ``options`` (keyword arguments
        of :func:`~bclss_runtime.correction.correct_mesh` or
        :func:`~bclss_runtime.classification.classify`), ``tables_digest`` (the content
        digest the tables must have) and ``version``.

    Returns
    -------
    record : dict
        ``status`` "done" or "failed" and the fields of
        :data:`bclss_runtime.batch_records.FIELDS`.

    Notes
    -----
    The output is written under a temporary name and renamed (by the mesh writer), so
    a task killed mid-write leaves no partial output under the final name. On Linux the
    peak memory is the task's own (the process's peak is reset first,
    ``peak_rss_scope="task"``); elsewhere, or in a worker running several tasks at
    once, it is the process's peak so far (``"process"``).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    scope = "task" if _reset_peak() else "process"
    rec = new_record(job)
    try:
        rec["input_sha256"] = _input_sha256(job["input"])
        mesh = read_input(job["input"])
        rec.update(vertices=mesh.n_vertices, faces=mesh.n_faces)
        tables = _check_tables(job)
        settings = job["settings"]
        if settings["task"] == "classify":
            _classify(rec, mesh, tables, settings["options"])
        else:
            _correct(rec, mesh, tables, settings["options"], job["output"])
        rec["status"] = "done"
    except Exception as exc:  # a bad mesh is a failed record, never the end of the batch
        failed_record(job, exc, rec)
    rec.update(seconds=time.perf_counter() - t0, cpu_seconds=time.process_time() - c0,
               peak_rss_mib=_peak_rss_mib(), peak_rss_scope=scope)
    return rec
