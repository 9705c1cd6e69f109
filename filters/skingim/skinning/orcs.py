"""Skinning with optimized centers of rotation (Le & Hodgins, SIGGRAPH 2016)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from skingim.errors import SkingimError
from skingim.progress import Progress
from skingim.skinning._common import check_vw, skin_dense
from skingim.skinning.sparse import sparse_to_dense

# Elements of one similarity block (vertices x triangles) evaluated at once.
_BLOCK = 2_000_000


def orcs_centers(
    V: np.ndarray,
    F: np.ndarray,
    W: np.ndarray,
    sigma: float = 0.1,
    progress: Progress | None = None,
    weight_threshold: float = 1e-4,
) -> np.ndarray:
    """Optimized center of rotation of every vertex.

    The center of vertex i is the centroid of the rest mesh's triangles, each weighted by its area
    and by the skinning-weight similarity

        s(w_p, w_v) = sum_{j != k} w_pj w_pk w_vj w_vk exp(-(w_pj w_vk - w_pk w_vj)^2 / sigma^2),

    with a triangle's weights the mean of its corners' weights:
    c_i = sum_t s(w_i, w_t) a_t centroid_t / sum_t s(w_i, w_t) a_t.

    Only bone pairs (j,k) where both the vertex and the triangle have weights above
    `weight_threshold` contribute, so the sum runs, pair by pair, over the vertices and triangles
    that share that pair (the exact sum when weights below the threshold are zero). A pair's term is
    at most the product of the four weights, so dropping weights below the threshold changes each
    term by less than the threshold times the others. Vertices with no shared pair (a single
    influence) get c_i = v_i: for them ORCS equals rigid skinning by their bone whatever c_i is.

    Parameters
    ----------
    V : (n,3) float rest positions
    F : (m,3) int triangles
    W : (n,b) float weights, rows summing to one, or a tuple (idx, w) of (n,s) sparse influences
    sigma : width of the similarity kernel in weight units (paper default 0.1), > 0
    progress : optional callback progress(done, total, message), called once per bone pair
    weight_threshold : weights at or below it are treated as zero, >= 0 (default 1e-4)

    Returns
    -------
    C : (n,3) float64 centers of rotation
    """
    V, F, W = _checked(V, F, W, sigma)
    n, b = W.shape
    X = V[F]  # (m,3,3)
    area = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
    centroid = X.mean(axis=1)
    Wt = W[F].mean(axis=1)  # (m,b)
    # Right-hand side of the block products: [a_t * centroid_t, a_t].
    rhs = np.concatenate([area[:, None] * centroid, area[:, None]], axis=1)

    mv = W > weight_threshold
    mt = Wt > weight_threshold
    Sv = sp.csr_matrix(mv.astype(np.float64))
    St = sp.csr_matrix(mt.astype(np.float64))
    both = (Sv.T @ Sv).toarray() > 0
    both &= (St.T @ St).toarray() > 0
    pairs = [(j, k) for j, k in zip(*np.nonzero(np.triu(both, 1)), strict=True)]

    acc = np.zeros((n, 4))
    inv_s2 = 1.0 / (sigma * sigma)
    mvT = np.ascontiguousarray(mv.T)
    mtT = np.ascontiguousarray(mt.T)
    for count, (j, k) in enumerate(pairs):
        iv = np.flatnonzero(mvT[j] & mvT[k])
        it = np.flatnonzero(mtT[j] & mtT[k])
        if progress is not None:
            progress(count, len(pairs), f"bones {j},{k}")
        if iv.size == 0 or it.size == 0:
            continue
        _add_pair(acc, W, Wt, rhs, j, k, iv, it, inv_s2)
    if progress is not None:
        progress(len(pairs), len(pairs), "done")

    C = V.copy()
    # Relative threshold: a denominator this small is rounding noise of an empty sum.
    ok = acc[:, 3] > 1e-12 * max(float(area.sum()), 1e-300)
    C[ok] = acc[ok, :3] / acc[ok, 3:]
    return C


def orcs(V: np.ndarray, W: np.ndarray, R: np.ndarray, T: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Skinning with optimized centers of rotation.

    p_ki = R_ki (v_i - c_i) + sum_j w_ij (R_kj c_i + T_kj), where R_ki is the rotation of the
    normalized weighted sum of the bone quaternions (signs aligned with the dominant bone's, as in
    `dqs`). The center follows linear blend skinning; the offset to it is rotated rigidly.

    Parameters
    ----------
    V : (n,3) float rest positions
    W : (n,b) float weights, rows summing to one
    R : (k,b,3,3) float bone rotations
    T : (k,b,3) float bone translations
    C : (n,3) float centers of rotation (`orcs_centers`)

    Returns
    -------
    P : (k,n,3) float64 skinned positions
    """
    return skin_dense(V, W, R, T, "orcs", np.asarray(C, dtype=np.float64))


def _checked(V, F, W, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`orcs_centers`' inputs checked: V (n,3) float64, F (m,3) int64, W (n,b) dense weights."""
    if isinstance(W, tuple):
        idx, w = W
        idx = np.asarray(idx, dtype=np.int64)
        W = sparse_to_dense(idx, w, int(idx.max()) + 1 if idx.size else 1)
    V, W = check_vw(V, W)
    F = np.asarray(F, dtype=np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and (F.min() < 0 or F.max() >= len(V))):
        raise SkingimError(f"F must be (m,3) indices into {len(V)} vertices, got shape {F.shape}")
    if not sigma > 0:
        raise SkingimError(f"sigma must be > 0, got {sigma}")
    return V, F, W


def _add_pair(acc, W, Wt, rhs, j: int, k: int, iv, it, inv_s2: float) -> None:
    """Add bone pair (j,k)'s terms to acc (n,4) for the vertices iv and triangles it sharing it, in
    blocks of at most _BLOCK vertex-triangle products."""
    tj, tk = Wt[it, j], Wt[it, k]
    rhs_p = rhs[it] * (tj * tk)[:, None]
    step = max(1, _BLOCK // it.size)
    for s in range(0, iv.size, step):
        ib = iv[s : s + step]
        vj, vk = W[ib, j], W[ib, k]
        d = np.multiply.outer(vj, tk)
        d -= np.multiply.outer(vk, tj)
        d *= d
        d *= -inv_s2
        np.exp(d, out=d)
        # The factor 2 counts (j,k) and (k,j); it cancels in the ratio but keeps s as defined.
        acc[ib] += (2.0 * vj * vk)[:, None] * (d @ rhs_p)
