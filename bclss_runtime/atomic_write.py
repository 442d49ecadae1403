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


def _raise_terminated(signum, frame):
    raise _Terminated(signum)


@contextlib.contextmanager
def _sigterm_raises():
    """In the main thread, make SIGTERM raise :class:`_Terminated` for the block.

    Yields ``old``: the handler to restore (``None`` where none was installed: outside
    the main thread, or where SIGTERM is ignored).
    """
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    old = signal.getsignal(signal.SIGTERM)
    if old is signal.SIG_IGN or old is None:  # ignored, or set outside Python: leave it
        yield None
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield old
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM back for a few statements (main thread, POSIX); a signal that
    arrives meanwhile is delivered when the block ends."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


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
    * SIGTERM: in the main thread a temporary handler is installed for the duration of
      the block; on SIGTERM the temporary file is removed, the previous handler is put
      back and the signal is sent again, so the process ends as it would have (or the
      previous Python handler runs; if that returns, ``error`` is raised). SIGTERM is not
      caught outside the main thread or where it is ignored.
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
    with _sigterm_raises() as old_handler:
        try:
            try:
                with _signals_deferred():  # no Ctrl-C between creating the file and knowing its name
                    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(target)}.", suffix=".tmp",
                                               dir=directory)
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
            os.replace(tmp, target)
        except _Terminated:
            terminated = True
            if tmp is not None:
                _unlink_quietly(tmp)
        except OSError as exc:
            if tmp is not None:
                _unlink_quietly(tmp)
            raise error(f"{path}: cannot write: {exc.strerror or exc}") from exc
        except BaseException:
            if tmp is not None:
                _unlink_quietly(tmp)
            raise
    if terminated:  # the old handler is back in place: deliver the signal to it
        if old_handler is not None:
            signal.raise_signal(signal.SIGTERM)
        raise error(f"{path}: not written: interrupted by SIGTERM")
