"""Reading the bclss table file (the serialised contract, tables/SCHEMA.md).

The file is small, so :func:`load_tables` reads every dataset into memory, checks the
format, the format version and the content digest, and closes it again. Nothing here
needs sympy or the generator.
"""

import hashlib
import json
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import h5py
import numpy as np

from .errors import TableError, TableVersionError, UnsupportedValenceError

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "content_digest",
    "default_table_path",
    "load_tables",
    "Tables",
    "valence_group",
]

FORMAT = "bclss-tables"
FORMAT_VERSION = 1
_ROOT = "bclss"


def valence_group(n, scheme):
    """HDF5 group path of one valence and scheme, e.g. ``bclss/valence_07/bclss``."""
    return f"{_ROOT}/valence_{int(n):02d}/{scheme}"


def content_digest(datasets):
    """SHA-256 over sorted dataset names, dtype, shape and bytes.

    Parameters
    ----------
    datasets : dict of str -> numpy array
        Dataset path (without leading slash) -> data.

    Returns
    -------
    digest : str
        Hex digest. HDF5 files are not byte-reproducible; this compares contents.
    """
    h = hashlib.sha256()
    for name in sorted(datasets):
        a = np.ascontiguousarray(datasets[name])
        h.update(name.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def default_table_path():
    """Path of the embedded default tables.

    Inside an installed wheel the file is ``bclss_runtime/data/bclss_tables.h5``; in a
    source checkout (editable install) it is ``tables/bclss_tables.h5`` of the
    repository, which the wheel build copies.
    """
    packaged = resources.files("bclss_runtime") / "data" / "bclss_tables.h5"
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "tables" / "bclss_tables.h5"


@dataclass(frozen=True)
class Tables:
    """All datasets and metadata of one table file, in memory.

    Attributes
    ----------
    path : pathlib.Path
    attrs : dict
        Root attributes (format, format_version, generator_version, command, ...).
    data : dict of str -> numpy array
        Dataset path -> array.
    dataset_attrs : dict of str -> dict
        Dataset path -> its attributes.
    """

    path: Path
    attrs: dict
    data: dict = field(repr=False)
    dataset_attrs: dict = field(repr=False)

    def valences(self, scheme="bclss"):
        """Sorted valences present for ``scheme``."""
        out = set()
        for name in self.data:
            parts = name.split("/")
            if len(parts) >= 4 and parts[1].startswith("valence_") and parts[2] == scheme:
                out.add(int(parts[1][len("valence_"):]))
        return sorted(out)

    def has(self, n, scheme, name):
        """True when dataset ``name`` exists for valence n and scheme."""
        return f"{valence_group(n, scheme)}/{name}" in self.data

    def get(self, n, scheme, name):
        """Dataset ``name`` of valence ``n`` and ``scheme``.

        Raises
        ------
        UnsupportedValenceError
            The file has no such valence (the message lists the ones it has).
        TableError
            The valence exists but lacks that dataset.
        """
        key = f"{valence_group(n, scheme)}/{name}"
        if key in self.data:
            return self.data[key]
        have = self.valences(scheme)
        if int(n) not in have:
            raise UnsupportedValenceError(
                f"valence {n} ({scheme}) is not in {self.path}; it has {_ranges(have)}"
            )
        raise TableError(f"{self.path}: valence {n} ({scheme}) has no dataset {name!r}")

    def summary(self):
        """Multi-line human-readable summary of the file."""
        lines = [f"tables: {self.path}"]
        for key in ("format", "format_version", "generator_version", "created", "command"):
            if key in self.attrs:
                lines.append(f"  {key}: {self.attrs[key]}")
        libs = self.attrs.get("library_versions")
        if libs:
            lines.append("  libraries: " + ", ".join(f"{k} {v}" for k, v in json.loads(libs).items()))
        for scheme in ("bclss", "loop"):
            lines.append(f"  {scheme} valences: {_ranges(self.valences(scheme))}")
        lines.append(f"  datasets: {len(self.data)}; digest {self.attrs.get('content_digest', '')[:16]}...")
        return "\n".join(lines)


def _ranges(values):
    values = sorted(values)
    if not values:
        return "none"
    out, start, prev = [], values[0], values[0]
    for v in values[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(out)


def _attr(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def load_tables(path=None):
    """Open a bclss table file and check it.

    Parameters
    ----------
    path : str or os.PathLike, optional
        Table file; default: the embedded tables (:func:`default_table_path`).

    Returns
    -------
    Tables

    Raises
    ------
    TableError
        The file is missing, unreadable or truncated, not a bclss table file, or its
        content digest does not match (tampered or damaged). The message names the file.
    TableVersionError
        Its ``format_version`` is not one this reader knows.
    """
    p = Path(default_table_path() if path is None else os.fspath(path))
    if not p.is_file():
        raise TableError(f"table file {p} does not exist")
    data, dattrs = {}, {}
    try:
        with h5py.File(p, "r") as f:
            attrs = {k: _attr(v) for k, v in f.attrs.items()}
            if attrs.get("format") != FORMAT:
                raise TableError(f"{p} is not a bclss table file (format {attrs.get('format')!r})")
            version = attrs.get("format_version")
            if not isinstance(version, int) or version != FORMAT_VERSION:
                raise TableVersionError(
                    f"{p} has format_version {version!r}; this reader knows {FORMAT_VERSION}"
                )

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    data[name] = obj[()]
                    dattrs[name] = {k: _attr(v) for k, v in obj.attrs.items()}

            f.visititems(visit)
    except TableError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        raise TableError(f"cannot read table file {p}: {exc}") from exc
    digest = content_digest(data)
    if digest != attrs.get("content_digest"):
        raise TableError(
            f"{p}: content digest mismatch (stored {attrs.get('content_digest')!r}, "
            f"computed {digest!r}): the file is damaged or was modified"
        )
    return Tables(path=p, attrs=attrs, data=data, dataset_attrs=dattrs)
