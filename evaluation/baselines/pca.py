"""PCA baseline: the animation as a low-rank matrix, quantized, predicted and entropy coded.

The classical family for fixed-connectivity animations (M. Alexa, W. Mueller, "Representing
animations by principal components", Eurographics 2000; L. Vasa, V. Skala, "CoDDyaC:
connectivity driven dynamic mesh compression", 3DTV 2007). Two layouts of the same idea:

* ``"shape"`` (Alexa & Mueller): every frame is one point in R^{3n}; the animation matrix
  ``M`` (3n x k) is approximated by ``V B^T`` with a temporal basis ``B`` (k x c+1, its first
  column constant: the mean shape) and spatial coefficients ``V`` (3n x c+1, the basis shapes).
* ``"trajectory"`` (CoDDyaC): every vertex trajectory ``(x_1..x_k, y_1..y_k, z_1..z_k)`` is one
  point in R^{3k}; ``M`` (n x 3k) ~ ``V B^T`` with ``B`` (3k x c) basis trajectories and ``V``
  (n x c) per-vertex coefficients.

Steps, the same for both layouts:

1. Alignment: each frame's centroid ``t_f`` (float32) is removed; with ``align="rigid"`` the
   centered frame is also rotated onto the centered first frame (Kabsch). The rotation is sent as a
   unit quaternion of 4 x 16 bits and the encoder works with the decoded (quantized) rotation, so
   the decoder's inverse rotation is exact and the error of the positions equals the error of the
   aligned data (rotations keep lengths).
2. Basis: eigenvectors of ``M^T M`` (the small side) with the ``c`` largest eigenvalues, each column
   quantized to 16 bits on its own range (float32 scale per column), coded as differences along
   its length (time), zigzag, byte planes, lzma.
3. Coefficients: least squares against the *quantized* basis (so its quantization error is
   partly absorbed), then quantized on one uniform step ``s = delta / max_r ||B_r||`` where
   ``delta = side / (2**bits - 1)`` (``side`` the largest extent of the aligned data: the grid of a
   ``bits``-bit quantization of the whole animation, as the residual baseline uses) and ``B_r`` a
   row of the quantized basis: the RMS position error per axis from this step is then at most that
   of a ``bits``-bit grid. Every position component is within ``s/2 * max_r sum_j |B_rj|``
   (triangle inequality) of the unquantized projection; ``bound`` reports that plus the
   projection's own error.
4. Prediction over the mesh (connectivity driven, as in CoDDyaC): vertices are visited by breadth
   first levels from one root per connected component (unreferenced vertices are roots too); every
   vertex of level L > 0 is predicted by the rounded mean of its neighbours' integers at level
   L - 1, so the decoder rebuilds one level at a time. The residual integers, in level order, go
   through zigzag, byte planes and lzma (raw LZMA2, preset 9).
5. Connectivity: the faces once, as a Draco stream (DracoPy, level 10) whose positions are quantized
   to 1 bit, since the positions come from the PCA. Draco renumbers the vertices. The encoder learns
   the numbering from a second Draco stream that carries the vertex numbers as positions; when the
   two streams number the vertices alike (horse_gallop, elastic_cow) the 1-bit one is sent, else
   (chicken_crossing) the one with the numbers. Everything is stored in Draco's vertex order: the
   decoder's output mesh is Draco's (same triangles, vertices renumbered, as with the per-frame
   Draco baseline).

The stream is ``header | draco | small (basis, scales, poses) | big (coefficients)``; ``encode``
returns the bytes, ``decode`` rebuilds the frames from them alone, and the rate counts every byte.
"""

from __future__ import annotations

import lzma
import struct

import numpy as np

__all__ = ["encode", "decode", "pca_sweep", "LAYOUTS", "ALIGNS"]

LAYOUTS = ("shape", "trajectory")
ALIGNS = ("center", "rigid")
_FILTERS = [{"id": lzma.FILTER_LZMA2, "preset": 9 | lzma.PRESET_EXTREME}]
_HEADER = struct.Struct("<4sBBIIIHBd")  # magic, layout, align, n, n_unref, k, c, bits, step


def _lz(data: bytes) -> bytes:
    return lzma.compress(data, format=lzma.FORMAT_RAW, filters=_FILTERS)


def _unlz(data: bytes) -> bytes:
    return lzma.decompress(data, format=lzma.FORMAT_RAW, filters=_FILTERS)


def _zigzag(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.int64)
    return np.where(q >= 0, 2 * q, -2 * q - 1).astype(np.uint64)


def _unzigzag(z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, dtype=np.int64)
    return np.where(z % 2 == 0, z // 2, -(z + 1) // 2)


def _planes(q: np.ndarray) -> bytes:
    """Signed integers -> one byte giving the plane count p, then p byte planes (low byte first)."""
    z = _zigzag(q.ravel())
    p = max(1, int(np.ceil(int(z.max(initial=0)).bit_length() / 8)))
    b = z.astype("<u8").view(np.uint8).reshape(-1, 8)[:, :p]
    return bytes([p]) + b.T.tobytes()


def _unplanes(data: bytes, count: int) -> tuple[np.ndarray, int]:
    """Inverse of `_planes` for `count` integers; returns them and the bytes consumed."""
    p = data[0]
    b = np.frombuffer(data, dtype=np.uint8, count=p * count, offset=1).reshape(p, count)
    z = np.zeros(count, dtype=np.uint64)
    for i in range(p):
        z |= b[i].astype(np.uint64) << np.uint64(8 * i)
    return _unzigzag(z), 1 + p * count


# ------------------------------------------------------------------------------------------------
# connectivity and prediction order


def _draco(V: np.ndarray, F: np.ndarray, bits: int) -> tuple[bytes, np.ndarray, np.ndarray]:
    import DracoPy

    from evaluation.baselines.draco import draco_encode_frame

    buf = draco_encode_frame(V, F, bits, level=10)
    m = DracoPy.decode(buf)
    return buf, np.asarray(m.points, np.float64).reshape(-1, 3), np.asarray(m.faces, np.int64).reshape(-1, 3)


def connectivity(P0: np.ndarray, F: np.ndarray) -> tuple[bytes, np.ndarray, np.ndarray]:
    """The Draco stream of the faces and the decoder's vertex numbering.

    Returns
    -------
    (stream, order, Fd): ``order[j]`` is the input vertex that becomes decoder vertex j (Draco's
    vertices first, then the unreferenced input vertices in input order); ``Fd`` the decoded faces.
    """
    F = np.asarray(F, dtype=np.int64)
    n = len(P0)
    ids = np.zeros((n, 3))
    ids[:, 0] = np.arange(n)
    # vertex numbers as positions on a grid of step < 1, so that they round back
    buf_ids, Vi, Fi = _draco(ids, F, max(1, int(n - 1).bit_length()))
    buf, _, Fd = _draco(P0, F, 1)
    if not np.array_equal(Fi, Fd):  # Draco numbered these differently: send the numbers themselves
        buf, Fd = buf_ids, Fi
    used = np.rint(Vi[:, 0]).astype(np.int64)
    if len(np.unique(used)) != len(used) or not np.array_equal(
            np.sort(np.sort(used[Fd], axis=1), axis=0), np.sort(np.sort(F, axis=1), axis=0)):
        raise RuntimeError("pca: Draco's decoded triangles are not the input's")
    unref = np.setdiff1d(np.arange(n), used)
    return buf, np.concatenate([used, unref]), Fd


def prediction_levels(F: np.ndarray, n: int) -> tuple[np.ndarray, list, object]:
    """Breadth-first levels of the vertex graph and the predictor matrix.

    Returns
    -------
    (level (n,), groups, A): ``groups[L]`` the vertices of level L (ascending), A a sparse (n,n)
    matrix whose row v averages v's neighbours of level ``level[v] - 1`` (empty rows for roots).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components, dijkstra

    F = np.asarray(F, dtype=np.int64)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    G = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    G.data[:] = 1.0
    _, lab = connected_components(G, directed=False)
    roots = np.unique(lab, return_index=True)[1]
    level = dijkstra(G, directed=False, indices=roots, unweighted=True, min_only=True)
    level = np.rint(level).astype(np.int64)
    Gc = G.tocoo()
    keep = level[Gc.col] == level[Gc.row] - 1
    A = sp.coo_matrix((np.ones(int(keep.sum())), (Gc.row[keep], Gc.col[keep])), shape=(n, n)).tocsr()
    cnt = np.asarray(A.sum(axis=1)).ravel()
    A = sp.diags(np.where(cnt > 0, 1.0 / np.maximum(cnt, 1), 0.0)) @ A
    groups = [np.flatnonzero(level == L) for L in range(int(level.max()) + 1)]
    return level, groups, A.tocsr()


def _predict_residual(Q: np.ndarray, A, groups) -> np.ndarray:
    """Residuals of the integers Q (n,d) in level order (rows of groups[0], then groups[1], ...)."""
    pred = np.rint(A @ Q).astype(np.int64)
    return np.concatenate([(Q - pred)[g] for g in groups])


def _unpredict(R: np.ndarray, A, groups, n: int) -> np.ndarray:
    Q = np.zeros((n, R.shape[1]), dtype=np.int64)
    at = 0
    for g in groups:
        Q[g] = R[at:at + len(g)] + np.rint(A[g] @ Q).astype(np.int64)
        at += len(g)
    return Q


# ------------------------------------------------------------------------------------------------
# alignment


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q).as_matrix()


def align_frames(P: np.ndarray, align: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, bytes]:
    """Aligned frames A (k,n,3), rotations R (k,3,3), translations t (k,3) and their coded bytes.

    ``P_f = A_f R_f^T + t_f`` exactly with the decoded (quantized) R and t.
    """
    from scipy.spatial.transform import Rotation

    t = P.mean(axis=1).astype(np.float32).astype(np.float64)
    C = P - t[:, None, :]
    k = len(P)
    if align == "center":
        return C, np.broadcast_to(np.eye(3), (k, 3, 3)).copy(), t, t.astype("<f4").tobytes()
    H = np.einsum("fni,nj->fij", C, C[0])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
    D[:, 2, 2] = d
    R = U @ D @ Vt  # C_f @ R ~ C_0
    q = Rotation.from_matrix(R).as_quat()
    qi = np.rint(np.clip(q, -1, 1) * 32767).astype(np.int64)
    Rq = _quat_to_matrix(qi / 32767.0)
    return np.einsum("fni,fij->fnj", C, Rq), Rq, t, t.astype("<f4").tobytes() + qi.astype("<i2").tobytes()


def _unalign(A: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.einsum("fnj,fij->fni", A, R) + t[:, None, :]


# ------------------------------------------------------------------------------------------------
# the model


def _matrix(A: np.ndarray, layout: str) -> np.ndarray:
    k, n, _ = A.shape
    if layout == "shape":
        return A.reshape(k, 3 * n).T  # (3n, k): row = (vertex, axis)
    return A.transpose(1, 2, 0).reshape(n, 3 * k)  # (n, 3k): row = vertex, (axis, frame)


def _unmatrix(M: np.ndarray, layout: str, k: int, n: int) -> np.ndarray:
    if layout == "shape":
        return M.T.reshape(k, n, 3)
    return M.reshape(n, 3, k).transpose(2, 0, 1)


def temporal_basis(M: np.ndarray, layout: str, c_max: int) -> np.ndarray:
    """The leading eigenvectors of the small Gram matrix (S, c_max (+1 with the shape layout's mean))."""
    S = M.shape[1]
    if layout == "shape":
        Mc = M - M.mean(axis=1, keepdims=True)
        w, E = np.linalg.eigh(Mc.T @ Mc)
        E = E[:, ::-1][:, :c_max]
        return np.concatenate([np.full((S, 1), 1.0 / np.sqrt(S)), E], axis=1)
    w, E = np.linalg.eigh(M.T @ M)
    return E[:, ::-1][:, :c_max]


def _quantize_basis(B: np.ndarray) -> tuple[np.ndarray, bytes]:
    scale = np.maximum(np.abs(B).max(axis=0), 1e-30).astype(np.float32)
    Q = np.rint(B / scale.astype(np.float64) * 32767).astype(np.int64)
    D = np.diff(Q, axis=0, prepend=0)
    return Q * (scale.astype(np.float64) / 32767), scale.astype("<f4").tobytes() + _planes(D.T)


def encode(P: np.ndarray, F: np.ndarray, components: int, bits: int, layout: str = "shape",
           align: str = "rigid", *, basis=None, conn=None) -> dict:
    """Encode frames P (k,n,3) with faces F (m,3).

    Parameters
    ----------
    components : c, basis vectors besides the shape layout's mean (1 .. min(k-1, 3n) for "shape",
        1 .. min(3k, n) for "trajectory")
    bits : 4..20, the coefficient grid (module docstring, step 3)
    layout, align : see the module docstring
    basis, conn : precomputed ``(A, R, t, pose_bytes, M, B_full)`` and ``connectivity`` results
        (a sweep computes them once; `pca_sweep`)

    Returns
    -------
    dict with ``data`` (the stream), ``total_bytes`` (its length), ``parts`` {header, faces, small,
    big: bytes}, ``decoded`` (k,n,3) in the input's vertex order, ``bound`` (largest error per axis
    guaranteed by the quantization of the coefficients, plus the unquantized projection's error, in
    absolute units), ``step``.
    """
    P = np.asarray(P, dtype=np.float64)
    k, n, _ = P.shape
    if layout not in LAYOUTS or align not in ALIGNS:
        raise ValueError(f"pca: layout must be one of {LAYOUTS} and align one of {ALIGNS}")
    if not 4 <= int(bits) <= 20:
        raise ValueError(f"pca: bits must be 4..20, got {bits}")
    c_lim = min(k - 1, 3 * n) if layout == "shape" else min(3 * k, n)
    if not 1 <= int(components) <= c_lim:
        raise ValueError(f"pca: components must be 1..{c_lim} for layout {layout}, got {components}")
    if conn is None:
        conn = connectivity(P[0], F)
    face_bytes, order, Fd = conn
    if basis is None:
        A, R, t, pose_bytes = align_frames(P[:, order], align)
        M = _matrix(A, layout)
        B_full = temporal_basis(M, layout, int(components))
        basis = (A, R, t, pose_bytes, M, B_full)
    A, R, t, pose_bytes, M, B_full = basis
    c_tot = int(components) + (1 if layout == "shape" else 0)
    Bq, basis_bytes = _quantize_basis(B_full[:, :c_tot])
    V = np.linalg.solve(Bq.T @ Bq, (M @ Bq).T).T  # least squares (rows, c_tot); Bq has full rank
    side = float((A.reshape(-1, 3).max(axis=0) - A.reshape(-1, 3).min(axis=0)).max())
    delta = side / (2 ** int(bits) - 1)
    step = delta / float(np.linalg.norm(Bq, axis=1).max())
    Q = np.rint(V / step).astype(np.int64)
    proj_err = float(np.abs(M - V @ Bq.T).max())
    bound = proj_err + 0.5 * step * float(np.abs(Bq).sum(axis=1).max())
    Qv = Q.reshape(n, -1)  # per decoder vertex: (3 c_tot) or (c_tot)
    n_unref = n - (int(Fd.max()) + 1 if len(Fd) else 0)
    _, groups, Apred = prediction_levels(Fd, n)
    big = _lz(_planes(_predict_residual(Qv, Apred, groups).T))
    small = _lz(pose_bytes + basis_bytes)
    header = _HEADER.pack(b"SPCA", LAYOUTS.index(layout), ALIGNS.index(align), n, n_unref, k, c_tot,
                          int(bits), step)
    head = header + struct.pack("<III", len(face_bytes), len(small), len(big))
    data = head + face_bytes + small + big
    dec = np.empty_like(P)
    dec[:, order] = _unalign(_unmatrix((Q * step) @ Bq.T, layout, k, n), R, t)
    return {"data": data, "total_bytes": len(data), "decoded": dec, "bound": bound, "step": step,
            "parts": {"header": len(head), "faces": len(face_bytes), "small": len(small), "big": len(big)},
            "components": int(components), "bits": int(bits), "layout": layout, "align": align}


def decode(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Frames (k,n,3) and faces (m,3) in the decoder's (Draco's) vertex numbering, from `encode`'s bytes."""
    import DracoPy

    magic, lay, al, n, n_unref, k, c_tot, _bits, step = _HEADER.unpack_from(data)
    if magic != b"SPCA":
        raise ValueError("pca: not a PCA baseline stream")
    at = _HEADER.size
    nf, ns, nb = struct.unpack_from("<III", data, at)
    at += 12
    Fd = np.asarray(DracoPy.decode(data[at:at + nf]).faces, np.int64).reshape(-1, 3)
    at += nf
    small = _unlz(data[at:at + ns])
    at += ns
    big = _unlz(data[at:at + nb])
    layout, align = LAYOUTS[lay], ALIGNS[al]
    t = np.frombuffer(small, "<f4", 3 * k).reshape(k, 3).astype(np.float64)
    off = 12 * k
    if align == "rigid":
        qi = np.frombuffer(small, "<i2", 4 * k, offset=off).reshape(k, 4).astype(np.float64)
        R = _quat_to_matrix(qi / 32767.0)
        off += 8 * k
    else:
        R = np.broadcast_to(np.eye(3), (k, 3, 3))
    S = 3 * k if layout == "trajectory" else k
    scale = np.frombuffer(small, "<f4", c_tot, offset=off).astype(np.float64)
    off += 4 * c_tot
    D, _ = _unplanes(small[off:], c_tot * S)
    Bq = np.cumsum(D.reshape(c_tot, S).T, axis=0) * (scale / 32767)
    d = c_tot * (3 if layout == "shape" else 1)
    Rr, _ = _unplanes(big, n * d)
    _, groups, Apred = prediction_levels(Fd, n)
    Qv = _unpredict(Rr.reshape(d, n).T, Apred, groups, n)
    Q = Qv.reshape(-1, c_tot)
    return _unalign(_unmatrix((Q * step) @ Bq.T, layout, k, n), R, t), Fd


def pca_sweep(P: np.ndarray, F: np.ndarray, components, bits, layouts=LAYOUTS, align: str = "rigid"):
    """Every (layout, components, bits) of the grid, one at a time: yields dicts as `encode` does,
    without ``data`` (a generator, so that only one decoded animation is held at once).

    The alignment, the eigen-decomposition and the connectivity are computed once per layout.
    """
    P = np.asarray(P, dtype=np.float64)
    k, n, _ = P.shape
    conn = connectivity(P[0], F)
    A, R, t, pose_bytes = align_frames(P[:, conn[1]], align)
    for layout in layouts:
        c_lim = min(k - 1, 3 * n) if layout == "shape" else min(3 * k, n)
        cs = sorted({int(c) for c in components if 1 <= int(c) <= c_lim})
        if not cs:
            continue
        M = _matrix(A, layout)
        B_full = temporal_basis(M, layout, max(cs))
        for c in cs:
            for b in bits:
                r = encode(P, F, c, b, layout, align, basis=(A, R, t, pose_bytes, M, B_full), conn=conn)
                r.pop("data")
                yield r
