"""Per-angle extremes of the boundary roots over many samples, by bounds in theta.

For samples p with forms Q_p and the angles theta_j of a uniform grid,
:func:`column_extremes` returns, for every j, the minimum over p of
r_lo(p, j) = ``first_nonpositive`` and the maximum of r_hi(p, j) = ``last_nonnegative``
with the (first) sample attaining them: exactly what ``min`` / ``argmin`` (``max`` /
``argmax``) over axis 0 of the full (P, T) arrays give, without forming them.

Method (branch and bound over blocks of consecutive angles). With
c = (1 - r, r cos theta, r sin theta),

    D(r, theta) = q00 (1-r)^2 + 2 r (1-r) g1(theta) + r^2 g2(theta),
    g1 = q01 cos + q02 sin,  g2 = q11 cos^2 + 2 q12 cos sin + q22 sin^2,

g1 is a first harmonic of amplitude A = |(q01, q02)| and g2 - mean a second harmonic of
amplitude B = |((q11 - q22)/2, q12)|. On a block |theta - theta_c| <= delta, for r in
[0, 1],

    |D(r, theta) - D(r, theta_c)| <= 2 r (1 - r) E1 + r^2 E2,
    E1 = min(A delta, |g1'(theta_c)| delta + A delta^2 / 2),
    E2 = min(2 B delta, |g2'(theta_c)| delta + 2 B delta^2)

(Lipschitz bound, or first-order Taylor term plus the remainder: |g1''| <= A,
|g2''| <= 4 B). The quadratics L = D(., theta_c) - that bound and U = D(., theta_c) +
that bound enclose D on the whole block, so first_nonpositive(L) <= r_lo <=
first_nonpositive(U) and last_nonnegative(L) <= r_hi <= last_nonnegative(U) there. A
sample whose lower bound of r_lo exceeds the smallest upper bound of any sample on the
block can neither be the minimum nor attain it at any angle of the block (likewise for
r_hi), and is skipped. The remaining (sample, block) pairs (3-15 % on the ring) are
evaluated exactly, with the arithmetic of :func:`generator.shape_chart.polar_coefficients`
and the root routines (one matrix product per block over at least two rows and two
columns), so the values are those of the full arrays. One exception (measured with
OpenBLAS' Haswell kernels): the last T mod 8 columns of a full (P, 3) x (3, T) product
come from another kernel, so there the full arrays may differ from the block products
in the last bit. A relative slack of 1e-9
of the form's size on [0, 1] in the enclosures and a margin of 1e-9 in r keep every
decision clear of rounding.
"""

import numpy as np

__all__ = ["BlockBounds", "column_extremes", "polar_basis"]

_SLACK = 1e-9
"""Relative widening of the enclosures (times the form's size on [0, 1])."""
_MARGIN = 1e-9
"""Margin in r of the skip test."""


def polar_basis(Q, theta):
    """The factors of D1 = A1 @ B1 and D2 = A2 @ B2 (see ``polar_coefficients``).

    Returns
    -------
    A1 : (P, 3) float64; B1 : (3, T) float64; A2 : (P, 6) float64; B2 : (6, T) float64
    """
    ct, st = np.cos(theta), np.sin(theta)
    q00, q01, q02 = Q[:, 0, 0], Q[:, 0, 1], Q[:, 0, 2]
    q11, q12, q22 = Q[:, 1, 1], Q[:, 1, 2], Q[:, 2, 2]
    A1 = np.stack([-2 * q00, 2 * q01, 2 * q02], axis=1)
    B1 = np.stack([np.ones_like(ct), ct, st])
    A2 = np.stack([q00, -2 * q01, -2 * q02, q11, 2 * q12, q22], axis=1)
    B2 = np.stack([np.ones_like(ct), ct, st, ct * ct, ct * st, st * st])
    return A1, B1, A2, B2


def _blocks(T, block):
    """Start and end indices of consecutive blocks of at least 2 angles."""
    starts = np.arange(0, T, block)
    ends = np.minimum(starts + block, T)
    if T >= 2 and ends[-1] - starts[-1] < 2:  # a lone last angle joins the previous block
        starts, ends = starts[:-1], np.concatenate([ends[:-2], [T]])
    return starts, ends


def _enclosures(Q, theta, starts, ends, chunk=256):
    """Bounds of r_lo and r_hi per (sample, block), in chunks of samples (cache-sized).

    Returns
    -------
    lo_lower, lo_upper, hi_lower, hi_upper : (P, nb) float64
    one_upper : (P, nb) float64
        Upper bound of D(r = 1) on the block.
    """
    out = [np.empty((len(Q), len(starts))) for _ in range(5)]
    for i in range(0, len(Q), chunk):
        for o, v in zip(out, _enclosures_chunk(Q[i:i + chunk], theta, starts, ends)):
            o[i:i + chunk] = v
    return tuple(out)


def _enclosures_chunk(Q, theta, starts, ends):
    from .shape_chart import _first, _last, _roots, polar_coefficients

    h = theta[1] - theta[0]
    centre = theta[0] + h * 0.5 * (starts + ends - 1)
    delta = h * 0.5 * (ends - starts - 1) * (1 + 1e-12) + 1e-15
    q00, q01, q02 = Q[:, 0, 0], Q[:, 0, 1], Q[:, 0, 2]
    q11, q12, q22 = Q[:, 1, 1], Q[:, 1, 2], Q[:, 2, 2]
    A = np.hypot(q01, q02)[:, None]
    B = np.hypot(0.5 * (q11 - q22), q12)[:, None]
    sigma = _SLACK * (np.abs(q00)[:, None] + 2 * A + 0.5 * np.abs(q11 + q22)[:, None] + B)  # |D| <= 1e9 sigma
    D0, D1, D2 = polar_coefficients(Q, centre)
    # |g(theta) - g(theta_c)| <= min(L delta, |g'(theta_c)| delta + M delta^2 / 2) with L, M
    # bounds of |g'|, |g''|: A, A for g1 and 2B, 4B for g2; e1 = 2 x that of g1, e2 that of g2
    dg1 = np.abs(np.outer(q02, np.cos(centre)) - np.outer(q01, np.sin(centre)))
    dg2 = np.abs(np.outer(2 * q12, np.cos(2 * centre)) - np.outer(q11 - q22, np.sin(2 * centre)))
    e1 = 2 * np.minimum(A * delta, dg1 * delta + A * (0.5 * delta * delta))
    e2 = np.minimum(2 * B * delta, dg2 * delta + B * (2 * delta * delta))
    out = []
    for c0, c1, c2 in ((D0 - sigma, D1 - e1, D2 + e1 - e2), (D0 + sigma, D1 + e1, D2 - e1 + e2)):
        one = c0 + c1 + c2  # D(1) -/+ (sigma + e2)
        r1, r2 = _roots(c0, c1, c2)  # the (P, 1) column broadcasts
        out.append((_first(np.broadcast_to(c0, c1.shape), r1, r2), _last(one, r1, r2), one))
    (lo_lower, hi_lower, _), (lo_upper, hi_upper, one_upper) = out
    return lo_lower, lo_upper, hi_lower, hi_upper, one_upper


class BlockBounds:
    """Enclosures of r_lo, r_hi and D(r = 1) per (sample, block of angles), and exact values.

    Parameters
    ----------
    Q : (P, 3, 3) float64
        Curvature forms of the samples (:func:`generator.shape_chart.curvature_form`).
    theta : (T,) float64
        Uniform grid (constant step, any offset), T >= 2.
    block : int
        Angles per block (the last block takes a lone remaining angle).
    """

    def __init__(self, Q, theta, block=24):
        self.Q = Q
        self.theta = np.asarray(theta, dtype=np.float64)
        if self.theta.size < 2:
            raise ValueError("the theta grid needs at least two angles")
        self.starts, self.ends = _blocks(self.theta.size, block)
        self.lo_lower, self.lo_upper, self.hi_lower, self.hi_upper, self.one_upper = _enclosures(
            Q, self.theta, self.starts, self.ends)
        self._factors = None

    def exact(self, rows, i, kind):
        """Exact values at the angles of block ``i``: (rows.size, block width) float64.

        ``kind`` "lo": first_nonpositive; "hi": last_nonnegative; "one": D0 + D1 + D2.
        Same arithmetic as ``polar_coefficients`` and the root routines.
        """
        from .shape_chart import _first, _last, _roots

        if self._factors is None:
            self._factors = polar_basis(self.Q, self.theta)
        A1, B1, A2, B2 = self._factors
        cols = slice(int(self.starts[i]), int(self.ends[i]))
        r = rows if rows.size >= 2 else np.repeat(rows, 2)  # one row would be a matrix-vector product
        D1 = A1[r] @ B1[:, cols]
        D2 = A2[r] @ B2[:, cols]
        D0 = self.Q[r, 0, 0][:, None]  # broadcasts like the (P, T) arrays' D0: same values
        if kind == "one":
            return (D0 + D1 + D2)[: rows.size]
        r1, r2 = _roots(D0, D1, D2)
        out = _first(np.broadcast_to(D0, D1.shape), r1, r2) if kind == "lo" else _last(D0 + D1 + D2, r1, r2)
        return out[: rows.size]

    def columns(self):
        """Per-angle min / first argmin of r_lo and max / first argmax of r_hi.

        Returns
        -------
        lo_min : (T,) float64; lo_arg : (T,) int64; hi_max : (T,) float64; hi_arg : (T,) int64
            ``min(axis=0)``, ``argmin(axis=0)``, ``max(axis=0)``, ``argmax(axis=0)`` of the
            full (P, T) arrays of ``first_nonpositive`` and ``last_nonnegative``.
        """
        T = self.theta.size
        keep_lo = self.lo_lower <= self.lo_upper.min(axis=0) + _MARGIN
        keep_hi = self.hi_upper >= self.hi_lower.max(axis=0) - _MARGIN
        lo_min, hi_max = np.empty(T), np.empty(T)
        lo_arg, hi_arg = np.empty(T, np.int64), np.empty(T, np.int64)
        for i, (j0, j1) in enumerate(zip(self.starts, self.ends)):
            cols, k = slice(int(j0), int(j1)), np.arange(j1 - j0)
            rows = np.flatnonzero(keep_lo[:, i])
            v = self.exact(rows, i, "lo")
            a = v.argmin(axis=0)
            lo_min[cols], lo_arg[cols] = v[a, k], rows[a]
            rows = np.flatnonzero(keep_hi[:, i])
            v = self.exact(rows, i, "hi")
            a = v.argmax(axis=0)
            hi_max[cols], hi_arg[cols] = v[a, k], rows[a]
        return lo_min, lo_arg, hi_max, hi_arg

    def groups(self, group, kind):
        """Extreme over each group of samples and all angles, with where it is attained.

        Parameters
        ----------
        group : (P,) int64
            Group of each sample, 0..G-1 (every group non-empty).
        kind : {"lo", "hi"}
            Minimum of r_lo or maximum of r_hi.

        Returns
        -------
        value : (G,) float64
            The group's extreme.
        sample : (G,) int64
            The first sample of the group whose extreme over theta is the group's.
        angle : (G,) int64
            The first theta index where that sample attains it.
        """
        sign = 1.0 if kind == "lo" else -1.0  # minimise sign * value
        lower = self.lo_lower if kind == "lo" else -self.hi_upper
        upper = self.lo_upper if kind == "lo" else -self.hi_lower
        G = int(group.max()) + 1
        thr = np.full(G, np.inf)
        np.minimum.at(thr, group, upper.min(axis=1))
        keep = lower <= thr[group][:, None] + _MARGIN
        best = np.full(group.size, np.inf)  # per sample: extreme over the kept blocks
        where = np.zeros(group.size, np.int64)
        for i in np.flatnonzero(keep.any(axis=0)):
            rows = np.flatnonzero(keep[:, i])
            v = sign * self.exact(rows, i, kind)
            a = v.argmin(axis=1)
            m = v[np.arange(rows.size), a]
            better = m < best[rows]  # strict: the first angle attaining it stays
            best[rows[better]] = m[better]
            where[rows[better]] = self.starts[i] + a[better]
        value = np.full(G, np.inf)
        np.minimum.at(value, group, best)
        cand = np.flatnonzero(best == value[group])
        sample = np.full(G, group.size, np.int64)
        np.minimum.at(sample, group[cand], cand)
        return sign * value, sample, where[sample]

    def all_negative_at_one(self):
        """True iff D0 + D1 + D2 < 0 (D at r = 1) for every sample and angle."""
        for i in np.flatnonzero((self.one_upper >= 0).any(axis=0)):
            rows = np.flatnonzero(self.one_upper[:, i] >= 0)
            if np.any(self.exact(rows, i, "one") >= 0):
                return False
        return True


def column_extremes(Q, theta, block=24):
    """Per-angle min / argmin of r_lo and max / argmax of r_hi over the samples.

    Parameters
    ----------
    Q : (P, 3, 3) float64
        Curvature forms of the samples (:func:`generator.shape_chart.curvature_form`).
    theta : (T,) float64
        Uniform grid (constant step, any offset), T >= 2.
    block : int
        Angles per block of the bounds.

    Returns
    -------
    lo_min : (T,) float64
        ``first_nonpositive(...).min(axis=0)`` of the full (P, T) array.
    lo_arg : (T,) int64
        Its ``argmin(axis=0)`` (the first sample attaining the minimum).
    hi_max : (T,) float64
        ``last_nonnegative(...).max(axis=0)``.
    hi_arg : (T,) int64
        Its ``argmax(axis=0)``.
    """
    return BlockBounds(Q, theta, block).columns()
