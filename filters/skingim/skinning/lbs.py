"""Linear blend skinning."""

from __future__ import annotations

import numpy as np

from skingim.skinning._common import skin_dense


def lbs(V: np.ndarray, W: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Linear blend skinning: p_ki = sum_j w_ij (R_kj v_i + T_kj).

    The per-vertex blended transforms sum_j w_ij [R_kj | T_kj] come from one sparse-dense product
    over the non-zero weights, so the cost is O(k nnz(W)) without a (k,b,n,3) intermediate.

    Parameters
    ----------
    V : (n,3) float rest positions
    W : (n,b) float weights (rows normally sum to one; not renormalized here)
    R : (k,b,3,3) float bone matrices (rotations, or general linear parts of affine transforms)
    T : (k,b,3) float bone translations

    Returns
    -------
    P : (k,n,3) float64 skinned positions
    """
    return skin_dense(V, W, R, T, "lbs")
