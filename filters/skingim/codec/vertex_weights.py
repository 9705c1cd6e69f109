"""Member ``weights`` (rest domain "vertices"): the skinning weights of the input's vertices.

Every vertex keeps its K (<= 4) largest influences (`skingim.skinning.sparse.prune_weights`),
quantized to ``bits`` so that the K weights of a vertex sum to exactly L = 2^bits - 1 (largest
remainder: floor(w L), then one unit more to the largest fractional parts). The influences of a
vertex are sorted by bone index ascending; an unused slot (a weight that quantizes to zero) repeats
the previous slot's bone index with weight 0, so the decoded weights are q / L with rows summing
to one.

Two layouts, both lzma'd and both with the vertices in the
traversal order of the ``mesh`` member. An index is one byte when the skeleton has at most 256
bones, a weight one byte when bits <= 8; otherwise a value takes two bytes and its stream is stored
as the high bytes, then the low bytes.

"counts-indices-weights" (the first layout; manifest ``original.weights`` absent): the n influence
counts c_j (1..K, the weights that quantize above zero; one byte each), then the sum(c) bone
indices (each vertex's c_j indices ascending), then the sum(c - 1) quantized weights (each vertex's
first c_j - 1, in the order of its indices; the last one is L minus the others);
`skingim.codec.packing.pack`.

"previous-vertex" (``original.weights`` = "previous-vertex"): neighbours in the traversal mostly
share their bones and have close weights, so each vertex is coded against the one before it:

1. n bytes s_j: 0 when vertex j (j > 0) has the same bone set as vertex j - 1, else c_j;
2. the ascending bone indices of the vertices with s_j > 0 (a repeated set is not sent again);
3. the predicted weights: every coded slot (one of a vertex's first c_j - 1, the last weight is
   still L minus the others) whose bone is also a coded slot of the previous vertex, as
   zigzag(q - q_previous) (one byte when 2 L < 256, else two);
4. the other coded slots' weights as they are;

`skingim.codec.packing.pack_symbols` (lzma's literal context cut to one bit).

Streams 3 and 4 run vertex by vertex, slot by slot. The last slot is never a prediction source, so
for one bone the predicted weights form chains over consecutive vertices that a cumulative sum
decodes (no loop over the vertices). (Predicting from the previous vertex's implied weight too, or
coding all c_j weights, measured larger; so did bone indices as ranks among the previous vertex's
bones, and coding every stream as differences along the traversal in the first layout.)

The encoder skins with exactly the decoded weights (closed loop), so their quantization error
only moves corrections.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, pack_symbols, unpack, unzigzag, zigzag
from skingim.errors import FormatError
from skingim.skinning.sparse import prune_weights

__all__ = ["quantize_vertex_weights", "encode_vertex_weights", "decode_vertex_weights", "weights_size",
           "MAX_INFLUENCES", "LAYOUTS", "PREVIOUS_VERTEX"]

MAX_INFLUENCES = 4
PREVIOUS_VERTEX = "previous-vertex"
FIRST_LAYOUT = "counts-indices-weights"
# manifest ``original.weights`` -> layout; absent (None) is the first layout
LAYOUTS = {None: FIRST_LAYOUT, PREVIOUS_VERTEX: PREVIOUS_VERTEX}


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


def _widths(bones: int, bits: int) -> tuple[int, int, int]:
    """Bytes of a bone index, of a weight and of a predicted weight's zigzag residual."""
    L = (1 << bits) - 1
    return _width(bones - 1), _width(L), _width(2 * L)


def weights_size(n: int, K: int, bones: int, bits: int) -> int:
    """Largest decompressed size in bytes of the weights member of n vertices in either layout
    (every vertex with K influences)."""
    wi, ww, wd = _widths(bones, bits)
    return n * (1 + K * wi + (K - 1) * max(ww, wd))


def _predicted(idx: np.ndarray, lead: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Layout "previous-vertex": which coded slots (`lead`) of each row hold a bone that is also a
    coded slot of the row before -> (has (n,K) bool, that slot of the previous row (n,K))."""
    src = np.where(lead, idx, -1)
    prev = np.concatenate([np.full((min(1, len(idx)), idx.shape[1]), -1, dtype=np.int64), src[:-1]])
    match = (idx[:, :, None] == prev[:, None, :]) & lead[:, :, None] & (prev[:, None, :] >= 0)
    return match.any(axis=2), np.argmax(match, axis=2)


def encode_vertex_weights(idx: np.ndarray, q: np.ndarray, order: np.ndarray, bones: int, bits: int,
                          layout: str = PREVIOUS_VERTEX) -> bytes:
    """idx, q (n,K) from `quantize_vertex_weights`, order (n,) the traversal order -> bytes in
    `layout` ("previous-vertex" or "counts-indices-weights")."""
    idx = np.asarray(idx, dtype=np.int64)[order]
    q = np.asarray(q, dtype=np.int64)[order]
    wi, ww, wd = _widths(bones, bits)
    used = q > 0  # the used slots come first (quantize_vertex_weights)
    counts = used.sum(axis=1)
    lead = used & (np.arange(q.shape[1]) < (counts - 1)[:, None])  # all used but the last
    if layout == FIRST_LAYOUT:
        return pack(_stream(counts, 1) + _stream(idx[used], wi) + _stream(q[lead], ww))
    if layout != PREVIOUS_VERTEX:
        raise ValueError(f"unknown weights layout {layout!r}")
    key = np.where(used, idx, -1)
    same = np.zeros(len(q), dtype=bool)
    same[1:] = (key[1:] == key[:-1]).all(axis=1)
    has, slot = _predicted(idx, lead)
    prev_q = np.concatenate([np.zeros((min(1, len(q)), q.shape[1]), dtype=np.int64), q[:-1]])
    resid = zigzag(q - np.take_along_axis(prev_q, slot, axis=1))
    new = ~same
    return pack_symbols(_stream(np.where(same, 0, counts), 1) + _stream(idx[new][used[new]], wi)
                + _stream(resid[has], wd) + _stream(q[lead & ~has], ww))


def _refuse_sum(L: int):
    return FormatError(f"weights member's weights do not sum to {L} with every influence above zero")


def _decode_first(raw: np.ndarray, n: int, K: int, wi: int, ww: int, L: int):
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
    return counts, idx, q


def _decode_previous(raw: np.ndarray, n: int, K: int, wi: int, ww: int, wd: int, L: int):
    s = raw[:n].astype(np.int64)
    if len(s) != n or (n and (s.max() > K or s[0] == 0)):
        raise FormatError(f"weights member's influence counts are not within 1..{K} (or the first "
                          "vertex repeats a bone set)")
    rows = np.arange(n)
    src = np.maximum.accumulate(np.where(s > 0, rows, 0)) if n else rows  # the row a set comes from
    counts = s[src]
    new = s > 0
    slot = np.arange(K)
    used = slot < counts[:, None]
    lead = slot < (counts - 1)[:, None]
    ni = int(counts[new].sum())
    if raw.size < n + wi * ni:
        raise FormatError(f"weights member holds {raw.size} bytes, its counts need at least {n + wi * ni}")
    idx = np.zeros((n, K), dtype=np.int64)
    idx[new[:, None] & used] = _unstream(raw[n: n + wi * ni], wi)
    idx = idx[src]
    for j in range(1, K):  # unused slots repeat the previous index (for the prediction below)
        idx[:, j] = np.where(used[:, j], idx[:, j], idx[:, j - 1])
    has, _ = _predicted(idx, lead)
    npred, nraw = int(has.sum()), int((lead & ~has).sum())
    need = n + wi * ni + wd * npred + ww * nraw
    if raw.size != need:
        raise FormatError(f"weights member holds {raw.size} bytes, its counts need {need}")
    at = n + wi * ni
    vals = np.zeros((n, K), dtype=np.int64)
    vals[has] = unzigzag(_unstream(raw[at: at + wd * npred], wd).astype(np.uint64))
    vals[lead & ~has] = _unstream(raw[at + wd * npred:], ww)
    # the coded slots of one bone over consecutive rows are a chain: its first value as it is,
    # then residuals; in (bone, row) order a predicted slot follows the slot it is predicted from
    r, c = np.nonzero(lead)
    perm = np.lexsort((r, idx[r, c]))
    v, root = vals[r, c][perm], ~has[r, c][perm]
    cs = np.cumsum(v)
    st = np.maximum.accumulate(np.where(root, np.arange(len(v)), 0)) if len(v) else v
    q = np.zeros((n, K), dtype=np.int64)
    got = np.empty_like(v)
    got[perm] = cs - cs[st] + v[st] if len(v) else v
    if got.size and (got.min() < 1 or got.max() > L):
        raise _refuse_sum(L)
    q[r, c] = got
    return counts, idx, q


def decode_vertex_weights(data: bytes, n: int, K: int, bones: int, bits: int, order: np.ndarray,
                          layout: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode_vertex_weights` -> (idx (n,K) int64, w (n,K) float64 = q / (2^bits - 1)),
    rows in input vertex order; unused slots repeat the previous index with weight 0. `layout` is
    the manifest's ``original.weights`` (None: the first layout)."""
    if not 1 <= K <= MAX_INFLUENCES or not 1 <= bits <= 16 or bones < 1:
        raise FormatError(f"weights member: {K} influences of {bits} bits over {bones} bones is not a "
                          "valid layout")
    if layout not in LAYOUTS:
        raise FormatError(f"unknown weights layout {layout!r}")
    wi, ww, wd = _widths(bones, bits)
    raw = np.frombuffer(unpack(data, "weights member", max_size=weights_size(n, K, bones, bits)),
                        dtype=np.uint8)
    L = (1 << bits) - 1
    if LAYOUTS[layout] == FIRST_LAYOUT:
        counts, idx, q = _decode_first(raw, n, K, wi, ww, L)
    else:
        counts, idx, q = _decode_previous(raw, n, K, wi, ww, wd, L)
    used = np.arange(K) < counts[:, None]
    rows = np.arange(n)
    q[rows, counts - 1] = L - q.sum(axis=1)
    if q.size and (q.min() < 0 or (q[used] == 0).any()):
        raise _refuse_sum(L)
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
