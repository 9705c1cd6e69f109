"""Resource limits of a `.sgim` stream, checked before anything is allocated.

A stream's manifest declares its shapes (frames, bones, geometry-image size, output vertices and
faces); the decoder's memory must follow those shapes, never what a member's compressed bytes
expand to. This module gives:

* `Limits`: the largest animation a decoder accepts (frames, vertices, faces, bones, geometry
  image side and texel count). Defaults are far above any real animation; each can be set with an
  environment variable (`SKINGIM_MAX_FRAMES`, `SKINGIM_MAX_VERTICES`, `SKINGIM_MAX_FACES`,
  `SKINGIM_MAX_BONES`, `SKINGIM_MAX_TEXTURE`).
* `declared_shapes(manifest, limits)`: the manifest's shapes as checked integers (FormatError when a
  shape is missing, not an integer, inconsistent, or above a limit).
* `member_bounds(shapes)`: the largest decompressed size each compressed member may have, and the
  exact size of the raw ones, derived from the shapes by each member module's ``bounds`` (the bound
  lives beside the member's encode / decode pair).
* `bounded_decompress(data, max_size, what, method)` (`skingim.codec.packing`, used here): lzma /
  zlib decompression that stops (one FormatError) as soon as the output would pass `max_size`.
* `preflight(path)`: all of the above on a file, with every compressed member expanded in chunks
  (constant memory, output discarded), before a `Decoder` touches it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np

from skingim.codec.packing import bounded_decompress
from skingim.errors import FormatError

__all__ = ["Limits", "declared_shapes", "member_bounds", "preflight"]

_ENV = {"max_frames": "SKINGIM_MAX_FRAMES", "max_vertices": "SKINGIM_MAX_VERTICES",
        "max_faces": "SKINGIM_MAX_FACES", "max_bones": "SKINGIM_MAX_BONES",
        "max_texture": "SKINGIM_MAX_TEXTURE"}


@dataclass(frozen=True)
class Limits:
    """Largest declared shapes a decoder accepts.

    max_texture bounds each side of the geometry image and of the DT video; the texel count is
    bounded by max_texture squared.
    """

    max_frames: int = 1_000_000
    max_vertices: int = 10_000_000
    max_faces: int = 20_000_000
    max_bones: int = 4096
    max_texture: int = 4096

    @classmethod
    def from_env(cls) -> Limits:
        """Defaults, overridden by the SKINGIM_MAX_* environment variables (positive integers)."""
        kw = {}
        for f in fields(cls):
            raw = os.environ.get(_ENV[f.name])
            if raw is None:
                continue
            try:
                value = int(raw)
            except ValueError:
                value = 0
            if value < 1:
                raise FormatError(f"{_ENV[f.name]}={raw!r}: a positive integer expected")
            kw[f.name] = value
        return cls(**kw)


MAX_MAGNITUDE = 1e30  # any real number in a manifest or the DT scales; float32 overflows at 3.4e38


def _floats(obj, path: str = ""):
    """(dotted path, value) of every float in a JSON value."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _floats(v, f"{path}.{k}" if path else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _floats(v, f"{path}[{i}]")
    elif isinstance(obj, float):
        yield path, obj


def _int(m: dict, path: str, lo: int, hi: int, what: str | None = None) -> int:
    cur = m
    for key in path.split("."):
        if not isinstance(cur, dict) or key not in cur:
            raise FormatError(f"manifest lacks {path}")
        cur = cur[key]
    if isinstance(cur, bool) or not isinstance(cur, int):
        raise FormatError(f"manifest {path} is not an integer ({cur!r})")
    if not lo <= cur <= hi:
        limit = f" (limit {hi}{', ' + what if what else ''})" if cur > hi else ""
        raise FormatError(f"manifest {path} = {cur} is outside {lo}..{hi}{limit}")
    return cur


def _pose_header(m: dict, s: dict) -> None:
    """The manifest's common pose fields, checked (s gains pose_bits)."""
    from skingim.codec.poses import BITS, MODES

    poses = m.get("stream", {}).get("poses", {})
    if not isinstance(poses, dict):
        raise FormatError("manifest stream.poses is not an object")
    if "bits" in poses:
        s["pose_bits"] = _int(m, "stream.poses.bits", *BITS)
    if "order" in poses:
        _int(m, "stream.poses.order", 1, 2)
    method = poses.get("compression", "lzma")  # per segment (its header); checked when present
    if poses.get("mode") not in MODES or method not in ("lzma", "zlib"):
        raise FormatError(f"manifest stream.poses: unknown mode {poses.get('mode')!r} or compression "
                          f"{poses.get('compression')!r}")
    if ("frames" in poses or "bones" in poses):  # a segmented stream's manifest has no frames here
        if (poses.get("frames", s["frames"]), poses.get("bones")) != (s["frames"], s["bones"]):
            raise FormatError(f"pose header declares {poses.get('frames')} frames of {poses.get('bones')} "
                              f"bones, the stream {s['frames']} of {s['bones']}")


def _vertex_shapes(m: dict, lim: Limits) -> dict:
    """Rest domain "vertices": frames, bones, the input mesh's vertices and faces, position and
    weight bits, influences (no geometry image, no video)."""
    s = {"frames": _int(m, "video.frames", 1, lim.max_frames, "SKINGIM_MAX_FRAMES"),
         "bones": _int(m, "skeleton.bones", 1, lim.max_bones, "SKINGIM_MAX_BONES"),
         "connectivity": "original", "rest_domain": "vertices",
         "vertices": _int(m, "original.vertices", 1, lim.max_vertices, "SKINGIM_MAX_VERTICES"),
         "faces": _int(m, "original.faces", 0, lim.max_faces, "SKINGIM_MAX_FACES"),
         "position_bits": _int(m, "original.position_bits", 1, 30),
         "weight_bits": _int(m, "original.weight_bits", 1, 16),
         "influences": _int(m, "original.influences", 1, 4)}
    if m.get("connectivity") != "original":
        raise FormatError("manifest rest_domain 'vertices' needs connectivity 'original'")
    _pose_header(m, s)
    return s


def declared_shapes(m: dict, limits: Limits | None = None) -> dict:
    """The shapes a stream manifest declares, checked against each other and against `limits`.

    Returns a dict: frames k, bones b, height H, width W, chart_rows, seam_row, n_seam, texels (the
    bound cr*W + n_seam on valid texels), map_bits, connectivity, vertices / faces of the original
    mesh (connectivity "original"), strip_triangles / excluded_cells, video_shape (H, W).
    """
    lim = limits or Limits.from_env()
    if not isinstance(m, dict):
        raise FormatError("manifest is not a JSON object")
    for path, x in _floats(m):
        if not abs(x) <= MAX_MAGNITUDE:
            raise FormatError(f"manifest {path} = {x:g} is beyond +-{MAX_MAGNITUDE:g} (decoded "
                              "positions would overflow)")
    shapes = _vertex_shapes if m.get("rest_domain") == "vertices" else _gim_shapes  # as Manifest reads it
    return shapes(m, lim)


def _gim_shapes(m: dict, lim: Limits) -> dict:
    """Rest domain "gim": frames, bones, the geometry image and its video, the skinning maps, the
    seam tables and (connectivity "original") the output mesh."""
    t = lim.max_texture
    s = {"frames": _int(m, "video.frames", 1, lim.max_frames, "SKINGIM_MAX_FRAMES"),
         "bones": _int(m, "skeleton.bones", 1, lim.max_bones, "SKINGIM_MAX_BONES"),
         "height": _int(m, "gim.height", 1, t, "SKINGIM_MAX_TEXTURE"),
         "width": _int(m, "gim.width", 1, t, "SKINGIM_MAX_TEXTURE")}
    H, W = s["height"], s["width"]
    s["chart_rows"] = _int(m, "gim.chart_rows", 1, H)
    s["seam_row"] = _int(m, "gim.seam_row", s["chart_rows"] + 1, H)
    s["n_seam"] = _int(m, "gim.n_seam", 0, (H - s["seam_row"]) * W)
    s["texels"] = s["chart_rows"] * W + s["n_seam"]
    s["map_bits"] = _int(m, "skinning.map_bits", 8, 16)
    if s["map_bits"] not in (8, 16):
        raise FormatError(f"manifest skinning.map_bits = {s['map_bits']} is neither 8 nor 16")
    s["position_bits"] = _int(m, "rest.position_bits", 1, 16)
    _pose_header(m, s)
    s["strip_triangles"] = _int(m, "rest.strip_triangles", 0, 2 * H * W)
    s["excluded_cells"] = _int(m, "rest.excluded_cells", 0, H * W)
    shape = m.get("video", {}).get("shape")
    if not (isinstance(shape, list) and len(shape) == 2):
        raise FormatError("manifest video.shape is not [H, W]")
    vs = []
    for i, v in enumerate(shape):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= t:
            raise FormatError(f"manifest video.shape[{i}] = {v!r} is outside 1..{t} (SKINGIM_MAX_TEXTURE)")
        vs.append(v)
    if tuple(vs) != (H, W):
        raise FormatError(f"manifest video.shape {vs} differs from the geometry image {[H, W]}")
    s["video_shape"] = (H, W)
    s["connectivity"] = m.get("connectivity", "gim")
    if s["connectivity"] == "original":
        s["vertices"] = _int(m, "original.vertices", 1, lim.max_vertices, "SKINGIM_MAX_VERTICES")
        s["faces"] = _int(m, "original.faces", 0, lim.max_faces, "SKINGIM_MAX_FACES")
    else:
        if s["texels"] > lim.max_vertices:
            raise FormatError(f"the geometry image declares {s['texels']} texels, more than the "
                              f"{lim.max_vertices} vertices allowed (SKINGIM_MAX_VERTICES)")
        s["vertices"] = s["texels"]
    return s


def _member_modules(domain: str) -> tuple:
    """The member modules of a rest domain, in the order `preflight` checks them (each has
    ``bounds(s, m)``)."""
    from skingim.codec import (
        basis,
        corrections,
        faces,
        maps,
        mask,
        poses,
        scales,
        seam,
        texture,
        vertex_centers,
        vertex_map,
        vertex_weights,
    )

    return {"vertices": (vertex_weights, vertex_centers, poses, corrections, basis),  # the Draco ``mesh``
            # member is bounded by its decoder's checks of the declared counts
            "gim": (mask, texture, seam, maps, scales, poses, faces, vertex_map, corrections)}[domain]


def member_bounds(s: dict, m: dict, valid: int | None = None) -> dict[str, tuple[str, int, bool]]:
    """member -> (kind, bytes, exact): kind "lzma" / "zlib" (decompressed size) or "raw" (stored
    size), asked of every member module of the stream's rest domain (its ``bounds``) with the
    declared shapes `s` (`declared_shapes`); exact False marks an upper bound. `valid`, the number
    of valid chart texels (set bits of the mask), makes the texture and skinning-map sizes exact."""
    domain = s.get("rest_domain", "gim")
    if domain == "gim" and valid is not None:
        s = dict(s, texels=valid + s["n_seam"], texels_exact=True)
    out: dict[str, tuple[str, int, bool]] = {}
    for member in _member_modules(domain):
        out.update(member.bounds(s, m))
    return out


def _check_segment(r, sg, s: dict, m: dict, valid) -> None:
    """Bounds of one segment's members: the declared shapes with the segment's frame count and its
    own pose header."""
    import json

    from skingim.codec.manifest import segment_member

    names = r.segment(sg.index)
    try:
        head = json.loads(r.read(segment_member(sg.index, "header"), max_size=1 << 20).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise FormatError(f"segment {sg.index} header is not JSON ({e})") from None
    if not isinstance(head, dict) or not isinstance(head.get("poses"), dict):
        raise FormatError(f"segment {sg.index} header is not an object with poses")
    common = m.get("stream", {}).get("poses", {})
    ms = dict(m, stream=dict(m.get("stream", {}), poses={**head["poses"], **common}))
    for base, (kind, size, exact) in member_bounds(dict(s, frames=sg.frames), ms, valid).items():
        name = segment_member(sg.index, base)
        if name not in names:
            continue
        if kind == "raw":
            if r.size(name) != size:
                raise FormatError(f"member {name!r} holds {r.size(name)} bytes, expected {size}")
            continue
        bounded_decompress(r.read(name), size, f"member {name!r}", kind, keep=False, exact=exact)


def preflight(path, limits: Limits | None = None, segments: bool = True) -> dict:
    """Check a stream file before decoding: container integrity, declared shapes against `limits`,
    and every compressed member's expansion against its bound (expanded in 1 MiB pieces, output
    discarded; memory stays constant). With segments=False only the rest package is checked (a
    reader of a few frames does not read every segment; the member decoders bound what they expand).
    Returns the declared shapes.

    Raises FormatError (message starting with the path) on the first problem.
    """
    from skingim.container import ContainerReader

    p = os.fspath(path)
    with ContainerReader(p) as r:
        m = r.manifest
        if m.get("format") != "skingim.sgim":
            return {}  # not a stream: the Decoder reports it
        try:
            s = declared_shapes(m, limits)
            names = set(r.names())
            valid = None
            if "mask" in names:  # the valid-texel count makes the texture sizes exact
                _, size, _ = member_bounds(s, m)["mask"]
                bits = bounded_decompress(r.read("mask"), size, "member 'mask'", exact=True)
                n_chart = s["chart_rows"] * s["width"]
                valid = int(np.unpackbits(np.frombuffer(bits, np.uint8))[:n_chart].sum())
            for name, (kind, size, exact) in member_bounds(s, m, valid).items():
                if name not in names or name == "mask":
                    continue
                if kind == "raw":
                    if r.size(name) != size:
                        raise FormatError(f"member {name!r} holds {r.size(name)} bytes, expected {size}")
                    values = np.frombuffer(r.read(name), dtype="<f4")  # dt_scales: float32 (k, 3)
                    if not (np.abs(values) <= MAX_MAGNITUDE).all():
                        raise FormatError(f"member {name!r} holds values that are not finite or beyond "
                                          f"+-{MAX_MAGNITUDE:g}")
                    continue
                bounded_decompress(r.read(name), size, f"member {name!r}", kind, keep=False, exact=exact)
            for sg in r.segments if segments else []:
                _check_segment(r, sg, s, m, valid)
        except FormatError as exc:
            msg = str(exc)
            raise FormatError(msg if msg.startswith(p) else f"{p}: {msg}") from None
        except (AttributeError, TypeError, KeyError, IndexError, OverflowError) as exc:
            raise FormatError(f"{p}: malformed manifest ({type(exc).__name__}: {exc})") from None
    return s
