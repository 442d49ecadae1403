"""Copying whole rows of C-contiguous arrays as single items.

A *row* here is ``width`` consecutive elements: a point (3 floats), a (6, 3) block of
coefficients (18 floats). numpy's fancy assignment ``dst[rows] = src`` of short rows
copies element by element; viewing each row as one opaque item (``np.void`` of
``width * itemsize`` bytes) copies it in one move, 2-3x faster and the same bytes (NaN
payloads and signed zeros included). Used by the stencil engine (the subdivided points),
the first-step operator of :mod:`bclss_runtime.eigencoefficients` and the
classification's output arrays.
"""

import numpy as np

__all__ = ["put_rows"]


def _as_rows(a, width):
    """C-contiguous ``a`` as a 1-D array of items of ``width`` elements (a view; never a copy)."""
    v = a.view()
    v.shape = (-1, width)  # raises rather than copies
    return v.view(np.dtype((np.void, width * a.itemsize)))[:, 0]


def put_rows(dst, rows, src, width, gather=False):
    """Row ``rows[i]`` of ``dst`` := row ``i`` of ``src`` (or, with ``gather``, row ``rows[i]``).

    Parameters
    ----------
    dst : C-contiguous array
        Written in place, seen as rows of ``width`` elements.
    rows : (k,) int array
        Row indices into ``dst`` (and, with ``gather``, into ``src``).
    src : C-contiguous array of ``dst``'s dtype
        ``k`` rows of ``width`` elements (or, with ``gather``, at least ``max(rows) + 1``).
    width : int
        Elements per row.
    gather : bool
        Take row ``rows[i]`` of ``src`` instead of row ``i``.

    Raises
    ------
    ValueError or AttributeError
        ``dst`` or ``src`` cannot be seen as rows without a copy (not C-contiguous): it
        never writes into a silent copy.
    """
    s = _as_rows(src, width)
    _as_rows(dst, width)[rows] = s.take(rows) if gather else s
