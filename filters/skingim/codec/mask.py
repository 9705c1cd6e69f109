"""Member ``mask``: which texels of the chart rows are valid.

Layout: the (chart_rows, W) boolean mask in raster order as packed bits (numpy ``packbits``, most
significant bit first, the last byte zero-padded), lzma.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError

__all__ = ["encode_mask", "decode_mask", "mask_size", "bounds"]


def encode_mask(valid: np.ndarray) -> bytes:
    """(h,w) bool -> bytes."""
    return pack(np.packbits(np.asarray(valid).ravel().astype(np.uint8)).tobytes())


def decode_mask(data: bytes, h: int, w: int) -> np.ndarray:
    """Inverse of `encode_mask`: (h,w) bool."""
    need = mask_size(h, w)
    bits = np.frombuffer(unpack(data, "valid mask", max_size=need), dtype=np.uint8)
    if bits.size != need:
        raise FormatError("valid mask has the wrong size")
    return np.unpackbits(bits)[: h * w].reshape(h, w).astype(bool)


def mask_size(h: int, w: int) -> int:
    """Bytes of the packed (h,w) mask."""
    return -(-h * w // 8)


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`)."""
    return {"mask": ("lzma", mask_size(s["chart_rows"], s["width"]), True)}
