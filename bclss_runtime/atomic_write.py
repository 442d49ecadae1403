"""Writing output files atomically, and checking an output path before the work.

:func:`atomic_output` gives a temporary file in the target's directory and renames it
over the target (``os.replace``) only when the caller's block finishes without error,
so a reader of the target sees the old file or the complete new one, never a part.
On any exception, on Ctrl-C (KeyboardInterrupt) and on SIGTERM the temporary file is
removed and the target is left as it was.

:func:`check_output_path` checks what can be checked before expensive work starts
(extension, directory, permissions), so a command fails at once instead of after
computing its result.

Both raise the error class they are given (default :class:`~bclss_runtime.errors.MeshError`;
a table writer passes :class:`~bclss_runtime.errors.TableError`), with a message that
names the *target* path, never the temporary one.
"""

import contextlib
import errno
import functools
import os
import signal
import stat
import tempfile
import threading

from .errors import MeshError

__all__ = ["atomic_output", "check_output_path", "check_output_dir", "file_kind", "new_file_mode"]


def new_file_mode():
    """Permission bits of a newly created file: ``0o666 & ~umask``.

    Returns
    -------
    mode : int

    Notes
    -----
    The umask is read from ``/proc/self/status`` where the kernel gives it (Linux), which
    leaves the process's umask untouched; elsewhere it is read by setting and restoring
    it with :func:`os.umask`.
    """
    try:
        with open("/proc/self/status", "rb") as fh:
            for line in fh:
                if line.startswith(b"Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def file_kind(mode):
    """Name of a non-regular file type for messages, with its article (``"a FIFO (named pipe)"``)."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "a special file"


def _resolved(path):
    """The file the output really goes to: a symbolic link is followed (the link is kept)."""
    return os.path.realpath(path) if os.path.islink(path) else os.path.abspath(path)


def check_output_path(path, kinds=None, *, error=MeshError):
    """Check that ``path`` can be written, before any expensive work.

    Parameters
    ----------
    path : str or os.PathLike
        The target file.
    kinds : iterable of str, optional
        Accepted extensions, lower case with the dot (e.g. ``{".obj", ".ply"}``);
        ``None`` accepts any.
    error : type, optional
        Exception class raised (default :class:`~bclss_runtime.errors.MeshError`).

    Returns
    -------
    path : str
        ``os.fspath(path)``.

    Raises
    ------
    error
        Wrong extension; the target is a directory or another non-regular file; its
        parent directory is missing, not a directory or not writable. The message names
        ``path``.
    """
    path = os.fspath(path)
    if kinds is not None:
        kinds = sorted(kinds)
        ext = os.path.splitext(path)[1].lower()
        if ext not in kinds:
            raise error(f"{path}: cannot write: unknown extension {ext or '(none)'!r} "
                        f"(supported: {', '.join(kinds)})")
    target = _resolved(path)
    try:
        st = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):  # the parent checks below say why
        st = None
    except OSError as exc:
        raise error(f"{path}: cannot write: {exc.strerror}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: cannot write: it is {file_kind(st.st_mode)}, not a regular file")
    parent = os.path.dirname(target)
    if not os.path.exists(parent):
        raise error(f"{path}: cannot write: directory {parent} does not exist")
    if not os.path.isdir(parent):
        raise error(f"{path}: cannot write: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise error(f"{path}: cannot write: directory {parent} is not writable")
    return path


def check_output_dir(path, *, error=MeshError):
    """Check that ``path`` is a writable directory or can be made as one.

    Raises ``error`` naming ``path`` if it exists as something other than a directory,
    is not writable, or its parent is missing or not writable.
    """
    path = os.fspath(path)
    target = os.path.abspath(path)
    if os.path.exists(target):
        if not os.path.isdir(target):
            raise error(f"{path}: cannot write into it: it exists and is not a directory")
        if not os.access(target, os.W_OK | os.X_OK):
            raise error(f"{path}: cannot write into it: the directory is not writable")
        return path
    parent = os.path.dirname(target)
    if not os.path.isdir(parent):
        raise error(f"{path}: cannot create it: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise error(f"{path}: cannot create it: directory {parent} is not writable")
    return path


class _Terminated(BaseException):
    """Raised by the temporary SIGTERM handler of :func:`atomic_output`."""


_LIVE = set()
"""Temporary files of the :func:`atomic_output` blocks in progress. The temporary signal
handlers remove them before anything else, so an interrupt that lands anywhere, even inside
``contextlib``'s ``__exit__`` before the generator resumes, leaves no temporary file."""


def _remove_live():
    for tmp in list(_LIVE):
        _unlink_quietly(tmp)
        _LIVE.discard(tmp)


def _on_sigterm(old, signum, frame):
    _remove_live()
    if old is signal.SIG_DFL:  # end the process now, as the signal would have
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.raise_signal(signal.SIGTERM)
    raise _Terminated(signum)  # a Python handler: atomic_output delivers the signal to it


def _on_sigint(old, signum, frame):
    if old is signal.SIG_DFL:
        _remove_live()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.raise_signal(signal.SIGINT)
    try:
        old(signum, frame)  # Python's default raises KeyboardInterrupt
    except BaseException:
        _remove_live()
        raise


@contextlib.contextmanager
def _cleanup_on_signals():
    """In the main thread, make SIGTERM and SIGINT remove the live temporary files first.

    Yields ``old``: the SIGTERM handler to restore (``None`` where none was installed:
    outside the main thread, or where SIGTERM is ignored). SIGINT keeps its own behaviour
    (Python's default raises KeyboardInterrupt) after the files are removed; an ignored
    SIGINT stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    olds = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    installed = {sig: old for sig, old in olds.items() if old is not signal.SIG_IGN and old is not None}
    for sig, old in installed.items():
        signal.signal(sig, functools.partial(_on_sigterm if sig == signal.SIGTERM else _on_sigint, old))
    try:
        yield installed.get(signal.SIGTERM)
    finally:
        for sig, old in installed.items():
            signal.signal(sig, old)


def _create_temporary(directory, name):
    """Create ``directory/.name.<random>.tmp`` exclusively; return (fd, path).

    The path is entered in the live set *before* the file is created, so a signal that lands
    anywhere, even between the creation and this function's return, finds the file there and
    removes it. (Holding the signals back with a thread mask cannot give this: a signal sent
    to the process is delivered to any thread that does not block it, such as a BLAS thread,
    and the main thread then runs the Python handler at its next instruction.)
    """
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    names = tempfile._get_candidate_names()  # mkstemp's own name source
    for _ in range(tempfile.TMP_MAX):
        path = os.path.join(directory, f".{name}.{next(names)}.tmp")
        _LIVE.add(path)
        try:
            return os.open(path, flags, 0o600), path
        except FileExistsError:
            _LIVE.discard(path)
        except BaseException:
            _forget(path)  # O_EXCL: if it exists, it is ours
            raise
    raise FileExistsError(errno.EEXIST, "no usable temporary name")


def _forget(tmp):
    """Remove a temporary file (if any) and drop it from the live set."""
    if tmp is not None:
        _unlink_quietly(tmp)
        _LIVE.discard(tmp)


def _unlink_quietly(path):
    try:
        os.unlink(path)
    except OSError:
        pass


@contextlib.contextmanager
def atomic_output(path, *, error=MeshError):
    """Write a file under a temporary name and rename it over ``path`` at the end.

    Use as ``with atomic_output(path) as tmp: write to tmp``. The temporary file (empty,
    already created) lives in the target's directory, so the final :func:`os.replace` is
    atomic; a symbolic link as target is followed (the file it points to is replaced and
    the link kept).

    Parameters
    ----------
    path : str or os.PathLike
        The target file.
    error : type, optional
        Exception class for write failures (default
        :class:`~bclss_runtime.errors.MeshError`).

    Yields
    ------
    tmp : str
        Path of the temporary file to write.

    Raises
    ------
    error
        The temporary file cannot be created or written, or the rename fails (missing or
        read-only directory, target is a directory, disk full, ...); names ``path``.
    KeyboardInterrupt, other exceptions
        Raised in the block: re-raised after the temporary file is removed.

    Notes
    -----
    * Mode: the new file gets the mode of the file it replaces (permission bits only;
      owner and group are the writer's), or ``0o666 & ~umask`` when the target is new,
      as ``open()`` would give (:func:`tempfile.mkstemp` alone would give ``0o600``).
    * SIGTERM and SIGINT: in the main thread temporary handlers are installed for the
      duration of the block. They remove the temporary file first, wherever the signal lands
      (also between the end of the block and the rename). Then SIGTERM is sent again with the
      previous handler in place, so the process ends as it would have (or the previous Python
      handler runs; if that returns, ``error`` is raised), and SIGINT does what it did before
      (Python's default raises KeyboardInterrupt). Neither is caught outside the main thread
      or where it is ignored.
    * SIGKILL or a power cut can still leave a temporary file named
      ``.<name>.<random>.tmp`` beside the target; the target itself is never partial.
    """
    path = os.fspath(path)
    target = _resolved(path)
    if os.path.isdir(target):
        raise error(f"{path}: cannot write: it is a directory")
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        mode = new_file_mode()
    directory = os.path.dirname(target)
    tmp = None
    terminated = False
    with _cleanup_on_signals() as old_handler:
        try:
            try:
                fd, tmp = _create_temporary(directory, os.path.basename(target))
            except OSError as exc:
                if not os.path.isdir(directory):
                    raise error(f"{path}: cannot write: directory {directory} does not exist") from None
                raise error(f"{path}: cannot write: {exc.strerror}") from None
            try:
                if hasattr(os, "fchmod"):
                    os.fchmod(fd, mode)
                else:  # pragma: no cover - Windows before Python 3.13
                    os.chmod(tmp, mode)
            finally:
                os.close(fd)
            yield tmp
            os.replace(tmp, target)  # a signal from here on finds the name gone: harmless
            _LIVE.discard(tmp)
        except _Terminated:
            terminated = True
            _forget(tmp)
        except OSError as exc:
            _forget(tmp)
            raise error(f"{path}: cannot write: {exc.strerror or exc}") from exc
        except BaseException:
            _forget(tmp)
            raise
    if terminated:  # the old handler is back in place: deliver the signal to it
        if old_handler is not None:
            signal.raise_signal(signal.SIGTERM)
        raise error(f"{path}: not written: interrupted by SIGTERM")
