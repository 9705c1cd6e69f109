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

Rest domain "vertices" (the default with connectivity "original"): the rest package is the input's
rest mesh (``mesh``, Draco), its vertex weights (``weights``) and, with ORCS, centers (``centers``,
or recomputed); the same skinner runs on the n input vertices, the residual basis (``basis``, with
each segment's coefficients ``coefs``, `skingim.codec.basis`) and the corrections are added:
v_kj = skin_j(pose_k) [+ sum_i a_ki w_i B_ij] [+ c_kj]. There is no video, no DT scales and no
vertex map.

The stream is read segment by segment (`segment`): each segment's poses, scales and corrections
are decoded when its first frame is asked for and only the current segment is kept, and its video
is decoded from its own key frame, so `frames(start, stop)` reads the rest package and the segments
overlapping start:stop only, and memory does not depend on the frame count. A file cut off inside
its segments decodes the frames of its whole segments (`available_frames`); asking for a later
frame raises a FormatError saying where the file ends.
"""

from __future__ import annotations

import base64
import json
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from skingim.animation import Surface
from skingim.codec.basis import basis_fields, decode_basis, decode_coefs
from skingim.codec.corrections import Corrections
from skingim.codec.faces import decode_faces
from skingim.codec.manifest import Manifest, segment_member
from skingim.codec.maps import decode_ism, decode_map, decode_wsm
from skingim.codec.mask import decode_mask
from skingim.codec.poses import decode_poses
from skingim.codec.rest_mesh import decode_rest_mesh_attributes
from skingim.codec.scales import decode_scales
from skingim.codec.seam import decode_seam
from skingim.codec.surface import decode_materials, decode_uv_sets, skinned_normals, vertex_normals
from skingim.codec.texture import decode_texture, requantize16
from skingim.codec.vertex_centers import decode_vertex_centers
from skingim.codec.vertex_map import decode_vertex_map
from skingim.codec.vertex_weights import decode_vertex_weights
from skingim.container import ContainerReader
from skingim.errors import FormatError, SkingimError
from skingim.gim import GeometryImage, dequantize
from skingim.limits import preflight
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
    surface : `skingim.animation.Surface` (UVs, rest normals, colours, materials) or None
    source : the rest domain's frame source (`_VertexFrames` or `_GimFrames`), which decodes the rest
        package and every frame; gim, lin, map (rest domain "gim") and influences, basis ("vertices")
        are its attributes, None in the other domain
    """

    def __init__(self, path):
        self.path = Path(path)
        # integrity, declared shapes against the limits and every rest member's expansion, before
        # anything is allocated; each segment is verified when it is first read
        preflight(path, segments=False)
        self.reader = ContainerReader(path)
        try:
            self.manifest = self.reader.manifest
            m = self.header = Manifest.from_json(self.manifest, path)
            self.n_frames, self.fps, self.connectivity = m.video.frames, m.video.fps, m.connectivity
            self.video = self.manifest["video"]
            # the rest package and the per-frame decoding of the file's rest domain
            self.source = _FRAME_SOURCES[m.rest_domain](self.reader, m, self.path)
            for name in _SOURCE_ATTRIBUTES:
                setattr(self, name, getattr(self.source, name))
            self._check_segments()
            self.fix_domain = m.corrections.domain if m.corrections is not None else None
            self._seg: tuple | None = None  # the last segment decoded: (index, _SegmentData)
        except FormatError as exc:
            self.reader.close()
            msg = str(exc)
            raise FormatError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            self.reader.close()
            raise FormatError(f"{path}: malformed stream ({type(exc).__name__}: {exc})") from None
        except BaseException:
            self.reader.close()
            raise

    def frame_normals(self, k: int, Y: np.ndarray) -> np.ndarray | None:
        """(n,3) unit normals of decoded frame k with positions Y, by the file's rule: recomputed from
        Y ("faces", "welded" over the rest positions), or the carried rest normals moved by each
        vertex's blended rotation (sum_j w_ij R_kj). None when the file has no normals."""
        sf = None if self.header.original is None else self.header.original.surface
        if not sf or sf.get("normals") is None:
            return None
        if sf["normals"] != "carried":
            return vertex_normals(Y, self.faces, sf["normals"], rest=self.rest_vertices)
        sd = self.segment(self.reader.segment_of(k))
        return skinned_normals(self.surface.normals, *self.influences, sd.R[k - sd.first])

    def _check_segments(self):
        """The container's segments against the manifest's segmentation (a cut-off file has fewer)."""
        m, segs = self.header, self.reader.segments
        if self.reader.complete and len(segs) != m.segment_count:
            raise FormatError(f"{len(segs)} segments, the manifest declares {m.segment_count}")
        for sg in segs:
            want = min(m.segment_frames, self.n_frames - sg.first)
            if sg.frames != want or sg.index >= m.segment_count:
                raise FormatError(f"segment {sg.index} holds frames {sg.first}:{sg.stop}, the manifest "
                                  f"{sg.first}:{sg.first + want}")

    @property
    def available_frames(self) -> int:
        """Frames held by the whole segments of the file (n_frames unless the file was cut off)."""
        segs = self.reader.segments
        return segs[-1].stop if segs else 0

    def segment(self, i: int) -> _SegmentData:
        """The decoded poses, scales and corrections of segment i (only the last one is kept)."""
        if self._seg is not None and self._seg[0] == i:
            return self._seg[1]
        try:
            names = self.reader.segment(i)
            data = _SegmentData(self.reader, i, self.header, names, self.n_vertices, self.source.n_texels)
        except FormatError as exc:
            msg = str(exc)
            raise FormatError(msg if msg.startswith(str(self.path)) else f"{self.path}: {msg}") from None
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise FormatError(f"{self.path}: malformed segment {i} ({type(exc).__name__}: {exc})") from None
        self._seg = (i, data)
        return data

    # ---------------------------------------------------------------------------------------------
    def skinned(self, k: int) -> np.ndarray:
        """(nv,3) skinned texel positions of frame k (no DT)."""
        sd = self.segment(self.reader.segment_of(k))
        return sd.skinned(self.skinner, k - sd.first)

    def frames(self, start: int = 0, stop: int | None = None, *, dt: bool = True) -> Iterator[np.ndarray]:
        """Yield the decoded frames start .. stop-1, each (n_vertices,3) float64.

        dt=False gives skinning only (the video is not read).
        """
        k = self.n_frames
        stop = k if stop is None else int(stop)
        start = int(start)
        if not (0 <= start <= stop <= k):
            raise SkingimError(f"frame range {start}:{stop} outside 0:{k}")
        if stop > self.available_frames:
            self.reader.segment_of(stop - 1)  # FormatError: the file was cut off before that frame
        for sg in self.reader.segments:
            if sg.stop > start and sg.first < stop:
                yield from self._segment_frames(sg.index, max(start, sg.first), min(stop, sg.stop), dt)

    def _segment_frames(self, i: int, start: int, stop: int, dt: bool) -> Iterator[np.ndarray]:
        """Frames start..stop-1 of segment i, by the rest domain's frame source."""
        yield from self.source.frames(self.segment(i), i, start, stop, dt)

    def close(self) -> None:
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _VertexFrames:
    """Rest domain "vertices": the rest mesh, the vertex weights and centers; the skinner runs on the
    input's vertices; no vertex map and no video: a frame is skinning, the residual basis and the
    corrections."""

    gim = lin = map = None

    def __init__(self, reader: ContainerReader, m: Manifest, path: Path):
        o = m.original
        n, b = o.vertices, m.skeleton.bones
        X, self.faces, order, att = decode_rest_mesh_attributes(reader.read("mesh"), n, o.faces, o.mesh)
        idx, w = decode_vertex_weights(reader.read("weights"), n, o.influences, b, o.weight_bits, order,
                                       o.weights, self.faces)
        self.influences = (idx, w)
        self.surface = self._surface(reader, o, att, order, X) if o.surface else None
        C = None
        if m.skinning == "orcs":
            if m.centers == "texture":
                if "centers" not in m.members:
                    raise FormatError("the centers member is missing")
                lo, size = np.asarray(m.offset, dtype=np.float64), np.asarray(m.size, dtype=np.float64)
                C = dequantize(decode_vertex_centers(reader.read("centers"), n, order), lo, size)
            else:
                from skingim.skinning.orcs import orcs_centers

                C = orcs_centers(X, self.faces, (idx, w))
        self.basis = None  # (m, 3n) fields of the residual basis
        if m.basis is not None:
            B = decode_basis(reader.read(m.basis.member), m.basis.components, n, order)
            self.basis = basis_fields(B, m.basis.scales)
        self.rest_vertices = X
        self.skinner = TexelSkinner(X, idx, w, b, m.skinning, C)
        self.n_vertices, self.n_texels = n, 0

    def _surface(self, reader, o, att: dict, order, X) -> Surface:
        """The UVs, rest normals, colours and materials of the file (`skingim.codec.surface`), `att`
        the mesh member's attributes."""
        sf = o.surface
        uv = [att["uv"]] if sf["uv_sets"] >= 1 else []
        if sf["uv_sets"] > 1:
            uv += decode_uv_sets(reader.read("uv_sets"), o.vertices, sf["uv_ranges"], order,
                                 sf["uv_bits"])
        if (sf["uv_sets"] >= 1 and "uv" not in att) or (sf["normals"] == "carried" and "normals" not in att):
            raise FormatError("the mesh member lacks the surface attributes the manifest declares")
        N = None
        if sf["normals"] == "carried":
            N = att["normals"]
        elif sf["normals"] is not None:
            N = vertex_normals(X, self.faces, sf["normals"])
        out = Surface(uv=uv, normals=N, colors=att.get("colors") if sf["colors"] else None)
        if sf["materials"]:
            d = decode_materials(reader, o.faces)
            out.materials, out.textures, out.samplers = d["materials"], d["textures"], d["samplers"]
            out.images, out.face_material = d["images"], d["face_material"]
        return out

    def frames(self, sd: _SegmentData, i: int, start: int, stop: int, dt: bool) -> Iterator[np.ndarray]:
        """Frames start..stop-1 of segment i (decoded members `sd`)."""
        fixes = sd.fixes.frames() if sd.fixes is not None else None
        for f in range(sd.first, stop):
            fix = next(fixes) if fixes is not None else None  # every frame: the prediction runs on
            if f >= start:
                Y = sd.skinned(self.skinner, f - sd.first)
                if sd.coefs is not None and dt:
                    Y += (sd.coefs[f - sd.first].astype(np.float64) @ self.basis).reshape(-1, 3)
                if fix is not None and dt:
                    Y[fix[0]] += fix[1]
                yield Y


class _GimFrames:
    """Rest domain "gim": the geometry image, skinning maps, centers, faces and vertex map; a frame is
    the skinned texels plus the DT video frame and the corrections (through the vertex map with
    connectivity "original")."""

    influences = basis = surface = None

    def __init__(self, reader: ContainerReader, m: Manifest, path: Path):
        self.reader, self.path, self.video = reader, path, m.video
        self.fix_domain = m.corrections.domain if m.corrections is not None else None
        gi, ism, wsm, cor = read_rest_package(reader, m)
        self.gim, self.lin = gi, gi.vertex_texels()
        self.rest_vertices = X = gi.positions().reshape(-1, 3)[self.lin]
        b = m.skeleton.bones
        idx, w = decode_ism(ism, m.map_bits), decode_wsm(wsm, m.map_bits)
        if idx.size and idx.max() >= b:
            raise FormatError("index skinning map refers to a bone beyond the skeleton")
        self.skinner = TexelSkinner(X, idx, w, b, m.skinning, _centers(m, gi, X, idx, w, cor))
        self.faces, self.map, self.n_vertices = gi.faces(), None, len(self.lin)
        if m.original is not None:
            o = m.original
            self.faces, order = decode_faces(reader.read("faces"), o.face_encoding, o.vertices,
                                             o.faces)
            self.map = decode_vertex_map(reader.read("vertex_map"), o.vertices, self.lin, order)
            self.n_vertices = o.vertices
        self.n_texels = len(self.lin)

    def _out(self, Y: np.ndarray) -> np.ndarray:
        return Y if self.map is None else self.map @ Y

    def frames(self, sd: _SegmentData, i: int, start: int, stop: int, dt: bool) -> Iterator[np.ndarray]:
        """Frames start..stop-1 of segment i (decoded members `sd`): its video is decoded from its key
        frame on."""
        if not dt:
            for f in range(start, stop):
                yield self._out(sd.skinned(self.skinner, f - sd.first))
            return
        v = self.video
        name = segment_member(i, v.member)
        if self.reader.size(name) == 0:  # PyAV would seek before the start of an empty member
            raise FormatError(f"{self.path}: member {name!r} is empty (no DT video frames)")
        stream = self.reader.open_stream(name)
        gen = decode_video(stream, v.codec, v.shape)
        fixes = sd.fixes.frames() if sd.fixes is not None else None
        try:
            f = sd.first
            for img in gen:
                if f >= stop:
                    break
                fix = next(fixes) if fixes is not None else None  # every frame: the prediction runs on
                if f >= start:
                    D = img.reshape(-1, 3)[self.lin]
                    Y = sd.skinned(self.skinner, f - sd.first) + (D - 0.5) * (2.0 * sd.scales[f - sd.first])
                    if fix is not None and self.fix_domain == "texel":
                        Y[fix[0]] += fix[1]
                    Y = self._out(Y)
                    if fix is not None and self.fix_domain == "vertex":
                        Y[fix[0]] += fix[1]
                    yield Y
                f += 1
            if f < stop:
                raise FormatError(f"{self.path}: the DT video of segment {i} holds {f - sd.first} frames, "
                                  f"expected {sd.frames}")
        finally:
            gen.close()
            stream.close()


def _centers(m: Manifest, gi, X, idx, w, cor):
    """ORCS centers of rotation: the stored texture, or recomputed from the decoded rest mesh."""
    if m.skinning != "orcs":
        return None
    if m.centers == "texture":
        if cor is None:
            raise FormatError("the centers-of-rotation texture is missing")
        return dequantize(cor, gi.offset, gi.size)
    from skingim.skinning.orcs import orcs_centers

    return orcs_centers(X, gi.faces(), (idx, w))


_FRAME_SOURCES = {"vertices": _VertexFrames, "gim": _GimFrames}  # by the manifest's rest_domain
# what a Decoder exposes of its frame source
_SOURCE_ATTRIBUTES = ("faces", "skinner", "rest_vertices", "n_vertices", "surface", "gim", "lin", "map",
                      "influences", "basis")


class _SegmentData:
    """The decoded small members of one segment: poses, DT scales, corrections (frame-local)."""

    def __init__(self, reader, i: int, m: Manifest, names: list, n_vertices: int, n_texels: int):
        want = [segment_member(i, n) for n in m.segment_members()]
        if names != want:
            raise FormatError(f"segment {i} holds members {names}, expected {want}")
        head = json.loads(reader.read(segment_member(i, "header"), max_size=1 << 20).decode("utf-8"))
        seg = reader.segments[i]
        if not isinstance(head, dict) or (head.get("first"), head.get("frames")) != (seg.first, seg.frames):
            raise FormatError(f"segment {i} header does not match frames {seg.first}:{seg.stop}")
        self.first, self.frames = seg.first, seg.frames
        common = {key: v for key, v in m.poses.items() if key != "member"}
        ph = {**dict(head["poses"]), **common}  # the manifest's common fields win
        if ph.get("frames") != seg.frames or ph.get("bones") != m.skeleton.bones:
            raise FormatError(f"segment {i} poses are {ph.get('frames')} frames of {ph.get('bones')} "
                              f"bones, expected {seg.frames} of {m.skeleton.bones}")
        self.R, self.T, self.q = decode_poses(reader.read(segment_member(i, "poses")), ph)
        self.scales = None
        if "dt_scales" in m.segment_members():
            self.scales = decode_scales(reader.read(segment_member(i, "dt_scales")), seg.frames)
        self.coefs = None  # (f, m) residual basis coefficients
        if m.basis is not None:
            self.coefs = decode_coefs(reader.read(segment_member(i, m.basis.coefs)), seg.frames,
                                      m.basis.components)
        self.fixes = None
        if m.corrections is not None:
            fx = m.corrections
            bound = n_vertices if fx.domain == "vertex" else n_texels
            self.fixes = Corrections(reader.read(segment_member(i, fx.member)), seg.frames, bound, fx.step,
                                     temporal=fx.prediction == "previous-frame")

    def skinned(self, skinner, f: int) -> np.ndarray:
        """Skinned texels of the segment's frame f (frame-local index)."""
        return skinner(self.R[f], self.T[f], None if self.q is None else self.q[f])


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
