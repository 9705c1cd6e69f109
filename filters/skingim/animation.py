"""The animation model: the same vertices and faces in every frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Skeleton:
    """Bones, per-frame rigid transforms and sparse skinning weights.

    Attributes
    ----------
    names : list of str, one per bone j
    parents : (b,) int64, -1 for roots (or all -1 when the source has no hierarchy)
    rest : (b,4,4) float64 rest (bind) transforms of the bones, world space
    R : (k,b,3,3) float64 per-frame bone rotations, relative to the rest pose (skinning matrices)
    T : (k,b,3) float64 per-frame bone translations, so that v' = sum_j w_ij (R_kj v_i + T_kj)
    W : (n,b) float64 weights, rows sum to one (kept dense internally; maps keep at most 4)
    """

    R: np.ndarray
    T: np.ndarray
    W: np.ndarray
    names: list[str] = field(default_factory=list)
    parents: np.ndarray | None = None
    rest: np.ndarray | None = None

    @property
    def n_bones(self) -> int:
        return int(self.W.shape[1])


@dataclass
class Animation:
    """A mesh animation.

    Attributes
    ----------
    P : (k,n,3) float64 vertex positions of every frame: an array, or a
        `skingim.io.frames.FrameSource` that reads frames when indexed (`load_animation(lazy=True)`)
    F : (m,3) int64 triangles shared by all frames
    fps : float playback rate
    name : str
    skeleton : Skeleton or None
    rest : (n,3) float64 rest pose when the source has one distinct from frame 0, else None
    source : the path `skingim.io.load_animation` read it from ("" when built in memory); the
        encoder's input errors name it
    """

    P: np.ndarray
    F: np.ndarray
    fps: float = 30.0
    name: str = ""
    skeleton: Skeleton | None = None
    rest: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    source: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.P.shape[1])

    @property
    def n_faces(self) -> int:
        return int(self.F.shape[0])

    @property
    def rest_pose(self) -> np.ndarray:
        """(n,3) the rest pose: the source's own when it has one, else frame 0."""
        return self.P[0] if self.rest is None else self.rest

    def bbox_diagonal(self) -> float:
        """Diagonal of the bounding box of all frames."""
        from skingim.io.frames import frame_bounds

        lo, hi = frame_bounds(self.P)
        return float(np.linalg.norm(hi.max(axis=0) - lo.min(axis=0)))
