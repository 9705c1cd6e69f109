"""Connectivity "original": the input's faces, its vertex order and how its vertices sample the
textures, coded compactly.

Sampling. Every output vertex is a fixed combination of three reconstruction vertices (texels),
chosen by the encoder (`skingim.encoder.original_vertex_map`): a seam vertex is its own seam texel
(one texel per chart-boundary or pinned vertex, so it has one value whatever the lossy video
does); any other vertex takes the reconstructed triangle and coefficients that follow it best over
sampled frames. The encoder computes its corrections through the decoded matrix (closed loop), so
the coarse coefficients cost no accuracy. (Sampling inner vertices bilinearly at their atlas
coordinates was measured and dropped: on horse_gallop at W=96 its resampling error raised the
corrections from 6.9 to 83.7 kB, for 11 kB saved on the faces and the map.)

Faces ("draco-index"): Draco's Edgebreaker codes the connectivity in about 1.3 bits per face, but
it renumbers the vertices. To get the input's numbering back, each vertex's position attribute is
its own index (x = i, y = z = 0, quantized to ceil(log2 n) bits, origin 0, range 2^q - 1, so that
the quantization is exact); the decoder reads the index of every Draco vertex and renumbers the
faces. The triangles and their winding are kept; the decoder returns them in canonical order
(each rotated to start at its smallest index, sorted). A mesh Draco does not keep as it is
(non-manifold vertices it splits, degenerate faces it drops) falls back to "canon-lzma": canonical
faces coded as planes of deltas and offsets, lzma. Measured on horse_gallop (8431 vertices, 16843
faces): draco-index 12,712 bytes against 25,544 canon-lzma and 46,086 for int32 deltas with zlib.

Vertex map member, in the Draco traversal order (neighbours in it are mostly neighbours on the
surface): the three texel indices of each vertex sorted ascending, as zigzag planes (first-index
deltas, second and third index offsets from the first), then the two coefficients of the second
and third as uint8 ``round(16 b) + 8`` (b in [-0.5, 15.4] in steps of 1/16, zero exact); lzma.
An index whose coefficient codes to zero is coded as the first. Measured on horse_gallop at W=96:
32 kB, against 54 kB for int32 ids with uint16 coefficients.
"""

from __future__ import annotations

import lzma

import numpy as np
import scipy.sparse as sp

from skingim.decoder import _byte_planes, _from_byte_planes, _unzigzag, _zigzag
from skingim.errors import FormatError

__all__ = ["encode_faces", "decode_faces", "encode_vertex_map", "decode_vertex_map", "canonical_faces"]

BARY_STEP = 16  # vertex-map coefficients are kept to 1/16
BARY_ZERO = 8


def _lzma(data: bytes) -> bytes:
    return lzma.compress(data, preset=9 | lzma.PRESET_EXTREME)


def _unlzma(data: bytes, what: str) -> bytes:
    try:
        return lzma.decompress(data)
    except lzma.LZMAError as exc:
        raise FormatError(f"{what} is corrupt: {exc}") from None


def canonical_faces(F: np.ndarray) -> np.ndarray:
    """Faces rotated to start at their smallest index (winding kept), sorted."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if not len(F):
        return F
    r = np.argmin(F, axis=1)
    rows = np.arange(len(F))
    S = np.stack([F[rows, (r + i) % 3] for i in range(3)], axis=1)
    return S[np.lexsort((S[:, 2], S[:, 1], S[:, 0]))]


def _draco_encode(F: np.ndarray, n: int) -> bytes:
    import DracoPy

    q = max(1, int(np.ceil(np.log2(max(n, 2)))))
    pts = np.zeros((n, 3), dtype=np.float32)
    pts[:, 0] = np.arange(n)
    return bytes(DracoPy.encode(pts, F.astype(np.uint32), quantization_bits=q, compression_level=10,
                                quantization_range=float((1 << q) - 1),
                                quantization_origin=[0.0, 0.0, 0.0]))


def _draco_decode(data: bytes, n: int, m: int):
    """-> (faces in input numbering, order (n,): Draco vertex j is input vertex order[j])."""
    import DracoPy

    try:
        mesh = DracoPy.decode(data)
    except Exception as exc:  # DracoPy raises its own types for bad input
        raise FormatError(f"faces member is corrupt: {exc}") from None
    P = np.asarray(mesh.points, dtype=np.float64).reshape(-1, 3)
    Fd = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    order = np.rint(P[:, 0]).astype(np.int64)
    if len(order) != n or len(Fd) != m or not np.array_equal(np.sort(order), np.arange(n)):
        raise FormatError("faces member does not hold the stored vertex and face counts")
    if Fd.size and (Fd.min() < 0 or Fd.max() >= n):
        raise FormatError("faces member refers to vertices outside the mesh")
    return order[Fd], order


def encode_faces(F: np.ndarray, n: int) -> tuple[bytes, str, np.ndarray]:
    """Code the faces of an n-vertex mesh.

    Returns (bytes, encoding "draco-index" or "canon-lzma", order (n,): the traversal order of the
    vertex map, position j holding input vertex order[j]).
    """
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    try:
        data = _draco_encode(F, n)
        Fd, order = _draco_decode(data, n, len(F))
        if np.array_equal(canonical_faces(Fd), canonical_faces(F)):
            return data, "draco-index", order
    except (FormatError, ValueError, RuntimeError, TypeError):
        pass
    S = canonical_faces(F)
    planes = np.stack([np.diff(S[:, 0], prepend=0), S[:, 1] - S[:, 0], S[:, 2] - S[:, 0]])
    return _lzma(_zigzag(planes).astype("<u4").tobytes()), "canon-lzma", np.arange(n)


def decode_faces(data: bytes, encoding: str, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode_faces`: (faces (m,3) int64, order (n,))."""
    if encoding == "draco-index":
        F, order = _draco_decode(data, n, m)
        return canonical_faces(F), order
    if encoding != "canon-lzma":
        raise FormatError(f"unknown face encoding {encoding!r}")
    raw = np.frombuffer(_unlzma(data, "faces member"), dtype="<u4")
    if raw.size != 3 * m:
        raise FormatError(f"faces member holds {raw.size} values, expected {3 * m}")
    a = _unzigzag(raw.reshape(3, m))
    first = np.cumsum(a[0])
    F = np.stack([first, first + a[1], first + a[2]], axis=1)
    if F.size and (F.min() < 0 or F.max() >= n):
        raise FormatError("faces member refers to vertices outside the mesh")
    return F, np.arange(n)


def quantize_vertex_bary(bary: np.ndarray) -> np.ndarray:
    """Coefficients (n,3) -> uint8 codes of the second and third, round(b * 16) + 8, (n,2)."""
    return np.clip(np.rint(np.asarray(bary)[:, 1:] * BARY_STEP) + BARY_ZERO, 0, 255).astype(np.uint8)


def _bary_from_codes(b2: np.ndarray) -> np.ndarray:
    b = (b2.astype(np.float64) - BARY_ZERO) / BARY_STEP
    return np.concatenate([1.0 - b.sum(axis=1, keepdims=True), b], axis=1)


def encode_vertex_map(ids: np.ndarray, bary: np.ndarray, order: np.ndarray, lin: np.ndarray) -> bytes:
    """ids (n,3) reconstruction-vertex ids, bary (n,3) coefficients, order (n,) traversal order,
    lin (nv,) texel index of every reconstruction vertex -> bytes (see module notes)."""
    t = np.asarray(lin, dtype=np.int64)[np.asarray(ids, dtype=np.int64)[order]]
    b = np.asarray(bary, dtype=np.float64)[order]
    s = np.argsort(t, axis=1, kind="stable")  # ascending texel index: small positive offsets
    t = np.take_along_axis(t, s, axis=1)
    q = quantize_vertex_bary(np.take_along_axis(b, s, axis=1))
    zero = np.concatenate([np.zeros((len(q), 1), bool), q == BARY_ZERO], axis=1)
    t = np.where(zero, t[:, :1], t)  # an unused id is coded as the first (offset 0)
    planes = np.stack([np.diff(t[:, 0], prepend=0), t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]])
    return _lzma(_byte_planes(_zigzag(planes)) + np.ascontiguousarray(q.T).tobytes())


def decode_vertex_map(data: bytes, n: int, lin: np.ndarray, order: np.ndarray) -> sp.csr_matrix:
    """Inverse of `encode_vertex_map` -> sparse (n, nv) matrix (rows in input vertex order)."""
    raw = np.frombuffer(_unlzma(data, "vertex map"), dtype=np.uint8)
    if raw.size != 14 * n:
        raise FormatError(f"vertex map holds {raw.size} bytes, expected {14 * n}")
    p = _unzigzag(_from_byte_planes(raw[: 12 * n].tobytes(), 3, n))
    first = np.cumsum(p[0])
    t = np.stack([first, first + p[1], first + p[2]], axis=1)
    lin = np.asarray(lin, dtype=np.int64)
    pos = np.searchsorted(lin, t)
    ok = (t >= 0) & (pos < len(lin))
    ok[ok] &= lin[pos[ok]] == t[ok]
    if not ok.all():
        raise FormatError("vertex map refers to texels that are not valid")
    bary_o = _bary_from_codes(raw[12 * n:].reshape(2, n).T)
    ids = np.empty_like(pos)
    bary = np.empty_like(bary_o)
    ids[order] = pos
    bary[order] = bary_o
    rows = np.repeat(np.arange(n), 3)
    M = sp.csr_matrix((bary.ravel(), (rows, ids.ravel())), shape=(n, len(lin)))
    M.sum_duplicates()
    return M
