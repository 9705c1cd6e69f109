"""Members ``ism`` / ``wsm``: the skinning maps (bone indices and weights of every texel).

Layout: the (nv,3) map of the valid texels in texel order (`GeometryImage.vertex_texels`), uint8
(``map_bits`` 8) or little-endian uint16 (16), stored channel by channel (three planes of nv
values), lzma. What the values mean is `skingim.skinning.maps` (encode_skinning_maps / decode_ism /
decode_wsm).
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError

__all__ = ["encode_map", "decode_map", "map_dtype"]


def map_dtype(map_bits: int) -> np.dtype:
    return np.dtype(np.uint8 if int(map_bits) == 8 else "<u2")


def encode_map(values: np.ndarray) -> bytes:
    """(nv,c) map values (uint8 or uint16) -> bytes."""
    return pack(np.ascontiguousarray(np.asarray(values).T).tobytes())


def decode_map(data: bytes, map_bits: int, rows: int, cols: int, what: str) -> np.ndarray:
    """Inverse of `encode_map`: (rows, cols) values."""
    dt = map_dtype(map_bits)
    need = rows * cols * dt.itemsize
    raw = unpack(data, what, max_size=need)
    if len(raw) != need:
        raise FormatError(f"{what} holds {len(raw)} bytes, expected {need}")
    return np.frombuffer(raw, dtype=dt).reshape(cols, rows).T.copy()
