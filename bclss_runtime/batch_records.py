"""The records of a batch: fields, the JSON Lines / CSV files, the journal, the summary.

One record per input (:func:`bclss_runtime.batch_task.run_job` makes them). A run writes
``OUTDIR/bclss-batch.jsonl`` (one JSON object a line, in input order) and
``OUTDIR/bclss-batch.csv`` (the same, flattened: class counts as ``before_<class>`` /
``after_<class>`` columns, id lists space-separated) when it ends, each under a
temporary name and then renamed. While it runs, every finished record is appended to a
journal, ``OUTDIR/.bclss-batch.journal.jsonl``, so a run that is interrupted (Ctrl-C,
a lost connection, a killed process) loses nothing that was finished: the next run of
the same command reads both files and skips what is done. A torn last line of the
journal is ignored.
"""

import csv
import io
import json
import os
import uuid

__all__ = ["FIELDS", "VOLATILE", "RECORDS_JSONL", "RECORDS_CSV", "JOURNAL", "Journal", "write_records",
           "read_previous", "summarize", "format_summary", "stable"]

RECORDS_JSONL = "bclss-batch.jsonl"
RECORDS_CSV = "bclss-batch.csv"
JOURNAL = ".bclss-batch.journal.jsonl"

FIELDS = (
    "input", "input_sha256", "status", "task", "settings", "vertices", "faces", "before", "after",
    "near_boundary", "corrected", "uncorrectable", "uncorrectable_reason", "level", "max_relative_limit_move",
    "output", "output_sha256", "output_vertices", "output_faces", "error_class", "error_message",
    "error_traceback", "seconds", "cpu_seconds", "peak_rss_mib", "peak_rss_scope", "host", "pid",
)
"""Every record has these keys (None where not known or not applicable):

* ``input`` absolute path, ``input_sha256`` SHA-256 of its bytes;
* ``status``: "done", "failed" or "skipped" (done by an earlier run; the fields are that run's);
* ``task`` and ``settings`` (task, options, tables' content digest, bclss version);
* ``vertices``, ``faces`` of the input;
* ``before`` / ``after``: dict class name -> number of vertices, of the mesh the
  correction worked on (the level it classified) and of its result (``classify``:
  ``before`` only); ``near_boundary``: vertices decided within the tables' accuracy;
* ``corrected`` / ``uncorrectable``: vertex ids, with ``uncorrectable_reason``;
* ``level``: subdivision steps of the output below the input;
  ``max_relative_limit_move``: largest predicted limit-point move over the bounding-box
  diagonal;
* ``output`` absolute path, ``output_sha256``, ``output_vertices``, ``output_faces``;
* ``error_class``, ``error_message`` of a failed mesh (``error_traceback`` too for an
  exception that is not a BclssError);
* ``seconds`` spent on the mesh (wall clock; ``cpu_seconds``: CPU time of the process
  meanwhile, all its threads), ``peak_rss_mib`` and its ``peak_rss_scope`` ("task" or
  "process"), ``host`` and ``pid`` of the process that ran it.
"""

VOLATILE = ("seconds", "cpu_seconds", "peak_rss_mib", "peak_rss_scope", "host", "pid")
"""Fields that depend on where and when a mesh ran; the others depend only on the input
bytes and the settings."""

_CSV_SCALARS = ("input", "input_sha256", "status", "task", "vertices", "faces")
_CSV_TAIL = ("near_boundary", "corrected", "uncorrectable", "level", "max_relative_limit_move", "output",
             "output_sha256", "output_vertices", "output_faces", "error_class", "error_message", "seconds",
             "cpu_seconds", "peak_rss_mib", "peak_rss_scope", "host", "pid")


def stable(record):
    """The record without its :data:`VOLATILE` fields (for comparing runs)."""
    return {k: v for k, v in record.items() if k not in VOLATILE}


def _atomic_text(path, text):
    """Write text to ``path`` under a temporary name in the same folder, then rename.

    The temporary file is created like any new file (its mode follows the umask).
    """
    directory, name = os.path.split(os.path.abspath(path))
    tmp = os.path.join(directory, f".{name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_line(record):
    return json.dumps(record, sort_keys=False, allow_nan=False, separators=(",", ":")) + "\n"


def _csv_text(records, class_names):
    cols = (list(_CSV_SCALARS) + [f"before_{c}" for c in class_names] + [f"after_{c}" for c in class_names]
            + list(_CSV_TAIL))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in records:
        row = [r.get(k) for k in _CSV_SCALARS]
        for part in ("before", "after"):
            counts = r.get(part) or {}
            row += [counts.get(c) for c in class_names]
        for k in _CSV_TAIL:
            v = r.get(k)
            row.append(" ".join(map(str, v)) if isinstance(v, list) else v)
        w.writerow(["" if v is None else v for v in row])
    return buf.getvalue()


def write_records(outdir, records):
    """Write ``bclss-batch.jsonl`` and ``bclss-batch.csv`` in ``outdir``, atomically.

    Parameters
    ----------
    outdir : str
    records : list of dict
        In input order.

    Returns
    -------
    paths : (str, str)
        The JSON Lines and CSV files.

    Raises
    ------
    UsageError
        A file cannot be written (the old one, if any, is left as it was).
    """
    from .classification import CLASS_NAMES

    from .errors import UsageError

    jsonl = os.path.join(outdir, RECORDS_JSONL)
    csv_path = os.path.join(outdir, RECORDS_CSV)
    for path, text in ((jsonl, "".join(_json_line(r) for r in records)), (csv_path, _csv_text(records, CLASS_NAMES))):
        try:
            _atomic_text(path, text)
        except OSError as exc:
            raise UsageError(f"{path}: cannot write the records: {exc.strerror or exc}") from None
    return jsonl, csv_path


class Journal:
    """Append-only log of finished records in ``outdir`` (see the module docstring).

    Use as a context manager; :meth:`add` writes one whole line and flushes it.
    :meth:`discard` removes the file once the final record files are written.
    """

    def __init__(self, outdir):
        self.path = os.path.join(outdir, JOURNAL)
        self._fh = None

    def __enter__(self):
        self._fh = open(self.path, "a+b")
        if self._fh.tell() > 0:  # a torn last line of an interrupted run: end it
            self._fh.seek(self._fh.tell() - 1)
            if self._fh.read(1) != b"\n":
                self._fh.write(b"\n")
        return self

    def add(self, record):
        """Append one record and flush it to the operating system."""
        self._fh.write(_json_line(record).encode("utf-8"))
        self._fh.flush()

    def __exit__(self, *exc):
        self._fh.close()
        return False

    def discard(self):
        """Remove the journal (its records are in the final files now)."""
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


def _read_lines(path):
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.readlines()
    except (FileNotFoundError, UnicodeDecodeError):
        return []
    out = []
    for line in lines:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:  # a torn last line of an interrupted run
            continue
        if isinstance(rec, dict) and isinstance(rec.get("input"), str):
            out.append(rec)
    return out


def read_previous(outdir):
    """Records of earlier runs in ``outdir``: dict input path -> its latest record.

    Reads the final JSON Lines file, then the journal of an interrupted run (newer, so
    it wins). Unreadable lines are ignored; a missing file gives nothing.
    """
    out = {}
    for name in (RECORDS_JSONL, JOURNAL):
        for rec in _read_lines(os.path.join(outdir, name)):
            out[rec["input"]] = rec
    return out


def summarize(records):
    """Totals of a batch.

    Returns
    -------
    summary : dict
        ``inputs``; ``done``, ``failed``, ``skipped`` (numbers of records);
        ``before`` and ``after``: class name -> total vertices over the done and skipped
        meshes; ``corrected`` and ``uncorrectable``: total vertex counts; ``seconds``:
        total time spent on meshes in this run; ``failures``: error class -> count.
    """
    from .classification import CLASS_NAMES

    s = {"inputs": len(records), "done": 0, "failed": 0, "skipped": 0,
         "before": dict.fromkeys(CLASS_NAMES, 0), "after": dict.fromkeys(CLASS_NAMES, 0),
         "corrected": 0, "uncorrectable": 0, "seconds": 0.0, "failures": {}}
    for r in records:
        status = r.get("status")
        s[status] = s.get(status, 0) + 1
        if status == "failed":
            s["failures"][r.get("error_class")] = s["failures"].get(r.get("error_class"), 0) + 1
            s["seconds"] += r.get("seconds") or 0.0
            continue
        if status == "done":
            s["seconds"] += r.get("seconds") or 0.0
        for part in ("before", "after"):
            for c, n in (r.get(part) or {}).items():
                s[part][c] = s[part].get(c, 0) + n
        s["corrected"] += len(r.get("corrected") or ())
        s["uncorrectable"] += len(r.get("uncorrectable") or ())
    return s


def format_summary(summary, task="correct"):
    """The summary as a few lines of text."""
    s = summary
    lines = [f"{s['inputs']} inputs: {s['done']} done, {s['failed']} failed, {s['skipped']} skipped "
             f"(earlier run); {s['seconds']:.1f} s of mesh work"]
    lines.append("before: " + ", ".join(f"{k} {v}" for k, v in s["before"].items()))
    if task == "correct":
        lines.append("after:  " + ", ".join(f"{k} {v}" for k, v in s["after"].items()))
        lines.append(f"corrected vertices {s['corrected']}, uncorrectable {s['uncorrectable']}")
    if s["failures"]:
        lines.append("failures: " + ", ".join(f"{k} {v}" for k, v in sorted(s["failures"].items())))
    return "\n".join(lines)
