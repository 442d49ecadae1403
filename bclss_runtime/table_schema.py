"""The layout of a bclss table file and the checks of what is read from it.

``tables/SCHEMA.md`` is the contract; this module states it as data. A table file holds
*digest groups*: ``bclss/valence_NN/<scheme>`` (one valence and scheme) and the other
groups directly under ``bclss`` (``bclss/box_spline``). The reader reads a file group by
group and checks every dataset of a group against :func:`check_group` when it first reads
the group: dtype, shape (in terms of the valence n and the mode count m), finiteness and
value range, and the consistency of datasets that belong together (the four parts of a
CSR matrix, ``theta`` / ``r_lo`` / ``r_hi``, ``chart`` / ``chart_r`` / ``chart_theta``).
Nothing here opens a file or imports h5py.
"""

import math
from typing import NamedTuple

import numpy as np

from .errors import TableError

__all__ = ["CONTENTS", "FORMAT", "FORMAT_VERSION", "ROOT", "check_group", "group_of", "parse_group",
           "valence_group"]

FORMAT = "bclss-tables"
FORMAT_VERSION = 2
CONTENTS = "contents"  # root dataset: the group index
ROOT = "bclss"
_VALENCE = "valence_"
_TWO_PI = 2.0 * math.pi


def valence_group(n, scheme):
    """HDF5 group path of one valence and scheme, e.g. ``bclss/valence_07/bclss``."""
    return f"{ROOT}/{_VALENCE}{int(n):02d}/{scheme}"


def parse_group(group):
    """Split a digest-group path.

    Parameters
    ----------
    group : str
        E.g. ``"bclss/valence_07/loop"`` or ``"bclss/box_spline"``.

    Returns
    -------
    valence : int or None
        The valence of a valence group, None for another group.
    name : str
        The scheme of a valence group, else the group's own name (``"box_spline"``).

    Raises
    ------
    ValueError
        ``group`` is not the path of a digest group.
    """
    parts = str(group).split("/")
    if parts[0] != ROOT or any(not p for p in parts):
        raise ValueError(f"{group!r} is not a group under {ROOT}/")
    if parts[1].startswith(_VALENCE):
        digits = parts[1][len(_VALENCE):]
        if len(parts) != 3 or not digits.isdigit() or len(digits) < 2:
            raise ValueError(f"{group!r} is not a group {ROOT}/{_VALENCE}NN/<scheme>")
        return int(digits), parts[2]
    if len(parts) != 2:
        raise ValueError(f"{group!r} is not a group {ROOT}/<name>")
    return None, parts[1]


def group_of(name):
    """The digest group holding dataset ``name``.

    Parameters
    ----------
    name : str
        Full dataset path, e.g. ``"bclss/valence_07/bclss/A/indptr"``.

    Returns
    -------
    group : str
        ``"bclss/valence_07/bclss"`` for a valence's dataset, ``"bclss/<name>"`` for one of
        another group.

    Raises
    ------
    ValueError
        The path lies in no digest group (for example ``"bclss/x"``).
    """
    parts = str(name).split("/")
    depth = 3 if len(parts) > 1 and parts[1].startswith(_VALENCE) else 2
    if len(parts) <= depth:
        raise ValueError(f"dataset {name!r} lies in no table group (see tables/SCHEMA.md)")
    group = "/".join(parts[:depth])
    parse_group(group)
    return group


class _Spec(NamedTuple):
    """One dataset: dtype code, shape (ints, or names of sizes shared between datasets),
    closed lower / upper bound (``hi_open``: upper bound excluded) or the exact contents."""

    dtype: str
    shape: tuple
    lo: float = None
    hi: float = None
    hi_open: bool = False
    equals: tuple = None


_DTYPES = {"f8": ("f", 8), "i8": ("i", 8), "u1": ("u", 1)}
_FLAG = _Spec("u1", (), hi=1)  # 0 / 1
_ANGLE = dict(lo=0.0, hi=_TWO_PI, hi_open=True)
_UNIT = dict(lo=0.0, hi=1.0)
_CHART_CORE = ("r_min", "r_max", "theta", "r_lo", "r_hi")
_CHART_SAMPLED = ("chart", "chart_r", "chart_theta")
_CSR_PARTS = ("indptr", "indices", "data", "shape")
_INCREASING = ("theta", "chart_r", "chart_theta")


def _valence_specs(n):
    m = 6 if n >= 5 else 3
    N, N3 = 3 * n + 1, 6 * n + 1
    spec = {
        "beta": _Spec("f8", ()),
        "kappa": _Spec("f8", ()),
        "spoke_weights": _Spec("f8", (n,)),
        "spoke_eigenvalues": _Spec("f8", (n,)),
        "eigenvalues": _Spec("f8", (N,)),
        "eigenvalue_fourier_index": _Spec("i8", (N,), lo=0, hi=n // 2),
        "leading_eigenvalues": _Spec("f8", (m,)),
        "right_eigenvectors": _Spec("f8", (N, m)),
        "right_eigenvectors_ring": _Spec("f8", (N3, m)),
        "left_eigenvectors": _Spec("f8", (m, N)),
        "W": _Spec("f8", (m, n + 1)),
        "W_pinv": _Spec("f8", (n + 1, m)),
        "r_min": _Spec("f8", (), **_UNIT),
        "r_max": _Spec("f8", (), **_UNIT),
        "r_min_at": _Spec("f8", (6,)),
        "r_max_at": _Spec("f8", (6,)),
        "theta": _Spec("f8", ("T",), **_ANGLE),
        "r_lo": _Spec("f8", ("T",), **_UNIT),
        "r_hi": _Spec("f8", ("T",), **_UNIT),
        "chart": _Spec("u1", ("R", "T2"), hi=2),  # 0 / 1 / 2
        "chart_r": _Spec("f8", ("R",), **_UNIT),
        "chart_theta": _Spec("f8", ("T2",), **_ANGLE),
    }
    for flag in ("characteristic_map_regular", "psi3_elliptic", "psi45_hyperbolic", "rows_monotone",
                 "elliptic_everywhere", "hyperbolic_everywhere"):
        spec[flag] = _FLAG
    spec.update(_evaluation_specs(n))
    for mat, (rows, cols) in (("A", (N, N)), ("Abar", (N3, N))):
        spec[f"{mat}/indptr"] = _Spec("i8", (rows + 1,), lo=0)
        spec[f"{mat}/indices"] = _Spec("i8", (f"{mat}.nnz",), lo=0, hi=cols - 1)
        spec[f"{mat}/data"] = _Spec("f8", (f"{mat}.nnz",))
        spec[f"{mat}/shape"] = _Spec("i8", (2,), equals=(rows, cols))
    return spec


# exact evaluation (docs/exact_evaluation.md): the complete eigenbasis of A, sub-group evaluation/
EVALUATION = "evaluation"
_EVALUATION_SET = ("eigenvalues", "fourier_index", "jordan", "coefficients", "net_values", "net_points",
                   "net_index", "triangles")


def _evaluation_specs(n):
    K = 3 * n + 1
    e = EVALUATION
    return {
        f"{e}/eigenvalues": _Spec("f8", (K,), lo=0.0, hi=1.0),
        f"{e}/fourier_index": _Spec("i8", (K,), lo=0, hi=n // 2),
        f"{e}/jordan": _Spec("i8", (K,), lo=-1, hi=K - 1),
        f"{e}/coefficients": _Spec("f8", (K, n + 6)),
        f"{e}/net_values": _Spec("f8", ("Q", K)),
        f"{e}/net_points": _Spec("i8", ("Q",), lo=1, hi=15 * n),
        f"{e}/net_index": _Spec("i8", (12, 12), lo=0),
        f"{e}/triangles": _Spec("i8", (12, 3), lo=0, hi=4),
    }


def _check_evaluation(datasets, fail):
    """The evaluation/ set: all or none; indices inside net_values; eigenvalue 1 first; chains valid."""
    names = [f"{EVALUATION}/{k}" for k in _EVALUATION_SET]
    present = [k for k in names if k in datasets]
    if not present:
        return
    if len(present) != len(names):
        missing = [k for k in names if k not in datasets]
        fail(present[0], f"is present but {', '.join(missing)} of the same set is missing")
    e = EVALUATION
    q = np.asarray(datasets[f"{e}/net_values"]).shape[0]
    if np.asarray(datasets[f"{e}/net_index"]).max() >= q:
        fail(f"{e}/net_index", f"refers to a row >= {q}, the number of rows of {e}/net_values")
    lam = np.asarray(datasets[f"{e}/eigenvalues"])
    if lam[0] != 1.0:
        fail(f"{e}/eigenvalues", f"starts with {lam[0]}; mode 0 must be the eigenvalue 1 (all ones)")
    jordan = np.asarray(datasets[f"{e}/jordan"])
    for i in np.flatnonzero(jordan >= 0):
        j = int(jordan[i])
        if j == i or jordan[j] != -1 or abs(lam[j] - lam[i]) > 1e-15:
            fail(f"{e}/jordan", f"links mode {i} to mode {j}, which is not an eigenvector of the same eigenvalue")


_OTHER_SPECS = {
    "box_spline": {
        "coefficients": _Spec("f8", (12, 15)),
        "offsets": _Spec("i8", (12, 2)),
        "monomials": _Spec("i8", (15, 2), lo=0, hi=4),
    },
}


_CERT_ITEMS = {
    "r_min": _Spec("f8", (2,), **_UNIT), "r_max": _Spec("f8", (2,), **_UNIT),
    "r_min_T": _Spec("f8", (), lo=0.0), "r_max_S": _Spec("f8", (), lo=0.0),
    "r_min_tree": _Spec("u1", ("K1",), hi=4), "r_max_tree": _Spec("u1", ("K2",), hi=4),
    "r_min_witness": _Spec("f8", (5,)), "r_max_witness": _Spec("f8", (5,)),
    "jacobian_tree": _Spec("u1", ("K3",), hi=4), "jacobian_sign": _Spec("i8", (), lo=-1, hi=1),
    "r_max_one_witness": _Spec("f8", (4,)), "r_min_zero_witness": _Spec("f8", (3,)),
    "psi3_elliptic_tree": _Spec("u1", ("K4",), hi=4), "psi45_hyperbolic_tree": _Spec("u1", ("K5",), hi=4),
}


def _certificate_specs(datasets):
    """Specs of the certificates group (generator.certificate_tables): valence_NN/<scheme>/<item>."""
    specs = {}
    for name in datasets:
        parts = name.split("/")
        if (len(parts) == 3 and parts[0].startswith(_VALENCE) and parts[0][len(_VALENCE):].isdigit()
                and parts[1] in ("bclss", "loop") and parts[2] in _CERT_ITEMS):
            spec = _CERT_ITEMS[parts[2]]
            if parts[2].endswith("_tree"):  # its own length
                spec = spec._replace(shape=(f"{name}.size",))
            specs[name] = spec
    return specs


_CELL_ITEMS = {
    "cell_bounds": {"grid": _Spec("i8", (), lo=1), "lo": _Spec("f8", ("C",), **_UNIT),
                    "hi": _Spec("f8", ("C",), **_UNIT)},
    "cell_certificates": {"lo_T": _Spec("f8", ("C",), lo=0.0), "hi_S": _Spec("f8", ("C",), lo=0.0),
                          "lo_scale": _Spec("f8", (), lo=0.0), "hi_scale": _Spec("f8", (), lo=0.0),
                          "lo_tree": _Spec("u1", ("K",), hi=4), "hi_tree": _Spec("u1", ("K",), hi=4)},
}


def _cell_specs(kind, datasets):
    """Specs of the cell groups (generator.cell_certificates): valence_NN/<scheme>/<item>.

    Sizes are per valence (``C`` ring cells, each tree its own length K)."""
    specs = {}
    for name in datasets:
        parts = name.split("/")
        if (len(parts) == 3 and parts[0].startswith(_VALENCE) and parts[0][len(_VALENCE):].isdigit()
                and parts[1] in ("bclss", "loop") and parts[2] in _CELL_ITEMS[kind]):
            spec = _CELL_ITEMS[kind][parts[2]]
            size = f"{name}.size" if parts[2].endswith("_tree") else f"{parts[0]}/{parts[1]}.C"
            specs[name] = spec._replace(shape=(size,) * len(spec.shape))
    return specs


def _check_cell_bounds(datasets, fail):
    """lo <= hi in every cell (r_lo <= r_hi: no (r, theta) is both elliptic and hyperbolic)."""
    for name in datasets:
        if name.endswith("/lo") and name[:-2] + "hi" in datasets:
            lo, hi = np.asarray(datasets[name]), np.asarray(datasets[name[:-2] + "hi"])
            if lo.shape == hi.shape and np.any(lo > hi):
                fail(name, f"exceeds {name[:-2]}hi in cell {int(np.argmax(lo > hi))}; a lower bound of r_lo "
                           "cannot exceed an upper bound of r_hi")


def check_group(source, group, datasets):
    """Check the datasets of one group against the schema.

    Parameters
    ----------
    source : str or os.PathLike
        The file, for messages.
    group : str
        Digest-group path (:func:`group_of`).
    datasets : dict of str -> numpy array or numpy scalar
        Dataset path relative to ``group`` -> its data.

    Raises
    ------
    TableError
        A dataset the schema does not list, a wrong dtype or shape, a NaN / infinity, a
        value out of range, or datasets that belong together and disagree (unequal ``theta``,
        ``r_lo``, ``r_hi`` lengths; inconsistent CSR parts; half a chart). The message names
        the file and the dataset path.

    Notes
    -----
    Float datasets must be finite everywhere. Sizes named by letters (``T`` for the theta
    grid, ``R`` x ``T2`` for the sampled chart, the CSR entry counts) must agree between
    the datasets that share them.
    """
    n, kind = parse_group(group)
    where = ""
    if n is not None:
        specs = _valence_specs(n)
        where = f" for n = {n}"
    elif kind == "certificates":
        specs = _certificate_specs(datasets)
    elif kind in _CELL_ITEMS:
        specs = _cell_specs(kind, datasets)
    elif kind in _OTHER_SPECS:
        specs = _OTHER_SPECS[kind]
    else:
        raise TableError(f"{source}: group {group} is not one tables/SCHEMA.md describes")

    def fail(name, what):
        raise TableError(f"{source}: dataset {group}/{name} {what}")

    sizes = {}  # shared size name -> (value, dataset that set it)
    for name in sorted(datasets):
        spec = specs.get(name)
        if spec is None:
            fail(name, "is not in tables/SCHEMA.md")
        a = np.asarray(datasets[name])
        kind_code, itemsize = _DTYPES[spec.dtype]
        if a.dtype.kind != kind_code or a.dtype.itemsize != itemsize:
            fail(name, f"has dtype {a.dtype}; the schema says {spec.dtype}")
        if a.ndim != len(spec.shape):
            fail(name, f"has shape {a.shape}; the schema says {_shape_text(spec.shape)}{where}")
        for got, want in zip(a.shape, spec.shape):
            if isinstance(want, str):
                if want not in sizes:
                    sizes[want] = (got, name)
                elif sizes[want][0] != got:
                    fail(name, f"has shape {a.shape} but {group}/{sizes[want][1]} gives {want} = "
                               f"{sizes[want][0]}; the schema says {_shape_text(spec.shape)}")
            elif got != want:
                fail(name, f"has shape {a.shape}; the schema says {_shape_text(spec.shape)}{where}")
        _check_values(a, spec, lambda what, name=name: fail(name, what))
    _check_sets(datasets, fail)
    _check_evaluation(datasets, fail)
    if kind == "cell_bounds":
        _check_cell_bounds(datasets, fail)
    for prefix in ("A", "Abar"):
        if f"{prefix}/indptr" in datasets:
            _check_csr(prefix, datasets, fail)


def _shape_text(shape):
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _check_values(a, spec, fail):
    if a.dtype.kind == "f" and a.size and not np.isfinite(a).all():
        if a.ndim == 0:
            fail(f"is {a}; the schema says finite")
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        fail(f"holds {a[bad]} at index {bad}; the schema says finite")
    if not a.size:
        return
    if spec.equals is not None and tuple(int(v) for v in a) != spec.equals:
        fail(f"is {tuple(int(v) for v in a)}; the schema says {spec.equals}")
    if spec.lo is not None and a.min() < spec.lo:
        fail(f"holds {a.min()} < {spec.lo}; the schema says >= {spec.lo}")
    if spec.hi is not None:
        top = a.max()
        if top > spec.hi or (spec.hi_open and top >= spec.hi):
            fail(f"holds {top}; the schema says {'<' if spec.hi_open else '<='} {spec.hi}")


def _check_sets(datasets, fail):
    for members in (_CHART_CORE, _CHART_SAMPLED) + tuple(
            tuple(f"{m}/{p}" for p in _CSR_PARTS) for m in ("A", "Abar")):
        present = [m for m in members if m in datasets]
        if present and len(present) != len(members):
            missing = [m for m in members if m not in datasets]
            fail(present[0], f"is present but {', '.join(missing)} of the same set is missing")
    for name in _INCREASING:
        if name in datasets:
            a = np.asarray(datasets[name])
            if a.size < 2 or not (np.diff(a) > 0).all():
                fail(name, "is not a strictly increasing grid of at least 2 values")


def _check_csr(prefix, datasets, fail):
    indptr = np.asarray(datasets[f"{prefix}/indptr"])
    nnz = np.asarray(datasets[f"{prefix}/indices"]).size
    if indptr[0] != 0 or indptr[-1] != nnz or (np.diff(indptr) < 0).any():
        fail(f"{prefix}/indptr", f"is not a CSR row pointer for {nnz} entries "
                                 f"(must start at 0, not decrease, end at {nnz})")
