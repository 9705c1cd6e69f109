"""Decoder of `.sgim` files (Algorithm 1 of Fusek et al. 2021, vectorized).

Everything static is prepared once when a `Decoder` opens a file, one decode call per member: the
rest positions of the texels (``mask``, ``mcgim``), their bone indices and weights (``ism``,
``wsm``), their centers of rotation (``cor``, or recomputed from the decoded rest mesh and
weights), the poses, the DT scales, the output faces and vertex map. Each frame then costs one
skinning of the texels (`skingim.skinning.texel.TexelSkinner`), one decoded video frame and one
multiply-add:

    p_i = skin_i(pose_k) + (D_k(i) - 0.5) * 2 s_k [+ c_ki]   (s_k: the frame's per-axis DT scale)

(the encoder wrote D = 0.5 + DT / (2 s); c_ki are the closed-loop corrections of the ``dt_fix``
member). With connectivity "original" an output vertex is v_j = sum_c b_jc p_(t_jc) over three
texels t_jc (the ``vertex_map`` member), and the corrections apply to the output vertices instead.
Seam texels are single texels shared by both charts of a seam, so every seam vertex decodes to one
position whatever the lossy video does to it.

Frames are produced one by one (`frames`); memory does not depend on the frame count beyond the
poses and scales (a few dozen bytes per bone and frame).
"""

from __future__ import annotations

import base64
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from skingim.codec.corrections import Corrections
from skingim.codec.faces import decode_faces
from skingim.codec.manifest import Manifest
from skingim.codec.maps import decode_map
from skingim.codec.mask import decode_mask
from skingim.codec.poses import decode_poses
from skingim.codec.scales import decode_scales
from skingim.codec.seam import decode_seam
from skingim.codec.texture import decode_texture, requantize16
from skingim.codec.vertex_map import decode_vertex_map
from skingim.container import ContainerReader
from skingim.errors import FormatError, SkingimError
from skingim.gim import GeometryImage, dequantize
from skingim.skinning.maps import decode_ism, decode_wsm
from skingim.skinning.texel import TexelSkinner
from skingim.video import decode_video

__all__ = ["Decoder", "read_rest_package"]


class Decoder:
    """Decode a `.sgim` file written by `skingim.codec.encoder.encode_animation`.

    Attributes
    ----------
    faces : (m,3) int64 output triangles (reconstructed mesh, or the input's with connectivity
        "original")
    n_frames, n_vertices (output), fps, manifest (the stored dict), header (`Manifest`), connectivity
    rest_vertices : (nv,3) decoded rest positions of the reconstruction's vertices
    """

    def __init__(self, path):
        self.path = Path(path)
        self.reader = ContainerReader(path)
        self.manifest = self.reader.manifest
        m = self.header = Manifest.from_json(self.manifest, path)
        try:
            gi, ism, wsm, cor = read_rest_package(self.reader, m)
            self.gim, self.lin = gi, gi.vertex_texels()
            self.rest_vertices = X = gi.positions().reshape(-1, 3)[self.lin]
            b, k = m.skeleton.bones, m.video.frames
            idx, w = decode_ism(ism, m.map_bits), decode_wsm(wsm, m.map_bits)
            if idx.size and idx.max() >= b:
                raise FormatError("index skinning map refers to a bone beyond the skeleton")
            self.skinner = TexelSkinner(X, idx, w, b, m.skinning, self._centers(gi, X, idx, w, cor))
            self.R, self.T, self.q = decode_poses(self.reader.read(m.poses["member"]), m.poses)
            if self.R.shape[:2] != (k, b):
                raise FormatError(f"poses are {self.R.shape[:2]}, expected ({k}, {b})")
            self.n_frames, self.fps, self.connectivity = k, m.video.fps, m.connectivity
            self.video = self.manifest["video"]
            self.scales = decode_scales(self.reader.read("dt_scales"), k)
            self.faces, self.map, self.n_vertices = gi.faces(), None, len(self.lin)
            if m.original is not None:
                o = m.original
                self.faces, order = decode_faces(self.reader.read("faces"), o.face_encoding, o.vertices,
                                                 o.faces)
                self.map = decode_vertex_map(self.reader.read("vertex_map"), o.vertices, self.lin, order)
                self.n_vertices = o.vertices
            self.fixes = self.fix_domain = None
            if m.corrections is not None:
                fx = m.corrections
                self.fix_domain = fx.domain
                bound = self.n_vertices if fx.domain == "vertex" else len(self.lin)
                self.fixes = Corrections(self.reader.read(fx.member), k, bound, fx.step,
                                         temporal=fx.prediction == "previous-frame")
        except FormatError as exc:
            msg = str(exc)
            raise FormatError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise FormatError(f"{path}: malformed stream ({type(exc).__name__}: {exc})") from None

    def _centers(self, gi, X, idx, w, cor):
        """ORCS centers of rotation: the stored texture, or recomputed from the decoded rest mesh."""
        m = self.header
        if m.skinning != "orcs":
            return None
        if m.centers == "texture":
            if cor is None:
                raise FormatError("the centers-of-rotation texture is missing")
            return dequantize(cor, gi.offset, gi.size)
        from skingim.skinning.orcs import orcs_centers

        return orcs_centers(X, gi.faces(), (idx, w))

    # ---------------------------------------------------------------------------------------------
    def skinned(self, k: int) -> np.ndarray:
        """(nv,3) skinned texel positions of frame k (no DT)."""
        return self.skinner(self.R[k], self.T[k], None if self.q is None else self.q[k])

    def _out(self, Y: np.ndarray) -> np.ndarray:
        return Y if self.map is None else self.map @ Y

    def frames(self, start: int = 0, stop: int | None = None, *, dt: bool = True) -> Iterator[np.ndarray]:
        """Yield the decoded frames start .. stop-1, each (n_vertices,3) float64.

        dt=False gives skinning only (the video is not read).
        """
        k = self.n_frames
        stop = k if stop is None else int(stop)
        start = int(start)
        if not (0 <= start <= stop <= k):
            raise SkingimError(f"frame range {start}:{stop} outside 0:{k}")
        if not dt:
            for f in range(start, stop):
                yield self._out(self.skinned(f))
            return
        v = self.header.video
        stream = self.reader.open_stream(v.member)
        gen = decode_video(stream, v.codec, v.shape)
        fixes = self.fixes.frames() if self.fixes is not None else None
        try:
            f = 0
            for img in gen:
                if f >= stop:
                    break
                fix = next(fixes) if fixes is not None else None  # every frame: the prediction runs on
                if f >= start:
                    D = img.reshape(-1, 3)[self.lin]
                    Y = self.skinned(f) + (D - 0.5) * (2.0 * self.scales[f])
                    if fix is not None and self.fix_domain == "texel":
                        Y[fix[0]] += fix[1]
                    Y = self._out(Y)
                    if fix is not None and self.fix_domain == "vertex":
                        Y[fix[0]] += fix[1]
                    yield Y
                f += 1
            if f < stop:
                raise FormatError(f"{self.path}: DT video holds {f} frames, expected {k}")
        finally:
            gen.close()
            stream.close()

    def close(self) -> None:
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_rest_package(reader, m: Manifest):
    """Decode the rest members of a container.

    Returns (gi GeometryImage, ism (nv,3), wsm (nv,3), cor (nv,3) uint16 or None), texel order.
    """
    main = dict(m.gim)
    H, W = int(main["height"]), int(main["width"])
    cr, seam_row, n_seam = int(main["chart_rows"]), int(main["seam_row"]), int(main["n_seam"])
    if not (0 < cr < seam_row <= H and seam_row * W + n_seam <= H * W):
        raise FormatError("geometry image layout is inconsistent")
    vc = decode_mask(reader.read("mask"), cr, W)
    I, S = decode_texture(reader.read("mcgim"), vc, n_seam, 3)
    valid = np.zeros((H, W), dtype=bool)
    valid[:cr] = vc
    seam_lin = seam_row * W + np.arange(n_seam)
    valid.ravel()[seam_lin] = True
    rgba = np.zeros((H * W, 4), dtype=np.uint16)
    rgba[: cr * W, :3] = requantize16(I.reshape(-1, 3), m.position_bits)
    rgba[seam_lin, :3] = requantize16(S, m.position_bits)
    rgba[valid.ravel(), 3] = 65535
    rgba[~valid.ravel(), :3] = 0
    empty = base64.b64encode(zlib.compress(b"", 9)).decode("ascii")
    main["seam"] = {"strip_triangles": empty, "excluded_cells": empty}
    gi = GeometryImage.from_arrays(main, rgba.reshape(H, W, 4))
    seam = reader.read("seam") if "seam" in m.members else None
    gi.strip, gi.excluded_cells = decode_seam(seam, m.strip_triangles, m.excluded_cells, valid.ravel())
    nv = int(valid.sum())
    ism = decode_map(reader.read("ism"), m.map_bits, nv, 3, "index skinning map")
    wsm = decode_map(reader.read("wsm"), m.map_bits, nv, 3, "weight skinning map")
    cor = None
    if "cor" in reader.names():
        Ic, Sc = decode_texture(reader.read("cor"), vc, n_seam, 3)
        img = np.zeros((H * W, 3), dtype=np.int64)
        img[: cr * W] = Ic.reshape(-1, 3)
        img[seam_lin] = Sc
        cor = img[valid.ravel()].astype(np.uint16)
    return gi, ism, wsm, cor
