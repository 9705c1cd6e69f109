"""Stage 1: the skeleton - the input's own (glTF skins), a skeleton JSON, or the SSDR decomposition
with the settings' bones (10 iterations), whose rest pose is the animation's.

Long animations: the decomposition fits its weights on at most ``decompose_frames`` evenly spaced
frames (by default `DECOMPOSE_VERTEX_FRAMES` vertex-frames, at least 100 frames); the transforms of
every other frame are fitted for those weights by `PoseFit` when the stream stage reaches the
frame's segment, so no per-frame array of the whole animation is held.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.codec.maps import max_bones
from skingim.codec.settings import DECOMPOSE_VERTEX_FRAMES, EncodeSettings
from skingim.errors import SkingimError

__all__ = ["PoseFit", "SkeletonStage", "sampled_frames", "skeleton_stage"]

FIT_CHUNK = 64  # frames per `fit_transforms` call


class PoseFit:
    """Bone transforms of any frame for fixed weights W and rest pose V (`skingim.decompose.fit_transforms`).

    Each frame starts from the transforms of the nearest sampled frame (`sub`, `R`, `T`: the
    frames the decomposition was fitted on and their transforms); a frame past the last sampled one
    (open-ended input) starts from the previous frame fitted instead, when that is nearer.
    """

    def __init__(self, V, W, sub, R, T):
        self.V, self.W = np.asarray(V, dtype=np.float64), np.asarray(W, dtype=np.float64)
        self.sub, self.R, self.T = np.asarray(sub, dtype=np.int64), np.asarray(R), np.asarray(T)
        self._last = None  # (frame, R (b,3,3), T (b,3)) of the last frame fitted

    def __call__(self, first: int, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from skingim.decompose import fit_transforms

        k = len(frames)
        R = np.empty((k,) + self.R.shape[1:])
        T = np.empty((k,) + self.T.shape[1:])
        for a in range(0, k, FIT_CHUNK):
            fr = np.arange(first + a, first + min(k, a + FIT_CHUNK))
            j = np.abs(self.sub[None, :] - fr[:, None]).argmin(axis=1)
            R0, T0 = self.R[j], self.T[j]
            if self._last is not None and fr[0] > self.sub[-1] and \
                    fr[0] - self._last[0] < fr[0] - self.sub[-1]:
                R0, T0 = np.broadcast_to(self._last[1], R0.shape), np.broadcast_to(self._last[2], T0.shape)
            sl = slice(a, a + len(fr))
            R[sl], T[sl] = fit_transforms(frames[sl], self.V, self.W, R0, T0)
            self._last = (int(fr[-1]), R[sl][-1].copy(), T[sl][-1].copy())
        return R, T


def sampled_frames(k: int, max_frames: int) -> np.ndarray:
    """The evenly spaced frames (at most `max_frames`, at least 2) the decomposition is fitted on."""
    return np.unique(np.linspace(0, k - 1, max(2, int(max_frames))).round().astype(np.int64))



@dataclass
class SkeletonStage:
    skel: Skeleton
    source: str  # "file", "input" or "decomposition"
    skinning: str  # the skinning method ("auto" resolved)
    map_bits: int
    seconds: float  # of the decomposition (0 when the skeleton was given)
    fit: PoseFit | None = None  # fits every frame's transforms (skel.R, skel.T are then None)

    def poses(self, first: int, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R (f,b,3,3), T (f,b,3) of the frames first..first+f-1 (`frames` (f,n,3) their positions)."""
        if self.fit is not None:
            return self.fit(first, frames)
        stop = first + len(frames)
        return self.skel.R[first:stop], self.skel.T[first:stop]


def _decompose_long(P, F, params, rest, max_frames: int) -> Skeleton:
    """SSDR on at most `max_frames` evenly spaced frames (`sampled_frames`) of P (an array or a
    `FrameSource`): with more frames than that, the skeleton's R and T are those of the sampled
    frames only (`PoseFit` fits the others)."""
    from skingim.decompose import decompose

    k = len(P)
    if k <= max_frames:
        return decompose(np.asarray(P, dtype=np.float64), F, params, progress=None, rest=rest).to_skeleton()
    sub = sampled_frames(k, max_frames)
    return decompose(np.asarray(P[sub], dtype=np.float64), F, params, progress=None,
                     rest=P[0] if rest is None else rest).to_skeleton()


def skeleton_stage(anim: Animation, s: EncodeSettings, report, decompose_params=None, *,
                   open_ended: bool = False) -> SkeletonStage:
    """Read or fit the skeleton and check it against the animation.

    `open_ended`: `anim` holds the first frames of a stream of unknown length (`encode_stream`),
    so every frame's transforms are fitted (`PoseFit`) for the weights, decomposed or given."""
    P = anim.P
    k, n = P.shape[:2]
    seconds = 0.0
    fit = None
    if s.skeleton is not None:
        if isinstance(s.skeleton, Skeleton):
            skel = s.skeleton
        else:
            from skingim.skinning.skeleton_io import read_skeleton

            skel = read_skeleton(s.skeleton)  # a JSON, or the skin of a mesh file (poses to fit)
        source = "file"
        if skel.bind is not None and skel.W.shape[0] == n and anim.rest is None:
            # the skin's weights belong to its bind-pose mesh: that is the rest pose of the encoding
            anim.rest = np.asarray(skel.bind, dtype=np.float64)
    elif anim.skeleton is not None:
        skel, source = anim.skeleton, "input"
    else:
        from skingim.decompose import DecomposeParams

        params = decompose_params or DecomposeParams(bones=min(int(s.bones), n), iterations=10)
        report(0, 4, "decomposition")
        t0 = time.perf_counter()
        most = s.decompose_frames or max(100, DECOMPOSE_VERTEX_FRAMES // max(n, 1))
        skel = _decompose_long(P, np.asarray(anim.F, dtype=np.int64), params, anim.rest, most)
        seconds, source = time.perf_counter() - t0, "decomposition"
        if k > most or open_ended:
            fit = PoseFit(anim.rest_pose, skel.W, sampled_frames(k, most) if k > most else np.arange(k),
                          skel.R, skel.T)
            skel.R = skel.T = None
    if skel.W.shape[0] != n:
        named = f"{s.skeleton}: " if isinstance(s.skeleton, str | os.PathLike) else ""
        raise SkingimError(f"{named}skeleton weights are for {skel.W.shape[0]} vertices, "
                           f"the animation has {n}")
    if fit is None and (open_ended or skel.R is None):
        # poses fitted to the frames for the weights, started from the skeleton's own poses of the
        # first frames, if any (a skin read from a mesh file has none: `read_skeleton`)
        b = skel.W.shape[1]
        if skel.R is not None and len(skel.R) >= k:
            fit = PoseFit(anim.rest_pose, skel.W, np.arange(k), skel.R[:k], skel.T[:k])
        else:
            fit = PoseFit(anim.rest_pose, skel.W, [0], np.broadcast_to(np.eye(3), (1, b, 3, 3)),
                          np.zeros((1, b, 3)))
    elif fit is None and skel.R.shape[0] != k:
        raise SkingimError(f"skeleton has {skel.R.shape[0]} frames of poses, the animation has {k}")
    b = skel.n_bones
    map_bits = s.map_bits or (8 if b <= max_bones(8) else 16)
    if b > max_bones(16):
        raise SkingimError(f"{b} bones exceed the {max_bones(16)} a 16-bit index map holds")
    if b > max_bones(map_bits):
        raise SkingimError(f"skinning maps of {map_bits} bits cannot hold {b} bones")
    # auto: the input's own skin (glTF, and the other interchange formats) is linear blend skinning,
    # so LBS reproduces its frames exactly; so does the decomposition, fitted for LBS; ORCS for a
    # skeleton file, whose weights may come from anywhere (the paper's choice)
    skinning = s.skinning if s.skinning != "auto" else ("orcs" if source == "file" else "lbs")
    return SkeletonStage(skel, source, skinning, map_bits, seconds, fit)
