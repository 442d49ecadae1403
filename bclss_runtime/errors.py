"""The exception hierarchy of bclss.

Every error a caller can provoke derives from :class:`BclssError`, and also from the
built-in exception that describes it best, so ``except ValueError`` keeps working.
The CLIs catch :class:`BclssError`, print its message and exit with status 2.
"""

__all__ = [
    "BclssError",
    "MeshError",
    "ParameterError",
    "TableError",
    "TableVersionError",
    "UnsupportedValenceError",
    "OptionalDependencyError",
    "UsageError",
]


class BclssError(Exception):
    """Base class of all bclss errors."""


class MeshError(BclssError, ValueError):
    """A mesh is malformed; the message names the offending vertex, edge or face.

    Parameters
    ----------
    message : str
    vertex, face : int, optional
        0-based index of the first offending vertex / face, for callers that re-word the
        message in another numbering (a file reader names them as the file does).
    edge : (int, int), optional
        The offending edge's two vertices.
    """

    def __init__(self, message, *, vertex=None, face=None, edge=None):
        super().__init__(message)
        self.vertex = None if vertex is None else int(vertex)
        self.face = None if face is None else int(face)
        self.edge = None if edge is None else (int(edge[0]), int(edge[1]))


class ParameterError(BclssError, ValueError):
    """A function argument other than the mesh is invalid; the message names it."""


class TableError(BclssError, ValueError):
    """A table file is missing, malformed, tampered with or truncated; names the file."""


class TableVersionError(TableError):
    """A table file has a format_version this reader does not know."""


class UnsupportedValenceError(BclssError, KeyError):
    """A valence is not available (not tabled, or outside the method's scope)."""

    def __str__(self):  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class OptionalDependencyError(BclssError, ImportError):
    """An optional package a feature needs is not installed; the message gives the
    install command (for example ``pip install 'bclss[figures]'``)."""


def require(module, extra, feature):
    """Import an optional module or raise :class:`OptionalDependencyError`.

    Parameters
    ----------
    module : str
        Import name, e.g. ``"matplotlib"``.
    extra : str
        The bclss extra that installs it, e.g. ``"figures"``.
    feature : str
        What needs it, for the message (e.g. ``"drawing figures"``).

    Returns
    -------
    module : the imported module
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise OptionalDependencyError(
            f"{feature} needs {module.split('.')[0]}, which is not installed: pip install 'bclss[{extra}]'"
        ) from None


class UsageError(BclssError, ValueError):
    """A command-line usage error found after argument parsing (e.g. an unusable output path)."""
