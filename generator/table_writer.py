"""Writing the table file: temporary name, then an atomic rename.

The root attributes make the file self-describing (tables/SCHEMA.md): format,
integer format_version, generator and library versions, the exact command, and the
root digest. The root dataset ``/contents`` lists every digest group (one valence and
scheme, or the box-spline basis) with its content digest and dataset names
(:func:`bclss_runtime.table_file.contents_index`); the reader checks the root digest at
open and a group's digest when it first reads the group.
"""

import datetime
import io
import json
import os
from pathlib import Path

import h5py
import numpy as np

from bclss_runtime.atomic_write import atomic_output
from bclss_runtime.errors import TableError
from bclss_runtime.table_file import CONTENTS, FORMAT, FORMAT_VERSION, contents_index
from bclss_runtime.table_schema import check_group

__all__ = ["write_tables", "library_versions"]

GENERATOR_VERSION = "0.2.0"


def library_versions():
    """Versions of the libraries that shaped the numbers, as a dict."""
    import mpmath
    import numpy
    import scipy
    import sympy

    try:
        import flint

        extra = {"python-flint": flint.__version__}
    except ImportError:  # the certificates need it; plain tables do not
        extra = {}
    return {**extra,
        "sympy": sympy.__version__,
        "mpmath": mpmath.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "h5py": h5py.__version__,
    }


def write_tables(path, datasets, command, extra_attrs=None):
    """Write datasets to ``path`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; written as a temporary file in the same folder, then renamed,
        so an existing file stays intact until the new one is complete.
    datasets : dict of str -> (numpy array, dict)
        Full dataset path (e.g. ``bclss/valence_07/bclss/W``) -> (data, attributes). Every
        path lies in a digest group: ``bclss/valence_NN/<scheme>/...`` or
        ``bclss/<group>/...`` (tables/SCHEMA.md).
    command : str
        The exact command that regenerates the file.
    extra_attrs : dict, optional
        Further root attributes (numbers or strings).

    Returns
    -------
    digest : str
        The root digest (SHA-256 of ``/contents``).

    Raises
    ------
    ValueError
        A dataset path outside the digest groups (before anything is written).
    TableError
        A group the reader would reject (:func:`bclss_runtime.table_schema.check_group`:
        dtype, shape, finiteness, ranges), before anything is written.
    """
    path = Path(path)
    arrays = {name: np.asarray(a) for name, (a, _) in datasets.items()}
    contents, digest = contents_index(arrays)
    for group, entry in json.loads(contents).items():
        check_group(path, group, {k: arrays[f"{group}/{k}"] for k in entry["datasets"]})
    path.parent.mkdir(parents=True, exist_ok=True)
    # the HDF5 image is built in memory and written with plain file I/O (atomic_output:
    # temporary name, rename, cleaned up on errors, Ctrl-C and SIGTERM, umask-honouring
    # mode): a failing disk then gives an OSError naming the target, never an HDF5 error
    # about a temporary file
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = np.int64(FORMAT_VERSION)
        f.attrs["generator_version"] = GENERATOR_VERSION
        f.attrs["library_versions"] = json.dumps(library_versions(), sort_keys=True)
        f.attrs["command"] = command
        f.attrs["created"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        f.attrs["content_digest"] = digest
        f.attrs["schema"] = "tables/SCHEMA.md"
        for k, v in (extra_attrs or {}).items():
            f.attrs[k] = v
        f.create_dataset(CONTENTS, data=contents, dtype=h5py.string_dtype("utf-8"))
        for name in sorted(datasets):
            _, attrs = datasets[name]
            a = arrays[name]
            kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True} if a.size > 256 else {}
            ds = f.create_dataset(name, data=a, **kw)
            for k, v in attrs.items():
                ds.attrs[k] = v
    with atomic_output(path, error=TableError) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(image.getbuffer())
            fh.flush()
            os.fsync(fh.fileno())
    return digest
