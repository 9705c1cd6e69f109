"""Member ``vertex_map`` (connectivity "original"): every output vertex as a fixed combination of
three reconstructed vertices (texels).

Layout, in the traversal order of the ``faces`` member: the three texel indices of each vertex
sorted ascending, as 4-byte zigzag planes (first-index deltas, second and third offsets from the
first), then the coefficients of the second and third texel as uint8 ``round(16 b) + 8`` (b in
[-0.5, 15.4] in steps of 1/16, zero exact), second plane then third; lzma. An index whose
coefficient codes to zero is coded as the first (offset 0). The decoder rebuilds a sparse (n, nv)
matrix; the encoder computes its corrections through that same matrix (closed loop), so the coarse
coefficients cost no accuracy. How the encoder chooses the combinations: `skingim.codec.stages.
vertex_fit`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from skingim.codec.packing import byte_planes, from_byte_planes, pack, unpack, unzigzag, zigzag
from skingim.errors import FormatError

__all__ = ["encode_vertex_map", "decode_vertex_map", "quantize_vertex_bary", "BARY_STEP", "BARY_ZERO",
           "bounds"]

BARY_STEP = 16  # vertex-map coefficients are kept to 1/16
BARY_ZERO = 8  # the code of a zero coefficient


def quantize_vertex_bary(bary: np.ndarray) -> np.ndarray:
    """Coefficients (n,3) -> uint8 codes of the second and third, round(b * 16) + 8, (n,2)."""
    return np.clip(np.rint(np.asarray(bary)[:, 1:] * BARY_STEP) + BARY_ZERO, 0, 255).astype(np.uint8)


def _bary_from_codes(b2: np.ndarray) -> np.ndarray:
    b = (b2.astype(np.float64) - BARY_ZERO) / BARY_STEP
    return np.concatenate([1.0 - b.sum(axis=1, keepdims=True), b], axis=1)


def encode_vertex_map(ids: np.ndarray, bary: np.ndarray, order: np.ndarray, lin: np.ndarray) -> bytes:
    """ids (n,3) reconstruction-vertex ids, bary (n,3) coefficients, order (n,) traversal order,
    lin (nv,) texel index of every reconstruction vertex -> bytes."""
    t = np.asarray(lin, dtype=np.int64)[np.asarray(ids, dtype=np.int64)[order]]
    b = np.asarray(bary, dtype=np.float64)[order]
    s = np.argsort(t, axis=1, kind="stable")  # ascending texel index: small positive offsets
    t = np.take_along_axis(t, s, axis=1)
    q = quantize_vertex_bary(np.take_along_axis(b, s, axis=1))
    zero = np.concatenate([np.zeros((len(q), 1), bool), q == BARY_ZERO], axis=1)
    t = np.where(zero, t[:, :1], t)  # an unused id is coded as the first (offset 0)
    planes = np.stack([np.diff(t[:, 0], prepend=0), t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]])
    return pack(byte_planes(zigzag(planes)) + np.ascontiguousarray(q.T).tobytes())


def decode_vertex_map(data: bytes, n: int, lin: np.ndarray, order: np.ndarray) -> sp.csr_matrix:
    """Inverse of `encode_vertex_map` -> sparse (n, nv) matrix (rows in input vertex order)."""
    raw = np.frombuffer(unpack(data, "vertex map", max_size=14 * n), dtype=np.uint8)
    if raw.size != 14 * n:
        raise FormatError(f"vertex map holds {raw.size} bytes, expected {14 * n}")
    p = unzigzag(from_byte_planes(raw[: 12 * n].tobytes(), 3, n, "vertex map indices"))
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


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`)."""
    return {"vertex_map": ("lzma", 14 * s["vertices"], True)} if s["connectivity"] == "original" else {}
