"""Members ``ism`` / ``wsm``: the skinning maps (bone indices and weights of every texel).

Layout: the (nv,3) map of the valid texels in texel order (`GeometryImage.vertex_texels`), uint8
(``map_bits`` 8) or little-endian uint16 (16), stored channel by channel (three planes of nv
values), lzma. The values: 4 bone indices and 4 weights per texel packed into two 3-channel
maps (the array codecs here are pure; the rest stage and the decoder call them):

Index Skinning Map (ISM): the 4 indices of a texel are packed into one integer of 3*bits bits,
q = 3*bits/4 bits per index (6 for 8-bit channels: at most 64 bones; 12 for 16-bit: 4096 bones):
packed = idx0 | idx1 << q | idx2 << 2q | idx3 << 3q, and channel c holds bits [c*bits, (c+1)*bits)
of packed (channel 0 the least significant).

Weight Skinning Map (WSM): the 4 weights are sorted in descending order (the indices must be
permuted the same way, see `sort_influences`); the largest is not stored (it is 1 minus the sum of
the others); the r-th largest (r = 2,3,4) satisfies w_r <= 1/r, so r*w_r in [0,1] is quantized to
the channel's bit depth: channel r-2 = round(r * w_r * (2^bits - 1)).
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError, SkingimError
from skingim.skinning.sparse import prune_weights

__all__ = ["max_bones", "sort_influences", "encode_ism", "decode_ism", "encode_wsm", "decode_wsm",
           "encode_skinning_maps", "encode_map", "decode_map", "map_dtype", "map_size", "bounds"]

_DTYPES = {8: np.uint8, 16: np.uint16}
_RANKS = np.array([2.0, 3.0, 4.0])


def _check_bits(bits: int) -> int:
    if bits not in _DTYPES:
        raise SkingimError(f"skinning map bit depth must be 8 or 16, got {bits}")
    return int(bits)


def max_bones(bits: int = 8) -> int:
    """Largest bone count an ISM of this channel depth can index: 2^(3*bits/4) (64 or 4096)."""
    return 1 << (3 * _check_bits(bits) // 4)


def sort_influences(idx: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort each texel's influences by descending weight (stable), permuting the indices alike.

    Parameters
    ----------
    idx : (n,4) int bone indices
    w : (n,4) float weights

    Returns
    -------
    idx, w : (n,4) int64 and float64, w[:,0] >= w[:,1] >= w[:,2] >= w[:,3]
    """
    idx = np.asarray(idx)
    w = np.asarray(w, dtype=np.float64)
    if idx.shape != w.shape or idx.ndim != 2:
        raise SkingimError(f"idx and w must have the same (n,4) shape, got {idx.shape} and {w.shape}")
    order = np.argsort(-w, axis=1, kind="stable")
    return np.take_along_axis(idx, order, 1).astype(np.int64), np.take_along_axis(w, order, 1)


def encode_ism(idx: np.ndarray, bits: int = 8) -> np.ndarray:
    """Pack 4 bone indices per texel into 3 channels.

    Parameters
    ----------
    idx : (n,4) int bone indices in [0, max_bones(bits))
    bits : channel depth, 8 (indices < 64) or 16 (indices < 4096)

    Returns
    -------
    (n,3) uint8 (bits=8) or uint16 (bits=16); lossless

    Raises
    ------
    SkingimError if an index is negative or too large for the bit depth, or idx is not (n,4)
    """
    bits = _check_bits(bits)
    idx = np.asarray(idx)
    if idx.ndim != 2 or idx.shape[1] != 4:
        raise SkingimError(f"ISM needs (n,4) bone indices, got shape {idx.shape}")
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise SkingimError(f"bone indices must be integers, got dtype {idx.dtype}")
    limit = max_bones(bits)
    if idx.size and (idx.min() < 0 or idx.max() >= limit):
        raise SkingimError(
            f"{bits}-bit index skinning map holds bone indices 0..{limit - 1} ({limit} bones); "
            f"got indices {idx.min()}..{idx.max()}: use bits=16 (up to 4096 bones) or fewer bones"
        )
    q = 3 * bits // 4
    u = idx.astype(np.uint64)
    packed = u[:, 0] | (u[:, 1] << q) | (u[:, 2] << 2 * q) | (u[:, 3] << 3 * q)
    mask = np.uint64((1 << bits) - 1)
    shifts = np.arange(3, dtype=np.uint64) * np.uint64(bits)
    return ((packed[:, None] >> shifts) & mask).astype(_DTYPES[bits])


def _map_and_bits(m, bits: int | None, what: str) -> tuple[np.ndarray, int]:
    """A decoded map's array and its bit depth (from the dtype when not given), checked."""
    m = np.asarray(m)
    if bits is None:
        bits = {np.dtype(np.uint8): 8, np.dtype(np.uint16): 16}.get(m.dtype)
        if bits is None:
            raise SkingimError(f"{what} dtype must be uint8 or uint16, got {m.dtype}")
    if m.shape[-1:] != (3,):
        raise SkingimError(f"{what} must have 3 channels, got shape {m.shape}")
    return m, _check_bits(bits)


def decode_ism(ism: np.ndarray, bits: int | None = None) -> np.ndarray:
    """Unpack an index skinning map.

    Parameters
    ----------
    ism : (n,3) uint8 or uint16 (or (h,w,3) image: leading axes are kept)
    bits : 8 or 16; default from the dtype

    Returns
    -------
    idx : (...,4) int64 bone indices
    """
    ism, bits = _map_and_bits(ism, bits, "ISM")
    if ism.size and (ism.min() < 0 or ism.max() >= (1 << bits)):
        raise SkingimError(f"ISM values exceed {bits} bits")
    u = ism.astype(np.uint64)
    b = np.uint64(bits)
    packed = u[..., 0] | (u[..., 1] << b) | (u[..., 2] << (b + b))
    q = 3 * bits // 4
    shifts = np.arange(4, dtype=np.uint64) * np.uint64(q)
    return ((packed[..., None] >> shifts) & np.uint64((1 << q) - 1)).astype(np.int64)


def encode_wsm(w: np.ndarray, bits: int = 8) -> np.ndarray:
    """Quantize 4 weights per texel into 3 channels.

    Rows are renormalized to sum to one and sorted in descending order (the ISM must use the
    indices permuted the same way: `sort_influences` or `encode_skinning_maps`). Channel r-2 holds
    round(r * w_r * (2^bits - 1)) for the r-th largest weight, r = 2,3,4.

    Round-trip error bound (`decode_wsm`), with L = 2^bits - 1: the r-th weight is off by at most
    0.5 / (r * L) (r = 2,3,4); the largest, recomputed as 1 minus the others, by at most their sum,
    0.5 * (1/2 + 1/3 + 1/4) / L = 13 / (24 L) (2.1e-3 for 8 bits, 8.3e-6 for 16 bits).

    Parameters
    ----------
    w : (n,4) float non-negative weights, rows with positive sum
    bits : 8 or 16

    Returns
    -------
    (n,3) uint8 or uint16
    """
    bits = _check_bits(bits)
    w = np.asarray(w, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != 4:
        raise SkingimError(f"WSM needs (n,4) weights, got shape {w.shape}")
    if w.size and (not np.all(np.isfinite(w)) or w.min() < 0):
        raise SkingimError("weights must be finite and non-negative")
    total = w.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise SkingimError("every texel needs a positive weight sum")
    w = -np.sort(-(w / total), axis=1)
    L = (1 << bits) - 1
    scaled = np.clip(w[:, 1:] * _RANKS, 0.0, 1.0) * L
    return np.rint(scaled).astype(_DTYPES[bits])


def decode_wsm(wsm: np.ndarray, bits: int | None = None) -> np.ndarray:
    """Weights from a weight skinning map (see `encode_wsm` for the error bound).

    Parameters
    ----------
    wsm : (...,3) uint8 or uint16
    bits : 8 or 16; default from the dtype

    Returns
    -------
    w : (...,4) float64, w[...,0] = 1 - sum of the others (rows sum to one)
    """
    wsm, bits = _map_and_bits(wsm, bits, "WSM")
    L = (1 << bits) - 1
    rest = wsm.astype(np.float64) / (L * _RANKS)
    first = 1.0 - rest.sum(axis=-1, keepdims=True)
    # A valid map stores w2+w3+w4 <= 3/4 (plus rounding), so a negative largest weight means the
    # data is not a WSM of this bit depth.
    if first.size and first.min() < 0:
        raise SkingimError(f"not a {bits}-bit weight skinning map: stored weights sum above one")
    return np.concatenate([first, rest], axis=-1)


def encode_skinning_maps(
    weights: np.ndarray | tuple[np.ndarray, np.ndarray], bits: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """ISM and WSM of dense weights (n,b) (4 largest kept) or of sparse (idx, w) (n,4).

    Returns
    -------
    ism : (n,3) uint8/uint16, wsm : (n,3) uint8/uint16; `decode_ism`, `decode_wsm` give indices and
    weights in matching (descending-weight) order
    """
    if isinstance(weights, tuple):
        idx, w = weights
        idx, w = np.asarray(idx), np.asarray(w, dtype=np.float64)
        if idx.ndim == 2 and idx.shape[1] < 4:  # pad to 4 influences with zero weight
            pad = 4 - idx.shape[1]
            idx = np.concatenate([idx, np.zeros((len(idx), pad), idx.dtype)], axis=1)
            w = np.concatenate([w, np.zeros((len(w), pad))], axis=1)
    else:
        idx, w = prune_weights(weights, 4)
    idx, w = sort_influences(idx, w)
    return encode_ism(idx, bits), encode_wsm(w, bits)


# the member's bytes


def map_dtype(map_bits: int) -> np.dtype:
    return np.dtype(np.uint8 if int(map_bits) == 8 else "<u2")


def encode_map(values: np.ndarray) -> bytes:
    """(nv,c) map values (uint8 or uint16) -> bytes."""
    return pack(np.ascontiguousarray(np.asarray(values).T).tobytes())


def decode_map(data: bytes, map_bits: int, rows: int, cols: int, what: str) -> np.ndarray:
    """Inverse of `encode_map`: (rows, cols) values."""
    dt = map_dtype(map_bits)
    need = map_size(map_bits, rows, cols)
    raw = unpack(data, what, max_size=need)
    if len(raw) != need:
        raise FormatError(f"{what} holds {len(raw)} bytes, expected {need}")
    return np.frombuffer(raw, dtype=dt).reshape(cols, rows).T.copy()


def map_size(map_bits: int, rows: int, cols: int = 3) -> int:
    """Decompressed bytes of a (rows, cols) map."""
    return rows * cols * map_dtype(map_bits).itemsize


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`); exact once the mask has given the valid texels."""
    size, exact = map_size(s["map_bits"], s["texels"]), s.get("texels_exact", False)
    return {"ism": ("lzma", size, exact), "wsm": ("lzma", size, exact)}
