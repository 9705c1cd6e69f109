"""Encoder: mesh animation -> `.sgim` (skinning + differential texture video).

`encode_animation` validates the settings, runs the stages - `stages.skeleton` (read or fit the
skeleton), `stages.rest` (the rest mesh and weights on the input's vertices, or the geometry image,
skinning maps, centers and vertex map), `stages.basis` (rest domain "vertices": the residual basis,
fitted on sampled segments, when it makes the file smaller) and `stages.stream` (poses, basis
coefficients, DT video, corrections) - and writes the manifest and the members into a container
(`skingim.container`, written atomically). The members' byte layouts are in the member modules of
`skingim.codec`; the manifest in `skingim.codec.manifest`.

Memory does not grow with the frame count: the stream stage reads the frames one segment at a time
(from an array, or from the `FrameSource` of `load_animation(..., lazy=True)`), the decomposition
fits its weights on sampled frames and every frame's transforms in its segment. `encode_stream`
takes the frames from any iterable (a simulation, a capture) whose length is not known in advance:
the rest package (and the residual basis) is fixed from its first frames, or from a given skeleton
and rest pose.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from skingim.animation import Animation
from skingim.codec.manifest import Corrections, Manifest, Original, Skeleton, Video, segment_member
from skingim.codec.scales import encode_scales
from skingim.codec.settings import EncodeSettings
from skingim.codec.stages.basis import train_basis
from skingim.codec.stages.rest import GimRest, RestStage, VertexRest, quantization_box, rest_stage
from skingim.codec.stages.skeleton import SkeletonStage, skeleton_stage
from skingim.codec.stages.stream import COMMON_POSE_KEYS, StreamStage, segment_bounds, stream_stage
from skingim.codec.vertex_order import renumber_stage, traversal_order
from skingim.container import ContainerReader, ContainerWriter
from skingim.errors import SkingimError
from skingim.io.frames import frame_blocks
from skingim.metrics import bpvf, ply_frame_bytes, stream_kBps
from skingim.progress import null_progress

__all__ = ["COMMON_POSE_KEYS", "STREAM_FIRST_FRAMES", "encode_animation", "encode_stream", "rate_summary",
           "segment_header"]

STREAM_FIRST_FRAMES = 100  # encode_stream: frames the rest package and the decomposition are fitted on


def one_thread(fn):
    """Run `fn` with BLAS and OpenMP pools limited to one thread.

    A multi-threaded BLAS splits some reductions (gemv, dot, the LAPACK factorizations built on
    them) by its thread count, so the decomposition's weights and poses, and with them the file,
    changed with the thread count (a 162-vertex sphere: 6,314 bytes on one thread, 6,328 on two) and
    with the runner (Dask workers start with one BLAS thread). On one thread the bytes are the same
    under any thread setting; on 2 cores it was also faster (horse_gallop 39 s against 70 s).
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1):
            return fn(*args, **kwargs)

    return wrapper


@one_thread
def encode_animation(anim: Animation, out_path, settings: EncodeSettings | None = None, progress=None, *,
                     decompose_params=None, **options) -> dict:
    """Encode an animation into a `.sgim` file.

    Parameters
    ----------
    anim : Animation, P (k,n,3), F (m,3)
    out_path : output file (written atomically)
    settings : EncodeSettings (default: the defaults); keyword `options` override its fields
    progress : callback progress(done, total, message)
    decompose_params : skingim.decompose.DecomposeParams overriding the settings' bones

    Returns
    -------
    dict summary (the CLI's JSON keys; see `rate_summary`)
    """
    from skingim.io import check_animation

    s = dataclasses.replace(settings or EncodeSettings(), **options).validate()
    report = progress or null_progress
    _check_output(Path(out_path))
    check_animation(anim)  # the checks of every entry point; messages name anim.source
    return _encode(anim, Path(out_path), s, report, decompose_params, lambda per: frame_blocks(anim.P, per),
                   _fps(anim), anim.n_frames)


def _encode(anim: Animation, out_path: Path, s: EncodeSettings, report, decompose_params, blocks,
            fps: float, k_total: int | None, open_ended: bool = False) -> dict:
    """`_pipeline`, with the bone count searched first when it is automatic (``bones`` None) and
    the encoder decomposes (no skeleton given or in the input, no `decompose_params`)."""
    if s.bones is not None or decompose_params is not None or s.skeleton is not None \
            or anim.skeleton is not None:
        return _pipeline(anim, out_path, s, report, decompose_params, blocks, fps, k_total, open_ended)
    return _bone_search(anim, out_path, s, report, blocks, fps, k_total, open_ended)


def _bone_search(anim: Animation, out_path: Path, s: EncodeSettings, report, blocks, fps: float,
                 k_total: int | None, open_ended: bool) -> dict:
    """Bones "auto": `skingim.codec.stages.bones.search_bones` over the ladder of counts, every
    candidate a whole encode into a hidden temporary folder beside `out_path` (removed at the end).

    The candidates are encoded from the frames in `anim` (open-ended input: the first frames, after
    which the stream is encoded once more, at the chosen count and decomposition); otherwise the
    smallest candidate file is the output (moved into place)."""
    import os
    import shutil
    import tempfile

    from skingim.codec.maps import max_bones
    from skingim.codec.settings import options
    from skingim.codec.stages.bones import (
        QUICK_INIT_ITERATIONS,
        QUICK_ITERATIONS,
        START,
        ladder,
        search_bones,
    )
    from skingim.decompose import DecomposeParams

    t0 = time.perf_counter()
    n = anim.n_vertices
    # the geometry image's skinning maps hold max_bones(8) bones at 8 bits; the vertex domain's weights
    # any count the option allows
    hi = int(next(opt.hi for name, _, opt in options() if name == "bones"))
    most = hi if s.vertex_domain else max_bones(s.map_bits or 8)
    head = blocks if not open_ended else (lambda per: frame_blocks(anim.P, per))
    k_head = k_total if not open_ended else anim.n_frames
    tmp = Path(tempfile.mkdtemp(prefix=".skingim-bones-", dir=out_path.parent))
    files: dict = {}  # (bones, quick) -> (path, summary)

    def params(b: int, quick: bool):
        return DecomposeParams(bones=min(b, n), iterations=QUICK_ITERATIONS,
                               init_iterations=QUICK_INIT_ITERATIONS) if quick else None

    try:
        def size(b: int, quick: bool) -> int:
            path = tmp / f"{b}{'q' if quick else ''}.sgim"
            summary = _pipeline(anim, path, dataclasses.replace(s, bones=b), null_progress, params(b, quick),
                                head, fps, k_head, open_ended)
            files[(b, quick)] = (path, summary)
            return int(summary["bytes_total"])

        search = search_bones(size, ladder(n, most), START, report)
        quick = search.decomposition == "quick"
        if open_ended:
            summary = _pipeline(anim, out_path, dataclasses.replace(s, bones=search.chosen), report,
                                params(search.chosen, quick), blocks, fps, k_total, open_ended)
        else:
            path, summary = files[(search.chosen, quick)]
            os.replace(path, out_path)
            summary["output"] = str(out_path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary["bones_search"] = search.to_dict()
    summary["seconds_bones_search"] = time.perf_counter() - t0
    return summary


def _pipeline(anim: Animation, out_path: Path, s: EncodeSettings, report, decompose_params, blocks,
              fps: float, k_total: int | None, open_ended: bool = False) -> dict:
    """The stages both entry points run: skeleton, rest package, residual basis, stream, container.

    `anim` holds the frames the static stages are fitted on (all of them, or the first frames of
    `encode_stream`); ``blocks(per)`` gives the stream's (first, (f,n,3)) segment blocks of `per`
    frames; `k_total` is the frame count when known (None: open-ended)."""
    t0 = time.perf_counter()
    box = quantization_box(anim, s)
    sk = skeleton_stage(anim, s, report, decompose_params, open_ended=open_ended)
    order = _output_order(anim, s)
    if order is not None:  # vertex order "traversal": renumbered once the skeleton is in
        anim, sk, blocks = renumber_stage(anim, sk, blocks, order)
    rest = rest_stage(anim, s, box, sk, report)
    per = s.segment_frames(fps, 1 << 62 if k_total is None else k_total)
    # the basis from the frames in `anim` (open-ended: the first frames, their bytes not scaled)
    basis, cache = _basis(anim, s, box, sk, rest, segment_bounds(anim.n_frames, per), anim.n_frames, report)
    seconds_static = time.perf_counter() - t0
    st = stream_stage(blocks(per), s, box, sk, rest, anim.rest_pose, fps, report, total=k_total, basis=basis,
                      pose_cache=cache)
    return _finish(out_path, anim, s, box, sk, rest, st, seconds_static)


def _basis(anim: Animation, s: EncodeSettings, box, sk: SkeletonStage, rest: RestStage, bounds: list,
           k_total: int, report):
    """The residual basis of the rest domain "vertices" with corrections (None otherwise) and the
    coded poses of its training segments."""
    if not isinstance(rest, VertexRest) or box.tau is None or s.basis == "off":
        return None, {}
    return train_basis(anim.P, bounds, s, box, sk, rest, anim.rest_pose, k_total, report)


def _output_order(anim: Animation, s: EncodeSettings) -> np.ndarray | None:
    """The renumbering of vertex order "traversal" (None: the input's numbering is kept, also when
    Draco cannot keep the mesh and the encoder falls back to the geometry image)."""
    return traversal_order(anim.rest_pose, anim.F) if s.vertex_order == "traversal" else None


@one_thread
def encode_stream(frames, faces, out_path, settings: EncodeSettings | None = None, progress=None, *,
                  fps: float = 30.0, first_frames: int = STREAM_FIRST_FRAMES, rest=None, name: str = "",
                  decompose_params=None, **options) -> dict:
    """Encode frames from an iterable of unknown length (a simulation, a capture) into a `.sgim` file.

    The rest package (geometry image, skinning maps, vertex map) and the decomposition are fitted on
    the first `first_frames` frames (with a skeleton in the settings: its bones and weights, every
    frame's transforms fitted to them); after that the frames are coded one segment at a time as
    they arrive, so memory holds the first frames and one segment, whatever the stream's length.
    The file is complete (written atomically) when the iterable ends.

    The quantization box and the correction threshold come from the first frames: later frames may
    leave the box (the DT video and corrections carry them; the box bounds only the rest positions
    and centers), and the threshold is a percentage of the smallest diagonal among the first frames.

    Parameters
    ----------
    frames : iterable of (n,3) float arrays, the same vertices in every frame
    faces : (m,3) int triangles
    out_path : output file
    settings, progress, decompose_params, options : as `encode_animation`
    fps : playback rate
    first_frames : frames the rest package is fixed from (at least 1)
    rest : (n,3) rest pose (default: the first frame)

    Returns
    -------
    dict summary as `encode_animation`
    """
    from skingim.io import require_surface, validate_frames

    s = dataclasses.replace(settings or EncodeSettings(), **options).validate()
    report = progress or null_progress
    _check_output(Path(out_path))
    if int(first_frames) < 1:
        raise SkingimError(f"first frames must be at least 1, got {first_frames}")
    if not s.segment_seconds:
        raise SkingimError("encode_stream codes the stream in segments: segment_seconds must be positive")
    it = iter(frames)
    head_list = [np.asarray(V, dtype=np.float64) for V in itertools.islice(it, int(first_frames))]
    if not head_list:
        raise SkingimError("encode_stream: the frame iterable is empty")
    F = np.asarray(faces, dtype=np.int64)
    srcs = ["frames"] * (len(head_list) + (rest is not None))
    head = validate_frames(([np.asarray(rest, dtype=np.float64)] if rest is not None else []) + head_list,
                           [F] * len(srcs), srcs, first_is_rest=rest is not None, stacked=True)
    del head_list
    head.fps, head.name = float(fps), name or "stream"
    require_surface(head.rest_pose, head.F, "encode_stream")
    def blocks(per: int):  # the first frames, then the iterable's
        return _stream_blocks(head.P, it, per, head.n_vertices)

    return _encode(head, Path(out_path), s, report, decompose_params, blocks, head.fps, None,
                   open_ended=True)


def _stream_blocks(first: np.ndarray, rest_iter, per: int, n: int):
    """(first, (f,n,3) float64) segment blocks of the first frames followed by the iterator's."""
    k, buf = 0, list(first)
    while True:
        while len(buf) < per:
            V = next(rest_iter, None)
            if V is None:
                break
            V, f = np.asarray(V, dtype=np.float64), k + len(buf)
            if V.shape != (n, 3):
                raise SkingimError(f"encode_stream: frame {f} has shape {V.shape}, expected ({n}, 3)")
            if not np.isfinite(V).all():
                raise SkingimError(f"encode_stream: frame {f} has a NaN or infinite coordinate")
            buf.append(V)
        if not buf:
            return
        block, buf = np.stack(buf[:per]), buf[per:]
        yield k, block
        k += len(block)


def _check_output(out_path: Path) -> None:
    if not out_path.parent.exists():
        raise SkingimError(f"{out_path.parent}: output folder does not exist")


def _fps(anim: Animation) -> float:
    return float(anim.fps) if anim.fps and anim.fps > 0 else 30.0


def _finish(out_path: Path, anim: Animation, s: EncodeSettings, box, sk: SkeletonStage, rest: RestStage,
            st: StreamStage, seconds_static: float) -> dict:
    """Write the container and return the summary (the CLI's JSON keys; see `rate_summary`)."""
    try:
        manifest = _manifest(anim, s, box, sk, rest, st)
        _write(out_path, manifest, rest, st)
    finally:
        st.close()
    with ContainerReader(out_path) as r:
        summary = rate_summary(r.section_sizes(), anim.n_vertices, anim.n_faces, st.frames,
                               manifest.video.fps, r.sizes())
    rs = rest.summary(s)
    summary.update({
        "width": rs["width"], "height": rs["height"],
        "bones": sk.skel.n_bones, "codec": rs["codec"],
        "quality": st.quality, "skinning": sk.skinning, "connectivity": s.connectivity,
        "rest_domain": rest.domain, "rest_domain_reason": rest.reason,
        "texels": rs["texels"],
        "seconds_static": seconds_static, "seconds_decompose": sk.seconds,
        "frames_per_second_encode": st.frames / max(st.seconds, 1e-9),
        "max_texel_error_pct": s.threshold_pct, "dt": st.dt, "output": str(out_path)})
    if st.search is not None:
        summary["quality_search"] = st.search
    summary["basis_components"] = 0 if st.basis is None else st.basis.info.components
    return summary


def _write(out_path, manifest: Manifest, rest: RestStage, st: StreamStage) -> None:
    """The container: the manifest, the rest members, then one segment per `StreamSegment`."""
    with ContainerWriter(out_path, manifest.to_json()) as cw:
        for name, data in rest.members.items():
            cw.add(name, data)
        if st.basis is not None:
            cw.add("basis", st.basis.member)
        for i, seg in enumerate(st.segments):
            cw.begin_segment(seg.first, seg.frames)
            members = {"header": segment_header(seg), "poses": seg.pose_bytes}
            if seg.video is not None:
                members.update(dt_video=seg.video, dt_scales=encode_scales(seg.scales))
            if seg.coefs is not None:
                members["coefs"] = seg.coefs
            if seg.fix_bytes is not None:
                members["dt_fix"] = seg.fix_bytes
            for name in manifest.segment_members():
                cw.add(segment_member(i, name), members[name], section="stream")


def segment_header(seg) -> bytes:
    """Member ``header`` of a segment: compact sorted JSON of its frames and the fields of its pose
    header that are its own (frames, translation range, prediction order, compression); the fields
    common to every segment (`COMMON_POSE_KEYS`) are in the manifest's ``stream.poses``."""
    own = {key: v for key, v in seg.pose_header.items() if key not in COMMON_POSE_KEYS}
    return json.dumps({"first": seg.first, "frames": seg.frames, "poses": own},
                      sort_keys=True, separators=(",", ":")).encode("utf-8")


def _manifest(anim: Animation, s: EncodeSettings, box, sk: SkeletonStage, rest: RestStage,
              st: StreamStage) -> Manifest:
    k, fps = st.frames, _fps(anim)
    common = dict(  # the fields both rest domains fill alike
        offset=[float(x) for x in box.lo], size=[float(x) for x in box.size],
        skeleton=_skeleton(sk.skel, sk.source), skinning=sk.skinning,
        centers=s.centers if sk.skinning == "orcs" else None, poses={"member": "poses", **st.pose_header},
        source={"name": anim.name, "vertices": anim.n_vertices, "faces": anim.n_faces, "frames": k,
                "fps": fps, "diag": box.diag},
        members=list(rest.members) + (["basis"] if st.basis is not None else []),
        segment_frames=st.segments[0].frames, segment_count=len(st.segments),
        corrections=None if st.fix_info is None else Corrections(**st.fix_info))
    return _rest_manifest(rest, s, sk, st, common)


@functools.singledispatch
def _rest_manifest(rest, s: EncodeSettings, sk: SkeletonStage, st: StreamStage, common: dict) -> Manifest:
    """The manifest of a rest domain, `common` its fields that both domains fill alike."""
    raise TypeError(f"no manifest for {type(rest).__name__}")


@_rest_manifest.register
def _(rest: VertexRest, s: EncodeSettings, sk: SkeletonStage, st: StreamStage, common: dict) -> Manifest:
    # no geometry image, no DT video (see `skingim.codec.manifest`)
    k, fps = common["source"]["frames"], common["source"]["fps"]
    meta = {"tool": "skingim", "skeleton_source": sk.source}
    if st.basis is not None:  # the estimated bytes of each component count tried
        meta["basis_search"] = st.basis.estimate
    return Manifest(
        gim={}, position_bits=int(rest.original["position_bits"]), strip_triangles=0, excluded_cells=0,
        map_bits=0, video=Video("", "", None, (0, 0), k, fps), dt=False, connectivity="original",
        original=Original(**rest.original), metadata=meta,
        rest_domain="vertices", basis=None if st.basis is None else st.basis.info, **common)


@_rest_manifest.register
def _(rest: GimRest, s: EncodeSettings, sk: SkeletonStage, st: StreamStage, common: dict) -> Manifest:
    gi = rest.gi
    k, fps = common["source"]["frames"], common["source"]["fps"]
    return Manifest(
        gim={**gi.main_dict(), "seam": None, "chart_stretch": []},  # the stretch is a report
        position_bits=s.gim_position_bits(), strip_triangles=int(len(gi.strip)),
        excluded_cells=int(len(gi.excluded_cells)), map_bits=sk.map_bits,
        video=Video("dt_video", s.codec, st.quality, (gi.height, gi.width), k, fps), dt=st.dt,
        connectivity=s.connectivity, original=None if rest.original is None else Original(**rest.original),
        metadata={"tool": "skingim", "width": rest.width, "skeleton_source": sk.source,
                  "scale_quantile": s.scale_quantile, "quality_search": st.search}, **common)


def _skeleton(skel, source: str) -> Skeleton:
    b = skel.n_bones
    return Skeleton(b, list(skel.names) if skel.names else [f"bone{j}" for j in range(b)],
                    [int(x) for x in (skel.parents if skel.parents is not None else np.full(b, -1))], source)


def rate_summary(section_sizes: dict, n: int, m: int, k: int, fps: float, sizes: dict | None = None) -> dict:
    """Rate figures of a container: bytes of the rest package (header and manifest included) and
    of the stream, bpvf over the input vertex count, ratios against one binary PLY frame; with the
    member `sizes`, the bytes of the images (members ``image_<i>``, the input's own files) apart."""
    stream = int(section_sizes["stream"])
    total = int(section_sizes["total"])
    images = sum(int(v) for name, v in (sizes or {}).items() if name.startswith("image_"))
    rest = total - stream
    per_frame = stream / k
    ply = ply_frame_bytes(n, m)
    return {
        "frames": int(k), "vertices": int(n),
        "bytes_rest": rest, "bytes_stream": stream, "bytes_total": total,
        "bytes_per_frame_stream": per_frame,
        "bpvf_total": bpvf(total, n, k), "bpvf_stream": bpvf(stream, n, k),
        "ratio_rest_vs_ply": ply / rest, "ratio_stream_vs_ply": ply / per_frame,
        "stream_kBps": stream_kBps(per_frame, fps),
        "bytes_images": images, "bpvf_total_without_images": bpvf(total - images, n, k),
    }
