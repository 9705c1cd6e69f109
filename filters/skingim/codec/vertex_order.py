"""The output's vertex numbering (connectivity "original", rest domain "vertices").

With ``vertex_order`` "input" (the default) the decoded mesh keeps the input's vertex numbers: the
``mesh`` member carries the input index of every Draco vertex, about 6 bits a vertex after lzma
(horse_gallop: 6.6 kB of a 45 kB file). With "traversal" the encoder renumbers the input, once its
skeleton is fitted or read, in the order Draco's Edgebreaker visits the rest mesh, so that the
member's index stream is 0, 1, 2, ... (a few bytes): the decoded mesh is the same mesh with its
vertices in that order, as Draco itself, gltfpack and the per-frame Draco and PCA baselines give
theirs. The other members hold the same content in the new numbering (the pose fits' float sums
run in another order, so the stream may differ by a few bytes); the manifest's
``original.vertex_order`` says which numbering the output has.

`traversal_order(V, F)` depends only on the rest pose and the faces, so a program holding the input
(``skingim eval``, evaluation/) recomputes the numbering to compare vertex by vertex:
`source_order(anim, manifest)`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from skingim.animation import Animation
from skingim.codec.rest_mesh import encode_rest_mesh
from skingim.errors import SkingimError
from skingim.io.frames import FrameSource

__all__ = ["VERTEX_ORDERS", "traversal_order", "renumber", "renumber_stage", "source_order",
           "in_output_order"]

VERTEX_ORDERS = ("input", "traversal")
ORDER_BITS = 12  # the positions' bits of the Draco encode that gives the order (Edgebreaker's
# traversal follows the connectivity; on every shared mesh the encoder's own Draco encode of the
# renumbered mesh visits it in the same order, and if it did not the index stream would only cost more)


def traversal_order(V: np.ndarray, F: np.ndarray) -> np.ndarray | None:
    """(n,) int64: input vertex order[j] becomes output vertex j (Draco's traversal of the rest mesh
    V (n,3), F (m,3)); None when Draco does not keep the mesh (the encoder then keeps the geometry
    image and the input's numbering)."""
    V = np.asarray(V, dtype=np.float64)
    try:
        _, order, _, _ = encode_rest_mesh(V, F, ORDER_BITS, V.min(axis=0), np.ptp(V, axis=0) + 1e-30)
    except ValueError:
        return None
    return order


class _RenumberedFrames(FrameSource):
    """A frame source with its vertices taken in `order` (read on demand like its source)."""

    def __init__(self, src: FrameSource, order: np.ndarray):
        super().__init__(src.shape[0], len(order))
        self._src, self._order = src, order

    def _read(self, a: int, b: int) -> np.ndarray:
        return np.asarray(self._src[a:b])[:, self._order]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._src.bounds()  # a renumbering keeps every frame's box


def _take(a, order):
    return None if a is None else np.asarray(a)[order]


def renumber(anim: Animation, order: np.ndarray) -> Animation:
    """The animation with input vertex order[j] as vertex j: frames, faces, rest pose, skin weights
    and bind pose, per-vertex surface attributes (faces keep their order, so do face materials)."""
    order = np.asarray(order, dtype=np.int64)
    pos = np.empty(len(order), dtype=np.int64)
    pos[order] = np.arange(len(order))
    P = _RenumberedFrames(anim.P, order) if isinstance(anim.P, FrameSource) else np.asarray(anim.P)[:, order]
    sk = None if anim.skeleton is None else _renumber_skeleton(anim.skeleton, order)
    sf = anim.surface
    if sf is not None:
        sf = dataclasses.replace(sf, uv=[np.asarray(u)[order] for u in sf.uv],
                                 normals=_take(sf.normals, order), colors=_take(sf.colors, order))
    return dataclasses.replace(anim, P=P, F=pos[np.asarray(anim.F, dtype=np.int64)], skeleton=sk,
                               rest=_take(anim.rest, order), surface=sf)


def _renumber_skeleton(sk, order):
    return dataclasses.replace(sk, W=np.asarray(sk.W)[order], bind=_take(sk.bind, order))


def renumber_stage(anim: Animation, sk, blocks, order: np.ndarray):
    """The encoder's inputs after its skeleton stage, renumbered: (animation, skeleton stage with its
    weights and pose fit in the new numbering, blocks(per) of renumbered segment frames). The
    skeleton is fitted or read in the input's numbering first, so that a skeleton given with the
    input's vertex order (a file, an in-memory one) stays right and the file differs from the
    input-order one only in the numbering."""
    from skingim.codec.stages.skeleton import PoseFit

    fit = sk.fit
    if fit is not None:
        fit = PoseFit(fit.V[order], fit.W[order], fit.sub, fit.R, fit.T)
    sk = dataclasses.replace(sk, skel=_renumber_skeleton(sk.skel, order), fit=fit)
    return renumber(anim, order), sk, lambda per: ((f, np.asarray(B)[:, order]) for f, B in blocks(per))


def source_order(anim: Animation, manifest: dict) -> np.ndarray | None:
    """The numbering of a `.sgim`'s output relative to its input `anim` (None: the input's own):
    compare ``decoded[:, j]`` with ``anim.P[:, order[j]]``."""
    if (manifest.get("original") or {}).get("vertex_order", "input") != "traversal":
        return None
    order = traversal_order(anim.rest_pose, anim.F)
    if order is None:
        raise SkingimError("the file's vertices are in traversal order, but Draco does not keep this "
                           "input's mesh, so its numbering cannot be recomputed")
    return order


def in_output_order(anim: Animation, manifest: dict) -> Animation:
    """`anim` numbered as the `.sgim` written from it numbers its output (`anim` itself when that
    is the input's numbering)."""
    order = source_order(anim, manifest)
    return anim if order is None else renumber(anim, order)
