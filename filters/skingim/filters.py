"""The skingim filters, specified once for MeshLab, pymeshlab and the docs.

Each `FilterSpec` gives a filter's pymeshlab name (verb prefix), menu label, MeshLab filter class,
arity, HTML help, typed parameters (`Param`) and the `apply` function that does the work on plain
arrays. The C++ MeshLab plugin (plugins/filter_skingim) holds no filter list of its own: at load time
it calls `_meshlab_specs`, when a dialog or pymeshlab needs parameters `_meshlab_parameters`, and to
run a filter `_meshlab_apply`. `write_docs` renders the same specs as docs/filters.md.

Parameters of type ``percentage`` are lengths in percent of the bounding-box diagonal of the current
layer; MeshLab holds them as absolute values with the range [0, diagonal], so that pymeshlab's
``PercentageValue(p)`` means p percent of the diagonal.

Method: Fusek, Riecicky, Stuchlik, Madaras, "Mesh Animation Compression using Skinning and
Multi-chart Displacement Texture", GRAPP 2021.
"""

from __future__ import annotations

import ctypes
import json
import os
import tempfile
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skingim.codec.settings import range_text
from skingim.errors import SkingimError
from skingim.progress import Progress, null_progress

__all__ = [
    "Context",
    "FILTERS",
    "FilterResult",
    "FilterSpec",
    "Layer",
    "NewLayer",
    "Param",
    "apply_filter",
    "filter_spec",
    "write_docs",
]

CITATION = (
    "Fusek, Riecicky, Stuchlik, Madaras: <i>Mesh Animation Compression using Skinning and Multi-chart "
    "Displacement Texture</i>, GRAPP 2021."
)
# FilterClass names of MeshLab 2025.07 that a plugin may declare (Generic is not accepted).
MESHLAB_CLASSES = (
    "Selection", "Cleaning", "Remeshing", "MeshCreation", "Smoothing", "Quality", "Layer", "Normal",
    "Sampling", "Texture", "PointSet", "Measure", "Polygonal", "Other",
)
ARITIES = ("none", "single", "fixed", "variable")
PARAM_TYPES = ("bool", "int", "float", "percentage", "enum", "string", "file_open", "file_save", "mesh")


# --------------------------------------------------------------------------------------------------
# Spec types
@dataclass(frozen=True)
class LayerInfo:
    """What a parameter default may depend on: one layer of the document (no arrays)."""

    id: int
    name: str
    visible: bool
    current: bool
    n_vertices: int
    n_faces: int
    bbox_diag: float


@dataclass(frozen=True)
class Context:
    """The document a filter's parameters are initialised for (layers in document order)."""

    layers: tuple[LayerInfo, ...] = ()

    @property
    def current(self) -> LayerInfo | None:
        for layer in self.layers:
            if layer.current:
                return layer
        return self.layers[0] if self.layers else None

    @property
    def diag(self) -> float:
        """Bounding-box diagonal of the current layer (1 for an empty document)."""
        cur = self.current
        return cur.bbox_diag if cur is not None and cur.bbox_diag > 0 else 1.0


@dataclass(frozen=True)
class Param:
    """A typed filter parameter.

    name : snake_case (the pymeshlab keyword)
    type : one of PARAM_TYPES; ``enum`` values are the strings of ``choices`` (MeshLab passes the index),
        ``mesh`` values are layer ids, ``percentage`` values are percent of the bbox diagonal
    default : the value, or a function of the `Context` returning it
    label, tooltip : dialog texts
    min, max : inclusive range for int, float and percentage (None = unbounded)
    choices : enum values, or a function returning them (evaluated at plugin load)
    ext : file filter for file_open / file_save (e.g. ``*.sgim``)
    advanced : shown in the dialog's advanced section
    """

    name: str
    type: str
    default: Any
    label: str
    tooltip: str
    min: float | None = None
    max: float | None = None
    choices: Sequence[str] | Callable[[], Sequence[str]] = ()
    ext: str = ""
    advanced: bool = False

    def resolved_choices(self) -> tuple[str, ...]:
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def resolved_default(self, ctx: Context) -> Any:
        return self.default(ctx) if callable(self.default) else self.default

    def range_text(self) -> str:
        return "" if self.min is None and self.max is None else range_text(self.min, self.max)

    def validate(self, value: Any) -> Any:
        """Check a value given by the user; returns it normalized, raises SkingimError."""
        t = self.type
        if t == "bool":
            return bool(value)
        if t == "enum":
            choices = self.resolved_choices()
            if isinstance(value, str):
                if value not in choices:
                    raise SkingimError(f"{self.name}: {value!r} is not one of {list(choices)}")
                return value
            idx = int(value)
            if not 0 <= idx < len(choices):
                raise SkingimError(f"{self.name}: index {idx} is not one of 0..{len(choices) - 1} "
                                   f"({', '.join(choices)})")
            return choices[idx]
        if t in ("string", "file_open", "file_save"):
            return str(value)
        if t == "mesh":
            return int(value)
        v = int(value) if t == "int" else float(value)
        if t == "float" or t == "percentage":
            if not np.isfinite(v):
                raise SkingimError(f"{self.name}: {v} is not a finite number")
        unit = " %" if t == "percentage" else ""
        if (self.min is not None and v < self.min) or (self.max is not None and v > self.max):
            raise SkingimError(f"{self.name}: {v:g}{unit} is out of range {self.range_text()}{unit}")
        return v


@dataclass
class Layer:
    """One mesh layer given to a filter: V (n,3) float64, F (m,3) int64."""

    id: int
    name: str
    V: np.ndarray
    F: np.ndarray
    visible: bool = True
    current: bool = False


@dataclass
class NewLayer:
    """A mesh layer a filter adds to the document: V (n,3) float64, F (m,3) int64, and optionally
    per-vertex UVs (n,2) (glTF convention, v down) with one texture image (name, file bytes)."""

    name: str
    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    texture: tuple[str, bytes] | None = None


@dataclass
class FilterResult:
    """What a filter returns: output values (pymeshlab's returned dict), new layers, log lines."""

    values: dict = field(default_factory=dict)
    layers: list[NewLayer] = field(default_factory=list)
    log: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FilterSpec:
    """One filter. ``apply(layers, params, progress) -> FilterResult`` gets validated params."""

    name: str
    label: str
    meshlab_class: str
    arity: str
    info: str
    params: tuple[Param, ...]
    apply: Callable[[list[Layer], dict, Progress], FilterResult]
    returns: tuple[tuple[str, str], ...] = ()  # (key, description) of the output values, for the docs


# --------------------------------------------------------------------------------------------------
# Helpers shared by the filters
def _current(layers: list[Layer]) -> Layer:
    if not layers:
        raise SkingimError("the document has no mesh layer")
    for layer in layers:
        if layer.current:
            return layer
    return layers[0]


def _need_faces(layer: Layer) -> None:
    if len(layer.F) == 0:
        raise SkingimError(f"layer {layer.id} '{layer.name}' has no faces (a triangle mesh is needed)")


def _bbox_diag(V: np.ndarray) -> float:
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) if len(V) else 0.0


def _frames_of(layers: Sequence[Layer], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Stack layers as frames P (k,n,3); all must share vertex count and faces (names the first that
    does not)."""
    if not layers:
        raise SkingimError(f"{what}: no layers")
    ref = layers[0]
    _need_faces(ref)
    for layer in layers[1:]:
        if len(layer.V) != len(ref.V):
            raise SkingimError(
                f"{what}: layer {layer.id} '{layer.name}' has {len(layer.V)} vertices but layer {ref.id} "
                f"'{ref.name}' has {len(ref.V)}; all frames must share vertex count and faces")
        if layer.F.shape != ref.F.shape or not np.array_equal(layer.F, ref.F):
            raise SkingimError(
                f"{what}: layer {layer.id} '{layer.name}' has faces different from layer {ref.id} "
                f"'{ref.name}'; all frames must share vertex count and faces")
    return np.stack([layer.V for layer in layers]), ref.F


def _codec_width(ctx: Context) -> int:
    """The encoder's automatic width (connectivity original) for the current layer."""
    from skingim.codec.settings import REFERENCE_VERTICES, auto_width

    cur = ctx.current
    return auto_width(cur.n_vertices if cur is not None and cur.n_vertices > 0 else REFERENCE_VERTICES,
                      "original")


def _pow2_width(ctx: Context) -> int:
    """A geometry-image width with about two texels per vertex in the chart area (32 to 1024)."""
    cur = ctx.current
    n = cur.n_vertices if cur is not None else 0
    if n <= 0:
        return 256
    return int(np.clip(2 ** np.round(np.log2(np.sqrt(2.0 * n))), 32, 1024))


# --------------------------------------------------------------------------------------------------
# generate_skingim_geometry_image
def _apply_gim(layers: list[Layer], p: dict, progress: Progress) -> FilterResult:
    from skingim.gim import generate_gim
    from skingim.metrics import hausdorff

    src = _current(layers)
    _need_faces(src)
    gi = generate_gim(src.V, src.F, width=p["width"], progress=progress)
    V2, F2 = gi.reconstruct()
    folder = p["output_folder"].strip()
    if folder:
        sizes = gi.save(folder)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            sizes = gi.save(tmp)
    if hasattr(gi, "report"):
        rep = gi.report(src.V, src.F)
        h_mean, h_max = rep["hausdorff_mean_pct"], rep["hausdorff_max_pct"]
    else:
        h = hausdorff(src.V, src.F, V2, F2)
        h_mean, h_max = h["mean_pct"], h["max_pct"]
    values = {
        "width": int(gi.width),
        "height": int(gi.height),
        "charts": int(gi.charts),
        "l2_stretch": float(gi.l2_stretch),
        "bytes": int(sum(sizes.values())),
        "hausdorff_mean_pct": float(h_mean),
        "hausdorff_max_pct": float(h_max),
        "vertices": int(len(V2)),
        "faces": int(len(F2)),
    }
    log = [f"skingim geometry image {gi.width}x{gi.height}, {gi.charts} charts, "
           f"{values['bytes']} bytes, Hausdorff mean {h_mean:.4f} % max {h_max:.4f} % of the bbox diagonal"]
    if folder:
        log.append(f"saved to {folder}")
    return FilterResult(values, [NewLayer(f"{src.name} gim", V2, F2)], log)


# --------------------------------------------------------------------------------------------------
# apply_skingim_encode
_PARAM_TYPES = {"int": "int", "float": "float", "percent": "percentage", "enum": "enum", "file": "file_open"}


def _encode_params() -> tuple[Param, ...]:
    """The encode filter's parameters: one per `EncodeSettings` field (an option's `off` value stands
    for None, the width defaults to the encoder's automatic width for the current layer)."""
    from skingim.codec.settings import options

    out = []
    for name, default, opt in options():
        if opt.kind == "enum":
            value = opt.resolved_choices().index(default)
        elif name == "width":
            value = _codec_width
        elif default is None:
            value = "" if opt.kind == "file" else opt.off
        else:
            value = default
        lo = opt.lo if opt.off is None or opt.lo is None else min(opt.lo, opt.off)
        tip = opt.help[:1].upper() + opt.help[1:] + "."
        out.append(Param(name, _PARAM_TYPES[opt.kind], value, opt.label, tip, lo, opt.hi, choices=opt.choices,
                         ext="*.json" if opt.kind == "file" else "", advanced=opt.advanced))
    return tuple(out)


def _apply_encode(layers: list[Layer], p: dict, progress: Progress) -> FilterResult:
    frames = [layer for layer in layers if layer.visible]
    if len(frames) < 1:
        raise SkingimError("apply_skingim_encode: no visible layer to encode")
    P, F = _frames_of(frames, "apply_skingim_encode")
    out = p["output_path"].strip()
    if not out:
        raise SkingimError("output_path: give the .sgim file to write")

    from skingim.animation import Animation
    from skingim.codec.encoder import encode_animation
    from skingim.codec.settings import EncodeSettings, options

    settings = EncodeSettings.from_options(**{name: p[name] for name, _, _ in options()})
    summary = encode_animation(Animation(P, F, p["fps"]), out, settings.validate(), progress=progress)
    values = {**summary, "path": out}
    return FilterResult(values, [], [f"skingim: encoded {len(frames)} layers as frames into {out} "
                                     f"(bbox diagonal {_bbox_diag(P.reshape(-1, 3)):g})"])


# --------------------------------------------------------------------------------------------------
# apply_skingim_decode
def _apply_decode(layers: list[Layer], p: dict, progress: Progress) -> FilterResult:
    path = p["input_path"].strip()
    if not path or not Path(path).is_file():
        raise SkingimError(f"input_path: no such file {path!r}")

    from skingim.codec.decoder import Decoder

    dec = Decoder(path)
    start, stop = p["frame_start"], p["frame_stop"]
    F = np.asarray(dec.faces, dtype=np.int64)
    new = []
    stem = Path(path).stem
    total = max(1, (dec.n_frames if stop < 0 else stop) - start)
    uv, texture = _layer_surface(dec.surface)
    for k, V in enumerate(dec.frames(start, None if stop < 0 else stop)):
        new.append(NewLayer(f"{stem} frame {start + k:04d}", np.asarray(V, dtype=np.float64), F, uv, texture))
        progress(k + 1, total, "decoding")
    if not new:
        raise SkingimError(f"frame range [{start}, {stop}) of {path} is empty")
    return FilterResult({"frames": len(new), "vertices": int(len(new[0].V)), "faces": int(len(F))}, new,
                        [f"skingim: decoded {len(new)} frames of {path}"])


def _rgba(data: bytes) -> np.ndarray | None:
    """An image file's bytes -> (h,w,4) uint8 RGBA, rows top first (None when OpenCV cannot read it)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255).round().astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    code = cv2.COLOR_BGRA2RGBA if img.shape[2] == 4 else cv2.COLOR_BGR2RGBA
    return np.ascontiguousarray(cv2.cvtColor(img, code))


def _layer_surface(sf) -> tuple[np.ndarray | None, tuple[str, bytes] | None]:
    """The UV set 0 and the base colour texture of the first textured material of a decoded surface
    (a MeshLab layer holds one texture per vertex UV here)."""
    from skingim.codec.surface import base_color_image, image_file_name

    if sf is None or not sf.uv:
        return None, None
    for mat in sf.materials:
        src = base_color_image(sf, mat)
        if src is not None:
            mime, data = sf.images[src]
            return sf.uv[0], (image_file_name(src, mime), bytes(data))
    return sf.uv[0], None


# --------------------------------------------------------------------------------------------------
# get_skingim_reconstruction_error
def _layer_by_id(layers: list[Layer], lid: int, what: str) -> int:
    for pos, layer in enumerate(layers):
        if layer.id == lid:
            return pos
    raise SkingimError(f"{what}: no layer with id {lid}")


def _apply_error(layers: list[Layer], p: dict, progress: Progress) -> FilterResult:
    from skingim.metrics import HausdorffEvaluator

    r0 = _layer_by_id(layers, p["reference_mesh"], "reference_mesh")
    t0 = _layer_by_id(layers, p["test_mesh"], "test_mesh")
    k = p["frames"]
    if k <= 0:
        k = min(len(layers) - r0, len(layers) - t0) if r0 != t0 else 1
        if r0 < t0:
            k = min(k, t0 - r0)
        elif t0 < r0:
            k = min(k, r0 - t0)
    if r0 + k > len(layers) or t0 + k > len(layers):
        raise SkingimError(f"frames: {k} frames from layers at positions {r0} and {t0} run past the "
                           f"last of the {len(layers)} layers")
    ev = HausdorffEvaluator(p["samples"] if p["samples"] > 0 else None)
    rows = []
    for f in range(k):
        ref, test = layers[r0 + f], layers[t0 + f]
        _need_faces(ref)
        _need_faces(test)
        ev.set_reference(ref.V, ref.F)
        rows.append(ev.compare(test.V, test.F))
        progress(f + 1, k, "hausdorff")
    mean = [float(r["mean_pct"]) for r in rows]
    mx = [float(r["max_pct"]) for r in rows]
    rms = [float(r["rms_pct"]) for r in rows]
    values = {
        "frames": k,
        "mean_pct": mean,
        "max_pct": mx,
        "rms_pct": rms,
        "avg_mean_pct": float(np.mean(mean)),
        "avg_max_pct": float(np.mean(mx)),
        "avg_rms_pct": float(np.mean(rms)),
        "max_max_pct": float(np.max(mx)),
    }
    msg = (f"skingim: Hausdorff over {k} frames: mean {values['avg_mean_pct']:.4f} %, "
           f"max {values['max_max_pct']:.4f} % of the bbox diagonal")
    return FilterResult(values, [], [msg])


def _default_test_layer(ctx: Context) -> int:
    n = len(ctx.layers)
    return ctx.layers[n // 2].id if n >= 2 else (ctx.layers[0].id if n else 0)


# --------------------------------------------------------------------------------------------------
FILTERS: tuple[FilterSpec, ...] = (
    FilterSpec(
        name="generate_skingim_geometry_image",
        label="Skingim: Multi-chart Geometry Image",
        meshlab_class="Remeshing",
        arity="single",
        info=(
            "Cuts the current mesh into charts, packs them into one square-ish image and resamples the "
            "surface on the texel grid (a multi-chart geometry image with 16-bit positions). Adds the "
            "mesh rebuilt from the image alone as a new layer and returns its size, number of charts, "
            "L2 stretch, file size and symmetric Hausdorff error (percent of the bounding-box diagonal)."
            f"<br>This is the connectivity stage of {CITATION}"
        ),
        params=(
            Param("width", "int", _pow2_width, "Image width",
                  "Width of the geometry image in texels (its level of detail); the height follows from "
                  "the chart packing. Default: a power of two near sqrt(2 n) for n vertices.", 32, 1024),
            Param("output_folder", "string", "", "Output folder",
                  "Folder to write gim.json and gim.png into; empty: do not save (sizes are still "
                  "measured)."),
        ),
        apply=_apply_gim,
        returns=(("width, height", "image size in texels"), ("charts", "number of charts"),
                 ("l2_stretch", "atlas L2 stretch (1 is ideal)"), ("bytes", "bytes of the saved files"),
                 ("hausdorff_mean_pct, hausdorff_max_pct", "symmetric Hausdorff error, % of bbox diagonal"),
                 ("vertices, faces", "size of the rebuilt mesh")),
    ),
    FilterSpec(
        name="apply_skingim_encode",
        label="Skingim: Encode Animation from Visible Layers",
        meshlab_class="Other",
        arity="variable",
        info=(
            "Encodes the visible layers, in layer order, as the frames of one animation into a .sgim "
            "file: a skinning decomposition (bones, weights, per-frame transforms) plus a video of "
            "per-frame differential geometry images. All visible layers must share vertex count and "
            f"faces. Returns the encoder's summary.<br>Method of {CITATION}"
        ),
        params=(
            Param("output_path", "file_save",
                  lambda ctx: f"{ctx.current.name if ctx.current else 'animation'}.sgim",
                  "Output file", "The .sgim file to write.", ext="*.sgim"),
            Param("fps", "float", 30.0, "Frames per second", "Playback rate stored in the file.", 1e-3, 1000),
            *_encode_params(),
        ),
        apply=_apply_encode,
        returns=(("(encoder summary)", "bytes, bpvf, errors, timings: see skingim.codec.encoder"),),
    ),
    FilterSpec(
        name="apply_skingim_decode",
        label="Skingim: Decode Animation into Layers",
        meshlab_class="MeshCreation",
        arity="none",
        info=(
            "Decodes a .sgim file into new layers, one per frame of the range [frame_start, "
            f"frame_stop).<br>Decoder of {CITATION}"
        ),
        params=(
            Param("input_path", "file_open", "", "Input file", "The .sgim file to read.", ext="*.sgim"),
            Param("frame_start", "int", 0, "First frame", "Index of the first frame to decode.", 0, None),
            Param("frame_stop", "int", -1, "Stop frame",
                  "Index after the last frame to decode; -1: to the end.", -1, None),
        ),
        apply=_apply_decode,
        returns=(("frames", "layers added"), ("vertices, faces", "size of each frame")),
    ),
    FilterSpec(
        name="get_skingim_reconstruction_error",
        label="Skingim: Reconstruction Error between Layer Sequences",
        meshlab_class="Measure",
        arity="fixed",
        info=(
            "Per-frame symmetric Hausdorff distance between two runs of layers: frame f compares the "
            "layer f places after the reference layer with the one f places after the test layer (in "
            "document order). Errors are percent of each reference frame's bounding-box diagonal; "
            "mean and RMS pool the samples of both directions. Returns per-frame lists and their "
            f"averages.<br>Error measure used by {CITATION}"
        ),
        params=(
            Param("reference_mesh", "mesh", lambda ctx: ctx.layers[0].id if ctx.layers else 0,
                  "Reference first frame", "First layer of the reference sequence."),
            Param("test_mesh", "mesh", _default_test_layer, "Test first frame",
                  "First layer of the sequence to measure."),
            Param("frames", "int", 0, "Frames",
                  "Number of frames to compare; 0: as many as fit before the other sequence starts.",
                  0, None),
            Param("samples", "int", 0, "Samples",
                  "Hausdorff samples per direction; 0: skingim.metrics default.", 0, None, advanced=True),
        ),
        apply=_apply_error,
        returns=(("mean_pct, max_pct, rms_pct", "per-frame lists"),
                 ("avg_mean_pct, avg_max_pct, avg_rms_pct, max_max_pct", "over frames"),
                 ("frames", "frames compared")),
    ),
)


def filter_spec(name: str) -> FilterSpec:
    """The spec of the filter called ``name``; raises SkingimError naming the known filters."""
    for spec in FILTERS:
        if spec.name == name:
            return spec
    raise SkingimError(f"unknown skingim filter {name!r}; known: {', '.join(s.name for s in FILTERS)}")


def _context_of(layers: Sequence[Layer]) -> Context:
    return Context(tuple(
        LayerInfo(layer.id, layer.name, layer.visible, layer.current, len(layer.V), len(layer.F),
                  _bbox_diag(np.asarray(layer.V))) for layer in layers))


def _validated(spec: FilterSpec, ctx: Context, given: dict) -> dict:
    known = {p.name: p for p in spec.params}
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise SkingimError(f"{spec.name}: unknown parameter(s) {', '.join(unknown)}; "
                           f"expected {', '.join(known)}")
    out = {}
    for p in spec.params:
        value = given[p.name] if p.name in given else p.resolved_default(ctx)
        out[p.name] = p.validate(value)
    return out


def apply_filter(name: str, layers: Sequence[Layer], progress: Progress | None = None,
                 **params) -> FilterResult:
    """Run a skingim filter in Python on explicit layers (what the MeshLab plugin does).

    Parameters
    ----------
    name : filter name (see FILTERS)
    layers : the document's layers in order; the one with ``current=True`` (else the first) is current
    progress : callback progress(done, total, message)
    **params : parameter values; enum values as strings or indices, percentages in percent

    Returns
    -------
    FilterResult with output values, new layers and log lines.
    """
    spec = filter_spec(name)
    layers = [Layer(lay.id, lay.name, np.asarray(lay.V, dtype=np.float64), np.asarray(lay.F, dtype=np.int64),
                    lay.visible, lay.current) for lay in layers]
    p = _validated(spec, _context_of(layers), params)
    return spec.apply(layers, p, progress or null_progress)


# --------------------------------------------------------------------------------------------------
# Bridge called by the C++ plugin (python_bridge.cpp). Each returns (json text, bytes); errors come
# back as {"error": message} so MeshLab shows the message, not a traceback.
def _error_reply(exc: BaseException) -> tuple[str, bytes]:
    if isinstance(exc, SkingimError):
        msg = str(exc)
    elif isinstance(exc, ModuleNotFoundError) and (exc.name or "").startswith("skingim"):
        msg = f"this filter needs {exc.name}, which this installation of skingim does not have"
    else:
        msg = f"{type(exc).__name__}: {exc}\n" + "".join(traceback.format_exception(exc)[-3:])
    return json.dumps({"error": msg}), b""


def _meshlab_specs() -> tuple[str, bytes]:
    try:
        return json.dumps({"filters": [
            {"name": s.name, "label": s.label, "meshlab_class": s.meshlab_class, "arity": s.arity,
             "info": s.info} for s in FILTERS]}), b""
    except Exception as exc:  # noqa: BLE001 - reported to MeshLab
        return _error_reply(exc)


def _ctx_from_json(obj: dict) -> Context:
    return Context(tuple(
        LayerInfo(int(o["id"]), str(o["name"]), bool(o["visible"]), bool(o["current"]), int(o["n_vertices"]),
                  int(o["n_faces"]), float(o["bbox_diag"])) for o in obj.get("layers", [])))


def _meshlab_param(p: Param, ctx: Context) -> dict:
    tip = p.tooltip + (f" Range {p.range_text()}." if p.range_text() else "")
    d = {"name": p.name, "type": p.type, "label": p.label, "tooltip": tip, "advanced": p.advanced}
    default = p.resolved_default(ctx)
    if p.type == "percentage":
        d["default"] = default * ctx.diag / 100.0
        d["min"], d["max"] = 0.0, ctx.diag
        d["tooltip"] = tip + " Percent of the bounding-box diagonal."
    elif p.type == "enum":
        choices = p.resolved_choices()
        d["choices"] = list(choices)
        d["default"] = choices.index(default) if isinstance(default, str) else int(default)
    else:
        d["default"] = default
    if p.type in ("file_open", "file_save"):
        d["ext"] = p.ext
    return d


def _meshlab_parameters(name: str, ctx_json: str) -> tuple[str, bytes]:
    try:
        ctx = _ctx_from_json(json.loads(ctx_json))
        return json.dumps({"parameters": [_meshlab_param(p, ctx) for p in filter_spec(name).params]}), b""
    except Exception as exc:  # noqa: BLE001 - reported to MeshLab
        return _error_reply(exc)


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_bool, ctypes.c_int, ctypes.c_char_p)


def _meshlab_progress(address: int) -> Progress:
    """vcg::CallBackPos (bool(int percent, const char*)) at ``address`` as a progress callback."""
    if address == 0:
        return null_progress
    cb = _CALLBACK(address)

    def progress(done: int, total: int, message: str = "") -> None:
        pct = int(100 * done / total) if total > 0 else 0
        cb(max(0, min(100, pct)), (message or "skingim").encode("utf-8", "replace"))

    return progress


def _array_at(address: int, shape: tuple[int, int], ctype) -> np.ndarray:
    count = shape[0] * shape[1]
    if count == 0:
        return np.zeros(shape)
    buf = (ctype * count).from_address(address)
    return np.ctypeslib.as_array(buf).reshape(shape).copy()


def _flat_values(values: dict, prefix: str = "") -> list[list]:
    """Output dict -> [key, kind, value] triples (nested dicts flattened with '_')."""
    out = []
    for key, v in values.items():
        k = f"{prefix}{key}"
        if isinstance(v, dict):
            out += _flat_values(v, k + "_")
        elif isinstance(v, bool | np.bool_):
            out.append([k, "bool", bool(v)])
        elif isinstance(v, int | np.integer):
            out.append([k, "int", int(v)])
        elif isinstance(v, float | np.floating):
            out.append([k, "float", float(v)])
        elif isinstance(v, str | os.PathLike):
            out.append([k, "str", str(v)])
        elif isinstance(v, list | tuple | np.ndarray):
            a = np.asarray(v)
            if a.dtype.kind in "biuf" and a.ndim == 1:
                out.append([k, "vector", [float(x) for x in a]])
            else:
                out.append([k, "str", json.dumps(np.asarray(v).tolist())])
        elif v is None:
            continue
        else:
            out.append([k, "str", str(v)])
    return out


def _meshlab_apply(name: str, request_json: str) -> tuple[str, bytes]:
    try:
        req = json.loads(request_json)
        spec = filter_spec(name)
        layers = []
        for o in req["layers"]:
            n, m = int(o["n_vertices"]), int(o["n_faces"])
            V = _array_at(int(o["v_addr"]), (n, 3), ctypes.c_double).astype(np.float64)
            F = _array_at(int(o["f_addr"]), (m, 3), ctypes.c_int32).astype(np.int64)
            layers.append(Layer(int(o["id"]), str(o["name"]), V, F, bool(o["visible"]), bool(o["current"])))
        ctx = _context_of(layers)
        given = dict(req["params"])
        for p in spec.params:  # MeshLab holds percentages as absolute lengths
            if p.type == "percentage" and p.name in given:
                given[p.name] = float(given[p.name]) * 100.0 / ctx.diag
        params = _validated(spec, ctx, given)
        result = spec.apply(layers, params, _meshlab_progress(int(req.get("progress", 0))))
        blob = bytearray()
        new = []
        for lay in result.layers:
            V = np.ascontiguousarray(lay.V, dtype="<f8")
            F = np.ascontiguousarray(lay.F, dtype="<i4")
            if F.size and (F.min() < 0 or F.max() >= len(V)):
                raise SkingimError(f"new layer '{lay.name}': face index out of range")
            entry = {"name": lay.name, "n_vertices": len(V), "n_faces": len(F), "v_offset": len(blob)}
            blob += V.tobytes()
            entry["f_offset"] = len(blob)
            blob += F.tobytes()
            if lay.uv is not None:
                entry["uv_offset"] = len(blob)
                blob += np.ascontiguousarray(lay.uv, dtype="<f8").reshape(len(V), 2).tobytes()
            if lay.texture is not None:
                rgba = _rgba(lay.texture[1])
                if rgba is not None:
                    entry.update(texture_name=lay.texture[0], texture_offset=len(blob),
                                 texture_width=int(rgba.shape[1]), texture_height=int(rgba.shape[0]))
                    blob += rgba.tobytes()
            new.append(entry)
        reply = {"values": _flat_values(result.values), "layers": new, "log": result.log}
        return json.dumps(reply), bytes(blob)
    except Exception as exc:  # noqa: BLE001 - reported to MeshLab as an MLException
        return _error_reply(exc)


# --------------------------------------------------------------------------------------------------
def _doc_default(p: Param) -> str:
    if callable(p.default):
        doc = {"_pow2_width": "power of two near sqrt(2 n), n = vertices of the current mesh",
               "_codec_width": "the encoder's auto_width for the current mesh",
               "_default_test_layer": "the layer in the middle of the document"}.get(
                   getattr(p.default, "__name__", ""), "depends on the document")
        return f"*{doc}*"
    if p.type == "enum":
        ch = p.resolved_choices()
        return f"`{ch[p.default] if isinstance(p.default, int) and ch else p.default}`"
    if p.type == "percentage":
        return f"`{p.default:g}` %"
    return f"`{p.default!r}`" if isinstance(p.default, str) else f"`{p.default}`"


def _doc_type(p: Param) -> str:
    if p.type == "enum":
        return "enum: " + " / ".join(f"`{c}`" for c in p.resolved_choices())
    if p.type == "percentage":
        return "percentage of bbox diagonal (`pymeshlab.PercentageValue`)"
    if p.type == "mesh":
        return "mesh layer id"
    return {"file_open": "input file name", "file_save": "output file name"}.get(p.type, p.type)


def docs_markdown() -> str:
    """The filter list page (docs/filters.md) as Markdown, generated from FILTERS."""
    lines = [
        "# skingim filters",
        "",
        "<!-- Generated by skingim.filters.write_docs from skingim/filters.py; do not edit. -->",
        "",
        "The MeshLab plugins `libfilter_skingim_float.so` (MeshLab 2025.07) and",
        "`libfilter_skingim_double.so` (2025.07d and pymeshlab), both built by `make plugin`, add these",
        "filters to MeshLab's filter menu and, after `import skingim`, to `pymeshlab.MeshSet`. Method: "
        + CITATION.replace("<i>", "*").replace("</i>", "*"),
        "",
        "| filter | MeshLab menu entry | class | layers |",
        "|---|---|---|---|",
    ]
    arity = {"none": "none needed", "single": "current", "fixed": "chosen layers",
             "variable": "visible layers"}
    for s in FILTERS:
        lines.append(f"| [`{s.name}`](#{s.name}) | {s.label} | {s.meshlab_class} | {arity[s.arity]} |")
    for s in FILTERS:
        info = s.info.replace("<br>", "\n\n").replace("<i>", "*").replace("</i>", "*")
        lines += ["", f"## {s.name}", "", f"MeshLab: **{s.label}** (class {s.meshlab_class})", "", info, "",
                  "| parameter | type | default | range | description |", "|---|---|---|---|---|"]
        for p in s.params:
            lines.append(f"| `{p.name}` | {_doc_type(p)} | {_doc_default(p)} | {p.range_text()} | "
                         f"**{p.label}**: {p.tooltip} |")
        if s.returns:
            lines += ["", "Returns: " + "; ".join(f"`{k}` ({d})" for k, d in s.returns) + "."]
        args = ", ".join(f"{p.name}=..." for p in s.params[:2])
        lines += ["", "```python", f"out = ms.{s.name}({args})", "```"]
    return "\n".join(lines) + "\n"


def write_docs(path: str | os.PathLike = "docs/filters.md") -> Path:
    """Write the filter list page generated from FILTERS; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(docs_markdown(), encoding="utf-8")
    return p
