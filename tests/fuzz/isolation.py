"""Running one fuzz case in a child process, with a timeout and a memory limit.

Library cases run in a child forked from the test process (cheap: the imports are
already done), so a crash, a hang or a runaway allocation costs the child and not the
test run. The child first caps its address space (``RLIMIT_AS``) at its current size
plus a budget, snapshots the inputs, calls the function, checks that the inputs are
unchanged (values and flags), and sends back an :class:`Outcome` through a pipe.

CLI cases run ``bclss`` / ``bclss-tables`` as fresh processes (``subprocess``) with the
same cap set in the child before ``exec`` (``preexec_fn``) and a timeout.
"""

import copy
import os
import pickle
import resource
import select
import signal
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Outcome", "run_isolated", "CliResult", "run_cli", "start_cli", "MEMORY_BUDGET", "cli_command",
           "shipped_tables", "default_signals"]

MEMORY_BUDGET = 1 << 30
"""Bytes of address space a library case may add to what the test process holds."""
CLI_MEMORY = 3 << 30
"""Address-space cap of a CLI process (a fresh interpreter needs about 0.2 GB)."""


@dataclass
class Outcome:
    """What happened to one isolated call.

    Attributes
    ----------
    kind : str
        ``"ok"`` (returned), ``"error"`` (raised), ``"crash"`` (killed by a signal or
        exited without a report), ``"timeout"``.
    value : object
        The return value (``"ok"``), after ``reduce`` if one was given.
    exc_type : str
        Qualified name of the exception class (``"error"``).
    exc_mro : tuple of str
        Names of its classes, most derived first.
    typed : bool
        The exception derives from ``bclss_runtime.errors.BclssError``.
    message : str
    exc_attrs : dict
        ``vertex``, ``face``, ``edge`` attributes of the exception, if present.
    trace : str
        Formatted traceback (``"error"``), or why the child died.
    modified : list of str
        Arguments whose value or flags the call changed.
    seconds : float
        Wall time of the child.
    """

    kind: str
    value: object = None
    exc_type: str = ""
    exc_mro: tuple = ()
    typed: bool = False
    message: str = ""
    exc_attrs: dict = field(default_factory=dict)
    trace: str = ""
    modified: list = field(default_factory=list)
    seconds: float = 0.0

    def describe(self):
        """One line for failure messages."""
        if self.kind == "ok":
            return "returned normally"
        if self.kind == "error":
            return f"raised {self.exc_type}: {self.message}"
        return f"{self.kind}: {self.trace}"


def _snapshot(x):
    """A deep copy of an argument with the flags that must survive a call."""
    if isinstance(x, np.ndarray):
        return ("array", x.copy(), x.dtype, x.shape, x.strides, x.flags.writeable,
                x.flags.c_contiguous, x.flags.f_contiguous)
    if isinstance(x, (list, tuple)):  # meshes given as nested Python sequences
        try:
            return ("object", copy.deepcopy(x))
        except Exception:
            pass
    return ("opaque", id(x))  # tables, paths, scalars: not mesh data


def _unchanged(x, snap):
    if snap[0] == "array":
        if not isinstance(x, np.ndarray):
            return False
        _, values, dtype, shape, strides, writeable, c, f = snap
        same_values = x.dtype == dtype and x.shape == shape and np.array_equal(
            x, values, equal_nan=x.dtype.kind in "fc")
        return bool(same_values and x.strides == strides and x.flags.writeable == writeable
                    and x.flags.c_contiguous == c and x.flags.f_contiguous == f)
    if snap[0] == "object":
        try:
            return _deep_equal(x, snap[1])
        except Exception:
            return False
    return True


def _deep_equal(a, b):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_deep_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return bool(a == b)


def _address_space():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _child(write_fd, func, args, kwargs, reduce, memory):
    t0 = time.perf_counter()
    try:
        limit = _address_space() + memory
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        snaps = [(f"argument {i}", a, _snapshot(a)) for i, a in enumerate(args)]
        snaps += [(f"argument {k}=", v, _snapshot(v)) for k, v in kwargs.items()]
        try:
            value = func(*args, **kwargs)
            out = Outcome("ok", value=reduce(value) if reduce else value)
        except BaseException as exc:  # noqa: BLE001 - every exception is a result here
            from bclss_runtime.errors import BclssError

            attrs = {k: getattr(exc, k) for k in ("vertex", "face", "edge") if getattr(exc, k, None) is not None}
            out = Outcome(
                "error", exc_type=f"{type(exc).__module__}.{type(exc).__qualname__}",
                exc_mro=tuple(c.__name__ for c in type(exc).__mro__), typed=isinstance(exc, BclssError),
                message=str(exc), exc_attrs=attrs, trace="".join(traceback.format_exception(exc))[-4000:])
        out.modified = [name for name, a, s in snaps if not _unchanged(a, s)]
        out.seconds = time.perf_counter() - t0
        try:
            payload = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # an unpicklable result is reported, not lost
            payload = pickle.dumps(Outcome("crash", trace=f"result not picklable: {exc!r}"))
        view = memoryview(payload)
        while view:
            view = view[os.write(write_fd, view):]
    finally:
        os._exit(0)


_PRELOAD = ("scipy.sparse", "scipy.sparse.csgraph", "scipy.linalg", "scipy.spatial", "h5py", "meshio",
            "bclss_runtime.subdivision", "bclss_runtime.limit", "bclss_runtime.classification",
            "bclss_runtime.symmetric_correction", "bclss_runtime.local_optimisation", "bclss_runtime.mesh_io",
            "bclss_runtime.bundled", "bclss_runtime.eigencoefficients", "bclss_runtime.chart_bounds")
_preloaded = []


def _preload():
    """Import in the parent what bclss imports lazily, so children do not each pay for it."""
    if not _preloaded:
        import importlib

        for name in _PRELOAD:
            try:
                importlib.import_module(name)
            except ImportError:  # an optional extra: the child reports it
                pass
        _preloaded.append(True)


def run_isolated(func, *args, timeout=60.0, memory=MEMORY_BUDGET, reduce=None, **kwargs):
    """Call ``func(*args, **kwargs)`` in a forked child; return its :class:`Outcome`.

    Parameters
    ----------
    func : callable
    *args, **kwargs
        Passed on; the child checks afterwards that the call left them unchanged.
    timeout : float
        Seconds before the child is killed (``kind="timeout"``).
    memory : int
        Address space in bytes the child may add (``RLIMIT_AS``).
    reduce : callable, optional
        Applied to the return value in the child (to send back less).
    """
    _preload()
    sys.stdout.flush()
    sys.stderr.flush()
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - runs in the child
        os.close(read_fd)
        _child(write_fd, func, args, kwargs, reduce, memory)
    os.close(write_fd)
    chunks, deadline, timed_out = [], time.monotonic() + timeout, False
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                timed_out = True
                break
            ready, _, _ = select.select([read_fd], [], [], min(left, 1.0))
            if ready:
                chunk = os.read(read_fd, 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
    finally:
        os.close(read_fd)
        if timed_out:
            os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
    if os.environ.get("BCLSS_FUZZ_TRACE"):
        print(f"[isolated] {getattr(func, '__name__', func)} {time.monotonic() - deadline + timeout:.2f} s",
              file=sys.stderr)
    if timed_out:
        return Outcome("timeout", trace=f"no result within {timeout:g} s", seconds=timeout)
    if os.WIFSIGNALED(status):
        return Outcome("crash", trace=f"killed by signal {signal.Signals(os.WTERMSIG(status)).name}")
    if not chunks:
        return Outcome("crash", trace=f"child exited with status {os.waitstatus_to_exitcode(status)} "
                                      "without a result")
    return pickle.loads(b"".join(chunks))


@dataclass
class CliResult:
    """A finished (or killed) command."""

    argv: list
    returncode: int
    stdout: str
    stderr: str
    seconds: float
    timed_out: bool = False

    def describe(self):
        tail = self.stderr.strip().splitlines()[-3:]
        return (f"`{' '.join(map(str, self.argv))}` -> status {self.returncode}"
                f"{' (timed out)' if self.timed_out else ''}; stderr: {' | '.join(tail) or '(empty)'}")


def cli_command(name):
    """argv prefix running console script ``name`` ("bclss" or "bclss-tables")."""
    script = Path(sys.executable).with_name(name)
    if script.is_file():
        return [str(script)]
    module = {"bclss": "bclss_runtime.cli", "bclss-tables": "generator.cli"}[name]
    return [sys.executable, "-m", module]


def default_signals():
    """Give SIGINT and SIGTERM their default actions (Python: KeyboardInterrupt / exit).

    A process started in the background by a non-interactive shell inherits SIGINT
    *ignored*; an interruption test run from such a session would then pass without
    interrupting anything. Children of the tests reset them first.
    """
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _limit_memory(memory):
    def preexec():
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        os.setpgrp()  # its own process group: a timeout kills helpers too
        default_signals()  # before exec: Python then installs its KeyboardInterrupt handler

    return preexec


def run_cli(name, *args, cwd=None, timeout=120.0, memory=CLI_MEMORY, env=None):
    """Run ``name args...`` with an address-space cap and a timeout; return a :class:`CliResult`."""
    argv = cli_command(name) + [str(a) for a in args]
    full_env = dict(os.environ, MPLBACKEND="Agg", PYTHONFAULTHANDLER="1", **(env or {}))
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, env=full_env, preexec_fn=_limit_memory(memory))
    try:
        out, err = proc.communicate(timeout=timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        timed_out = True
    return CliResult([name, *args], proc.returncode, out.decode(errors="replace"),
                     err.decode(errors="replace"), time.perf_counter() - t0, timed_out)


def start_cli(name, *args, cwd=None, memory=CLI_MEMORY):
    """Start ``name args...`` (capped) without waiting; for interruption tests."""
    argv = cli_command(name) + [str(a) for a in args]
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, env=env, preexec_fn=_limit_memory(memory))


_TABLES = []


def shipped_tables():
    """The embedded tables, loaded once in the test process (forked children share them)."""
    if not _TABLES:
        from bclss_runtime.table_file import load_tables

        _TABLES.append(load_tables())
    return _TABLES[0]
