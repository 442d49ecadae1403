"""The shape-chart data of one valence, as the runtime reads it from the tables.

:class:`ChartBounds` holds the chart-free bounds ``r_min``, ``r_max``, the chart
boundaries ``r_lo(theta)``, ``r_hi(theta)`` and the sampled chart of one valence and
scheme, and evaluates them at arbitrary ``theta``. :func:`chart_bounds` reads it from a
:class:`~bclss_runtime.table_file.Tables`.

Symmetry reduction. The ring chart is even in theta and has period ``2 pi/n`` (n odd) or
``4 pi/n`` (n even) (docs/eigenfunctions_and_charts.md), so the class of a vertex must not depend on which
neighbour is ``p_1`` or on the ring's orientation. A relabelling shifts theta by a
multiple of ``4 pi/n`` and a reflection negates it; interpolating a sampled boundary at
the shifted angle gives a slightly different value (the grid is not aligned with the
period). :meth:`ChartBounds.reduce_theta` therefore maps theta to the fundamental domain
``[0, P/2]`` first, which makes every lookup exactly invariant under relabelling.
"""

from dataclasses import dataclass, field

import numpy as np

from .errors import TableError

__all__ = ["ChartBounds", "chart_bounds", "has_chart"]

_TWO_PI = 2.0 * np.pi
_CHART_NAMES = ("r_min", "r_max", "theta", "r_lo", "r_hi")


@dataclass(frozen=True, eq=False)
class ChartBounds:
    """Shape-chart data of one valence (docs/eigenfunctions_and_charts.md).

    Attributes
    ----------
    n : int
        Valence.
    r_min, r_max : float
        Chart-free bounds: ``r < r_min`` is elliptic, ``r > r_max`` hyperbolic for every
        theta.
    theta : (T,) float64 array
        Uniform grid on ``[0, 2 pi)``.
    r_lo, r_hi : (T,) float64 arrays
        Chart boundaries on ``theta``: all ``r' < r_lo`` elliptic (0 where ``r -> 0`` is
        not elliptic), all ``r' > r_hi`` hyperbolic (1 where ``r = 1`` is not).
    chart : (R, T2) uint8 array or None
        Sampled chart (0 hyperbolic, 1 hybrid, 2 elliptic) on ``chart_r`` x
        ``chart_theta`` cell centres.
    chart_r : (R,) float64 array or None
    chart_theta : (T2,) float64 array or None
    rows_monotone : bool
        Every chart row runs elliptic -> hybrid -> hyperbolic, so
        ``r_lo <= r <= r_hi`` is hybrid.
    elliptic_everywhere, hyperbolic_everywhere : bool
        ``r_lo > 0`` (resp. ``r_hi < 1``) for every theta.
    """

    n: int
    r_min: float
    r_max: float
    theta: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    chart: object = None
    chart_r: object = None
    chart_theta: object = None
    rows_monotone: bool = True
    elliptic_everywhere: bool = True
    hyperbolic_everywhere: bool = True
    _extended: object = field(default=None, repr=False, compare=False)

    @property
    def period(self):
        """Period of the ring chart in theta: ``2 pi/n`` (n odd) or ``4 pi/n`` (n even)."""
        return (2.0 if self.n % 2 else 4.0) * np.pi / self.n

    def reduce_theta(self, theta):
        """Map theta to the fundamental domain ``[0, period/2]`` (module docstring).

        Parameters
        ----------
        theta : (k,) array_like of float

        Returns
        -------
        theta_reduced : (k,) float64 array
        """
        p = self.period
        t = np.mod(np.asarray(theta, dtype=np.float64), p)
        return np.where(t > 0.5 * p, p - t, t)

    def reduce_theta_signed(self, theta):
        """:meth:`reduce_theta` and the sign of the map: ``theta_r = s theta + k period``.

        Returns
        -------
        theta_reduced : (k,) float64 array
        sign : (k,) float64 array
            +1 where theta was shifted only, -1 where it was also mirrored.
        """
        p = self.period
        t = np.mod(np.asarray(theta, dtype=np.float64), p)
        mirrored = t > 0.5 * p
        return np.where(mirrored, p - t, t), np.where(mirrored, -1.0, 1.0)

    def _interp(self, values, theta):
        t = self.reduce_theta(theta)
        return np.interp(t, self.theta, values, period=_TWO_PI)

    def r_lo_at(self, theta):
        """``r_lo(theta)``, linear periodic interpolation; (k,) float64."""
        return self._interp(self.r_lo, theta)

    def r_hi_at(self, theta):
        """``r_hi(theta)``, linear periodic interpolation; (k,) float64."""
        return self._interp(self.r_hi, theta)

    def boundaries_at(self, theta):
        """``(r_lo_at(theta), r_hi_at(theta))``, bit for bit, reducing theta once.

        ``np.interp(t, theta, values, period=2 pi)`` wraps t and the grid into
        ``[0, 2 pi)``, extends the sorted grid by one point at each end and then, for
        the interval ``x[j] <= t < x[j+1]`` it finds by bisection, returns ``y[j]`` if
        ``t == x[j]`` and ``s_j (t - x[j]) + y[j]`` with ``s_j = (y[j+1] - y[j]) /
        (x[j+1] - x[j])`` otherwise. The reduced t lies in ``[0, pi]``, inside the
        extended grid, and the shipped grids are uniform, so the interval is found by
        one division (corrected and checked against the grid) and shared by both
        boundaries; anything else (NaN, a non-uniform grid) goes to ``np.interp``.
        """
        t = self.reduce_theta(theta)
        xp, lo, hi, slope_lo, slope_hi, step = self._periodic_grid()
        j = None
        if step is not None and t.size and not np.isnan(t).any():
            j = (t / step).astype(np.intp) + 1  # extended grid: x[1] = 0
            np.clip(j, 0, xp.size - 2, out=j)
            for _ in range(2):
                j -= np.take(xp, j) > t
                j += np.take(xp, j + 1) <= t
            x0 = np.take(xp, j)
            if not ((x0 <= t) & (t < np.take(xp, j + 1))).all():
                j = None
        if j is None:
            return np.interp(t, xp, lo), np.interp(t, xp, hi)
        on_grid = x0 == t
        dt = t - x0
        out = []
        for y, slope in ((lo, slope_lo), (hi, slope_hi)):
            y0 = np.take(y, j)
            r = np.take(slope, j) * dt + y0
            np.copyto(r, y0, where=on_grid)
            out.append(r)
        return tuple(out)

    def _periodic_grid(self):
        """(grid, r_lo, r_hi, their slopes, uniform step or None) on the extended grid."""
        if self._extended is None:
            xp = np.asarray(self.theta, dtype=np.float64) % _TWO_PI
            order = np.argsort(xp)
            xp = xp[order]
            step = float(xp[1] - xp[0]) if xp.size > 1 else None
            if step is None or xp[0] != 0.0 or np.ptp(np.diff(xp)) > 1e-9 * step:
                step = None
            xp = np.concatenate((xp[-1:] - _TWO_PI, xp, xp[0:1] + _TWO_PI))
            ext = [xp]
            for v in (self.r_lo, self.r_hi):
                fp = np.asarray(v, dtype=np.float64)[order]
                ext.append(np.concatenate((fp[-1:], fp, fp[0:1])))
            with np.errstate(all="ignore"):
                ext += [(f[1:] - f[:-1]) / (xp[1:] - xp[:-1]) for f in ext[1:]]
            if not all(np.isfinite(a).all() for a in ext):
                step = None
            object.__setattr__(self, "_extended", (*ext, step))
        return self._extended

    def chart_at(self, r, theta):
        """Sampled chart class (0, 1, 2) of the cell nearest to ``(r, theta)``.

        Parameters
        ----------
        r, theta : (k,) array_like of float

        Returns
        -------
        code : (k,) int8 array
            The chart value; 1 (hybrid) if the tables carry no sampled chart.
        """
        r = np.asarray(r, dtype=np.float64)
        if self.chart is None:
            return np.ones(r.shape, dtype=np.int8)
        cr = np.asarray(self.chart_r)
        ct = np.asarray(self.chart_theta)
        i = np.clip(np.searchsorted(0.5 * (cr[1:] + cr[:-1]), r), 0, cr.size - 1)
        t = np.mod(self.reduce_theta(theta), _TWO_PI)
        dt = np.abs(np.mod(t[:, None] - ct[None, :] + np.pi, _TWO_PI) - np.pi)
        j = np.argmin(dt, axis=1)
        return np.asarray(self.chart, dtype=np.int8)[i, j]


def has_chart(tables, n, scheme="bclss"):
    """True when ``tables`` carries the chart data :func:`chart_bounds` needs for valence n."""
    return all(tables.has(n, scheme, name) for name in _CHART_NAMES)


def chart_bounds(tables, n, scheme="bclss"):
    """Read the chart data of valence ``n`` from the tables.

    Parameters
    ----------
    tables : Tables
    n : int
        Valence (>= 5, != 6 for the BCLSS).
    scheme : {"bclss", "loop"}

    Returns
    -------
    bounds : ChartBounds

    Raises
    ------
    UnsupportedValenceError
        The valence is not in the tables.
    TableError
        The valence has no chart data (``r_min``, ``r_max``, ``theta``, ``r_lo``,
        ``r_hi``) or it is malformed.

    Notes
    -----
    docs/eigenfunctions_and_charts.md; dataset names in ``tables/SCHEMA.md``. The optional ``chart``,
    ``chart_r``, ``chart_theta`` and the flags ``rows_monotone``,
    ``elliptic_everywhere``, ``hyperbolic_everywhere`` are used when present (flags
    default to the values of the paper's valences: monotone rows, both classes
    reachable).
    """
    n = int(n)
    vals = {name: tables.get(n, scheme, name) for name in _CHART_NAMES}
    theta = np.asarray(vals["theta"], dtype=np.float64)
    r_lo = np.asarray(vals["r_lo"], dtype=np.float64)
    r_hi = np.asarray(vals["r_hi"], dtype=np.float64)
    if theta.ndim != 1 or r_lo.shape != theta.shape or r_hi.shape != theta.shape or theta.size < 2:
        raise TableError(
            f"{tables.path}: valence {n} ({scheme}): theta, r_lo, r_hi must be equal (T,) arrays, "
            f"got {theta.shape}, {r_lo.shape}, {r_hi.shape}"
        )

    def opt(name):
        return np.asarray(tables.get(n, scheme, name)) if tables.has(n, scheme, name) else None

    def flag(name):
        v = opt(name)
        return True if v is None else bool(v)

    return ChartBounds(
        n=n,
        r_min=float(vals["r_min"]),
        r_max=float(vals["r_max"]),
        theta=theta,
        r_lo=r_lo,
        r_hi=r_hi,
        chart=opt("chart"),
        chart_r=opt("chart_r"),
        chart_theta=opt("chart_theta"),
        rows_monotone=flag("rows_monotone"),
        elliptic_everywhere=flag("elliptic_everywhere"),
        hyperbolic_everywhere=flag("hyperbolic_everywhere"),
    )
