"""Reading the bclss table file (the serialised contract, tables/SCHEMA.md).

:func:`load_tables` opens the file, checks its format, format version and root digest,
reads the root attributes and the group index ``/contents``, and closes it again: a few
milliseconds. The datasets of one group (one valence and scheme, or the box-spline basis)
are read when the group is first used, checked against the group's digest and the schema
(:mod:`bclss_runtime.table_schema`), made read-only, and kept. :func:`load_tables` keeps
the :class:`Tables` of each file it opened and hands the same object out again while the
file is unchanged. h5py is imported when a file is first opened
(:mod:`bclss_runtime.table_hdf5`), not on ``import bclss_runtime``.

Digests (format_version 2). A group's digest is :func:`content_digest` over its datasets;
``/contents`` lists every group with its digest and dataset names; the root attribute
``content_digest`` is the SHA-256 of ``/contents``. Opening checks the root digest, reading
a group checks that group. The digests detect damage and accidental edits, not a forger
who recomputes them.
"""

import json
import os
import threading
from pathlib import Path
from types import MappingProxyType

import numpy as np

from . import table_hdf5
from .chart_bounds import chart_bounds, has_chart
from .errors import ParameterError, TableError, UnsupportedValenceError
from .table_schema import (CONTENTS, FORMAT, FORMAT_VERSION, check_group, group_of, parse_group,
                           valence_group)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "CONTENTS",
    "content_digest",
    "contents_index",
    "default_table_path",
    "load_tables",
    "Tables",
    "valence_group",
]


def _sha256(data=b""):
    import hashlib  # on first use: `import bclss_runtime` stays light (OpenSSL bindings)

    return hashlib.sha256(data)


def content_digest(datasets):
    """SHA-256 over sorted dataset paths; for each: path, dtype, shape and C-order bytes.

    Parameters
    ----------
    datasets : dict of str -> numpy array or scalar
        Dataset path -> data.

    Returns
    -------
    digest : str
        64 hex digits. HDF5 files are not byte-reproducible; this compares contents.
    """
    h = _sha256()
    for name in sorted(datasets):
        a = np.asarray(datasets[name])
        h.update(name.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes(order="C"))
    return h.hexdigest()


def contents_index(datasets):
    """The group index ``/contents`` of a set of datasets and its root digest.

    Parameters
    ----------
    datasets : dict of str -> numpy array or scalar
        Full dataset path -> data; every path must lie in a digest group
        (:func:`bclss_runtime.table_schema.group_of`).

    Returns
    -------
    contents : str
        Compact JSON with sorted keys: group path -> ``{"digest": content_digest of the
        group's datasets (full paths), "datasets": sorted paths relative to the group}``.
    root_digest : str
        SHA-256 (hex) of the UTF-8 bytes of ``contents``.

    Raises
    ------
    ValueError
        A dataset path in no digest group.
    """
    groups = {}
    for name in datasets:
        groups.setdefault(group_of(name), []).append(name)
    index = {
        g: {"digest": content_digest({k: datasets[k] for k in names}),
            "datasets": sorted(k[len(g) + 1:] for k in names)}
        for g, names in groups.items()
    }
    text = json.dumps(index, sort_keys=True, separators=(",", ":"))
    return text, _sha256(text.encode()).hexdigest()


def default_table_path():
    """Path of the embedded default tables.

    Inside an installed wheel the file is ``bclss_runtime/data/bclss_tables.h5``; in a
    source checkout (editable install) it is ``tables/bclss_tables.h5`` of the
    repository, which the wheel build copies.
    """
    from importlib import resources  # here: it pulls in tempfile, shutil, bz2, ...

    packaged = resources.files("bclss_runtime") / "data" / "bclss_tables.h5"
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "tables" / "bclss_tables.h5"


class Tables:
    """The datasets and metadata of one table file, read group by group on first use.

    Obtain one with :func:`load_tables` (or :meth:`from_datasets` for data in memory).
    Arrays handed out are read-only and shared; 0-d datasets come as numpy scalars.

    Attributes
    ----------
    path : pathlib.Path
        The file (as first opened).
    attrs : mapping
        Root attributes (format, format_version, generator_version, command, created,
        library_versions, content_digest, valences, chart_valences, ...), read-only.
    """

    def __init__(self, path, attrs, groups, root_digest):
        self.path = Path(path)
        self.attrs = MappingProxyType(dict(attrs))
        self._groups = dict(groups)  # group path -> (digest, sorted tuple of names)
        self._root_digest = root_digest
        self._data = {}  # full path -> read-only data, for the groups read
        self._dattrs = {}  # group -> {relative path -> attributes}, read on request
        self._loaded = set()
        self._charts = {}
        self._lock = threading.RLock()

    def __repr__(self):
        return f"Tables({str(self.path)!r}, {len(self._groups)} groups, {len(self._loaded)} read)"

    @classmethod
    def from_datasets(cls, datasets, attrs=None, dataset_attrs=None, path="<in memory>"):
        """Tables held in memory (tests, experiments), checked like a file's groups.

        Parameters
        ----------
        datasets : dict of str -> numpy array or scalar
            Full dataset path -> data (copied into read-only arrays).
        attrs : dict, optional
            Root attributes; the format, version and root digest are set.
        dataset_attrs : dict of str -> dict, optional
        path : str or os.PathLike
            Name used in messages.

        Returns
        -------
        Tables

        Raises
        ------
        TableError
            A dataset outside the schema's groups, or one that fails its checks.
        """
        arrays = {}
        for name, value in datasets.items():
            a = np.array(value)
            arrays[name] = a[()] if a.ndim == 0 else table_hdf5.frozen(a)
        try:
            text, root = contents_index(arrays)
        except ValueError as exc:
            raise TableError(f"{path}: {exc}") from None
        groups = {g: (e["digest"], tuple(e["datasets"])) for g, e in json.loads(text).items()}
        full = dict(attrs or {}, format=FORMAT, format_version=FORMAT_VERSION, content_digest=root)
        t = cls(path, full, groups, root)
        for g, (_, names) in groups.items():
            part = {k: arrays[f"{g}/{k}"] for k in names}
            check_group(t.path, g, part)
            t._keep(g, part)
            t._dattrs[g] = {k: MappingProxyType(dict((dataset_attrs or {}).get(f"{g}/{k}", {})))
                            for k in names}
        return t

    # ---- what is in the file (from /contents; reads no group) ----

    def groups(self):
        """Sorted paths of the file's digest groups."""
        return sorted(self._groups)

    def dataset_names(self):
        """Sorted full paths of every dataset in the file (reads no group)."""
        return sorted(f"{g}/{k}" for g, (_, names) in self._groups.items() for k in names)

    def valences(self, scheme="bclss"):
        """Sorted valences present for ``scheme`` (reads no group)."""
        out = []
        for g in self._groups:
            n, name = parse_group(g)
            if n is not None and name == scheme:
                out.append(n)
        return sorted(out)

    def has(self, n, scheme, name):
        """True when dataset ``name`` exists for valence n and scheme (reads no group)."""
        return self.has_dataset(f"{valence_group(n, scheme)}/{name}")

    def chart_valences(self, scheme="bclss"):
        """Sorted valences whose group carries the chart data
        (:func:`bclss_runtime.chart_bounds.has_chart`); reads no group."""
        return [n for n in self.valences(scheme) if has_chart(self, n, scheme)]

    def has_dataset(self, path):
        """True when the file lists the dataset at full ``path`` (reads no group)."""
        try:
            group = group_of(path)
        except ValueError:
            return False
        entry = self._groups.get(group)
        return entry is not None and path[len(group) + 1:] in entry[1]

    def has_charts(self, scheme="bclss"):
        """True when the file carries chart data for some valence of ``scheme``
        (a ``bclss-tables generate --no-charts`` file has none); reads no group."""
        return bool(self.chart_valences(scheme))

    # ---- data (reads the group on first use) ----

    def get(self, n, scheme, name):
        """Dataset ``name`` of valence ``n`` and ``scheme``; reads its group on first use.

        Parameters
        ----------
        n : int
        scheme : {"bclss", "loop"}
        name : str
            Path inside the group, e.g. ``"W"`` or ``"A/indptr"`` (tables/SCHEMA.md).

        Returns
        -------
        data : read-only numpy array, or numpy scalar for a 0-d dataset

        Raises
        ------
        UnsupportedValenceError
            The file has no such valence (the message lists the ones it has).
        TableError
            The valence exists but lacks that dataset, or its group is damaged or fails
            the schema's checks (the message names the file and the group / dataset).
        """
        group = valence_group(n, scheme)
        if group not in self._groups:
            raise UnsupportedValenceError(
                f"valence {n} ({scheme}) is not in {self.path}; it has {_ranges(self.valences(scheme))}"
            )
        if name not in self._groups[group][1]:
            raise TableError(f"{self.path}: valence {n} ({scheme}) has no dataset {name!r}")
        self._load(group)
        return self._data[f"{group}/{name}"]

    def dataset(self, path):
        """Any dataset by its full path, e.g. ``"bclss/box_spline/coefficients"``.

        Returns
        -------
        data : read-only numpy array, or numpy scalar for a 0-d dataset

        Raises
        ------
        TableError
            No such dataset, or its group is damaged or fails the schema's checks.
        """
        group = self._group_holding(path)
        self._load(group)
        return self._data[path]

    def attributes(self, path):
        """The attributes of the dataset at full ``path`` (a new dict).

        Raises
        ------
        TableError
            As :meth:`dataset`.
        """
        group = self._group_holding(path)
        return dict(self._load_attrs(group)[path[len(group) + 1:]])

    def read_all(self):
        """Every dataset: a new dict full path -> read-only data (reads every group)."""
        for g in self.groups():
            self._load(g)
        return {k: self._data[k] for k in sorted(self._data)}

    def read_all_attributes(self):
        """Every dataset's attributes: a new dict full path -> dict (reads every group's
        attributes; dataset attributes are not covered by the digests)."""
        return {f"{g}/{k}": dict(v) for g in self.groups() for k, v in sorted(self._load_attrs(g).items())}

    def chart_bounds(self, n, scheme="bclss"):
        """The :class:`~bclss_runtime.chart_bounds.ChartBounds` of valence ``n``, built once.

        Raises
        ------
        UnsupportedValenceError, TableError
            As :func:`bclss_runtime.chart_bounds.chart_bounds`.
        """
        key = (int(n), scheme)
        with self._lock:
            if key not in self._charts:
                self._charts[key] = chart_bounds(self, key[0], scheme)
            return self._charts[key]

    def summary(self):
        """Multi-line human-readable summary of the file (reads no group)."""
        lines = [f"tables: {self.path}"]
        for key in ("format", "format_version", "generator_version", "created", "command"):
            if key in self.attrs:
                lines.append(f"  {key}: {self.attrs[key]}")
        libs = self.attrs.get("library_versions")
        if libs:
            lines.append("  libraries: " + ", ".join(f"{k} {v}" for k, v in json.loads(libs).items()))
        for scheme in ("bclss", "loop"):
            lines.append(f"  {scheme} valences: {_ranges(self.valences(scheme))}; "
                         f"with charts: {_ranges(self.chart_valences(scheme))}")
        lines.append(f"  {len(self._groups)} groups, {len(self.dataset_names())} datasets; "
                     f"digest {self._root_digest[:16]}...")
        return "\n".join(lines)

    # ---- internals ----

    def _group_holding(self, path):
        if not self.has_dataset(path):
            raise TableError(f"{self.path} has no dataset {path!r}")
        return group_of(path)

    def _load(self, group):
        with self._lock:
            if group in self._loaded:
                return
            digest, names = self._groups[group]
            data = table_hdf5.read_group(self.path, group, names, self._root_digest)
            computed = content_digest({f"{group}/{k}": v for k, v in data.items()})
            if computed != digest:
                raise TableError(
                    f"{self.path}: group {group}: content digest mismatch (listed {digest}, "
                    f"computed {computed}): the group is damaged or was modified"
                )
            check_group(self.path, group, data)
            self._keep(group, data)

    def _load_attrs(self, group):
        with self._lock:
            if group not in self._dattrs:
                names = self._groups[group][1]
                found = table_hdf5.read_group_attrs(self.path, group, names, self._root_digest)
                self._dattrs[group] = {k: MappingProxyType(v) for k, v in found.items()}
            return self._dattrs[group]

    def _keep(self, group, data):
        for k, v in data.items():
            self._data[f"{group}/{k}"] = table_hdf5.frozen(v)
        self._loaded.add(group)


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


# ---- files ----

_CACHE = {}  # resolved path -> ((size, mtime_ns, inode), Tables)
_CACHE_LOCK = threading.Lock()


def load_tables(path=None):
    """Open a bclss table file and check its header; groups are read on first use.

    Parameters
    ----------
    path : str or os.PathLike, optional
        Table file; default: the embedded tables (:func:`default_table_path`).

    Returns
    -------
    Tables
        The same object for every call on an unchanged file (same resolved path, size,
        modification time and inode); a changed file is opened anew.

    Raises
    ------
    ParameterError
        ``path`` is neither None, a str nor an os.PathLike.
    TableError
        The file does not exist, is a directory or another non-regular file, is not
        readable, is not HDF5 or is truncated, is not a bclss table file, or its group
        index does not match the root digest. The message names the file.
    TableVersionError
        Its ``format_version`` is not 2 (format_version 1 files must be regenerated).

    Notes
    -----
    A group that is damaged or fails the schema raises :class:`TableError` (naming the
    file and the group or dataset) when it is first read, from :meth:`Tables.get` and
    the other data accessors.
    """
    p = _table_path(path)
    before = table_hdf5.regular_file(p)
    key = p.resolve()
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0] == before:
            return hit[1]
    tables = _open(p)
    if table_hdf5.regular_file(p) == before:  # unchanged while we read it: keep it
        with _CACHE_LOCK:
            _CACHE[key] = (before, tables)
    return tables


def _table_path(path):
    if path is None:
        return default_table_path()
    if isinstance(path, (str, os.PathLike)):
        text = os.fspath(path)
        if isinstance(text, str) and text:
            return Path(text)
        raise ParameterError(f"tables: path {path!r} is empty or not text; give a str or os.PathLike")
    raise ParameterError(
        f"tables: expected a path (str or os.PathLike) to a bclss table file, or None for the "
        f"embedded tables; got {type(path).__name__} {path!r}"
    )


def _open(p):
    attrs, text = table_hdf5.read_header(p)
    root = attrs.get("content_digest")
    computed = _sha256(text.encode()).hexdigest()
    if computed != root:
        raise TableError(f"{p}: root digest mismatch (stored {root!r}, /{CONTENTS} gives {computed!r}): "
                         "the group index is damaged or was modified")
    return Tables(p, attrs, _parse_contents(p, text), root)


def _parse_contents(p, text):
    try:
        index = json.loads(text)
        groups = {}
        for g, entry in index.items():
            parse_group(g)
            digest, names = entry["digest"], entry["datasets"]
            if not (isinstance(digest, str) and len(digest) == 64 and isinstance(names, list)
                    and names and all(isinstance(k, str) and k for k in names)):
                raise ValueError(f"entry {g!r}")
            groups[g] = (digest, tuple(sorted(names)))
        return groups
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise TableError(f"{p}: the group index /{CONTENTS} is malformed ({exc})") from None
