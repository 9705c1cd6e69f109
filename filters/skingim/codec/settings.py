"""Every encoder option, declared once: `EncodeSettings`.

Each field carries its default and an `Option` (label, help, kind, range, choices). The command
line (`skingim encode`) and the MeshLab / pymeshlab filter (`apply_skingim_encode`) build their
parameters from these fields (`cli_arguments`, and `skingim.filters`), and `EncodeSettings.validate`
checks every value before the encoder does any work.

Optional numeric options take ``None`` in Python; on the command line and in the filter their
`Option.off` value (0, or -1 for the quality) stands for ``None``.

Defaults are the ones measured best over the shared data (evaluation/bench_codec.py, figures in
README.md): the decomposition's 48 bones with LBS (its DT costs fewer bytes than ORCS's once
corrected, and it needs no centers texture), connectivity "original" with the rest package on the
input's vertices (rest domain "vertices": no DT video; rest position, weight and pose bits follow
the correction threshold, `vertex_bits`), 12-bit rest positions and poses in the geometry image
(the corrections absorb the quantization), corrections above 0.3 % of each frame's
diagonal, svtav1 at crf 55 and the DT video only where it costs less than the corrections it saves.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skingim.errors import SkingimError
from skingim.video import CODECS, DEFAULT_CODEC

__all__ = ["EncodeSettings", "Option", "auto_width", "options", "cli_arguments", "range_text",
           "settings_from_args", "SECTIONS", "DEFAULT_QUALITY", "MIN_TARGET_ERROR", "GIM_POSITION_BITS",
           "GIM_POSE_BITS", "vertex_bits",
           "REFERENCE_VERTICES", "REFERENCE_WIDTH", "DECOMPOSE_VERTEX_FRAMES"]

# The automatic width scales with the square root of the vertex count from one reference: the
# paper's horse (horse_gallop, 8431 vertices), for which W = 128 was measured the cheapest at the
# default error bound with connectivity "gim" (with "original" half of it, see `auto_width`).
REFERENCE_VERTICES = 8431
REFERENCE_WIDTH = 128
# frames x vertices the decomposition works on at once (its memory is about 100 bytes per
# vertex-frame): longer animations get their weights from evenly spaced frames
DECOMPOSE_VERTEX_FRAMES = 1_200_000
# the video quality when neither a quality nor a target error is given (other codecs: their own)
DEFAULT_QUALITY = {"svtav1": 55}
GIM_POSITION_BITS = 12  # rest positions in the geometry image (the DT and corrections absorb the rest)
GIM_POSE_BITS = 12  # poses with the geometry image
# the smallest target error (percent of the diagonal): 1e-5 of the diagonal, far above float64 rounding
# and the float32 of the decoded frames (6e-8), so the corrections can always meet it
MIN_TARGET_ERROR = 0.001


def auto_width(n_vertices: int, connectivity: str = "gim") -> int:
    """Default image width: REFERENCE_WIDTH * sqrt(n / REFERENCE_VERTICES), halved with connectivity
    "original" (the texels then only carry the signals; pinned vertices keep the detail), rounded up
    to a multiple of 16 and kept within 64..512."""
    w = REFERENCE_WIDTH * np.sqrt(max(int(n_vertices), 1) / REFERENCE_VERTICES)
    w *= 0.5 if connectivity == "original" else 1.0
    return int(min(512, max(64, 16 * np.ceil(w / 16.0))))


# Rest domain "vertices": the bits the encoder picks from the correction threshold t (percent), fitted
# on horse_gallop and elastic_cow at t = 0.3, 0.1, 0.03 (the smallest total of rest members and the
# corrections they cause, evaluation in README.md): weights round(6 + log2(0.3 / t)) and poses
# round(10 + 0.6 log2(0.3 / t)), clamped to the options' ranges; the rest positions' error share of
# t is `skingim.codec.stages.rest.POSITION_SHARE`. Without corrections: 8 and 12 bits.
VERTEX_BITS_REFERENCE = 0.3


def vertex_bits(threshold_pct: float | None) -> tuple[int, int]:
    """(weight bits, pose bits) of rest domain "vertices" for a correction threshold in percent."""
    if threshold_pct is None or not threshold_pct > 0:
        return 8, 12
    octaves = float(np.log2(VERTEX_BITS_REFERENCE / float(threshold_pct)))
    return (int(np.clip(np.rint(6 + octaves), 6, 12)), int(np.clip(np.rint(10 + 0.6 * octaves), 10, 16)))


def range_text(lo: float | None, hi: float | None) -> str:
    """An inclusive range as "[lo, hi]" (-inf / inf where unbounded)."""
    return f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"


@dataclass(frozen=True)
class Option:
    """How an `EncodeSettings` field is presented and checked.

    kind : "int", "float", "percent" (percent of the bbox diagonal), "enum" or "file"
    lo, hi : inclusive range of a number (None: unbounded)
    choices : enum values (or a function returning them)
    off : the CLI / filter value that stands for None (optional numbers only)
    group : options of one group exclude each other on the command line
    advanced : shown in the filter dialog's advanced section
    cli_off : the command line takes the off value too (False: leave the option out instead; the
        MeshLab filter, which cannot leave a parameter out, still takes it)
    auto : the off value means "automatic", and the command line also takes the word ``auto`` for it
    """

    label: str
    help: str
    kind: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | Callable[[], Sequence[str]] = ()
    off: float | None = None
    group: str = ""
    advanced: bool = False
    cli_off: bool = True
    auto: bool = False

    def resolved_choices(self) -> tuple[str, ...]:
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def range_text(self) -> str:
        return range_text(self.lo, self.hi)

    def off_text(self) -> str:
        """What the off value stands for, as the help says it ("0: automatic from the vertex
        count"), or "" for an option without one."""
        if self.off is None:
            return ""
        m = re.search(rf"(?:^|[;(] ?){re.escape(f'{self.off:g}')}: ([^;()]+)", self.help)
        return f"{self.off:g}: {m.group(1).strip()}" if m else f"{self.off:g}: off"


def _opt(default, label: str, help: str, kind: str, lo=None, hi=None, **kw):
    return field(default=default, metadata={"option": Option(label, help, kind, lo, hi, **kw)})


def _codecs() -> tuple[str, ...]:
    return tuple(CODECS)


@dataclass(frozen=True)
class EncodeSettings:
    """The encoder's options (see each field's `Option` for its meaning and range)."""

    width: int | None = _opt(
        None, "Geometry image width",
        "geometry image width W in texels (rest domain gim or connectivity gim only); 0: automatic "
        "from the vertex count (auto_width), or with connectivity gim and a target error the "
        "smallest width that reaches it",
        "int", 32, 1024, off=0)
    bones: int | None = _opt(
        48, "Bones",
        "bones of the skinning decomposition (ignored with a skeleton); 0: automatic, the count that "
        "makes the file smallest at the error bound, searched from 48 on a ladder of counts half an "
        "octave apart, never larger than the 48-bone file, 3 to 11 times the encoding time "
        "(`skingim.codec.stages.bones`, results/bones.md; auto on the command line)",
        "int", 1, 512, off=0, group="skeleton", auto=True)
    skeleton: Any = _opt(
        None, "Skeleton file",
        "skeleton JSON (skingim decompose -o) used instead of decomposing, or a file with a skin "
        "(FBX, glTF, USD) whose weights and bind pose are used, the poses fitted; empty: decompose",
        "file", group="skeleton")
    skinning: str = _opt(
        "auto", "Skinning",
        "skinning of the texels: auto (lbs with the input's own skin or the decomposition, both "
        "linear blend skinning; orcs with a skeleton file), orcs (optimized centers of rotation), "
        "lbs (linear blend), dqs (dual quaternions)", "enum", choices=("auto", "orcs", "lbs", "dqs"))
    codec: str = _opt(DEFAULT_CODEC, "Video codec", "codec of the differential texture (DT) video",
                      "enum", choices=_codecs)
    quality: int | None = _opt(
        None, "Quality",
        "codec quality (crf / qscale, lower is better); -1: the codec's default (svtav1 55) or the "
        "one the target error picks", "int", 0, 63, off=-1, group="quality", advanced=True)
    target_error: float | None = _opt(
        None, "Target error",
        "the error bound: largest error of any output vertex (texel with connectivity gim), percent "
        "of each frame's bbox diagonal, at least 0.001. It replaces the correction threshold "
        "(max_texel_error) and, with a DT video, also picks the cheapest video quality that keeps "
        "it; without a DT video (the default rest domain vertices) it is the same as setting "
        "max_texel_error. With connectivity gim and no width it also picks the width, so that the "
        "output surface and the input stay within it of each other (or says that no width up to "
        "1024 can). Left out (0 in the MeshLab filter): the correction threshold alone",
        "percent", MIN_TARGET_ERROR, 100, off=0, group="quality", cli_off=False)
    connectivity: str = _opt(
        "original", "Connectivity",
        "original: the input's vertices and faces; gim: the geometry image's own mesh, as in the paper",
        "enum", choices=("original", "gim"))
    vertex_order: str = _opt(
        "input", "Vertex order",
        "connectivity original: input (the output keeps the input's vertex numbers, which the file "
        "carries: about 6 bits a vertex) or traversal (the output's vertices are numbered in the order "
        "the rest mesh's coding visits them, as Draco's own output; the numbers are not sent)",
        "enum", choices=("input", "traversal"))
    centers: str = _opt("texture", "ORCS centers",
                        "ORCS centers of rotation: a stored texture, or recomputed by the decoder",
                        "enum", choices=("texture", "recompute"), advanced=True)
    scale_quantile: float = _opt(1.0, "DT scale quantile",
                                 "quantile of |DT| used as each frame's DT scale (1: the maximum, "
                                 "no clipping)", "float", 0.5, 1.0, advanced=True)
    dt: str = _opt("auto", "DT video",
                   "auto: code the stream with and without the DT video and keep the smaller (same "
                   "error bound); on; off: skinning plus corrections", "enum", choices=("auto", "on", "off"))
    rest_domain: str = _opt(
        "auto", "Rest domain",
        "where the rest pose and weights are coded: vertices (connectivity original only: one Draco "
        "mesh of the input's vertices and faces, weights per vertex, no DT video), gim (the geometry "
        "image, skinning maps and vertex map); auto: vertices with connectivity original unless the "
        "DT video is asked for (dt on), else gim",
        "enum", choices=("auto", "vertices", "gim"))
    basis: str = _opt(
        "auto", "Residual basis",
        "rest domain vertices with corrections: principal components of the skinning residual sent "
        "once, a few coefficients per frame; auto: the component count that makes the file smallest "
        "(none when that is smallest); off: corrections only", "enum", choices=("auto", "off"),
        advanced=True)
    basis_components: int | None = _opt(
        None, "Basis components",
        "components of the residual basis when it is on (at most one fewer than the frames it is "
        "fitted on); 0: chosen by size", "int", 1, 256, off=0, advanced=True)
    position_bits: int | None = _opt(
        None, "Position bits",
        "bits of the rest positions in the container; 0: automatic (12 in the geometry image; on the "
        "vertices, from the correction threshold: `vertex_position_bits`)", "int", 8, 16, off=0,
        advanced=True)
    weight_bits: int | None = _opt(
        None, "Weight bits",
        "rest domain vertices: bits of the quantized vertex weights; 0: automatic (from the "
        "correction threshold: `vertex_bits`)", "int", 4, 16, off=0, advanced=True)
    uv_bits: int = _opt(
        12, "UV bits",
        "rest domain vertices: bits of each texture coordinate over its range (Draco); 12 keeps a "
        "coordinate within 1/8192 of its range, a quarter texel of a 2048 texture", "int", 6, 20,
        advanced=True)
    normal_error: float = _opt(
        1.0, "Normal error",
        "largest angle in degrees between an input normal and the decoded one: the normals are "
        "recomputed from the mesh (area-weighted, by a stated rule) where that stays within it, "
        "else carried (Draco octahedral, the fewest bits within it)", "float", 0.01, 90,
        advanced=True)
    map_bits: int | None = _opt(None, "Skinning map bits",
                                "bits of the skinning maps, 8 or 16; 0: 8 when the bones fit",
                                "int", 8, 16, off=0, advanced=True)
    max_texel_error: float | None = _opt(
        0.3, "Correction threshold",
        "the error bound when no target error is given: closed-loop corrections for output vertices "
        "(texels with connectivity gim) whose decoded error exceeds this, percent of the smallest "
        "frame's bbox diagonal (so of each frame's own), at the video quality given by quality; a "
        "target error replaces it; 0: no corrections (no bound)",
        "percent", 0, 100, off=0)
    pose_bits: int | None = _opt(
        None, "Pose bits",
        "bits per quantized rotation-vector component and translation; 0: automatic (12 with the geometry "
        "image; on the vertices, from the correction threshold: `vertex_bits`)", "int", 8, 16, off=0,
        advanced=True)
    weight_threshold: float = _opt(0.0, "Weight threshold",
                                   "texel influences below it are dropped (0: keep 4)", "float", 0.0, 0.5,
                                   advanced=True)
    dt_scale: float | None = _opt(
        None, "Fixed DT scale",
        "one DT scale for every frame and axis, percent of the diagonal (the paper's setting; larger "
        "values are clipped); 0: per frame", "percent", 0, 100, off=0, advanced=True)
    pin_above: float | None = _opt(
        0.5, "Pin above",
        "connectivity original: vertices whose best texel combination misses them by more than this "
        "times the correction threshold become exact seam texels; 0: no pinning",
        "float", 0, 100, off=0, advanced=True)
    decompose_frames: int | None = _opt(
        None, "Decomposition frames",
        "the decomposition fits its weights on at most this many evenly spaced frames; 0: "
        "1.2 million vertex-frames, at least 100 frames", "int", 2, 1_000_000, off=0, advanced=True)

    segment_seconds: float | None = _opt(
        1.0, "Segment seconds",
        "length of the stream's segments, each decodable on its own given the rest package (a player "
        "starts after the first and seeks to any); 0: one segment", "float", 0, 86400, off=0,
        advanced=True)

    def __post_init__(self):
        if isinstance(self.dt, bool):  # the Python API also takes dt=True / False
            object.__setattr__(self, "dt", "on" if self.dt else "off")
        for f in dataclasses.fields(self):  # "auto" for an option whose off value means automatic
            if f.metadata["option"].auto and isinstance(getattr(self, f.name), str) \
                    and getattr(self, f.name).strip().lower() == "auto":
                object.__setattr__(self, f.name, None)
        for f in dataclasses.fields(self):  # None for an option that is never off: its default
            if getattr(self, f.name) is None and f.default is not None:
                if f.metadata["option"].off is None:
                    object.__setattr__(self, f.name, f.default)

    # ---------------------------------------------------------------------------------------------
    @classmethod
    def from_options(cls, **values) -> EncodeSettings:
        """Settings from CLI / filter values: an option's `off` value (or an empty file) means None."""
        out = {}
        for f in dataclasses.fields(cls):
            if f.name not in values:
                continue
            v, opt = values[f.name], f.metadata["option"]
            if (opt.off is not None and v is not None and v == opt.off) or (opt.kind == "file" and v == ""):
                v = None
            out[f.name] = v
        return cls(**out)

    def validate(self) -> EncodeSettings:
        """Check every option against its kind and range; raises SkingimError (one line)."""
        for f in dataclasses.fields(self):
            _check(f.name, getattr(self, f.name), f.metadata["option"])
        qr = CODECS[self.codec].quality_range
        if self.quality is not None and (qr is None or not (qr[0] <= int(self.quality) <= qr[1])):
            what = ("has no quality setting" if qr is None
                    else f"quality {self.quality} outside {qr[0]}..{qr[1]}")
            raise SkingimError(f"codec {self.codec!r}: {what}")
        if self.target_error is not None and self.quality is not None:
            raise SkingimError("give either a quality or a target error, not both")
        if isinstance(self.skeleton, str | os.PathLike) and not os.path.isfile(self.skeleton):
            raise SkingimError(f"{self.skeleton}: no such skeleton file")
        if self.connectivity == "gim" and self.rest_domain == "vertices":
            raise SkingimError("rest domain 'vertices' needs connectivity 'original' (the geometry "
                               "image's own mesh has no input vertices)")
        if self.vertex_order == "traversal" and not self.vertex_domain:
            raise SkingimError("vertex order 'traversal' needs the rest domain 'vertices' (connectivity "
                               "original, no DT video)")
        if self.dt == "on" and self.rest_domain == "vertices":
            raise SkingimError("rest domain 'vertices' has no DT video (the DT is a texel-domain video): "
                               "use dt off / auto, or rest domain gim")
        if self.map_bits not in (None, 8, 16):
            raise SkingimError(f"map bits must be 8 or 16, got {self.map_bits}")
        return self

    # ---------------------------------------------------------------------------------------------
    @property
    def use_dt(self) -> bool | str:
        """The DT setting as the stream stage takes it: True, False or "auto"."""
        return {"auto": "auto", "on": True, "off": False}[self.dt]

    @property
    def threshold_pct(self) -> float | None:
        """The correction threshold in percent: the target error when given, else max_texel_error."""
        return self.target_error if self.target_error is not None else self.max_texel_error

    @property
    def vertex_domain(self) -> bool:
        """True when the rest package is coded on the input's vertices (rest domain "vertices",
        or "auto" with connectivity "original" and the DT video not asked for)."""
        return self.rest_domain == "vertices" or (self.rest_domain == "auto" and self.dt != "on"
                                                  and self.connectivity == "original")

    def gim_position_bits(self) -> int:
        """Bits of the geometry image's rest positions (the given ones, else GIM_POSITION_BITS)."""
        return int(self.position_bits) if self.position_bits is not None else GIM_POSITION_BITS

    def resolved_pose_bits(self, vertex_domain: bool) -> int:
        """Bits of the poses: the given ones, else GIM_POSE_BITS in the geometry image and
        `vertex_bits` on the vertices."""
        if self.pose_bits is not None:
            return int(self.pose_bits)
        return vertex_bits(self.threshold_pct)[1] if vertex_domain else GIM_POSE_BITS

    def resolved_weight_bits(self) -> int:
        """Bits of the vertex weights: the given ones, else `vertex_bits`."""
        return int(self.weight_bits) if self.weight_bits is not None else vertex_bits(self.threshold_pct)[0]

    def default_quality(self) -> int | None:
        return self.quality if self.quality is not None else DEFAULT_QUALITY.get(self.codec)

    def segment_frames(self, fps: float, k: int) -> int:
        """Frames per stream segment: `segment_seconds` of frames at `fps` (at least 1), or all k."""
        if not self.segment_seconds:  # None (the off value 0 from the CLI) or 0 from Python
            return max(int(k), 1)
        return max(1, min(int(k), int(round(float(self.segment_seconds) * float(fps)))))


def _check(name: str, value, opt: Option) -> None:
    flag = name
    if value is None:
        if opt.off is None and opt.kind not in ("file",):
            raise SkingimError(f"{flag}: a value is required")
        return
    if opt.kind == "enum":
        choices = opt.resolved_choices()
        if value not in choices:
            raise SkingimError(f"{flag}: {value!r} is not one of {', '.join(choices)}")
        return
    if opt.kind == "file":
        return
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SkingimError(f"{flag}: {value!r} is not a number")
    if not math.isfinite(float(value)):
        raise SkingimError(f"{flag}: {value} is not a finite number")
    if opt.kind == "int" and int(value) != value:
        raise SkingimError(f"{flag}: {value!r} is not an integer")
    if (opt.lo is not None and value < opt.lo) or (opt.hi is not None and value > opt.hi):
        off = f" ({opt.off_text()})" if opt.off is not None and opt.cli_off and value != opt.off else ""
        raise SkingimError(f"{flag}: {value:g} is out of range {opt.range_text()}{off}")


def options() -> list[tuple[str, Any, Option]]:
    """(name, default, Option) of every encoder option, in declaration order."""
    return [(f.name, f.default, f.metadata["option"]) for f in dataclasses.fields(EncodeSettings)]


# The sections of the options in `skingim encode --help` and `skingim batch --help`, in order: the
# default pipeline's options first, the paper's (geometry image, DT video) after them
SECTIONS = {
    "error bound and quality": ("target_error", "max_texel_error", "quality"),
    "skeleton and skinning": ("bones", "skeleton", "skinning", "decompose_frames", "weight_threshold"),
    "layout (default: the input's vertices and faces, no video)": (
        "connectivity", "rest_domain", "vertex_order", "segment_seconds"),
    "geometry image and DT video (the paper's pipeline: --rest-domain gim, --dt on or --connectivity "
    "gim; not the default)": ("width", "dt", "codec", "centers", "scale_quantile", "dt_scale", "map_bits",
                              "pin_above"),
    "advanced (bits, residual basis, normals)": (
        "basis", "basis_components", "position_bits", "weight_bits", "pose_bits", "uv_bits",
        "normal_error"),
}


def cli_arguments(parser) -> None:
    """Add one argument per option to an argparse parser (the options' off values stand for None),
    in the argument groups of `SECTIONS`."""
    section_of = {name: title for title, names in SECTIONS.items() for name in names}
    sections = {title: parser.add_argument_group(title) for title in SECTIONS}
    order = [name for names in SECTIONS.values() for name in names]
    groups: dict = {}
    for name, default, opt in sorted(options(), key=lambda o: order.index(o[0])):
        target = sections[section_of[name]]
        if opt.group:
            key = (opt.group, section_of[name])
            if key not in groups:
                groups[key] = target.add_mutually_exclusive_group()
            target = groups[key]
        kw: dict = {"default": default, "dest": name}
        shown = "auto" if default is None and opt.off is not None else default
        plain = default is None and (opt.off is None or not opt.cli_off)  # the help says what "left out" is
        help_text = opt.help if plain else f"{opt.help} (default {shown})"
        if opt.kind == "enum":
            kw["choices"] = opt.resolved_choices()
        elif opt.kind == "int" and opt.auto:
            kw["type"], kw["metavar"] = _int_or_auto(opt.off), "N|auto"
        elif opt.kind == "int":
            kw["type"] = int
        elif opt.kind in ("float", "percent"):
            kw["type"] = float
            if opt.kind == "percent":
                kw["metavar"] = "PCT"
        target.add_argument("--" + name.replace("_", "-"), help=help_text.replace("%", "%%"), **kw)


def _int_or_auto(off: float):
    """argparse type of an integer option whose off value means automatic: an integer, or the word
    ``auto`` for the off value."""
    import argparse

    def parse(text: str) -> int:
        if text.strip().lower() == "auto":
            return int(off)
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is neither an integer nor auto") from None

    parse.__name__ = "int_or_auto"
    return parse


def settings_from_args(args) -> EncodeSettings:
    """The settings of a command whose parser `cli_arguments` filled. An option without a
    command-line off value (`Option.cli_off` False: the target error) is refused below its range
    rather than taken as off."""
    values = {name: getattr(args, name) for name, _, _ in options()}
    for name, _, opt in options():
        v = values[name]
        if not opt.cli_off and v is not None and opt.lo is not None and v < opt.lo:
            unit = " % of each frame's bbox diagonal" if opt.kind == "percent" else ""
            default = ("the correction threshold --max-texel-error, default "
                       f"{EncodeSettings().max_texel_error:g} %" if name == "target_error" else "its default")
            raise SkingimError(f"--{name.replace('_', '-')} {v:g}: the smallest accepted value is {opt.lo:g}"
                               f"{unit}; leave the option out for {default}")
    return EncodeSettings.from_options(**values)
