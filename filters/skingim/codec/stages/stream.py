"""Stage 3: the stream - poses, the differential-texture (DT) video and the corrections.

Rest domain "vertices": there is no DT video; per frame the input's vertices are skinned with the
decoded rest mesh, weights and poses, and the vertices missing their target by more than tau are
corrected (closed loop).

Rest domain "gim", per frame f:

* target texel positions t_f = sum_c bary_c P_f[F[tri, c]] (the exact correspondence);
* skinned texels s_f from the *decoded* rest positions, weights, centers and poses;
* DT_f = t_f - s_f; per-axis scale s = max |DT_f| over the valid texels (or a quantile with
  clipping, ``scale_quantile``, or a fixed ``dt_scale``); image D = 0.5 + DT / (2 s) in [0, 1]
  (the decoder inverts it as (D - 0.5) * 2 s); invalid texels are filled by push-pull
  (`skingim.video.fill_invalid`) and the frames video coded;
* closed-loop corrections: the encoder decodes its own video and corrects the texels (output
  vertices with connectivity "original") whose error still exceeds the threshold tau
  (`skingim.codec.corrections`), so the video can run at a coarse quality.

The stream is cut into segments of `EncodeSettings.segment_frames` frames, each decodable given the
rest package alone: its own pose member (the temporal prediction restarts), its own DT video (a key
frame first), scales and corrections (the previous-frame prediction restarts). A segment's poses
are quantized over its own translation range, and the closed loop skins with them.

``target_error`` also picks the video quality: five qualities across the codec's range are encoded
with their corrections and the one with the fewest bytes wins. With ``dt="auto"`` and corrections,
the stream without a DT video (a constant image; skinning plus corrections) is one more candidate.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.codec.corrections import FIX_STEP, encode_corrections
from skingim.codec.poses import decode_poses, encode_poses
from skingim.codec.settings import EncodeSettings
from skingim.codec.stages.rest import Box, RestStage
from skingim.video import CODECS, decode_video, encode_video, fill_invalid

__all__ = ["StreamSegment", "StreamStage", "segment_bounds", "stream_stage"]

SEARCH_POINTS = (0.3, 0.5, 0.7, 0.85, 1.0)  # target error: qualities tried, fractions of the codec's range


@dataclass
class StreamSegment:
    """The members of one segment: frames [first, first + frames)."""

    first: int
    frames: int
    pose_bytes: bytes
    pose_header: dict
    video: bytes | None  # None: no DT video (rest domain "vertices")
    scales: np.ndarray | None  # (frames,3) float32 DT scales
    fix_bytes: bytes | None


@dataclass
class StreamStage:
    segments: list  # StreamSegment, in frame order
    pose_header: dict  # the fields common to every segment's pose header
    fix_info: dict | None  # the manifest's stream.dt_fix
    quality: int | None
    dt: bool
    search: dict | None  # bytes of every candidate of the quality search
    seconds: float


class _Frames:
    """Targets, skinned texels and residuals of every frame, over the decoded poses."""

    def __init__(self, anim: Animation, rest: RestStage, Rd, Td, qd):
        self.P, self.rest = np.asarray(anim.P), rest
        self.R, self.T, self.q = Rd, Td, qd

    def skinned(self, f: int) -> np.ndarray:
        return self.rest.skinner(self.R[f], self.T[f], None if self.q is None else self.q[f])

    def residual(self, f: int) -> np.ndarray:
        if self.rest.domain == "vertices":
            return self.P[f].astype(np.float64) - self.skinned(f)
        target = np.einsum("nc,nca->na", self.rest.bary, self.P[f][self.rest.Fv].astype(np.float64))
        return target - self.skinned(f)


def _poses(skel: Skeleton, V: np.ndarray, bits: int, bounds: list):
    """Per segment [a, b): poses with the weighted bone centers (rest) as translation origins; and
    the decoded poses of every frame, as the decoder will have them."""
    Wv = np.asarray(skel.W, dtype=np.float64)
    mass = Wv.sum(axis=0)
    bone_c = (Wv.T @ V) / np.where(mass > 0, mass, 1.0)[:, None]
    coded, dec = [], []
    for a, b in bounds:
        data, header = encode_poses(skel.R[a:b], skel.T[a:b], bits=bits, centers=bone_c)
        coded.append((data, header))
        dec.append(decode_poses(data, header))
    Rd, Td = np.concatenate([d[0] for d in dec]), np.concatenate([d[1] for d in dec])
    qd = None if dec[0][2] is None else np.concatenate([d[2] for d in dec])
    return coded, (Rd, Td, qd)


def segment_bounds(k: int, per: int) -> list[tuple[int, int]]:
    """[(first, stop)] of the segments of `per` frames covering k frames (the last may be shorter)."""
    return [(a, min(a + per, k)) for a in range(0, k, per)]


def _scales(fr: _Frames, s: EncodeSettings, box: Box, k: int, use_dt: bool) -> np.ndarray:
    """(k,3) float32 per-frame DT scales (a tiny constant without the DT video)."""
    eps = 1e-6 * box.diag + 1e-30
    out = np.full((k, 3), eps, dtype="<f4")
    for f in range(k if use_dt else 0):
        a = np.abs(fr.residual(f))
        if s.dt_scale is not None:
            sc = np.full(3, float(s.dt_scale) / 100.0 * box.diag)
        elif s.scale_quantile >= 1.0:
            sc = a.max(axis=0)
        else:
            sc = np.quantile(a, s.scale_quantile, axis=0)
        out[f] = np.maximum(sc, eps).astype("<f4")
    return out


def _dt_images(fr: _Frames, rest: RestStage, scales: np.ndarray, use_dt: bool, report, a: int, b: int):
    """The DT video's frames a..b-1 (H,W,3) in [0,1]."""
    gi, lin = rest.gi, rest.lin
    H, W = gi.height, gi.width
    k = len(scales)
    for f in range(a, b):
        if use_dt:
            v = np.clip(0.5 + fr.residual(f) / (2.0 * scales[f].astype(np.float64)), 0.0, 1.0)
        else:
            v = np.full((len(lin), 3), 0.5)
        img = np.full((H * W, 3), 0.5)
        img[lin] = v
        report(f + 1, k, "DT frames")
        yield fill_invalid(img.reshape(H, W, 3), gi.valid)


def _corrections(fr: _Frames, rest: RestStage, s: EncodeSettings, box: Box, scales, video: bytes,
                 a: int, b: int) -> bytes:
    """Closed-loop corrections of frames a..b-1: decode the segment's video as the decoder will and
    correct the texels (the output vertices with connectivity "original") whose error exceeds tau."""
    k = b - a
    step = box.tau * FIX_STEP
    out = []
    with io.BytesIO(video) as fh:
        for i, img in enumerate(decode_video(fh, s.codec, (rest.gi.height, rest.gi.width))):
            if i >= k:
                break
            f = a + i
            dec = (img.reshape(-1, 3)[rest.lin] - 0.5) * (2.0 * scales[f].astype(np.float64))
            if rest.Mv is not None:
                err = fr.P[f].astype(np.float64) - rest.Mv @ (fr.skinned(f) + dec)
            else:
                err = fr.residual(f) - dec
            ids = np.flatnonzero(np.linalg.norm(err, axis=1) > box.tau)
            out.append((ids, np.rint(err[ids] / step).astype(np.int64)))
    bound = rest.Mv.shape[0] if rest.Mv is not None else len(rest.lin)
    return encode_corrections(out, k, bound)


def _vertex_corrections(fr: _Frames, box: Box, a: int, b: int) -> bytes:
    """Rest domain "vertices" (no DT video): closed-loop corrections of frames a..b-1, the output
    vertices whose skinned position misses the input by more than tau."""
    step = box.tau * FIX_STEP
    out = []
    for f in range(a, b):
        err = fr.residual(f)
        ids = np.flatnonzero(np.linalg.norm(err, axis=1) > box.tau)
        out.append((ids, np.rint(err[ids] / step).astype(np.int64)))
    return encode_corrections(out, b - a, fr.P.shape[1])


def _candidates(s: EncodeSettings, box: Box) -> list[tuple[bool, int | None]]:
    """(DT video on, quality) pairs to encode; the one with the fewest bytes is kept."""
    quality = s.default_quality()
    qualities = [quality]
    qr = CODECS[s.codec].quality_range
    if s.target_error is not None and qr is not None:
        qualities = sorted({int(round(qr[0] + (qr[1] - qr[0]) * t)) for t in SEARCH_POINTS})
    cands = [(True, q) for q in qualities] if s.use_dt is not False else []
    if s.use_dt is False or (s.use_dt == "auto" and box.tau is not None):
        cands.append((False, quality))  # equal error only when corrections are on
    return cands


def stream_stage(anim: Animation, s: EncodeSettings, box: Box, skel: Skeleton, rest: RestStage,
                 report) -> StreamStage:
    """Encode the stream, segment by segment."""
    t0 = time.perf_counter()
    k = anim.n_frames
    fps = float(anim.fps) if anim.fps and anim.fps > 0 else 30.0
    bounds = segment_bounds(k, s.segment_frames(fps, k))
    coded, (Rd, Td, qd) = _poses(skel, np.asarray(anim.rest_pose, dtype=np.float64),
                                   s.resolved_pose_bits(rest.domain == "vertices"), bounds)
    fr = _Frames(anim, rest, Rd, Td, qd)

    def encode(use_dt: bool, q):
        if rest.domain == "vertices":  # skinning plus corrections, no video
            segs = [StreamSegment(a, b - a, pose_bytes, header, None, None,
                                  _vertex_corrections(fr, box, a, b) if box.tau is not None else None)
                    for (a, b), (pose_bytes, header) in zip(bounds, coded, strict=True)]
            return sum(len(g.fix_bytes or b"") for g in segs), segs
        scales = _scales(fr, s, box, k, use_dt)
        segs, nbytes = [], 0
        for (a, b), (pose_bytes, header) in zip(bounds, coded, strict=True):
            with io.BytesIO() as fh:
                encode_video(_dt_images(fr, rest, scales, use_dt, report, a, b), s.codec, q, fps, out=fh)
                video = fh.getvalue()
            fix = _corrections(fr, rest, s, box, scales, video, a, b) if box.tau is not None else None
            segs.append(StreamSegment(a, b - a, pose_bytes, header, video, scales[a:b], fix))
            nbytes += len(video) + (len(fix) if fix is not None else 0)
        return nbytes, segs

    cands = _candidates(s, box) if rest.domain == "gim" else [(False, None)]
    search = None
    if len(cands) > 1:
        search, best = {}, None
        for d, q in cands:
            total, _ = encode(d, q)
            search[str(q) if d else "no_dt"] = total
            if best is None or total < best[0]:
                best = (total, d, q)
        cands = [best[1:]]
    use_dt, quality = cands[0]
    _, segs = encode(use_dt, quality)
    common = {key: v for key, v in coded[0][1].items() if key in ("mode", "bits", "bones", "centers")}
    fix_info = None if box.tau is None else {
        "member": "dt_fix", "step": box.tau * FIX_STEP, "threshold": box.tau,
        "domain": "vertex" if rest.Mv is not None or rest.domain == "vertices" else "texel",
        "prediction": "previous-frame"}
    return StreamStage(segs, common, fix_info, quality, bool(use_dt), search, time.perf_counter() - t0)
