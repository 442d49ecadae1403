"""Assemble every dataset of the table file (the ``generate`` job).

Eigen part per valence and scheme (:mod:`generator.eigen_tables`), the complete eigenbasis for
exact evaluation (:mod:`generator.evaluation_tables`, sub-group ``evaluation/``); chart part for
valences 5 and >= 7 (:mod:`generator.chart_tables`) and the shared box-spline basis.
Valences are processed in a pool of worker processes (one per core).
"""

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bclss_runtime.table_file import valence_group

from .chart_tables import CHART_VALENCES, box_spline_datasets, chart_datasets
from .eigen_tables import eigen_datasets
from .evaluation_tables import evaluation_datasets
from .stencils import SCHEMES

__all__ = ["build_datasets", "valence_datasets", "worker_pool"]

_SINGLE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_WATCH_INTERVAL = 0.25  # seconds between two looks at the parent


def _die_with_parent(parent_pid, deathsig):
    """Pool initializer: end this worker as soon as the process that started it is gone.

    A daemon thread polls :func:`os.getppid` and calls :func:`os._exit` when the worker
    has been re-parented (its parent died, even by SIGKILL). On Linux the kernel is also
    asked to send SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``), which acts
    even while a long computation holds the GIL. Without workers the resource tracker
    sees its pipe close and exits by itself.
    """
    if deathsig and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no usable libc: the watchdog alone
            pass
    if os.getppid() != parent_pid:  # the parent died before we got here
        os._exit(1)

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(_WATCH_INTERVAL)
        os._exit(1)

    threading.Thread(target=watch, name="bclss-parent-watchdog", daemon=True).start()


@contextlib.contextmanager
def worker_pool(workers=None):
    """A process pool of single-threaded workers (one per core by default).

    Each valence is independent; one BLAS thread per process avoids oversubscribing the
    cores (the thread-count variables are set only for the spawned workers). Every
    worker ends when this process ends, however it ends (:func:`_die_with_parent`).

    Notes
    -----
    Submit work from the thread that opened the pool: the kernel's parent-death signal
    (Linux) belongs to the thread that started a worker, so it is only asked for when
    that is the main thread; the watchdog covers every case.
    """
    workers = workers or min(2, os.cpu_count() or 1)
    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD}
    os.environ.update({k: "1" for k in _SINGLE_THREAD})
    deathsig = threading.current_thread() is threading.main_thread()
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_die_with_parent, initargs=(os.getpid(), deathsig))
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    with pool:
        yield pool


def _progress(iterable, enabled, desc, total):
    if not enabled:
        return iterable
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is in the generator extra; run without a bar otherwise
        return iterable
    return tqdm(iterable, desc=desc, unit="valence", total=total)


def valence_datasets(n, charts=True):
    """All datasets of valence n, both schemes, with full paths; plus chart evidence."""
    out, evidence = {}, {}
    for scheme in SCHEMES:
        g = valence_group(n, scheme)
        for name, item in eigen_datasets(n, scheme).items():
            out[f"{g}/{name}"] = item
        for name, item in evaluation_datasets(n, scheme).items():  # exact evaluation (evaluation/)
            out[f"{g}/{name}"] = item
        if charts and CHART_VALENCES([n]):
            d, ev = chart_datasets(n, scheme)
            for name, item in d.items():
                out[f"{g}/{name}"] = item
            evidence[(n, scheme)] = ev
    return out, evidence


def build_datasets(valences, charts=True, progress=False, workers=None):
    """All datasets for ``valences``.

    Returns
    -------
    datasets : dict of str -> (array, attrs)
        Full dataset paths.
    extra_attrs : dict
        Root attributes: valence lists and the worst convergence figures of the bounds.
    """
    with worker_pool(workers) as pool:
        jobs = pool.map(valence_datasets, valences, [charts] * len(valences))
        return assemble_datasets(_progress(jobs, progress, "valences", len(valences)), valences, charts)


_EVIDENCE_KEYS = ("r_min_convergence", "r_max_convergence", "r_lo_interpolation_error",
                  "r_hi_interpolation_error", "r_lo_sampling_error", "r_hi_sampling_error")


def assemble_datasets(results, valences, charts):
    """Datasets and root attributes from per-valence ``(datasets, evidence)`` results.

    The one assembly of :func:`build_datasets` and of the distributed build
    (:mod:`generator.distributed`), so both give the same content digest.
    """
    out, evidence = {}, {}
    for d, ev in results:
        out.update(d)
        evidence.update(ev)
    extra = {"valences": np.array(valences, dtype=np.int64)}
    if charts:
        out.update(box_spline_datasets())
        extra["chart_valences"] = np.array(CHART_VALENCES(valences), dtype=np.int64)
        if evidence:
            for key in _EVIDENCE_KEYS:
                extra[f"max_{key}"] = float(np.nanmax([e[key] for e in evidence.values()]))
    return out, extra
