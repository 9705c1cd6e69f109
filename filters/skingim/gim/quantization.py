"""16-bit quantization of positions relative to a box (Algorithm 1 of Fusek et al. 2021)."""

from __future__ import annotations

import numpy as np

__all__ = ["QMAX", "quantize", "dequantize"]

QMAX = 65535  # 16-bit quantization of positions


def quantize(X: np.ndarray, offset: np.ndarray, size: np.ndarray) -> np.ndarray:
    """16-bit quantization relative to a box: round((X - o) / s * 65535), clamped.

    The round-trip error per coordinate is at most s / (2 * 65535).
    """
    q = np.round((np.asarray(X, float) - offset) / size * QMAX)
    return np.clip(q, 0, QMAX).astype(np.uint16)


def dequantize(Q: np.ndarray, offset: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Inverse of `quantize`: Q / 65535 * s + o (Algorithm 1 of the paper)."""
    return Q.astype(np.float64) / QMAX * size + offset
