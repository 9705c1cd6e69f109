"""Shared validation and influence iteration for the skinning kernels (private)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp

from skingim.errors import SkingimError
from skingim.skinning.quaternion import dual_quaternions, quat_conjugate, quat_multiply

# Frame chunks keep per-vertex blended (k,n,3,3) intermediates under this many bytes.
CHUNK_BYTES = 64 * 2**20


def check_rt(R: np.ndarray, T: np.ndarray, n_bones: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate R (k,b,3,3) and T (k,b,3); return float64 copies/views."""
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3):
        raise SkingimError(f"R must be (k,b,3,3) bone matrices, got shape {R.shape}")
    if T.shape != R.shape[:2] + (3,):
        raise SkingimError(f"T must be (k,b,3) = {R.shape[:2] + (3,)}, got shape {T.shape}")
    if n_bones is not None and R.shape[1] != n_bones:
        raise SkingimError(f"weights have {n_bones} bones but R, T have {R.shape[1]}")
    return R, T


def check_vw(V: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate V (n,3) and dense W (n,b)."""
    V = np.asarray(V, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise SkingimError(f"V must be (n,3) rest positions, got shape {V.shape}")
    if W.ndim != 2 or W.shape[0] != V.shape[0]:
        raise SkingimError(f"W must be (n,b) with n = {V.shape[0]}, got shape {W.shape}")
    return V, W


def check_sparse(V: np.ndarray, idx: np.ndarray, w: np.ndarray, n_bones: int) -> tuple:
    """Validate V (n,3) and the sparse influences idx, w (n,s)."""
    V = np.asarray(V, dtype=np.float64)
    idx = np.asarray(idx)
    w = np.asarray(w, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise SkingimError(f"V must be (n,3) rest positions, got shape {V.shape}")
    if idx.ndim != 2 or idx.shape[0] != V.shape[0] or w.shape != idx.shape:
        raise SkingimError(f"idx and w must both be (n,s) with n = {V.shape[0]}, got {idx.shape}, {w.shape}")
    if not np.issubdtype(idx.dtype, np.integer):
        raise SkingimError(f"idx must be integer bone indices, got dtype {idx.dtype}")
    if idx.size and (idx.min() < 0 or idx.max() >= n_bones):
        raise SkingimError(f"bone indices must lie in [0,{n_bones}), got [{idx.min()},{idx.max()}]")
    return V, idx.astype(np.intp), w


def influence_matrix(W: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """CSR (n,b) matrix of the non-zero dense weights and the dominant bone of each vertex."""
    return sp.csr_matrix(W), np.argmax(W, axis=1)


def sparse_influence_matrix(idx: np.ndarray, w: np.ndarray, n_bones: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """CSR (n,b) matrix of sparse influences (repeated indices add up) and the dominant bones."""
    n, s = idx.shape
    S = sp.csr_matrix((w.ravel(), (np.repeat(np.arange(n), s), idx.ravel())), shape=(n, n_bones))
    S.sum_duplicates()
    dominant = idx[np.arange(n), np.argmax(w, axis=1)] if s else np.zeros(n, np.intp)
    return S, dominant


def frame_chunks(k: int, n: int, per_item_bytes: int) -> Iterator[slice]:
    """Slices over frames so that chunk * n * per_item_bytes stays under CHUNK_BYTES."""
    step = max(1, CHUNK_BYTES // max(1, n * per_item_bytes))
    for start in range(0, k, step):
        yield slice(start, min(k, start + step))


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v by unit quaternions q (broadcast): v + 2w (u x v) + 2 u x (u x v)."""
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[..., :1] * t + np.cross(u, t)


def blend_affine(S: sp.csr_matrix, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per-vertex blended affine transforms sum_j w_ij [R_kj | T_kj]: (n,k,3,4).

    One sparse-dense product over the bones: O(nnz(S) * 12 k).
    """
    k, b = R.shape[:2]
    A = np.concatenate([R, T[..., None]], axis=-1)  # (k,b,3,4)
    A = np.ascontiguousarray(A.transpose(1, 0, 2, 3)).reshape(b, k * 12)
    return np.asarray(S @ A).reshape(-1, k, 3, 4)


def apply_affine(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(n,k,3) = M (n,k,3,4) applied to the points X (n,3)."""
    X = X[:, None, None, :]
    return M[..., 0] * X[..., 0] + M[..., 1] * X[..., 1] + M[..., 2] * X[..., 2] + M[..., 3]


def blend_quaternions(S: sp.csr_matrix, dominant: np.ndarray, Q0: np.ndarray, Qe: np.ndarray | None = None):
    """Weighted sums of bone (dual) quaternions with the antipodality fix.

    A bone's quaternion enters with the sign of its dot product with the quaternion of the vertex's
    dominant bone, so that all blended quaternions lie in one hemisphere. The sign depends only on
    the (bone, dominant bone) pair and the frame, so vertices are grouped by dominant bone and each
    group is one sparse-dense product with suitably negated bone quaternions.

    Parameters
    ----------
    S : (n,b) CSR weights
    dominant : (n,) bone of largest weight per vertex
    Q0 : (k,b,4) bone rotation quaternions
    Qe : (k,b,4) dual parts or None

    Returns
    -------
    b0 : (n,k,4) blended real parts (not normalized)
    be : (n,k,4) blended dual parts, or None
    """
    k, b = Q0.shape[:2]
    Q = Q0 if Qe is None else np.concatenate([Q0, Qe], axis=-1)  # (k,b,4|8)
    c = Q.shape[-1]
    sign = np.where(np.einsum("kja,kda->kjd", Q0, Q0) < 0, -1.0, 1.0)  # (k,b,b) pair signs
    out = np.empty((S.shape[0], k, c))
    order = np.argsort(dominant, kind="stable")
    bounds = np.searchsorted(dominant[order], np.arange(b + 1))
    for d in range(b):
        rows = order[bounds[d] : bounds[d + 1]]
        if rows.size == 0:
            continue
        Qd = (Q * sign[:, :, d, None]).transpose(1, 0, 2).reshape(b, k * c)
        out[rows] = np.asarray(S[rows] @ Qd).reshape(-1, k, c)
    if Qe is None:
        return out, None
    return out[..., :4], out[..., 4:]


def skin_dense(V, W, R, T, method: str, C=None) -> np.ndarray:
    """`skin` over dense weights W (n,b), after checking the shapes (lbs, dqs, orcs)."""
    V, W = check_vw(V, W)
    R, T = check_rt(R, T, W.shape[1])
    if C is not None:
        C = np.asarray(C, dtype=np.float64)
        if C.shape != V.shape:
            raise SkingimError(f"C must be (n,3) = {V.shape}, got shape {C.shape}")
    S, dominant = influence_matrix(W)
    return skin(V, S, dominant, R, T, method, C)


def skin(V, S, dominant, R, T, method: str, C=None) -> np.ndarray:
    """Shared engine of lbs, dqs, orcs and skin_sparse: (k,n,3).

    Frames are processed in chunks so that the (n,chunk,...) intermediates stay bounded.
    """
    k, n = R.shape[0], V.shape[0]
    P = np.empty((k, n, 3))
    for sl in frame_chunks(k, n, 40 * 8):
        if method == "lbs":
            out = apply_affine(blend_affine(S, R[sl], T[sl]), V)
        elif method == "dqs":
            Q0, Qe = dual_quaternions(R[sl], T[sl])
            b0, be = blend_quaternions(S, dominant, Q0, Qe)
            norm = np.maximum(np.linalg.norm(b0, axis=-1, keepdims=True), 1e-300)
            b0 /= norm
            be /= norm
            # Translation of the normalized dual quaternion, 2 vec(be * conj(b0)); the component of
            # be along b0 (non-unit part of the blend) drops out of the vector part.
            t = 2.0 * quat_multiply(be, quat_conjugate(b0))[..., 1:]
            out = quat_rotate(b0, V[:, None, :]) + t
        elif method == "orcs":
            Q0, _ = dual_quaternions(R[sl], T[sl])
            b0, _ = blend_quaternions(S, dominant, Q0)
            b0 /= np.maximum(np.linalg.norm(b0, axis=-1, keepdims=True), 1e-300)
            center = apply_affine(blend_affine(S, R[sl], T[sl]), C)
            out = quat_rotate(b0, (V - C)[:, None, :]) + center
        else:
            raise SkingimError(f"unknown skinning method {method!r}")
        P[sl] = out.transpose(1, 0, 2)
    return P
