"""Datasets of the eigen part of the tables, per valence and scheme.

SPEC sections 1-3; layout in tables/SCHEMA.md. Each entry is ``name -> (array, attrs)``
with attrs saying what rows and columns mean.
"""

import mpmath
import numpy as np

from .arithmetic import mp_arithmetic
from .eigenstructure import LEADING_MODES, eigenstructure
from .local_net import subdivision_matrix_float
from .stencils import is_modified, scheme_weights

__all__ = ["eigen_datasets", "to_float"]

_ORDER = "[p0, p_1..p_n, q_1..q_n, r_1..r_n] (+ ring 3: (3,0)_s, (2,1)_s, (1,2)_s) - see SCHEMA.md"


def to_float(m):
    """mpmath matrix or list -> float64 ndarray (one rounding from 40 digits)."""
    if isinstance(m, mpmath.matrix):
        return np.array([[float(m[i, j]) for j in range(m.cols)] for i in range(m.rows)])
    return np.array([float(x) for x in m])


def _csr(prefix, S, rows, cols):
    meaning = {"rows": rows, "columns": cols, "layout": "CSR: row i = data[indptr[i]:indptr[i+1]] at columns indices[...]"}
    return {
        f"{prefix}/indptr": (S.indptr.astype(np.int64), meaning),
        f"{prefix}/indices": (S.indices.astype(np.int64), meaning),
        f"{prefix}/data": (S.data.astype(np.float64), meaning),
        f"{prefix}/shape": (np.array(S.shape, dtype=np.int64), {"meaning": "(rows, columns)"}),
    }


def eigen_datasets(n, scheme):
    """Stencils, subdivision matrices and leading eigenstructure of one valence.

    Parameters
    ----------
    n : int
        Valence >= 3.
    scheme : {"loop", "bclss"}

    Returns
    -------
    datasets : dict of str -> (numpy array, dict)
        Relative names (e.g. ``"W"``, ``"A/data"``) -> (data, attributes).
    """
    ar = mp_arithmetic()
    w = scheme_weights(n, scheme, ar)
    E = eigenstructure(n, scheme)
    m = len(E.leading)
    modes = " ".join(LEADING_MODES[:m])
    d = {}
    d["beta"] = (np.float64(float(w.beta)), {"meaning": "Loop vertex weight beta_n = (5/8 - lambda^2)/n"})
    d["kappa"] = (np.float64(float(w.kappa)), {"meaning": "limit stencil neighbour weight 1/(3/(8 beta)+n)"})
    d["spoke_weights"] = (
        to_float(w.spoke),
        {"meaning": "c_m, m = 0..n-1: spoke point e_j = 3/8 p0 + sum_i c_{(i-j) mod n} p_i",
         "modified_spoke_rule": int(is_modified(n, scheme))},
    )
    d["spoke_eigenvalues"] = (to_float(w.sigma), {"meaning": "sigma_k, Fourier index k = 0..n-1, of the spoke rule"})
    d.update(_csr("A", subdivision_matrix_float(n, scheme, 2, 2), f"level m+1 2-ring {_ORDER}", "level m 2-ring"))
    d.update(_csr("Abar", subdivision_matrix_float(n, scheme, 3, 2), "level m+1 rings 0..3 (6n+1)", "level m 2-ring (3n+1)"))
    d["eigenvalues"] = (to_float(E.eigenvalues), {"meaning": "all 3n+1 eigenvalues of A, descending"})
    d["eigenvalue_fourier_index"] = (
        np.array(E.fourier_index, dtype=np.int64),
        {"meaning": "Fourier index min(k, n-k) of each eigenvalue"},
    )
    d["leading_eigenvalues"] = (to_float(E.leading), {"meaning": f"lambda_i of {modes}"})
    d["right_eigenvectors"] = (
        to_float(E.right),
        {"rows": f"2-ring {_ORDER}", "columns": modes,
         "normalisation": "v0 = 1; i >= 1: ||Abar v_i / lambda_i||_2 = 1 over the 6n+1 spline-ring net"},
    )
    d["right_eigenvectors_ring"] = (
        to_float(E.right_ring),
        {"rows": "rings 0..3 (6n+1), see SCHEMA.md", "columns": modes,
         "meaning": "Abar v_i / lambda_i: eigenvectors of the spline-ring matrix M"},
    )
    d["left_eigenvectors"] = (
        to_float(E.left),
        {"rows": modes.replace("v", "w"), "columns": f"2-ring {_ORDER}", "meaning": "w_i A = lambda_i w_i, w_i v_j = delta_ij"},
    )
    d["W"] = (to_float(E.W), {"rows": modes.replace("v", "w"), "columns": "[p0, p_1..p_n]",
                             "meaning": "d = W p: eigencoefficients of a 1-ring (SPEC section 6)"})
    d["W_pinv"] = (to_float(E.W_pinv()), {"rows": "[p0, p_1..p_n]", "columns": modes.replace("v", "w"),
                                          "meaning": "Moore-Penrose inverse of W (SPEC section 8)"})
    return d
