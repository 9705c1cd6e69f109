"""Member ``mask``: which texels of the chart rows are valid.

Layout: the (chart_rows, W) boolean mask in raster order as packed bits (numpy ``packbits``, most
significant bit first, the last byte zero-padded), lzma.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError

__all__ = ["encode_mask", "decode_mask"]


def encode_mask(valid: np.ndarray) -> bytes:
    """(h,w) bool -> bytes."""
    return pack(np.packbits(np.asarray(valid).ravel().astype(np.uint8)).tobytes())


def decode_mask(data: bytes, h: int, w: int) -> np.ndarray:
    """Inverse of `encode_mask`: (h,w) bool."""
    need = -(-h * w // 8)
    bits = np.frombuffer(unpack(data, "valid mask", max_size=need), dtype=np.uint8)
    if bits.size != need:
        raise FormatError("valid mask has the wrong size")
    return np.unpackbits(bits)[: h * w].reshape(h, w).astype(bool)
