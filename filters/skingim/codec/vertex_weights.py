"""Member ``weights`` (rest domain "vertices"): the skinning weights of the input's vertices.

Every vertex keeps its K (<= 4) largest influences (`skingim.skinning.sparse.prune_weights`),
quantized to ``bits`` so that the K weights of a vertex sum to exactly L = 2^bits - 1 (largest
remainder: floor(w L), then one unit more to the largest fractional parts). The influences of a
vertex are sorted by bone index ascending; an unused slot (a weight that quantizes to zero) repeats
the previous slot's bone index with weight 0, so the decoded weights are q / L with rows summing
to one.

Layout, vertices in the traversal order of the ``mesh`` member: the n influence counts c_i
(1..K, the weights that quantize above zero; one byte each), then the sum(c) bone indices (each
vertex's c_i indices ascending), then the sum(c - 1) quantized weights (each vertex's first
c_i - 1, in the order of its indices; the last one is L minus the others). Indices are one byte
when the skeleton has at most 256 bones, weights one byte when bits <= 8; otherwise a value takes
two bytes and its stream is stored as the high bytes, then the low bytes. The whole is lzma'd
(`skingim.codec.packing.pack`). (Coding the streams as differences along the traversal, in
descending weight order, or interleaved per vertex measured larger on horse_gallop and elastic_cow.)

The encoder skins with exactly the decoded weights (closed loop), so their quantization error
only moves corrections.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError
from skingim.skinning.sparse import prune_weights

__all__ = ["quantize_vertex_weights", "encode_vertex_weights", "decode_vertex_weights", "weights_size",
           "MAX_INFLUENCES"]

MAX_INFLUENCES = 4


def _width(max_value: int) -> int:
    return 1 if max_value < 256 else 2


def quantize_vertex_weights(W: np.ndarray, K: int, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """Dense weights W (n,b) -> (idx (n,K) int64 sorted ascending with unused slots repeating the
    previous index, q (n,K) int64 summing to 2^bits - 1 per row)."""
    L = (1 << int(bits)) - 1
    idx, w = prune_weights(W, K)  # descending weights
    n = len(idx)
    f = w * L
    q = np.floor(f).astype(np.int64)
    short = L - q.sum(axis=1)
    short[w.sum(axis=1) <= 0] = 0
    rank = np.argsort(np.argsort(-(f - q), axis=1, kind="stable"), axis=1, kind="stable")
    q += rank < short[:, None]
    empty = q.sum(axis=1) == 0  # a vertex without weights: all on its first bone
    q[empty, 0] = L
    used = q > 0
    key = np.where(used, idx, np.iinfo(np.int64).max)
    s = np.argsort(key, axis=1, kind="stable")
    idx, q, used = (np.take_along_axis(a, s, axis=1) for a in (idx, q, used))
    for j in range(1, idx.shape[1]):
        idx[:, j] = np.where(used[:, j], idx[:, j], idx[:, j - 1])
    return idx.reshape(n, -1), q.reshape(n, -1)


def _stream(values: np.ndarray, width: int) -> bytes:
    v = np.asarray(values, dtype=np.int64)
    if width == 1:
        return v.astype(np.uint8).tobytes()
    return (v >> 8).astype(np.uint8).tobytes() + (v & 0xFF).astype(np.uint8).tobytes()


def _unstream(raw: np.ndarray, width: int) -> np.ndarray:
    if width == 1:
        return raw.astype(np.int64)
    h = len(raw) // 2
    return (raw[:h].astype(np.int64) << 8) | raw[h:].astype(np.int64)


def _widths(bones: int, bits: int) -> tuple[int, int]:
    return _width(bones - 1), _width((1 << bits) - 1)


def weights_size(n: int, K: int, bones: int, bits: int) -> int:
    """Largest decompressed size in bytes of the weights member of n vertices (every vertex with
    K influences)."""
    wi, ww = _widths(bones, bits)
    return n * (1 + K * wi + (K - 1) * ww)


def encode_vertex_weights(idx: np.ndarray, q: np.ndarray, order: np.ndarray, bones: int, bits: int) -> bytes:
    """idx, q (n,K) from `quantize_vertex_weights`, order (n,) the traversal order -> bytes."""
    idx = np.asarray(idx, dtype=np.int64)[order]
    q = np.asarray(q, dtype=np.int64)[order]
    wi, ww = _widths(bones, bits)
    used = q > 0  # the used slots come first (quantize_vertex_weights)
    counts = used.sum(axis=1)
    lead = used & (np.arange(q.shape[1]) < (counts - 1)[:, None])  # all used but the last
    return pack(_stream(counts, 1) + _stream(idx[used], wi) + _stream(q[lead], ww))


def decode_vertex_weights(data: bytes, n: int, K: int, bones: int, bits: int,
                          order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode_vertex_weights` -> (idx (n,K) int64, w (n,K) float64 = q / (2^bits - 1)),
    rows in input vertex order; unused slots repeat the previous index with weight 0."""
    if not 1 <= K <= MAX_INFLUENCES or not 1 <= bits <= 16 or bones < 1:
        raise FormatError(f"weights member: {K} influences of {bits} bits over {bones} bones is not a "
                          "valid layout")
    wi, ww = _widths(bones, bits)
    raw = np.frombuffer(unpack(data, "weights member", max_size=weights_size(n, K, bones, bits)),
                        dtype=np.uint8)
    counts = raw[:n].astype(np.int64)
    if len(counts) != n or (n and (counts.min() < 1 or counts.max() > K)):
        raise FormatError(f"weights member's influence counts are not within 1..{K}")
    total = int(counts.sum())
    if raw.size != n + wi * total + ww * (total - n):
        raise FormatError(f"weights member holds {raw.size} bytes, its counts need "
                          f"{n + wi * total + ww * (total - n)}")
    slot = np.arange(K)
    used = slot < counts[:, None]
    lead = slot < (counts - 1)[:, None]
    idx = np.zeros((n, K), dtype=np.int64)
    q = np.zeros((n, K), dtype=np.int64)
    idx[used] = _unstream(raw[n: n + wi * total], wi)
    q[lead] = _unstream(raw[n + wi * total:], ww)
    L = (1 << bits) - 1
    rows = np.arange(n)
    q[rows, counts - 1] = L - q.sum(axis=1)
    if q.size and (q.min() < 0 or (q[used] == 0).any()):
        raise FormatError(f"weights member's weights do not sum to {L} with every influence above zero")
    for j in range(1, K):
        idx[:, j] = np.where(used[:, j], idx[:, j], idx[:, j - 1])
    if idx.size and (idx.max() >= bones or (np.diff(idx, axis=1) < 0).any()
                     or (np.diff(idx, axis=1)[used[:, 1:]] == 0).any()):
        raise FormatError("weights member's bone indices are beyond the skeleton or not ascending")
    out_i = np.empty_like(idx)
    out_w = np.empty((n, K), dtype=np.float64)
    out_i[order] = idx
    out_w[order] = q / float(L)
    return out_i, out_w
