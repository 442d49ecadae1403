"""The runtime's parameters in one place: allowed values, defaults and their checks.

Every public function and both command lines (``bclss``, ``bclss-tables``) check their
arguments with these functions, so a value is refused with the same
:class:`~bclss_runtime.errors.ParameterError` (also a ``ValueError``) wherever it
enters; :func:`argparse_type` turns a check into an argparse ``type=`` that reports
the same message as a usage error.

Size guard. Every step of 1-to-4 refinement multiplies the faces by 4, so a few levels
too many exhaust the memory (``--levels 10`` on the 902-face bunny would be 946 M
faces). Functions that refine check the predicted face count first
(:func:`check_output_size`) against ``max_faces`` (default :data:`MAX_FACES`, 2**26 =
67 M faces, about 5 GB at the peak of subdividing; pass a larger ``max_faces`` to go
beyond) and raise a ParameterError naming the estimate and the limit before
allocating anything.
"""

import math
from numbers import Real

import numpy as np

from .errors import ParameterError

__all__ = [
    "SCHEMES",
    "TARGETS",
    "OPTIMIZE_TARGETS",
    "BOUNDS",
    "METHODS",
    "DEFAULT_MARGIN",
    "MAX_FACES",
    "check_choice",
    "check_scheme",
    "check_int",
    "check_margin",
    "check_positive",
    "check_output_size",
    "argparse_type",
    "resolve_tables",
    "isolation_steps_type",
]

SCHEMES = ("bclss", "loop")
"""Subdivision rules: the bounded-curvature Loop scheme, or Loop (1987)."""
TARGETS = ("nearest", "elliptic", "hyperbolic")
"""Class a correction aims for; ``nearest`` is the reachable one needing the smaller change."""
OPTIMIZE_TARGETS = ("min_norm", "paper")
"""How the local optimisation picks its target (docs/corrections.md)."""
BOUNDS = ("chart", "chart_free")
"""``chart``: the boundaries r_lo(theta), r_hi(theta); ``chart_free``: r_min, r_max."""
METHODS = ("optimize", "symmetric")
"""Correction methods; ``optimize`` (local optimisation) is the default."""
DEFAULT_MARGIN = 0.02
"""Safety margin in r beyond the chart boundary a correction aims for (about 40 % of the
narrowest hybrid band of the paper's Table 1, n = 7: 0.404..0.455, and far above the
accuracy of the stored boundaries (linear interpolation errs by up to 4.2e-5 at their kinks))."""
MAX_FACES = 2**26
"""Default limit on the faces a refinement may produce (67,108,864)."""


def _is_int(value):
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value):
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def check_choice(value, name, choices):
    """Return ``value`` if it is one of ``choices`` (strings), else raise ParameterError."""
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_scheme(scheme):
    """Return ``scheme`` if it is ``"bclss"`` or ``"loop"``, else raise ParameterError."""
    return check_choice(scheme, "scheme", SCHEMES)


def check_int(value, name, minimum=0, maximum=None):
    """Return ``value`` as int if it is an integer in ``[minimum, maximum]`` (bools refused)."""
    if not _is_int(value) or value < minimum or (maximum is not None and value > maximum):
        rng = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ParameterError(f"{name} must be an integer {rng}, got {value!r}")
    return int(value)


def check_margin(margin):
    """Return ``margin`` as float if it is a finite number >= 0."""
    if not _is_real(margin) or not 0 <= margin < np.inf:
        raise ParameterError(f"margin must be a finite number >= 0, got {margin!r}")
    return float(margin)


def check_positive(value, name):
    """Return ``value`` as float if it is a finite number > 0."""
    if not _is_real(value) or not 0 < value < np.inf:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def check_output_size(n_faces, levels, max_faces=None, what="subdivision"):
    """Refuse a refinement whose output would exceed ``max_faces`` faces.

    Parameters
    ----------
    n_faces : int
        Faces of the mesh that is refined.
    levels : int
        Steps of 1-to-4 refinement.
    max_faces : int, optional
        Limit; default :data:`MAX_FACES`.
    what : str
        What is refined, for the message.

    Returns
    -------
    n_out : int
        ``n_faces * 4**levels``.

    Raises
    ------
    ParameterError
        The estimate exceeds the limit (the message names both and how to raise it).
    """
    limit = MAX_FACES if max_faces is None else check_int(max_faces, "max_faces", 1)
    levels = int(levels)
    if levels > 200:  # 4**levels itself would be a huge integer: estimate in logarithms
        exp10 = math.log10(max(int(n_faces), 1)) + levels * math.log10(4)
        estimate = f"about 10^{exp10:.0f} faces"
    else:
        n_out = int(n_faces) * 4**levels
        if n_out <= limit:
            return n_out
        mem = n_out * 48 / 2**30  # faces (int64) + about one vertex per two faces, float64, x2 at the peak
        estimate = f"{n_out:,} faces (about {mem:.3g} GiB at the peak)"
    raise ParameterError(
        f"{what} to {levels} level{'s' if levels != 1 else ''} would make {estimate}, above the limit "
        f"of {limit:,} faces; use fewer levels or raise max_faces (CLI: --max-faces)"
    )


def argparse_type(check, *args):
    """An argparse ``type=`` callable: parse the text as int or float, then apply ``check``.

    Parameters
    ----------
    check : callable
        One of the checks above, called as ``check(value, *args)``.
    *args
        Its further arguments (the name, bounds).

    Returns
    -------
    convert : callable
        Raises ``argparse.ArgumentTypeError`` with the check's message.
    """
    import argparse

    def convert(text):
        try:
            value = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        try:
            return check(value, *args)
        except ParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = getattr(check, "__name__", "value")
    return convert


def isolation_steps_type(text):
    """argparse ``type=`` of ``--isolation-steps``: ``auto`` or an integer 0..3."""
    import argparse

    if text == "auto":
        return "auto"
    try:
        return check_int(int(text), "--isolation-steps", 0, 3)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be auto, 0, 1, 2 or 3, got {text!r}") from None
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def resolve_tables(tables):
    """The :class:`~bclss_runtime.table_file.Tables` a function should use.

    Parameters
    ----------
    tables : Tables, str, os.PathLike or None
        None: the embedded default tables (loaded once per process); a path: that file.

    Returns
    -------
    tables : Tables

    Raises
    ------
    ParameterError
        ``tables`` is of another type.
    TableError
        The file cannot be used.
    """
    import os

    from .errors import TableError
    from .table_file import Tables, load_tables

    if tables is None:
        return load_tables()
    if isinstance(tables, (str, os.PathLike)):
        try:
            return load_tables(tables)
        except TableError as exc:  # name the parameter as well as the file
            raise type(exc)(f"tables: {exc}") from None
    if isinstance(tables, Tables):
        return tables
    raise ParameterError(f"tables must be a Tables object (load_tables()), a path or None, "
                         f"got {type(tables).__name__}")
