"""bclss runtime: Loop / BCLSS subdivision with curvature control on triangle meshes.

Depends on numpy, scipy and h5py only; never imports sympy or the generator.
"""

from .errors import (
    BclssError,
    MeshError,
    ParameterError,
    TableError,
    TableVersionError,
    UnsupportedValenceError,
)
from .table_file import Tables, load_tables

__version__ = "0.1.0"

__all__ = [
    "BclssError",
    "MeshError",
    "ParameterError",
    "TableError",
    "TableVersionError",
    "UnsupportedValenceError",
    "Tables",
    "load_tables",
    "__version__",
]
