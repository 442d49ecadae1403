"""Assemble every dataset of the table file (the ``generate`` job).

Eigen part per valence and scheme (:mod:`generator.eigen_tables`); the chart part
(:mod:`generator.chart_tables`) when present and requested.
"""

from bclss_runtime.table_file import valence_group

from .eigen_tables import eigen_datasets
from .stencils import SCHEMES

__all__ = ["build_datasets"]


def _progress(iterable, enabled, desc):
    if not enabled:
        return iterable
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is in the generator extra; run without a bar otherwise
        return iterable
    return tqdm(iterable, desc=desc, unit="valence")


def build_datasets(valences, charts=True, progress=False):
    """All datasets for ``valences``.

    Returns
    -------
    datasets : dict of str -> (array, attrs)
        Full dataset paths.
    extra_attrs : dict
        Root attributes to add (valence lists, chart convergence figures).
    """
    out = {}
    for n in _progress(valences, progress, "eigenstructure"):
        for scheme in SCHEMES:
            for name, item in eigen_datasets(n, scheme).items():
                out[f"{valence_group(n, scheme)}/{name}"] = item
    extra = {"valences": list(valences)}
    return out, extra
