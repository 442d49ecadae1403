"""bclss runtime: Loop / BCLSS subdivision with curvature control on triangle meshes.

Depends on numpy, scipy and h5py only; never imports sympy or the generator. Importing
the package loads numpy and the errors module alone: every public name below is imported
from its module on first use (PEP 562), so ``import bclss_runtime`` stays fast.

Public surface::

    from bclss_runtime import (Mesh, subdivide, subdivision_matrix, limit_positions,
                               limit_normals, gauss_curvature, evaluate, classify, correct_symmetric,
                               correct_optimize, correct_mesh, read_mesh, write_mesh,
                               load_tables, bundled_mesh)

The mathematics: the project's ``docs/`` folder.
"""

from .errors import (
    BclssError,
    MeshError,
    OptionalDependencyError,
    ParameterError,
    TableError,
    TableVersionError,
    UnsupportedValenceError,
)

__version__ = "0.2.0"

_PUBLIC = {
    "Mesh": "mesh",
    "subdivide": "subdivision",
    "subdivision_matrix": "subdivision",
    "limit_positions": "limit",
    "limit_normals": "limit",
    "gauss_curvature": "limit",
    "evaluate": "evaluation",
    "LimitEvaluation": "evaluation",
    "classify": "classification",
    "Classification": "classification",
    "correct_symmetric": "symmetric_correction",
    "correct_optimize": "local_optimisation",
    "correct_mesh": "correction",
    "read_mesh": "mesh_io",
    "read_mesh_file": "mesh_io",
    "write_mesh": "mesh_io",
    "load_tables": "table_file",
    "Tables": "table_file",
    "bundled_mesh": "bundled",
}

__all__ = [
    "BclssError",
    "MeshError",
    "OptionalDependencyError",
    "ParameterError",
    "TableError",
    "TableVersionError",
    "UnsupportedValenceError",
    "__version__",
    *_PUBLIC,
]


def __getattr__(name):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'bclss_runtime' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
