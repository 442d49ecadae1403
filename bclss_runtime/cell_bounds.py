"""Proven chart boundaries per theta cell, and which vertices they certify.

``bclss-tables certify-cells`` (``generator.cell_certificates``) proves, for each cell of
a valence's theta grid, a lower bound ``lo`` of r_lo and an upper bound ``hi`` of r_hi
over the whole cell (docs/certified_bounds.md):

- ``lo > 0``: D > 0 for every theta in the cell, every point of the spline ring and every
  r in [0, lo], so every such (r, theta) is elliptic; ``lo = 0`` claims nothing;
- ``hi < 1``: D < 0 for every theta in the cell, every point and every r in [hi, 1],
  so every such (r, theta) is hyperbolic; ``hi = 1`` claims nothing.

The bounds are stored in the digest group ``bclss/cell_bounds`` (a few kilobytes, read
by the runtime on first use), the proofs in ``bclss/cell_certificates`` (read only by
``bclss-tables verify-certificates``); tables/SCHEMA.md.

Cells. The full-circle grid has G cells 2 pi [m, m + 1] / G (G a multiple of
2n / gcd(n, 2), as the charts' theta grids). The ring chart has period 4 pi / n (and
2 pi / n for odd n: segment j of the ring is segment 0 turned by 4 pi j / n) and is even
in theta, so the G cells fall into C *ring cells* of the fundamental domain [0, P/2]
(P the period): ring cell j holds the full-circle cells j + s and -1 - j + s (mod G) for
every shift s = 2 G k / n. Their union is the circle, each cell once
(:func:`ring_cells`). A proof for ring cell j covers segment 0 of the ring over all its
cells, hence the whole ring over every one of them: the evenness is not assumed, the
mirrored cells are proven too.

A vertex is ``certified`` (:meth:`CellBounds.certify`) when every (r, theta) within its
floating-point error bound (:mod:`bclss_runtime.polar_errors`) lies in the proven region:
r + r_err < lo of every cell meeting [theta - theta_err, theta + theta_err] (elliptic),
or r - r_err > hi of every such cell (hyperbolic). Hybrid vertices are never certified.
"""

import threading
import weakref
from dataclasses import dataclass
from functools import cached_property, lru_cache
from math import gcd

import numpy as np

from .errors import TableError

__all__ = ["BOUNDS_GROUP", "PROOFS_GROUP", "ring_cells", "CellBounds", "certify_rows", "cell_bounds",
           "has_cell_bounds"]

BOUNDS_GROUP = "bclss/cell_bounds"
"""Digest group of the proven per-cell bounds: ``valence_NN/<scheme>/{grid, lo, hi}``."""
PROOFS_GROUP = "bclss/cell_certificates"
"""Digest group of their proofs (bisection trees and t-ranges)."""
_TWO_PI = 2.0 * np.pi
_BORDER = 1e-9  # a theta within this many cell widths of a cell border also meets the neighbour


@lru_cache(maxsize=None)
def ring_cells(n, grid):
    """The ring cells of a G-cell theta grid of valence n.

    Parameters
    ----------
    n : int
        Valence, >= 3.
    grid : int
        G, the number of full-circle cells: a multiple of 2n / gcd(n, 2).

    Returns
    -------
    cells : (C, K) int64 array
        Row j: the full-circle cells of ring cell j, ascending (K = 2n for odd n, n for
        even n; C K = G).
    cell_of : (G,) int64 array
        The ring cell of each full-circle cell.

    Raises
    ------
    ValueError
        G is not a multiple of 2n / gcd(n, 2), or the cells do not partition the circle.
    """
    n, grid = int(n), int(grid)
    step = 2 * n // gcd(n, 2)
    if n < 3 or grid < step or grid % step:
        raise ValueError(f"a theta grid of {grid} cells is not a multiple of {step} (valence {n})")
    C = grid // step
    shifts = sorted({(2 * k * grid // n) % grid for k in range(n)})
    j = np.arange(C)[:, None]
    s = np.asarray(shifts)[None, :]
    cells = np.sort(np.concatenate([(j + s) % grid, (-1 - j + s) % grid], axis=1), axis=1)
    cell_of = np.full(grid, -1, np.int64)
    cell_of[cells.ravel()] = np.repeat(np.arange(C), cells.shape[1])
    if (cell_of < 0).any() or len(np.unique(cells)) != grid:
        raise ValueError(f"valence {n}, {grid} cells: the ring cells do not partition the circle")
    cells.setflags(write=False)
    cell_of.setflags(write=False)
    return cells, cell_of


@dataclass(frozen=True, eq=False)
class CellBounds:
    """Proven per-cell chart bounds of one valence and scheme.

    Attributes
    ----------
    n, grid : int
        Valence; G, the number of full-circle theta cells.
    lo, hi : (C,) float64 arrays
        Per ring cell: D > 0 for r in [0, lo] (where lo > 0), D < 0 for r in [hi, 1]
        (where hi < 1), for every theta of the cell and every point of the ring.
    factors : (2, 2) float64 array or None
        The valence's coefficient error factors
        (:func:`bclss_runtime.polar_errors.coefficient_error_factors`), when read from tables.
    """

    n: int
    grid: int
    lo: np.ndarray
    hi: np.ndarray
    factors: object = None

    def extremes(self, theta, theta_err):
        """Smallest lo and largest hi over the cells meeting [theta - err, theta + err].

        Parameters
        ----------
        theta, theta_err : (k,) float64 arrays
            Angles and their error bounds (radians); an error of pi or more, or NaN,
            means any angle.

        Returns
        -------
        lo, hi : (k,) float64 arrays
        """
        G = self.grid
        theta = np.asarray(theta, np.float64)
        err = np.asarray(theta_err, np.float64)
        lo_full, hi_full = self._full
        x = theta * (G / _TWO_PI)
        k = np.floor(x)
        f = x - k
        w = err * (G / _TWO_PI) + _BORDER
        near = ~(np.isfinite(x) & (err < np.pi)) | (f < w) | (f > 1.0 - w)  # the interval may leave the cell
        kk = np.where(near, 0.0, k).astype(np.int64) % G
        lo, hi = lo_full[kk], hi_full[kk]
        if near.any():
            i = np.flatnonzero(near)
            lo[i], hi[i] = self._across(theta[i], err[i])
        return lo, hi

    @cached_property
    def _full(self):
        """lo and hi on the G full-circle cells."""
        _, cell_of = ring_cells(self.n, self.grid)
        return self.lo[cell_of], self.hi[cell_of]

    def _across(self, theta, err):
        """:meth:`extremes` where the interval may meet two cells or more."""
        G = self.grid
        lo_full, hi_full = self._full
        x0 = (theta - err) * (G / _TWO_PI) - _BORDER
        x1 = (theta + err) * (G / _TWO_PI) + _BORDER
        bad = ~(np.isfinite(x0) & np.isfinite(x1) & (err < np.pi))
        f0, f1 = np.floor(np.where(bad, 0.0, x0)), np.floor(np.where(bad, 0.0, x1))
        k0, k1 = f0.astype(np.int64) % G, f1.astype(np.int64) % G
        lo = np.minimum(lo_full[k0], lo_full[k1])
        hi = np.maximum(hi_full[k0], hi_full[k1])
        wide = bad | (f1 - f0 > 1)  # more than two cells: every cell (rare, conservative)
        lo[wide] = self.lo.min()
        hi[wide] = self.hi.max()
        return lo, hi

    def _lookup(self, theta, theta_err, flipped=None):
        """:meth:`extremes`, and where ``flipped`` also over the cells of theta + pi."""
        lo, hi = self.extremes(theta, theta_err)
        if flipped is not None and np.any(flipped):
            lo2, hi2 = self.extremes(np.asarray(theta) + np.pi, theta_err)
            lo = np.where(flipped, np.minimum(lo, lo2), lo)
            hi = np.where(flipped, np.maximum(hi, hi2), hi)
        return lo, hi

    def certify(self, r, theta, r_err, theta_err, flipped=None):
        """Which (r, theta) lie in the proven elliptic / hyperbolic region with their errors.

        Parameters
        ----------
        r, theta, r_err, theta_err : (k,) float64 arrays
            Computed chart coordinates and bounds on their errors
            (:func:`bclss_runtime.polar_errors.polar_error_bounds`).
        flipped : (k,) bool array, optional
            The orientation is undecided (h3 within its error of 0): the exact point may
            also be (r', theta + pi) with r' within the same bounds.

        Returns
        -------
        elliptic, hyperbolic : (k,) bool arrays
            Every point within the errors is proven elliptic (hyperbolic).
        """
        r = np.asarray(r, np.float64)
        r_err = np.asarray(r_err, np.float64)
        lo, hi = self._lookup(theta, theta_err, flipped)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & np.isfinite(r_err)
            elliptic = ok & (r + r_err < lo)
            hyperbolic = ok & (r - r_err > hi)
        return elliptic, hyperbolic

    def area_fractions(self, r_lo, r_hi):
        """Share of the sampled elliptic and hyperbolic (r, theta) areas that is proven.

        ``r_lo``, ``r_hi``: the chart's boundaries on the G grid angles (tables datasets).
        Returns (elliptic, hyperbolic) as fractions of the areas under the trapezoidal
        r_lo and above r_hi (nan where that area is 0).
        """
        _, cell_of = ring_cells(self.n, self.grid)
        lo_s = 0.5 * (r_lo + np.roll(r_lo, -1))
        hi_s = 1.0 - 0.5 * (r_hi + np.roll(r_hi, -1))
        with np.errstate(invalid="ignore", divide="ignore"):
            return (float(self.lo[cell_of].sum() / lo_s.sum()),
                    float((1.0 - self.hi[cell_of]).sum() / hi_s.sum()))


def certify_rows(bounds, which, r, theta, r_err, theta_err, flipped):
    """:meth:`CellBounds.certify` of rows of several valences at once.

    Parameters
    ----------
    bounds : sequence of CellBounds
    which : (k,) int array
        Per row, the index of its valence's bounds in ``bounds``.
    r, theta, r_err, theta_err : (k,) float64 arrays
    flipped : (k,) bool array

    Returns
    -------
    elliptic, hyperbolic : (k,) bool arrays
    """
    which = np.asarray(which, np.int64)
    elliptic = np.zeros(which.size, bool)
    hyperbolic = np.zeros(which.size, bool)
    for j in np.unique(which).tolist():
        i = np.flatnonzero(which == j)
        elliptic[i], hyperbolic[i] = bounds[j].certify(r[i], theta[i], r_err[i], theta_err[i], flipped[i])
    return elliptic, hyperbolic


def has_cell_bounds(tables, n, scheme="bclss"):
    """True when ``tables`` holds proven cell bounds of valence n (reads no group)."""
    return tables.has_dataset(f"{BOUNDS_GROUP}/valence_{int(n):02d}/{scheme}/lo")


_CACHE = weakref.WeakKeyDictionary()  # Tables -> {(n, scheme): CellBounds or None}
_LOCK = threading.Lock()


def cell_bounds(tables, n, scheme="bclss"):
    """The proven cell bounds of valence n from ``tables`` (built once per tables object).

    Returns
    -------
    CellBounds or None
        None when the file holds none for this valence and scheme (then nothing is
        certified). The group ``bclss/cell_bounds`` is read on first use only.

    Raises
    ------
    TableError
        The group is damaged or inconsistent (the reader's checks, tables/SCHEMA.md).
    """
    key = (int(n), scheme)
    with _LOCK:
        per = _CACHE.setdefault(tables, {})
        if key not in per:
            per[key] = _read(tables, *key)
        return per[key]


def _read(tables, n, scheme):
    if not has_cell_bounds(tables, n, scheme):
        return None
    p = f"{BOUNDS_GROUP}/valence_{n:02d}/{scheme}"
    grid = int(tables.dataset(f"{p}/grid"))
    lo = np.asarray(tables.dataset(f"{p}/lo"), np.float64)
    hi = np.asarray(tables.dataset(f"{p}/hi"), np.float64)
    try:
        cells, _ = ring_cells(n, grid)
    except ValueError as exc:
        raise TableError(f"{tables.path}: {p}/grid: {exc}") from None
    if lo.shape != (len(cells),) or hi.shape != lo.shape:
        raise TableError(f"{tables.path}: {p}: lo and hi must have {len(cells)} entries (one per ring cell)")
    from .polar_errors import coefficient_error_factors

    return CellBounds(n, grid, lo, hi, coefficient_error_factors(tables.get(n, scheme, "W"), n))
