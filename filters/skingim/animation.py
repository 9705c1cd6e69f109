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
    bind : (n,3) float64 the skin's bind-pose mesh the weights belong to, when the skeleton was read
        from a file of its own (`skingim.skinning.skeleton_io.read_skeleton`), else None
    """

    R: np.ndarray
    T: np.ndarray
    W: np.ndarray
    names: list[str] = field(default_factory=list)
    parents: np.ndarray | None = None
    rest: np.ndarray | None = None
    bind: np.ndarray | None = None

    @property
    def n_bones(self) -> int:
        return int(self.W.shape[1])


@dataclass
class Surface:
    """What a renderer needs beside the positions, on the input's vertices in their order.

    Attributes
    ----------
    uv : list of (n,2) float64, one per UV set (glTF TEXCOORD_s: origin top left, v down)
    normals : (n,3) float64 unit normals of the rest pose, or None
    colors : (n,4) float64 RGBA in [0,1] (glTF COLOR_0, linear), or None
    face_material : (m,) int64 index into `materials` of every face (-1: none), or None; in the
        order of the animation's faces (a decoder's surface: of its decoded faces)
    materials : list of dict, glTF 2.0 material objects (their texture indices into `textures`)
    textures : list of dict, glTF texture objects ({"source": image index, "sampler": index})
    samplers : list of dict, glTF sampler objects
    images : list of (mime type, bytes), the images as they were in the input (not re-encoded)
    """

    uv: list = field(default_factory=list)
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    face_material: np.ndarray | None = None
    materials: list = field(default_factory=list)
    textures: list = field(default_factory=list)
    samplers: list = field(default_factory=list)
    images: list = field(default_factory=list)

    def is_empty(self) -> bool:
        return not self.uv and self.normals is None and self.colors is None and not self.materials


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
    surface : Surface (UVs, normals, colours, materials) when the source has them, else None
    meta : what a scene reader found (format, meshes, time samples, blend shapes), for `skingim info`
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
    surface: Surface | None = None
    meta: dict = field(default_factory=dict)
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
