"""Member ``weights`` (rest domain "vertices"): the skinning weights of the input's vertices.

Every vertex keeps its K (<= 4) largest influences (`skingim.skinning.sparse.prune_weights`),
quantized to ``bits`` so that the K weights of a vertex sum to exactly L = 2^bits - 1 (largest
remainder: floor(w L), then one unit more to the largest fractional parts). The influences of a
vertex are sorted by bone index ascending; an unused slot (a weight that quantizes to zero) repeats
the previous slot's bone index with weight 0, so the decoded weights are q / L with rows summing
to one.

Two layouts, both lzma'd and both with the vertices in the traversal order of the ``mesh`` member.
An index is one byte when the skeleton has at most 256 bones, a weight one byte when bits <= 8;
otherwise a value takes two bytes and its stream is stored as the high bytes, then the low bytes.

"counts-indices-weights" (the first layout; manifest ``original.weights`` absent): the n influence
counts c_j (1..K, the weights that quantize above zero; one byte each), then the sum(c) bone
indices (each vertex's c_j indices ascending), then the sum(c - 1) quantized weights (each vertex's
first c_j - 1, in the order of its indices; the last one is L minus the others);
`skingim.codec.packing.pack`.

"previous-vertex" (``original.weights`` = "previous-vertex"): neighbours in the traversal mostly
share their bones and have close weights, so each vertex is coded against an earlier one, its
parent: the previous vertex, or the mesh neighbour whose bone set it repeats.

1. n bytes s_j: 0 when vertex j (j > 0) has the same bone set as vertex j - 1; else K + 1 + r
   when it has the same set as its earlier mesh neighbour of rank r (the neighbours before it in
   the traversal, vertex j - 1 left out, latest first; the lowest such rank, r <= 254 - K); else c_j;
2. the ascending bone indices of the vertices with 1 <= s_j <= K (a repeated set is not sent again);
3. the predicted weights: every coded slot (one of a vertex's first c_j - 1, the last weight is
   still L minus the others) whose bone is also a coded slot of the vertex's parent (vertex j - 1,
   or with s_j > K that neighbour), as zigzag(q - q_parent) (one byte when 2 L < 256, else two);
4. the other coded slots' weights as they are;

`skingim.codec.packing.pack_symbols` (lzma's literal context cut to one bit). Streams 3 and 4 run
vertex by vertex, slot by slot. The last slot is never a prediction source, so the decoder needs
no loop over the vertices: a set and a predicted weight are sums along parent links, resolved by
pointer jumping. (Predicting from the parent's implied weight too, or coding all c_j weights,
measured larger; so did bone indices as ranks among the previous vertex's bones, repeats of a set
further back in the traversal, and coding every stream as differences along the traversal in the
first layout.)

The encoder skins with exactly the decoded weights (closed loop), so their quantization error
only moves corrections.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, pack_symbols, unpack, unzigzag, zigzag
from skingim.errors import FormatError
from skingim.skinning.sparse import prune_weights

__all__ = ["quantize_vertex_weights", "encode_vertex_weights", "decode_vertex_weights", "weights_size",
           "MAX_INFLUENCES", "LAYOUTS", "PREVIOUS_VERTEX", "bounds"]

MAX_INFLUENCES = 4
MAX_SYMBOL = 255  # the per-vertex symbol of layout "previous-vertex" is one byte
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


def earlier_neighbours(faces: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Layout "previous-vertex": the mesh neighbours of every vertex that come before it in the
    traversal, the previous vertex left out -> (t, u) int64 pairs in traversal positions (u < t,
    u != t - 1), sorted by t and then u descending: the r-th pair of t is its neighbour of rank r."""
    n = len(order)
    pos = np.empty(n, dtype=np.int64)
    pos[np.asarray(order, dtype=np.int64)] = np.arange(n)
    F = pos[np.asarray(faces, dtype=np.int64).reshape(-1, 3)]
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    t, u = e.max(axis=1), e.min(axis=1)
    keep = u < t - 1
    code = np.unique(t[keep] * n + (n - 1 - u[keep]))  # t ascending, then u descending
    return code // n, n - 1 - code % n


def _ranks(t: np.ndarray) -> np.ndarray:
    """Rank of each pair within its t group (pairs sorted by t)."""
    first = np.searchsorted(t, t, side="left")
    return np.arange(len(t)) - first


def _predicted(idx: np.ndarray, lead: np.ndarray, parent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Layout "previous-vertex": which coded slots (`lead`) of each row hold a bone that is also a
    coded slot of the row's parent (-1: none) -> (has (n,K) bool, that slot of the parent (n,K))."""
    src = np.where(lead, idx, -1)[np.maximum(parent, 0)]
    src[parent < 0] = -1
    match = (idx[:, :, None] == src[:, None, :]) & lead[:, :, None] & (src[:, None, :] >= 0)
    return match.any(axis=2), np.argmax(match, axis=2)


def encode_vertex_weights(idx: np.ndarray, q: np.ndarray, order: np.ndarray, bones: int, bits: int,
                          layout: str = PREVIOUS_VERTEX, faces: np.ndarray | None = None) -> bytes:
    """idx, q (n,K) from `quantize_vertex_weights`, order (n,) the traversal order -> bytes in
    `layout` ("previous-vertex", which needs the mesh's faces (m,3), or "counts-indices-weights")."""
    idx = np.asarray(idx, dtype=np.int64)[order]
    q = np.asarray(q, dtype=np.int64)[order]
    n, K = q.shape
    wi, ww, wd = _widths(bones, bits)
    used = q > 0  # the used slots come first (quantize_vertex_weights)
    counts = used.sum(axis=1)
    lead = used & (np.arange(K) < (counts - 1)[:, None])  # all used but the last
    if layout == FIRST_LAYOUT:
        return pack(_stream(counts, 1) + _stream(idx[used], wi) + _stream(q[lead], ww))
    if layout != PREVIOUS_VERTEX or faces is None:
        raise ValueError(f"unknown weights layout {layout!r} or no faces for it")
    key = np.where(used, idx, -1)
    sym = counts.copy()
    sym[1:][(key[1:] == key[:-1]).all(axis=1)] = 0
    parent = np.arange(n) - 1
    t, u = earlier_neighbours(faces, order)
    r = _ranks(t)
    hit = (key[t] == key[u]).all(axis=1) & (sym[t] > 0) & (r <= MAX_SYMBOL - K - 1)
    th, first = np.unique(t[hit], return_index=True)  # each vertex's lowest-rank neighbour with its set
    sym[th] = K + 1 + r[hit][first]
    parent[th] = u[hit][first]
    has, slot = _predicted(idx, lead, parent)
    resid = zigzag(q - np.take_along_axis(q[np.maximum(parent, 0)], slot, axis=1))
    new = (sym >= 1) & (sym <= K)
    return pack_symbols(_stream(sym, 1) + _stream(idx[new][used[new]], wi)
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


def _decode_previous(raw: np.ndarray, n: int, K: int, wi: int, ww: int, wd: int, L: int, faces, order):
    s = raw[:n].astype(np.int64)
    rows = np.arange(n)
    if len(s) != n or (n and s[0] == 0):
        raise FormatError("weights member's first vertex repeats a bone set")
    # the row each set is read from: itself (1..K), the previous row (0), a neighbour (K + 1 + rank)
    ref = np.where(s == 0, rows - 1, rows)
    nb = s > K
    if nb.any():
        t, u = earlier_neighbours(faces, order)
        want = np.flatnonzero(nb)
        at = np.searchsorted(t, want) + (s[want] - K - 1)  # the pair of that rank, if t has it
        ok = at < len(t)
        ok[ok] = t[at[ok]] == want[ok]
        if not ok.all():
            raise FormatError("weights member refers to a mesh neighbour a vertex does not have")
        ref[want] = u[at]
    parent = np.where(s > K, ref, rows - 1)
    root = ref.copy()
    while True:  # pointer jumping: every row to the row that holds its set (ref < row: log n steps)
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    new = root == rows
    counts = s[root]
    slot = np.arange(K)
    used = slot < counts[:, None]
    lead = slot < (counts - 1)[:, None]
    ni = int(counts[new].sum())
    if raw.size < n + wi * ni:
        raise FormatError(f"weights member holds {raw.size} bytes, its counts need at least {n + wi * ni}")
    idx = np.zeros((n, K), dtype=np.int64)
    idx[new[:, None] & used] = _unstream(raw[n: n + wi * ni], wi)
    idx = idx[root]
    for j in range(1, K):  # unused slots repeat the previous index (for the prediction below)
        idx[:, j] = np.where(used[:, j], idx[:, j], idx[:, j - 1])
    has, pslot = _predicted(idx, lead, parent)
    npred, nraw = int(has.sum()), int((lead & ~has).sum())
    need = n + wi * ni + wd * npred + ww * nraw
    if raw.size != need:
        raise FormatError(f"weights member holds {raw.size} bytes, its counts need {need}")
    at = n + wi * ni
    acc = np.zeros(n * K, dtype=np.int64)  # slot (row, k) at row * K + k
    acc[has.ravel()] = unzigzag(_unstream(raw[at: at + wd * npred], wd).astype(np.uint64))
    acc[(lead & ~has).ravel()] = _unstream(raw[at + wd * npred:], ww)
    # a predicted slot adds its residual to its parent's slot: the sums along the paths to the
    # slots read as they are, by pointer jumping (parents are earlier rows)
    link = np.where(has, np.maximum(parent, 0)[:, None] * K + pslot, -1).ravel()
    while (link >= 0).any():
        m = link >= 0
        acc[m] += acc[link[m]]
        link[m] = link[link[m]]
    q = np.where(lead, acc.reshape(n, K), 0)
    if lead.any() and (q[lead].min() < 1 or q[lead].max() > L):
        raise _refuse_sum(L)
    return counts, idx, q


def decode_vertex_weights(data: bytes, n: int, K: int, bones: int, bits: int, order: np.ndarray,
                          layout: str | None = None, faces: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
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
        if faces is None:
            raise ValueError("weights layout 'previous-vertex' needs the mesh's faces")
        counts, idx, q = _decode_previous(raw, n, K, wi, ww, wd, L, faces, order)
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


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`)."""
    return {"weights": ("lzma", weights_size(s["vertices"], s["influences"], s["bones"], s["weight_bits"]),
                        False)}
