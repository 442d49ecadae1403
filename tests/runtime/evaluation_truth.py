"""High-precision (mpmath) evaluation of the limit surface: the truth for evaluate's rounding.

The same mathematics as ``bclss_runtime.evaluation``, written out plainly in world coordinates
and evaluated with mpmath at ``40 + m`` digits (m the power of the subdivision matrix), from
the same float64 inputs (control points, the refined levels' positions, the tables):

* regular face: the quartic box spline of its 12-point net, ``sum_k P_k b_k(s, t)``;
* eigen face: ``p0 + sum_i lam_i^m c_i phi_i(s', t')`` with ``c = L_net (N - p0)`` and the
  modes' box-spline pieces from ``evaluation/net_values`` (plus ``m lam^(m-1)`` on a Jordan
  chain), on the ring-(m+1) triangle that holds the point, whose index and local parameters
  are found here in exact arithmetic.

Derivatives follow by differentiating the polynomials term by term and the chain rule with the
exact Jacobians, the normal and K, H by their textbook definitions. No frame, no factored scale,
no cancellation-avoiding order: at 40 + m digits the cancellations that float64 must avoid
(the tangential part of x_uu is up to about (lambda / nu)^m times its normal part) cost nothing.
Which face and which piece a point lies on comes from the runtime's own topology (the router,
the nets): those are discrete and tested elsewhere (deep subdivision, limit stencils); this
module checks the arithmetic.
"""

from functools import lru_cache

import numpy as np
import pytest

mp = pytest.importorskip("mpmath")

from bclss_runtime.box_spline import MONOMIALS  # noqa: E402
from bclss_runtime.evaluation import _Levels, _route  # noqa: E402
from bclss_runtime.evaluation_patches import EIGEN, REGULAR, ev_frame, face_nets, regular_nets  # noqa: E402
from bclss_runtime.mesh import as_mesh  # noqa: E402

FIELDS = ("position", "du", "dv", "duu", "duv", "dvv", "normal", "gauss_curvature", "mean_curvature")


def _mpf(x):
    return mp.mpf(float(x))


def _poly_derivatives(coef, s, t):
    """{(da, db): (3,) mp vector} for a quartic with monomial coefficients coef[k][c] (MONOMIALS)."""
    out = {}
    for da, db in ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)):
        acc = [mp.mpf(0)] * 3
        for k, (i, j) in enumerate(MONOMIALS.tolist()):
            if i < da or j < db:
                continue
            f = mp.mpf(1)
            for q in range(da):
                f *= i - q
            for q in range(db):
                f *= j - q
            term = f * s ** (i - da) * t ** (j - db)
            for c in range(3):
                acc[c] += coef[k][c] * term
        out[(da, db)] = acc
    return out


def _geometry(x, d, J):
    """All outputs from position x and (s, t) derivatives d, chain rule through J (2x2, mp)."""
    (J00, J01), (J10, J11) = J
    xs, xt, xss, xst, xtt = d[(1, 0)], d[(0, 1)], d[(2, 0)], d[(1, 1)], d[(0, 2)]
    xu = [xs[c] * J00 + xt[c] * J10 for c in range(3)]
    xv = [xs[c] * J01 + xt[c] * J11 for c in range(3)]
    xuu = [xss[c] * J00 * J00 + 2 * xst[c] * J00 * J10 + xtt[c] * J10 * J10 for c in range(3)]
    xuv = [xss[c] * J00 * J01 + xst[c] * (J00 * J11 + J10 * J01) + xtt[c] * J10 * J11 for c in range(3)]
    xvv = [xss[c] * J01 * J01 + 2 * xst[c] * J01 * J11 + xtt[c] * J11 * J11 for c in range(3)]
    cr = [xu[1] * xv[2] - xu[2] * xv[1], xu[2] * xv[0] - xu[0] * xv[2], xu[0] * xv[1] - xu[1] * xv[0]]
    length = mp.sqrt(sum(c * c for c in cr))
    n = [c / length for c in cr]

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    E, F, G = dot(xu, xu), dot(xu, xv), dot(xv, xv)
    L, M, N = dot(xuu, n), dot(xuv, n), dot(xvv, n)
    det = E * G - F * F
    K = (L * N - M * M) / det
    H = -(E * N - 2 * F * M + G * L) / (2 * det)
    return dict(position=x, du=xu, dv=xv, duu=xuu, duv=xuv, dvv=xvv, normal=n, gauss_curvature=K,
                mean_curvature=H)


@lru_cache(maxsize=None)
def _box_spline(tables):
    return [[_mpf(x) for x in row] for row in np.asarray(tables.dataset("bclss/box_spline/coefficients"))]


class _Eigen:
    """One valence's tables in mpmath (the float64 values, exactly)."""

    def __init__(self, tables, n, scheme):
        get = lambda name: np.asarray(tables.get(n, scheme, "evaluation/" + name))  # noqa: E731
        self.lam = [_mpf(x) for x in get("eigenvalues")]
        jordan = get("jordan")
        self.chains = [(int(i), int(jordan[i])) for i in np.flatnonzero(jordan >= 0)]
        self.L = get("coefficients")
        self.values, self.net_index, self.tris = get("net_values"), get("net_index"), get("triangles")
        self.C = _box_spline(tables)
        self._T = {}

    def modes(self, tri):
        """[mode][monomial] mp coefficients of every mode on triangle ``tri`` (mode 0 exactly 1)."""
        if tri not in self._T:
            vals = self.values[self.net_index[tri]]  # (12, K)
            T = [[mp.mpf(1)] + [mp.mpf(0)] * 14]
            for k in range(1, vals.shape[1]):
                T.append([mp.fsum(self.C[q][mm] * _mpf(vals[q, k]) for q in range(12)) for mm in range(15)])
            self._T[tri] = T
        return self._T[tri]

    def triangle(self, kind, i, j):
        hit = np.flatnonzero((self.tris[:, 0] == kind) & (self.tris[:, 1] == i) & (self.tris[:, 2] == j))
        return int(hit[0])


def truth(V, F, face, u, v, scheme, tables):
    """Dict field -> list over the points (mp vectors / numbers; None at a vertex itself)."""
    mesh = as_mesh(V, F)
    levels = _Levels(mesh, scheme)
    face = np.asarray(face, dtype=np.int64)
    depth, f, s, t, J = _route(levels, face, np.asarray(u, float), np.asarray(v, float))
    eig = {}
    out = []
    for p in range(face.size):
        lev = levels.get(int(depth[p]))
        kinds, corners = levels.kinds(int(depth[p]))
        kind, corner = kinds[f[p]], int(corners[f[p]])
        Jr = [[_mpf(J[0, p]), _mpf(J[1, p])], [_mpf(J[2, p]), _mpf(J[3, p])]]
        if kind == REGULAR:
            mp.mp.dps = 40
            net = regular_nets(lev, lev.faces[f[p]:f[p] + 1])[0]
            P = [[_mpf(x) for x in lev.V[k]] for k in net]
            C = _box_spline(tables)
            coef = [[mp.fsum(C[k][mm] * P[k][c] for k in range(12)) for c in range(3)] for mm in range(15)]
            d = _poly_derivatives(coef, _mpf(s[p]), _mpf(t[p]))
            out.append(_geometry(d[(0, 0)], d, Jr))
            continue
        assert kind == EIGEN
        a, b, Js = ev_frame(np.array([corner]), s[p:p + 1], t[p:p + 1])
        if a[0] + b[0] == 0:
            out.append(None)
            continue
        m = max(0, int(-np.floor(np.log2(a[0] + b[0]))))  # a start; settled exactly below
        mp.mp.dps = 40 + m
        a, b = _mpf(a[0]), _mpf(b[0])
        while m > 0 and a + b > mp.mpf(2) ** -m:
            m -= 1
        while a + b <= mp.mpf(2) ** -(m + 1):
            m += 1
        mp.mp.dps = 40 + m  # 2^-(m+1) < a + b <= 2^-m: the ring-(m+1) spline ring
        n = int(lev.valence[lev.faces[f[p], corner]])
        if (n, scheme) not in eig:
            eig[(n, scheme)] = _Eigen(tables, n, scheme)
        E = eig[(n, scheme)]
        X, Y = a * 2 ** (m + 2), b * 2 ** (m + 2)
        i, j = int(mp.floor(X)), int(mp.floor(Y))
        if i + j >= 4:  # on the outer edge: the triangle below
            i, j = (i - 1, j) if i > 0 else (i, j - 1)
        x1, x2 = X - i, Y - j
        up = (x1 + x2 <= 1 or i + j >= 3) and i + j >= 2
        tri = E.triangle(0 if up else 1, i, j)
        ss, tt = (x1, x2) if up else (1 - x1, 1 - x2)
        sign = 1 if up else -1
        net = face_nets(lev, lev.faces[f[p]:f[p] + 1], np.array([corner]), n)[0]
        P = [[_mpf(x) for x in lev.V[k]] for k in net]
        p0 = P[0]
        c = [[mp.fsum(_mpf(E.L[k, q]) * (P[q][d] - p0[d]) for q in range(len(net))) for d in range(3)]
             for k in range(len(E.lam))]
        w = [lam ** m for lam in E.lam]
        T = E.modes(tri)
        coef = [[mp.fsum(w[k] * c[k][d] * T[k][mm] for k in range(len(w))) for d in range(3)] for mm in range(15)]
        for src, dst in E.chains:
            cw = m * E.lam[src] ** (m - 1) if m else mp.mpf(0)
            for mm in range(15):
                for d in range(3):
                    coef[mm][d] += cw * c[src][d] * T[dst][mm]
        d = _poly_derivatives(coef, ss, tt)
        x = [d[(0, 0)][k] + p0[k] for k in range(3)]
        # d(s', t')/d(u, v) = 2^(m+2) sign Js J_route, all exact
        Jm = [[_mpf(Js[0, 0]), _mpf(Js[1, 0])], [_mpf(Js[2, 0]), _mpf(Js[3, 0])]]
        scale = sign * mp.mpf(2) ** (m + 2)
        Jt = [[scale * (Jm[r][0] * Jr[0][q] + Jm[r][1] * Jr[1][q]) for q in range(2)] for r in range(2)]
        out.append(_geometry(x, d, Jt))
    mp.mp.dps = 40
    return out


def relative_errors(e, truths):
    """Per field, (k,) errors of the LimitEvaluation ``e`` against :func:`truth`: vectors
    ``|ours - true| / |true|`` (normals: ``|ours - true|``), scalars ``|ours - true| / |true|``;
    NaN where the truth is None (at a vertex). A true value beyond the float range counts as
    exact when ours is the infinity of its sign."""
    errs = {name: np.full(len(truths), np.nan) for name in FIELDS}
    for p, tr in enumerate(truths):
        if tr is None:
            continue
        for name in FIELDS:
            ours = np.atleast_1d(np.asarray(getattr(e, name)[p], dtype=float))
            true = tr[name] if isinstance(tr[name], list) else [tr[name]]
            norm = mp.sqrt(mp.fsum(x * x for x in true))
            if norm > mp.mpf(np.finfo(float).max):
                over = [abs(x) > mp.mpf(np.finfo(float).max) for x in true]
                errs[name][p] = 0.0 if all((not o) or ours[k] == (np.inf if true[k] > 0 else -np.inf)
                                           for k, o in enumerate(over)) and any(over) else np.inf
                continue
            diff = mp.sqrt(mp.fsum((mp.mpf(float(o)) - x) ** 2 for o, x in zip(ours, true)))
            errs[name][p] = float(diff if name == "normal" else diff / norm)
    return errs


def curvature_errors(e, truths):
    """(k,) errors of K and H against :func:`truth` in their natural sizes: ``|dK| / S`` and
    ``|dH| / sqrt(S)`` with S = (k1^2 + k2^2) / 2 = 2 H^2 - K of the truth (relative errors
    mislead where K or H passes through 0 while the principal curvatures do not). NaN at a
    vertex; where the true K or H is beyond the float range, 0 if ours is the infinity of its
    sign (else inf)."""
    big = mp.mpf(np.finfo(float).max)
    dK, dH = np.full(len(truths), np.nan), np.full(len(truths), np.nan)
    for p, tr in enumerate(truths):
        if tr is None:
            continue
        K, H = tr["gauss_curvature"], tr["mean_curvature"]
        S = 2 * H * H - K
        for out, true, ours, size in ((dK, K, e.gauss_curvature[p], S), (dH, H, e.mean_curvature[p], mp.sqrt(S))):
            if abs(true) > big:
                out[p] = 0.0 if ours == (np.inf if true > 0 else -np.inf) else np.inf
            else:
                out[p] = float(abs(mp.mpf(float(ours)) - true) / size)
    return dK, dH
