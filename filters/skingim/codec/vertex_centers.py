"""Member ``centers`` (rest domain "vertices", ORCS skinning with stored centers): the centers of
rotation of the input's vertices.

Each center is quantized to 16 bits in the manifest's quantization box (`skingim.gim.quantize`,
the same quantization as the geometry image's centers texture); layout, vertices in the traversal
order of the ``mesh`` member: per axis the differences from the previous vertex (the first from
0), zigzag, as 4 byte planes (`skingim.codec.packing.byte_planes`, x, y then z, most significant
byte first), lzma.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import byte_planes, from_byte_planes, pack, unpack, unzigzag, zigzag
from skingim.errors import FormatError
from skingim.gim import QMAX

__all__ = ["encode_vertex_centers", "decode_vertex_centers", "bounds"]


def encode_vertex_centers(Qc: np.ndarray, order: np.ndarray) -> bytes:
    """Qc (n,3) uint16 quantized centers, order (n,) traversal order -> bytes."""
    Q = np.asarray(Qc, dtype=np.int64)[order]
    return pack(byte_planes(zigzag(np.diff(Q, axis=0, prepend=0).T)))


def decode_vertex_centers(data: bytes, n: int, order: np.ndarray) -> np.ndarray:
    """Inverse of `encode_vertex_centers` -> (n,3) uint16 in input vertex order."""
    raw = unpack(data, "centers member", max_size=12 * n)
    Q = np.cumsum(unzigzag(from_byte_planes(raw, 3, n, "centers member")), axis=1).T
    if Q.size and (Q.min() < 0 or Q.max() > QMAX):
        raise FormatError("centers member holds values outside 16 bits")
    out = np.empty((n, 3), dtype=np.uint16)
    out[order] = Q
    return out


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`)."""
    return {"centers": ("lzma", 12 * s["vertices"], True)}
