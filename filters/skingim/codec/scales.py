"""Member ``dt_scales``: the per-frame, per-axis scale s of the DT video (DT = (D - 0.5) * 2 s).

Layout: (k,3) float32 little-endian, frame by frame, uncompressed (12 bytes a frame).
"""

from __future__ import annotations

import numpy as np

from skingim.errors import FormatError

__all__ = ["encode_scales", "decode_scales", "bounds"]


def encode_scales(scales: np.ndarray) -> bytes:
    """(k,3) -> bytes."""
    return np.ascontiguousarray(scales, dtype="<f4").tobytes()


def decode_scales(data: bytes, k: int) -> np.ndarray:
    """Inverse of `encode_scales`: (k,3) float64."""
    if len(data) != 12 * k:
        raise FormatError(f"dt_scales holds {len(data)} bytes, expected {12 * k}")
    return np.frombuffer(data, dtype="<f4").reshape(k, 3).astype(np.float64)


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`) (kind "raw": the stored size)."""
    return {"dt_scales": ("raw", 12 * s["frames"], True)}
