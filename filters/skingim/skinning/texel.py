"""Skinning of the geometry image's texels, one frame at a time (encoder and decoder share it).

The texels carry at most four influences each (the ISM / WSM maps), so the blend runs on the sparse
kernels of `skingim.skinning` (one sparse-dense product over the bones per frame). The encoder
computes its residuals against exactly what the decoder computes with this object, so both must use
it: the encoder's closed loop depends on the two agreeing to the last bit.
"""

from __future__ import annotations

import numpy as np

from skingim.errors import SkingimError
from skingim.skinning._common import blend_affine, blend_quaternions, quat_rotate, sparse_influence_matrix
from skingim.skinning.quaternion import quat_from_matrix
from skingim.skinning.sparse import METHODS, skin_sparse

__all__ = ["TexelSkinner"]


class TexelSkinner:
    """Skinning of fixed points with a few influences each, one frame at a time.

    Parameters
    ----------
    X : (n,3) float rest positions
    idx : (n,s) int bone indices; w : (n,s) float weights (rows sum to one)
    n_bones : b
    method : "lbs", "dqs" or "orcs"
    C : (n,3) centers of rotation (orcs only)

    Calling ``skinner(R, T, q)`` with one frame's R (b,3,3), T (b,3) and unit quaternions q (b,4)
    (orcs only; computed from R when None) returns the (n,3) skinned positions.
    """

    def __init__(self, X, idx, w, n_bones: int, method: str = "orcs", C=None):
        if method not in METHODS:
            raise SkingimError(f"skinning method must be lbs, dqs or orcs, got {method!r}")
        self.X = np.ascontiguousarray(X, dtype=np.float64)
        self.idx = np.ascontiguousarray(idx, dtype=np.int64)
        self.w = np.ascontiguousarray(w, dtype=np.float64)
        self.b = int(n_bones)
        self.method = method
        self.S, self.dominant = sparse_influence_matrix(self.idx, self.w, self.b)
        self.C = None
        if method == "orcs":
            if C is None:
                raise SkingimError("orcs skinning needs centers of rotation")
            self.C = np.ascontiguousarray(C, dtype=np.float64)
            self.XC = self.X - self.C

    def _affine(self, R, T, P) -> np.ndarray:
        """The blended affine transforms applied to P (n,3)."""
        M = blend_affine(self.S, R[None], T[None])[:, 0]  # (n,3,4)
        return np.einsum("nab,nb->na", M[:, :, :3], P) + M[:, :, 3]

    def __call__(self, R: np.ndarray, T: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        if self.method == "lbs":
            return self._affine(R, T, self.X)
        if self.method == "dqs":
            return skin_sparse(self.X, self.idx, self.w, R[None], T[None], "dqs")[0]
        q = quat_from_matrix(R) if q is None else q
        b0, _ = blend_quaternions(self.S, self.dominant, np.asarray(q, dtype=np.float64)[None])
        b0 = b0[:, 0]
        b0 /= np.maximum(np.linalg.norm(b0, axis=1, keepdims=True), 1e-300)
        return quat_rotate(b0, self.XC) + self._affine(R, T, self.C)
