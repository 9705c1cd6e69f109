"""Members ``mcgim`` (rest positions) and ``cor`` (ORCS centers): "pred-lzma" lossless textures.

Chart texels (rows < chart_rows) are predicted in raster order from already decoded neighbours:
left + up - up-left when all three are valid, else left, else up, else 0. Seam texels (one row
range, in boundary order) are predicted by the previous seam texel. Layout: the residuals of the
valid chart texels (raster order) zigzag-mapped, 4 byte planes per channel (channel-major), then
the seam residuals the same way; lzma. The valid mask is the ``mask`` member. Decoding is
vectorized per image row (a run of valid texels is a segmented cumulative sum).

Positions are quantized to ``position_bits`` in the container and brought back to the geometry
image's 16-bit grid by `requantize16`.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import byte_planes, from_byte_planes, pack, unpack, unzigzag, zigzag
from skingim.errors import FormatError

__all__ = ["encode_texture", "decode_texture", "split_texels", "chart_predictions", "decode_chart_texels",
           "requantize16", "texture_size", "bounds"]


def requantize16(qb: np.ndarray, bits: int) -> np.ndarray:
    """bits-bit values -> the 16-bit grid (round(qb * 65535 / (2^bits - 1)), exact integers)."""
    L = (1 << int(bits)) - 1
    return ((np.asarray(qb, dtype=np.int64) * 65535 + L // 2) // L).astype(np.uint16)


def chart_predictions(I: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Predictor of every texel from its left, up and up-left neighbours (see module notes).

    I : (h,w,c) int64 values; valid : (h,w) bool. Returns (h,w,c) int64 predictions.
    """
    h, w = valid.shape
    L = np.zeros_like(I)
    L[:, 1:] = I[:, :-1]
    U = np.zeros_like(I)
    U[1:] = I[:-1]
    UL = np.zeros_like(I)
    UL[1:, 1:] = I[:-1, :-1]
    Lv = np.zeros((h, w), bool)
    Lv[:, 1:] = valid[:, :-1]
    Uv = np.zeros((h, w), bool)
    Uv[1:] = valid[:-1]
    ULv = np.zeros((h, w), bool)
    ULv[1:, 1:] = valid[:-1, :-1]
    plane = (Lv & Uv & ULv)[..., None]
    return np.where(plane, L + U - UL, np.where(Lv[..., None], L, np.where(Uv[..., None], U, 0)))


def decode_chart_texels(res: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Inverse of the chart predictor: res (p,c) residuals of the valid texels in raster order ->
    (h,w,c) int64 image (zero where invalid)."""
    h, w = valid.shape
    c = res.shape[1]
    I = np.zeros((h, w, c), dtype=np.int64)
    pos = 0
    prev = np.zeros((w, c), dtype=np.int64)
    prev_valid = np.zeros(w, dtype=bool)
    for y in range(h):
        xs = np.flatnonzero(valid[y])
        if xs.size == 0:
            prev_valid = valid[y]
            prev = I[y]
            continue
        r = res[pos: pos + xs.size]
        pos += xs.size
        has_l = np.zeros(xs.size, bool)
        has_l[1:] = xs[1:] == xs[:-1] + 1
        has_u = prev_valid[xs]
        has_ul = np.where(xs > 0, prev_valid[np.maximum(xs - 1, 0)], False)
        up = np.where(has_u[:, None], prev[xs], 0)
        upleft = np.where(has_ul[:, None], prev[np.maximum(xs - 1, 0)], 0)
        term = np.where(has_l[:, None], r + np.where((has_u & has_ul)[:, None], up - upleft, 0), r + up)
        cs = np.cumsum(term, axis=0)
        start = np.flatnonzero(~has_l)
        run = np.cumsum(~has_l) - 1
        base = np.concatenate([np.zeros((1, c), np.int64), cs[start[1:] - 1]])  # cs before each run
        I[y, xs] = cs - base[run]
        prev, prev_valid = I[y], valid[y]
    return I


def split_texels(vals: np.ndarray, gi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texel-order values (nv,c) -> (chart-row image (h,w,c), chart valid mask, seam values)."""
    H, W, cr = gi.height, gi.width, gi.chart_rows
    img = np.zeros((H * W, vals.shape[1]), dtype=np.int64)
    img[gi.vertex_texels()] = vals
    seam_lin = gi.seam_row * W + np.arange(gi.n_seam)
    return img[: cr * W].reshape(cr, W, -1), gi.valid[:cr], img[seam_lin]


def encode_texture(I: np.ndarray, valid_charts: np.ndarray, seam: np.ndarray) -> bytes:
    """I (h,w,c) int chart rows, valid_charts (h,w) bool, seam (n_seam,c) int seam texels in order
    -> bytes (see module notes)."""
    I = np.asarray(I, dtype=np.int64)
    r = (I - chart_predictions(I, valid_charts))[valid_charts]  # (p,c) raster order
    s = np.diff(np.asarray(seam, dtype=np.int64), axis=0, prepend=0)
    return pack(byte_planes(zigzag(r).T) + byte_planes(zigzag(s).T))


def decode_texture(data: bytes, valid_charts: np.ndarray, n_seam: int, channels: int) -> tuple:
    """Inverse of `encode_texture`: (chart values (h,w,c) int64, seam values (n_seam,c) int64)."""
    p = int(valid_charts.sum())
    need = texture_size(p + n_seam, channels)
    raw = unpack(data, "texture data", max_size=need)
    if len(raw) != need:
        raise FormatError(f"texture holds {len(raw)} bytes, expected {need}")
    res = unzigzag(from_byte_planes(raw[: 4 * channels * p], channels, p)).T
    seam = unzigzag(from_byte_planes(raw[4 * channels * p:], channels, n_seam)).T
    return decode_chart_texels(res, valid_charts), np.cumsum(seam, axis=0)


def texture_size(texels: int, channels: int = 3) -> int:
    """Decompressed bytes of a texture of `texels` valid chart and seam texels."""
    return 4 * channels * texels


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`); exact once the mask has given the valid texels."""
    size, exact = texture_size(s["texels"]), s.get("texels_exact", False)
    return {"mcgim": ("lzma", size, exact), "cor": ("lzma", size, exact)}
