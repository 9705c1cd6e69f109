"""Connectivity "original": how the encoder expresses every input vertex as a fixed combination of
three reconstructed vertices (the ``vertex_map`` member codes the result).

A seam vertex is its own seam texel (weight 1): one texel per chart-boundary or pinned vertex, so it
has one value whatever the lossy video does. Any other vertex considers the 16 nearest
reconstructed rest triangles and takes the one whose least-squares coefficients, fitted over the
sampled frames' texel targets, give the smallest worst-frame error. Vertices are processed
`CHUNK` at a time: the fit holds (frames, vertices, candidates, 3) arrays, about 4 GB for 135k
vertices and 16 frames at once, and each vertex's result depends only on its own row, so the
chunked map equals the one-shot one.
"""

from __future__ import annotations

import numpy as np

__all__ = ["original_vertex_map", "closest_on_triangles"]

CANDIDATES = 16  # reconstructed triangles considered per vertex
COEFF_RANGE = (-0.25, 1.25)  # least-squares coefficients are clipped to it
# vertices per chunk: 16 frames x 16 candidates x 3 x 8 bytes = 6 kB per vertex and array
CHUNK = 8192


def original_vertex_map(gi, V: np.ndarray, F: np.ndarray, Vr: np.ndarray, Fr: np.ndarray,
                        targets: np.ndarray | None = None, Ps: np.ndarray | None = None,
                        chunk: int = CHUNK):
    """Express each source vertex as a fixed combination of 3 reconstructed vertices.

    Parameters
    ----------
    gi : GeometryImage (with seam_vertex); V (n,3), F (m,3) source rest mesh; Vr (nv,3), Fr (mr,3)
    the decoded rest reconstruction; targets (s,nv,3) the texel targets of s sampled frames and Ps
    (s,n,3) the source vertices of those frames (without them the closest rest point is used);
    chunk : vertices per chunk

    Returns
    -------
    ids (n,3) int64 reconstructed vertex ids, bary (n,3) float64 (rows sum to one), err (n,) the
    worst sampled-frame distance of each vertex from its combination (rest distance without targets;
    0 for seam vertices)
    """
    from scipy.spatial import cKDTree

    n = len(V)
    lin = gi.vertex_texels()
    vid = np.full(gi.width * gi.height, -1, dtype=np.int64)
    vid[lin] = np.arange(len(lin))
    ids = np.zeros((n, 3), dtype=np.int64)
    bary = np.zeros((n, 3))
    bary[:, 0] = 1.0
    err = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    sv = gi.seam_vertex
    if sv is not None:
        seam_lin = gi.seam_row * gi.width + np.arange(gi.n_seam)
        ok = sv >= 0
        ids[sv[ok], :] = vid[seam_lin[ok]][:, None]
        done[sv[ok]] = True
    todo_all = np.flatnonzero(~done)
    if len(todo_all) == 0:
        return ids, bary, err
    A, B, Cc = Vr[Fr[:, 0]], Vr[Fr[:, 1]], Vr[Fr[:, 2]]
    tree = cKDTree((A + B + Cc) / 3.0)
    kq = min(CANDIDATES, len(Fr))
    step = max(1, int(chunk))
    for s0 in range(0, len(todo_all), step):
        todo = todo_all[s0:s0 + step]
        _, cand = tree.query(V[todo], k=kq)
        cand = cand.reshape(len(todo), kq)
        u, v, dist = closest_on_triangles(V[todo][:, None, :], A[cand], B[cand], Cc[cand])
        if targets is not None:
            u, v, dist = _fit_over_frames(targets, Ps[:, todo], Fr[cand], u, v)
        best = np.argmin(dist, axis=1)
        r = np.arange(len(todo))
        ub, vb = u[r, best], v[r, best]
        ids[todo] = Fr[cand[r, best]]
        bary[todo] = np.stack([1.0 - ub - vb, ub, vb], axis=1)
        err[todo] = np.sqrt(dist[r, best]) if targets is None else dist[r, best]
    return ids, bary, err


def _fit_over_frames(targets, Ps, tris, u, v):
    """Least-squares coefficients (u, v) of every candidate triangle tris (p,c,3) over the sampled
    frames (falling back to the rest-pose ones where the system is singular) and the worst-frame
    distance (p,c)."""
    Ta = targets[:, tris[..., 0]]  # (s,p,c,3)
    e1 = targets[:, tris[..., 1]] - Ta
    e2 = targets[:, tris[..., 2]] - Ta
    dd = Ps[:, :, None, :] - Ta
    a11 = np.einsum("spca,spca->pc", e1, e1)
    a12 = np.einsum("spca,spca->pc", e1, e2)
    a22 = np.einsum("spca,spca->pc", e2, e2)
    b1 = np.einsum("spca,spca->pc", e1, dd)
    b2 = np.einsum("spca,spca->pc", e2, dd)
    det = a11 * a22 - a12 ** 2
    ok = det > 1e-12 * np.maximum(a11 * a22, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(ok, (a22 * b1 - a12 * b2) / det, u)
        v = np.where(ok, (a11 * b2 - a12 * b1) / det, v)
    u = np.clip(u, *COEFF_RANGE)
    v = np.clip(v, *COEFF_RANGE)
    res = dd - u[None, ..., None] * e1 - v[None, ..., None] * e2
    return u, v, np.sqrt((res ** 2).sum(-1)).max(axis=0)


def closest_on_triangles(P, A, B, C):
    """Closest points of P (p,1,3) on triangles A,B,C (p,c,3): barycentrics (u, v) of B and C and
    squared distances, (p,c) each (Ericson's region tests, vectorized)."""
    ab, ac, ap = B - A, C - A, P - A
    d1 = np.einsum("...i,...i", ab, ap)
    d2 = np.einsum("...i,...i", ac, ap)
    bp = P - B
    d3 = np.einsum("...i,...i", ab, bp)
    d4 = np.einsum("...i,...i", ac, bp)
    cp = P - C
    d5 = np.einsum("...i,...i", ab, cp)
    d6 = np.einsum("...i,...i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        u = np.where(den != 0, vb / den, 0.0)
        v = np.where(den != 0, vc / den, 0.0)
        # edge and vertex regions
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    inside = (va >= 0) & (vb >= 0) & (vc >= 0)
    cands_u = [u, t_ab, np.zeros_like(u), 1 - t_bc]
    cands_v = [v, np.zeros_like(v), t_ac, t_bc]
    best_u, best_v, best_d = u, v, np.full(u.shape, np.inf)
    for cu, cv in zip(cands_u, cands_v, strict=True):
        Q = A + cu[..., None] * ab + cv[..., None] * ac
        d = np.sum((P - Q) ** 2, axis=-1)
        if cu is u:
            d = np.where(inside, d, np.inf)
        better = d < best_d
        best_u = np.where(better, cu, best_u)
        best_v = np.where(better, cv, best_v)
        best_d = np.where(better, d, best_d)
    return best_u, best_v, best_d
