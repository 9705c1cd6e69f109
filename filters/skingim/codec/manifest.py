"""The manifest of a `.sgim` stream: what the members are and how to read them.

`Manifest.to_json` gives the dict the container stores (JSON, sorted keys); `Manifest.from_json`
reads one back and raises FormatError naming the first missing or malformed entry. Sections:

``format`` "skingim.sgim", ``format_version`` 3; ``gim`` the geometry image's main dict without its
seam tables (those are the ``seam`` member); ``rest`` position bits, strip / excluded-cell counts
and encodings; ``model`` the quantization box; ``skeleton`` bones, names, parents, source;
``skinning`` method, map bits, centers; ``textures`` the texture members; ``video`` the DT video
(member, codec, quality, shape, frames, fps); ``stream`` the poses header, the DT scales and the
corrections (``dt_fix``: step, threshold, domain, prediction); ``dt``; ``connectivity``;
``original`` (connectivity "original": counts and encodings of ``faces`` / ``vertex_map``);
``source`` the input's counts, fps and diagonal; ``rest_domain`` "vertices" or "gim" (absent:
"gim"); ``metadata`` (informative only); ``members`` the
rest member names in container order; ``segments`` the segmentation of the stream: ``frames`` per
segment (the last may hold fewer), ``count``, the ``members`` of every segment (``header``,
``poses``, ``dt_video``, ``dt_scales`` [, ``dt_fix``]), each stored as ``s<index>/<member>``
(`segment_member`). Version 2 had one member per signal and no segments.

Rest domain "vertices" (connectivity "original" only): no ``gim``, ``rest`` and ``textures``
sections, ``video`` holds ``frames`` and ``fps`` only (``member`` null: no DT video, ``dt`` false),
no DT scales; ``original`` holds ``mesh`` ("draco" or "draco-order", `skingim.codec.rest_mesh`),
``position_bits``, ``weight_bits``, ``influences`` and ``weights`` (absent or "previous-vertex",
`skingim.codec.vertex_weights`); the rest members are ``mesh``, ``weights`` [, ``centers``]
[, ``basis``] and every segment holds ``header``, ``poses`` [, ``coefs``] [, ``dt_fix``]. With a
residual basis (`skingim.codec.basis`) ``stream.basis`` holds its ``member`` ("basis", a rest
member), ``coefs`` (the segment member), ``components`` and the float ``scales``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from skingim.codec.basis import BasisInfo
from skingim.errors import FormatError

__all__ = ["FORMAT", "FORMAT_VERSION", "Manifest", "Skeleton", "Video", "Corrections", "Original",
           "segment_member"]

FORMAT = "skingim.sgim"
FORMAT_VERSION = 3
SEGMENT_MEMBERS = ("header", "poses", "dt_video", "dt_scales", "dt_fix")


def segment_member(index: int, name: str) -> str:
    """The container name of segment `index`'s member `name` ("s12/dt_video")."""
    return f"s{int(index)}/{name}"


def _get(m, *keys, default=KeyError):
    cur = m
    try:
        for k in keys:
            cur = cur[k]
    except (KeyError, TypeError, IndexError):
        if default is not KeyError:
            return default
        raise FormatError(f"manifest lacks {'.'.join(map(str, keys))}") from None
    return cur


def _typed(value, kind, what: str):
    try:
        return kind(value)
    except (TypeError, ValueError):
        raise FormatError(f"manifest entry {what} is malformed: {value!r}") from None


@dataclass(frozen=True)
class Skeleton:
    bones: int
    names: list
    parents: list
    source: str

    def to_json(self) -> dict:
        return {"bones": self.bones, "names": self.names, "parents": self.parents, "source": self.source}


@dataclass(frozen=True)
class Video:
    member: str
    codec: str
    quality: int | None
    shape: tuple[int, int]
    frames: int
    fps: float

    def to_json(self) -> dict:
        return {"member": self.member, "codec": self.codec, "quality": self.quality, "lossless": False,
                "shape": list(self.shape), "frames": self.frames, "fps": self.fps}


@dataclass(frozen=True)
class Corrections:
    member: str
    step: float
    threshold: float
    domain: str  # "texel" (before the vertex map) or "vertex" (after it)
    prediction: str  # "none" or "previous-frame"

    def to_json(self) -> dict:
        return {"member": self.member, "step": self.step, "threshold": self.threshold, "domain": self.domain,
                "prediction": self.prediction}


@dataclass(frozen=True)
class Original:
    """Connectivity "original": the output mesh's counts; rest domain "gim": the encodings of the
    ``faces`` and ``vertex_map`` members; rest domain "vertices": the ``mesh`` member's encoding
    ("draco") and position bits, the ``weights`` member's bits and influences per vertex."""

    vertices: int
    faces: int
    face_encoding: str | None = None
    map_encoding: str | None = None
    pinned: int = 0
    mesh: str | None = None
    position_bits: int | None = None
    weight_bits: int | None = None
    influences: int | None = None
    weights: str | None = None  # the weights member's layout: None (the first) or "previous-vertex"
    surface: dict | None = None  # UVs, normals, colours, materials (`skingim.codec.surface`)
    vertex_order: str = "input"  # the output's numbering (`skingim.codec.vertex_order`)

    def to_json(self) -> dict:
        if self.mesh is not None:
            return {"vertices": self.vertices, "faces": self.faces, "mesh": self.mesh,
                    "position_bits": self.position_bits, "weight_bits": self.weight_bits,
                    "influences": self.influences, **({"weights": self.weights} if self.weights else {}),
                    **({"surface": self.surface} if self.surface else {}),
                    **({"vertex_order": self.vertex_order} if self.vertex_order != "input" else {})}
        return {"vertices": self.vertices, "faces": self.faces, "face_encoding": self.face_encoding,
                "map_encoding": self.map_encoding, "pinned": self.pinned}


def _surface_entry(sf) -> dict | None:
    """The manifest's ``original.surface`` checked: uv_sets 0..8, uv_bits 6..20, normals None or a
    rule, normal_bits 6..16 when carried, colors a bool, materials a bool, uv_ranges one per later set."""
    if sf is None:
        return None
    from skingim.codec.surface import NORMAL_RULES

    try:
        sets, ub = int(sf["uv_sets"]), int(sf["uv_bits"])
        normals = sf.get("normals")
        colors, mats = bool(sf.get("colors", False)), bool(sf.get("materials", False))
        ranges = [[float(x) for x in r] for r in sf.get("uv_ranges", [])]
        ok = (0 <= sets <= 8 and 6 <= ub <= 20 and normals in (None, "carried", *NORMAL_RULES)
              and len(ranges) == max(sets - 1, 0) and all(len(r) == 4 for r in ranges)
              and (normals != "carried" or 6 <= int(sf["normal_bits"]) <= 16))
    except (KeyError, TypeError, ValueError):
        ok = False
    if not ok:
        raise FormatError(f"manifest entry original.surface is malformed: {sf!r}"[:200])
    return {**sf, "uv_sets": sets, "uv_bits": ub, "normals": normals, "colors": colors, "materials": mats,
            "uv_ranges": ranges}


@dataclass(frozen=True)
class Manifest:
    gim: dict
    position_bits: int
    strip_triangles: int
    excluded_cells: int
    offset: list
    size: list
    skeleton: Skeleton
    skinning: str
    map_bits: int
    centers: str | None
    video: Video
    poses: dict  # the poses header (`skingim.codec.poses.encode_poses`) with its member name
    dt: bool
    connectivity: str
    source: dict
    members: list
    segment_frames: int
    segment_count: int
    corrections: Corrections | None = None
    original: Original | None = None
    metadata: dict = field(default_factory=dict)
    rest_domain: str = "gim"
    basis: BasisInfo | None = None  # rest domain "vertices": the residual basis (`skingim.codec.basis`)

    def texture_bits(self) -> list[tuple[str, int, str]]:
        out = [("mcgim", self.position_bits, "pred-lzma"), ("ism", self.map_bits, "planes-lzma"),
               ("wsm", self.map_bits, "planes-lzma")]
        return out + ([("cor", 16, "pred-lzma")] if "cor" in self.members else [])

    def segment_members(self) -> list[str]:
        """The members every segment holds, in container order (rest domain "vertices": no DT video
        and no scales)."""
        video = [] if self.rest_domain == "vertices" else list(SEGMENT_MEMBERS[2:4])
        coefs = [self.basis.coefs] if self.basis is not None else []
        fix = ["dt_fix"] if self.corrections is not None else []
        return list(SEGMENT_MEMBERS[:2]) + coefs + video + fix

    def to_json(self) -> dict:
        if self.rest_domain == "vertices":
            return self._vertices_json()
        H, W = self.video.shape
        stream = {"poses": self.poses, "dt_scales": {"member": "dt_scales", "dtype": "<f4", "channels": 3,
                                                     "convention": "DT = (D - 0.5) * 2 s"}}
        if self.corrections is not None:
            stream["dt_fix"] = self.corrections.to_json()
        out = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "gim": self.gim,
            "rest": {"position_bits": self.position_bits, "strip_triangles": self.strip_triangles,
                     "excluded_cells": self.excluded_cells, "texture_encoding": "pred-lzma",
                     "map_encoding": "planes-lzma"},
            "model": {"offset": self.offset, "size": self.size},
            "skeleton": self.skeleton.to_json(),
            "skinning": {"method": self.skinning, "map_bits": self.map_bits, "centers": self.centers},
            "textures": [{"member": name, "kind": name, "width": W, "height": H, "bits": bits,
                          "encoding": enc} for name, bits, enc in self.texture_bits()],
            "video": self.video.to_json(), "stream": stream, "dt": self.dt,
            "connectivity": self.connectivity, "source": self.source, "metadata": self.metadata,
            "members": self.members,
            "segments": {"frames": self.segment_frames, "count": self.segment_count,
                         "members": self.segment_members()},
        }
        if self.original is not None:
            out["original"] = self.original.to_json()
        return out

    def _vertices_json(self) -> dict:
        """Rest domain "vertices": no ``gim``, ``rest``, ``textures`` sections; ``video`` keeps the
        frame count and rate only (member null: no DT video); no DT scales."""
        stream = {"poses": self.poses}
        if self.corrections is not None:
            stream["dt_fix"] = self.corrections.to_json()
        if self.basis is not None:
            stream["basis"] = self.basis.to_json()
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "rest_domain": "vertices",
            "model": {"offset": self.offset, "size": self.size},
            "skeleton": self.skeleton.to_json(),
            "skinning": {"method": self.skinning, "centers": self.centers},
            "video": {"member": None, "frames": self.video.frames, "fps": self.video.fps},
            "stream": stream, "dt": False, "connectivity": self.connectivity, "source": self.source,
            "metadata": self.metadata, "members": self.members,
            "segments": {"frames": self.segment_frames, "count": self.segment_count,
                         "members": self.segment_members()},
            "original": self.original.to_json(),
        }

    @classmethod
    def from_json(cls, m: dict, path="") -> Manifest:
        """Read a stored manifest; raises FormatError (prefixed with `path`) on a wrong format,
        version or a missing or malformed entry."""
        if not isinstance(m, dict) or m.get("format") != FORMAT:
            fmt = m.get("format") if isinstance(m, dict) else None
            raise FormatError(f"{path}: not a skingim animation stream (format {fmt!r})")
        if m.get("format_version") != FORMAT_VERSION:
            old = " (version 2 streams are not segmented; encode the source again)" \
                if m.get("format_version") == 2 else ""
            raise FormatError(f"{path}: unsupported stream version {m.get('format_version')!r} "
                              f"(this build reads {FORMAT_VERSION}){old}")
        try:
            return cls._parse(m)
        except FormatError as exc:
            msg = str(exc)
            raise FormatError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None

    @classmethod
    def _parse(cls, m: dict) -> Manifest:
        domain = m.get("rest_domain", "gim")
        if domain not in ("gim", "vertices"):
            raise FormatError(f"unknown rest domain {domain!r}")
        if domain == "vertices":
            return cls._parse_vertices(m)
        vid = _get(m, "video")
        shape = _get(vid, "shape")
        if not isinstance(shape, list) or len(shape) != 2:
            raise FormatError(f"manifest entry video.shape is malformed: {shape!r}")
        video = Video(str(_get(vid, "member")), str(_get(vid, "codec")), vid.get("quality"),
                      (_typed(shape[0], int, "video.shape"), _typed(shape[1], int, "video.shape")),
                      _typed(_get(vid, "frames"), int, "video.frames"),
                      _typed(vid.get("fps", 30.0), float, "video.fps"))
        fx = _get(m, "stream", "dt_fix", default=None)
        corr = None
        if fx is not None:
            corr = Corrections(str(_get(fx, "member")), _typed(_get(fx, "step"), float, "dt_fix.step"),
                               _typed(fx.get("threshold", 0.0), float, "dt_fix.threshold"),
                               fx.get("domain", "texel"), fx.get("prediction", "none"))
            if corr.domain not in ("texel", "vertex"):
                raise FormatError(f"unknown correction domain {corr.domain!r}")
            if corr.prediction not in ("none", "previous-frame"):
                raise FormatError(f"unknown correction prediction {corr.prediction!r}")
        connectivity = m.get("connectivity", "gim")
        if connectivity not in ("gim", "original"):
            raise FormatError(f"unknown connectivity {connectivity!r}")
        original = None
        if connectivity == "original":
            o = _get(m, "original")
            original = Original(_typed(_get(o, "vertices"), int, "original.vertices"),
                                _typed(_get(o, "faces"), int, "original.faces"),
                                str(o.get("face_encoding")), str(o.get("map_encoding")),
                                int(o.get("pinned", 0)))
        sk, rp = _get(m, "skinning"), _get(m, "rest")
        members = _get(m, "members")
        if not isinstance(members, list):
            raise FormatError("manifest entry members is malformed")
        seg_frames = _typed(_get(m, "segments", "frames"), int, "segments.frames")
        seg_count = _typed(_get(m, "segments", "count"), int, "segments.count")
        k = video.frames
        if seg_frames < 1 or seg_count != -(-k // seg_frames):
            raise FormatError(f"manifest segments ({seg_count} of {seg_frames} frames) do not cover the "
                              f"{k} frames")
        return cls(
            gim=dict(_get(m, "gim")),
            position_bits=_typed(_get(rp, "position_bits"), int, "rest.position_bits"),
            strip_triangles=_typed(_get(rp, "strip_triangles"), int, "rest.strip_triangles"),
            excluded_cells=_typed(_get(rp, "excluded_cells"), int, "rest.excluded_cells"),
            offset=_get(m, "model", "offset", default=None), size=_get(m, "model", "size", default=None),
            skeleton=Skeleton(_typed(_get(m, "skeleton", "bones"), int, "skeleton.bones"),
                              _get(m, "skeleton", "names", default=[]),
                              _get(m, "skeleton", "parents", default=[]),
                              _get(m, "skeleton", "source", default="")),
            skinning=str(_get(sk, "method")), map_bits=_typed(_get(sk, "map_bits"), int, "skinning.map_bits"),
            centers=sk.get("centers"), video=video, poses=dict(_get(m, "stream", "poses")),
            dt=bool(m.get("dt", True)), connectivity=connectivity, source=dict(m.get("source", {})),
            members=members, segment_frames=seg_frames, segment_count=seg_count,
            corrections=corr, original=original, metadata=dict(m.get("metadata") or {}))

    @classmethod
    def _parse_vertices(cls, m: dict) -> Manifest:
        """Rest domain "vertices" (see `_vertices_json`)."""
        if m.get("connectivity") != "original":
            raise FormatError("rest domain 'vertices' needs connectivity 'original'")
        vid = _get(m, "video")
        k = _typed(_get(vid, "frames"), int, "video.frames")
        video = Video("", "", None, (0, 0), k, _typed(vid.get("fps", 30.0), float, "video.fps"))
        fx = _get(m, "stream", "dt_fix", default=None)
        corr = None
        if fx is not None:
            corr = Corrections(str(_get(fx, "member")), _typed(_get(fx, "step"), float, "dt_fix.step"),
                               _typed(fx.get("threshold", 0.0), float, "dt_fix.threshold"),
                               fx.get("domain"), fx.get("prediction", "none"))
            if corr.domain != "vertex":
                raise FormatError(f"rest domain 'vertices' needs vertex corrections, not {corr.domain!r}")
            if corr.prediction not in ("none", "previous-frame"):
                raise FormatError(f"unknown correction prediction {corr.prediction!r}")
        o = _get(m, "original")
        if o.get("mesh") not in ("draco", "draco-order"):
            raise FormatError(f"unknown rest mesh encoding {o.get('mesh')!r}")
        if o.get("weights") not in (None, "previous-vertex"):
            raise FormatError(f"unknown weights layout {o.get('weights')!r}")
        if o.get("vertex_order", "input") not in ("input", "traversal"):
            raise FormatError(f"unknown vertex order {o.get('vertex_order')!r}")
        original = Original(_typed(_get(o, "vertices"), int, "original.vertices"),
                            _typed(_get(o, "faces"), int, "original.faces"), mesh=o["mesh"],
                            weights=o.get("weights"), surface=_surface_entry(o.get("surface")),
                            vertex_order=o.get("vertex_order", "input"),
                            position_bits=_typed(_get(o, "position_bits"), int, "original.position_bits"),
                            weight_bits=_typed(_get(o, "weight_bits"), int, "original.weight_bits"),
                            influences=_typed(_get(o, "influences"), int, "original.influences"))
        members = _get(m, "members")
        if not isinstance(members, list):
            raise FormatError("manifest entry members is malformed")
        seg_frames = _typed(_get(m, "segments", "frames"), int, "segments.frames")
        seg_count = _typed(_get(m, "segments", "count"), int, "segments.count")
        if seg_frames < 1 or seg_count != -(-k // seg_frames):
            raise FormatError(f"manifest segments ({seg_count} of {seg_frames} frames) do not cover the "
                              f"{k} frames")
        sk = _get(m, "skinning")
        b = _get(m, "stream", "basis", default=None)
        basis = None if b is None else BasisInfo.from_json(b)
        if basis is not None and basis.member not in members:
            raise FormatError("manifest declares a residual basis but no basis member")
        return cls(
            gim={}, position_bits=original.position_bits, strip_triangles=0, excluded_cells=0,
            offset=_get(m, "model", "offset"), size=_get(m, "model", "size"),
            skeleton=Skeleton(_typed(_get(m, "skeleton", "bones"), int, "skeleton.bones"),
                              _get(m, "skeleton", "names", default=[]),
                              _get(m, "skeleton", "parents", default=[]),
                              _get(m, "skeleton", "source", default="")),
            skinning=str(_get(sk, "method")), map_bits=0, centers=sk.get("centers"), video=video,
            poses=dict(_get(m, "stream", "poses")), dt=False, connectivity="original",
            source=dict(m.get("source", {})), members=members, segment_frames=seg_frames,
            segment_count=seg_count, corrections=corr, original=original,
            metadata=dict(m.get("metadata") or {}), rest_domain="vertices", basis=basis)
