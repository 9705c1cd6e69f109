"""Stage 1: the skeleton - the input's own (glTF skins), a skeleton JSON, or the SSDR decomposition
with the settings' bones (10 iterations), whose rest pose is the animation's.

Long animations: the decomposition fits its weights on at most ``decompose_frames`` evenly spaced
frames (by default `DECOMPOSE_VERTEX_FRAMES` vertex-frames, at least 100 frames) and then the
transforms of every frame for those weights, in chunks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.codec.settings import DECOMPOSE_VERTEX_FRAMES, EncodeSettings
from skingim.errors import SkingimError
from skingim.skinning.maps import max_bones

__all__ = ["SkeletonStage", "skeleton_stage"]


@dataclass
class SkeletonStage:
    skel: Skeleton
    source: str  # "file", "input" or "decomposition"
    skinning: str  # the skinning method ("auto" resolved)
    map_bits: int
    seconds: float  # of the decomposition (0 when the skeleton was given)


def _decompose_long(P, F, params, rest, max_frames: int, chunk: int = 64) -> Skeleton:
    """SSDR on at most `max_frames` evenly spaced frames, then every frame's transforms for the
    weights found (`skingim.decompose.fit_transforms`, started from the nearest fitted frame)."""
    from skingim.decompose import decompose, fit_transforms

    k = len(P)
    if k <= max_frames:
        return decompose(np.asarray(P, dtype=np.float64), F, params, progress=None, rest=rest).to_skeleton()
    sub = np.unique(np.linspace(0, k - 1, max(2, int(max_frames))).round().astype(np.int64))
    dec = decompose(np.asarray(P[sub], dtype=np.float64), F, params, progress=None,
                    rest=P[0] if rest is None else rest)
    skel = dec.to_skeleton()
    b = skel.n_bones
    R = np.empty((k, b, 3, 3))
    T = np.empty((k, b, 3))
    for a in range(0, k, chunk):
        fr = np.arange(a, min(k, a + chunk))
        near = sub[np.abs(sub[None, :] - fr[:, None]).argmin(axis=1)]
        j = np.searchsorted(sub, near)
        R[fr], T[fr] = fit_transforms(P[fr], dec.V, dec.W, dec.R[j], dec.T[j])
    skel.R, skel.T = R, T
    return skel


def skeleton_stage(anim: Animation, s: EncodeSettings, report, decompose_params=None) -> SkeletonStage:
    """Read or fit the skeleton and check it against the animation."""
    P = np.asarray(anim.P)
    k, n = P.shape[:2]
    seconds = 0.0
    if s.skeleton is not None:
        if isinstance(s.skeleton, Skeleton):
            skel = s.skeleton
        else:
            from skingim.skinning.skeleton_io import read_skeleton_json

            skel = read_skeleton_json(s.skeleton)
        source = "file"
    elif anim.skeleton is not None:
        skel, source = anim.skeleton, "input"
    else:
        from skingim.decompose import DecomposeParams

        params = decompose_params or DecomposeParams(bones=min(int(s.bones), n), iterations=10)
        report(0, 4, "decomposition")
        t0 = time.perf_counter()
        frames = s.decompose_frames or max(100, DECOMPOSE_VERTEX_FRAMES // max(n, 1))
        skel = _decompose_long(P, np.asarray(anim.F, dtype=np.int64), params, anim.rest, frames)
        seconds, source = time.perf_counter() - t0, "decomposition"
    if skel.W.shape[0] != n:
        raise SkingimError(f"skeleton weights are for {skel.W.shape[0]} vertices, the animation has {n}")
    if skel.R.shape[0] != k:
        raise SkingimError(f"skeleton has {skel.R.shape[0]} frames of poses, the animation has {k}")
    b = skel.n_bones
    map_bits = s.map_bits or (8 if b <= max_bones(8) else 16)
    if b > max_bones(16):
        raise SkingimError(f"{b} bones exceed the {max_bones(16)} a 16-bit index map holds")
    if b > max_bones(map_bits):
        raise SkingimError(f"skinning maps of {map_bits} bits cannot hold {b} bones")
    skinning = s.skinning if s.skinning != "auto" else ("lbs" if source == "decomposition" else "orcs")
    return SkeletonStage(skel, source, skinning, map_bits, seconds)
