"""Dual quaternion skinning (Kavan, Collins, Zara, O'Sullivan 2007)."""

from __future__ import annotations

import numpy as np

from skingim.skinning._common import skin_dense


def dqs(V: np.ndarray, W: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Dual quaternion skinning with the antipodality fix.

    Each vertex blends its bones' unit dual quaternions; a bone whose rotation quaternion has a
    negative dot product with that of the vertex's dominant (largest-weight) bone enters negated,
    so the blend takes the short way round. The blend is normalized by the length of its real part
    and applied as a rigid transform; a rigid motion shared by all bones is reproduced exactly.
    Arguments and result as `skingim.skinning.lbs.lbs`, with R rotations (k,b,3,3).
    """
    return skin_dense(V, W, R, T, "dqs")
