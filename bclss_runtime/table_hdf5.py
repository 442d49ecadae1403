"""HDF5 access of the bclss table file: file checks, the header, one group at a time.

The only runtime module that imports h5py, and only inside its functions, so that
``import bclss_runtime`` needs numpy alone. :mod:`bclss_runtime.table_file` builds the
:class:`~bclss_runtime.table_file.Tables` from what these functions return.
"""

import contextlib
import os
import stat

import numpy as np

from .errors import TableError, TableVersionError
from .table_schema import CONTENTS, FORMAT, FORMAT_VERSION

__all__ = ["attr_value", "frozen", "read_group", "read_group_attrs", "read_header", "regular_file"]

def frozen(value):
    """``value`` itself, made read-only if it is a numpy array."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    return value


def attr_value(value):
    """An HDF5 attribute value as Python: str for bytes, int / float for numpy scalars,
    read-only arrays."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return frozen(value)


def regular_file(p):
    """Check that ``p`` is a readable regular file.

    Returns
    -------
    identity : (int, int, int)
        Size, modification time (ns) and inode: the file's identity for the cache.

    Raises
    ------
    TableError
        It does not exist, is a directory, a FIFO, socket or device, or is not readable.
    """
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise TableError(f"table file {p} does not exist") from None
    except NotADirectoryError:
        raise TableError(f"table file {p} does not exist (a parent is not a directory)") from None
    except OSError as exc:
        raise TableError(f"table file {p} cannot be accessed: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise TableError(f"table file {p} is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        from .atomic_write import file_kind

        raise TableError(f"table file {p} is {file_kind(st.st_mode)}, not a regular file")
    if not os.access(p, os.R_OK):
        raise TableError(f"table file {p} is not readable (permission denied)")
    return st.st_size, st.st_mtime_ns, st.st_ino


def _h5_file(p):
    import h5py  # here, not at module level: `import bclss_runtime` needs numpy only

    try:
        return h5py.File(p, "r")
    except OSError as exc:
        raise TableError(f"cannot read table file {p}: not HDF5, truncated or damaged ({exc})") from None


def read_header(p):
    """The root attributes and the ``/contents`` text of a table file.

    Returns
    -------
    attrs : dict
    contents : str

    Raises
    ------
    TableError
        Not HDF5, truncated or damaged, not a bclss table file, no readable ``/contents``.
    TableVersionError
        ``format_version`` is not :data:`FORMAT_VERSION`.
    """
    with _h5_file(p) as f:
        try:
            attrs = {k: attr_value(v) for k, v in f.attrs.items()}
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise TableError(f"cannot read the root attributes of table file {p}: {exc}") from None
        if attrs.get("format") != FORMAT:
            raise TableError(f"{p} is not a bclss table file (format {attrs.get('format')!r}, "
                             f"expected {FORMAT!r})")
        version = attrs.get("format_version")
        if version != FORMAT_VERSION or not isinstance(version, int) or isinstance(version, bool):
            hint = ""
            if version == 1:
                hint = (" (one digest over the whole file, which made every open read all of it);"
                        f" regenerate it with: {attrs.get('command', 'bclss-tables generate')}")
            raise TableVersionError(
                f"{p} has format_version {version!r}; this reader knows {FORMAT_VERSION}{hint}"
            )
        text = _read_contents(f, p)
    return attrs, text


def _read_contents(f, p):
    import h5py

    ds = f.get(CONTENTS)
    if not isinstance(ds, h5py.Dataset):
        raise TableError(f"{p} has no group index /{CONTENTS} (tables/SCHEMA.md): damaged, or not "
                         "written by bclss-tables")
    try:
        value = ds[()]
        return value.decode() if isinstance(value, bytes) else str(value)
    except (OSError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
        raise TableError(f"cannot read /{CONTENTS} of table file {p}: {exc}") from None


def read_group(path, group, names, root_digest):
    """Read the listed datasets of one group.

    Parameters
    ----------
    path : pathlib.Path
    group : str
        Digest-group path, e.g. ``"bclss/valence_07/bclss"``.
    names : sequence of str
        Dataset paths relative to ``group`` (from ``/contents``).
    root_digest : str
        The root digest seen when the file was opened.

    Returns
    -------
    data : dict of str -> numpy array or numpy scalar
        Relative path -> data.

    Raises
    ------
    TableError
        The file changed since it was opened (another root digest), lacks the group or a
        listed dataset, or a dataset cannot be read.
    """
    with _h5_group(path, group, root_digest) as g:
        return {name: _read(path, group, name, g, lambda ds: ds[()]) for name in names}


def read_group_attrs(path, group, names, root_digest):
    """The attributes of the listed datasets of one group (parameters and errors as
    :func:`read_group`): dict relative path -> dict."""
    with _h5_group(path, group, root_digest) as g:
        return {name: _read(path, group, name, g, lambda ds: {k: attr_value(v) for k, v in ds.attrs.items()})
                for name in names}


@contextlib.contextmanager
def _h5_group(path, group, root_digest):
    import h5py

    with _h5_file(path) as f:
        try:
            same = attr_value(f.attrs.get("content_digest")) == root_digest
        except (OSError, RuntimeError, KeyError, ValueError, TypeError):
            same = False
        if not same:
            raise TableError(f"{path} changed since it was opened (its root digest differs); "
                             "load it again with load_tables")
        g = f.get(group)
        if not isinstance(g, h5py.Group):
            raise TableError(f"{path}: group {group}, listed in /{CONTENTS}, is missing")
        yield g


def _read(path, group, name, g, what):
    import h5py

    try:
        ds = g.get(name)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        raise TableError(f"{path}: cannot read dataset {group}/{name}: {exc}") from None
    if not isinstance(ds, h5py.Dataset):
        raise TableError(f"{path}: dataset {group}/{name}, listed in /{CONTENTS}, is missing")
    try:
        return what(ds)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        raise TableError(f"{path}: cannot read dataset {group}/{name}: {exc}") from None
