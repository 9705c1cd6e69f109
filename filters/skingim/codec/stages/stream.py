"""Stage 3: the stream - poses, the differential-texture (DT) video and the corrections.

Rest domain "vertices": there is no DT video; per frame the input's vertices are skinned with the
decoded rest mesh, weights and poses, the residual basis (`skingim.codec.stages.basis`, when one was
fitted) adds its fields times the frame's quantized coefficients, and the vertices still missing
their target by more than tau are corrected (closed loop).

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

Memory: the stage reads the frames one segment at a time (`frames`: an iterable of (first, (f,n,3)
positions) blocks, e.g. `skingim.io.frames.frame_blocks`), fits the segment's poses there
(`SkeletonStage.poses`), and codes every candidate of the quality search on that segment before the
next is read; the coded members go to a temporary file per candidate (`_Spool`) and the losers'
files are dropped at the end. What it holds is one segment's frames and residuals, and the per-frame
DT scales, plus the segments the basis training coded (`pose_cache`, at most its budget of
vertex-frames, each dropped once reached); the frame count is not known in advance (open-ended
input, `encode_stream`).

``target_error`` also picks the video quality: five qualities across the codec's range are encoded
with their corrections and the one with the fewest bytes wins. With ``dt="auto"`` and corrections,
the stream without a DT video (a constant image; skinning plus corrections) is one more candidate.
"""

from __future__ import annotations

import functools
import io
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from skingim.codec.basis import encode_coefs
from skingim.codec.corrections import FIX_STEP, encode_corrections
from skingim.codec.poses import decode_poses, encode_poses
from skingim.codec.settings import EncodeSettings
from skingim.codec.stages.rest import Box, GimRest, RestStage, VertexRest
from skingim.errors import SkingimError
from skingim.video import CODECS, decode_video, encode_video, fill_invalid

__all__ = ["SegmentResiduals", "StreamSegment", "StreamStage", "coded_segment", "pose_coding",
           "segment_bounds", "stream_stage"]

SEARCH_POINTS = (0.3, 0.5, 0.7, 0.85, 1.0)  # target error: qualities tried, fractions of the codec's range
COMMON_POSE_KEYS = ("mode", "bits", "bones", "centers")  # pose header fields the same in every segment


class _Spool:
    """Coded members of one candidate stream in an unlinked temporary file: (offset, size) spans."""

    def __init__(self):
        self._fh = tempfile.TemporaryFile(prefix="skingim-stream-")  # noqa: SIM115 - closed by close()
        self._end = 0

    def put(self, data: bytes) -> tuple[int, int]:
        self._fh.seek(self._end)
        self._fh.write(data)
        span = (self._end, len(data))
        self._end += len(data)
        return span

    def get(self, span: tuple[int, int]) -> bytes:
        self._fh.seek(span[0])
        return self._fh.read(span[1])

    def close(self) -> None:
        self._fh.close()


@dataclass
class StreamSegment:
    """The members of one segment: frames [first, first + frames); the video and corrections are
    read back from the stage's temporary file (`video`, `fix_bytes`)."""

    first: int
    frames: int
    pose_bytes: bytes
    pose_header: dict
    scales: np.ndarray | None  # (frames,3) float32 DT scales; None: no DT video (rest domain "vertices")
    spool: _Spool
    video_span: tuple[int, int] | None
    fix_span: tuple[int, int] | None
    coefs: bytes | None = None  # the residual basis coefficients (rest domain "vertices")

    @property
    def video(self) -> bytes | None:
        return None if self.video_span is None else self.spool.get(self.video_span)

    @property
    def fix_bytes(self) -> bytes | None:
        return None if self.fix_span is None else self.spool.get(self.fix_span)


@dataclass
class StreamStage:
    segments: list  # StreamSegment, in frame order
    pose_header: dict  # the fields common to every segment's pose header
    fix_info: dict | None  # the manifest's stream.dt_fix
    quality: int | None
    dt: bool
    search: dict | None  # bytes of every candidate of the quality search
    seconds: float
    frames: int  # frames coded
    basis: object | None = None  # the ResidualBasis the frames were coded with

    def close(self) -> None:
        """Drop the temporary file of the coded members (after they are written)."""
        if self.segments:
            self.segments[0].spool.close()


class SegmentResiduals:
    """Targets, skinned texels and residuals of one segment's frames, over its decoded poses."""

    def __init__(self, P: np.ndarray, rest: RestStage, Rd, Td, qd):
        self.P, self.rest = P, rest
        self.R, self.T, self.q = Rd, Td, qd
        self._res = None

    def skinned(self, i: int) -> np.ndarray:
        return self.rest.skinner(self.R[i], self.T[i], None if self.q is None else self.q[i])

    def residual(self, i: int) -> np.ndarray:
        """(nv,3) targets minus skinned positions of the segment's frame i (computed once): the
        input's vertices in the rest domain "vertices", texel targets otherwise."""
        if self._res is None:
            self._res = [None] * len(self.P)
        if self._res[i] is None:
            self._res[i] = self.rest.target(self.P[i]) - self.skinned(i)
        return self._res[i]


def bone_centers(W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """(b,3) weighted bone centers of the rest pose: the poses' translation origins."""
    Wv = np.asarray(W, dtype=np.float64)
    mass = Wv.sum(axis=0)
    return (Wv.T @ V) / np.where(mass > 0, mass, 1.0)[:, None]


def segment_bounds(k: int, per: int) -> list[tuple[int, int]]:
    """[(first, stop)] of the segments of `per` frames covering k frames (the last may be shorter)."""
    return [(a, min(a + per, k)) for a in range(0, k, per)]


def _scales(seg: SegmentResiduals, s: EncodeSettings, box: Box, use_dt: bool) -> np.ndarray:
    """(f,3) float32 per-frame DT scales of a segment (a tiny constant without the DT video)."""
    eps = 1e-6 * box.diag + 1e-30
    k = len(seg.P)
    out = np.full((k, 3), eps, dtype="<f4")
    for i in range(k if use_dt else 0):
        a = np.abs(seg.residual(i))
        if s.dt_scale is not None:
            sc = np.full(3, float(s.dt_scale) / 100.0 * box.diag)
        elif s.scale_quantile >= 1.0:
            sc = a.max(axis=0)
        else:
            sc = np.quantile(a, s.scale_quantile, axis=0)
        out[i] = np.maximum(sc, eps).astype("<f4")
    return out


def _dt_images(seg: SegmentResiduals, rest: GimRest, scales: np.ndarray, use_dt: bool):
    """The segment's DT video frames (H,W,3) in [0,1]."""
    gi, lin = rest.gi, rest.lin
    H, W = gi.height, gi.width
    for i in range(len(seg.P)):
        if use_dt:
            v = np.clip(0.5 + seg.residual(i) / (2.0 * scales[i].astype(np.float64)), 0.0, 1.0)
        else:
            v = np.full((len(lin), 3), 0.5)
        img = np.full((H * W, 3), 0.5)
        img[lin] = v
        yield fill_invalid(img.reshape(H, W, 3), gi.valid)


def _corrections(seg: SegmentResiduals, rest: GimRest, s: EncodeSettings, box: Box, scales,
                 video: bytes) -> bytes:
    """Closed-loop corrections of a segment: decode its video as the decoder will and correct the
    texels (the output vertices with connectivity "original") whose error exceeds tau."""
    k = len(seg.P)
    step = box.tau * FIX_STEP
    out = []
    with io.BytesIO(video) as fh:
        for i, img in enumerate(decode_video(fh, s.codec, (rest.gi.height, rest.gi.width))):
            if i >= k:
                break
            dec = (img.reshape(-1, 3)[rest.lin] - 0.5) * (2.0 * scales[i].astype(np.float64))
            if rest.Mv is not None:
                err = seg.P[i] - rest.Mv @ (seg.skinned(i) + dec)
            else:
                err = seg.residual(i) - dec
            ids = np.flatnonzero(np.linalg.norm(err, axis=1) > box.tau)
            out.append((ids, np.rint(err[ids] / step).astype(np.int64)))
    bound = rest.Mv.shape[0] if rest.Mv is not None else len(rest.lin)
    return encode_corrections(out, k, bound)


def _vertex_stream(seg: SegmentResiduals, box: Box, basis) -> tuple[bytes | None, bytes | None]:
    """Rest domain "vertices" (no DT video): the segment's basis coefficients (with a residual
    basis) and closed-loop corrections, the output vertices whose skinned position plus basis
    offset misses the input by more than tau."""
    k = len(seg.P)
    coefs, offsets = None, None
    if basis is not None:
        C, offsets = basis.coefficients(np.stack([seg.residual(i) for i in range(k)]))
        coefs = encode_coefs(C)
    if box.tau is None:
        return coefs, None
    step = box.tau * FIX_STEP
    out = []
    for i in range(k):
        err = seg.residual(i) if offsets is None else seg.residual(i) - offsets[i]
        ids = np.flatnonzero(np.linalg.norm(err, axis=1) > box.tau)
        out.append((ids, np.rint(err[ids] / step).astype(np.int64)))
    return coefs, encode_corrections(out, k, seg.P.shape[1])


def pose_coding(s: EncodeSettings, sk, V: np.ndarray, rest: RestStage) -> tuple[int, np.ndarray]:
    """(bits, bone centers) every segment's poses are coded with (the basis training and the stream
    stage code alike, so the stream stage can reuse the training's segments)."""
    return rest.pose_bits(s), bone_centers(sk.skel.W, np.asarray(V, dtype=np.float64))


def coded_segment(sk, rest: RestStage, a: int, P: np.ndarray, coding: tuple[int, np.ndarray],
                  cache: dict | None = None) -> tuple[bytes, dict, SegmentResiduals]:
    """(pose bytes, header, residuals over the decoded poses) of the segment starting at frame a:
    fitted and coded with `coding` (`pose_coding`), or taken from `cache` (filled by the basis
    training, its residuals already computed). A cached segment of other frames is not reused: the
    training of an open-ended stream (`encode_stream`) sees only its first frames, so its last
    segment can be a head of the stream's."""
    if cache is not None and a in cache:
        hit = cache.pop(a)
        if len(hit[2].P) == len(P):
            return hit
    R, T = sk.poses(a, P)
    bits, centers = coding
    pose_bytes, header = encode_poses(R, T, bits=bits, centers=centers)
    return pose_bytes, header, SegmentResiduals(P, rest, *decode_poses(pose_bytes, header))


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


@functools.singledispatch
def _segment_candidates(rest, s: EncodeSettings, box: Box) -> list[tuple[bool, int | None]]:
    """(DT video on, quality) pairs each segment is coded with, by rest domain."""
    raise TypeError(f"no stream coding for {type(rest).__name__}")


@_segment_candidates.register
def _(rest: VertexRest, s: EncodeSettings, box: Box) -> list[tuple[bool, int | None]]:
    return [(False, None)]  # skinning, basis and corrections: no video


@_segment_candidates.register
def _(rest: GimRest, s: EncodeSettings, box: Box) -> list[tuple[bool, int | None]]:
    return _candidates(s, box)


@functools.singledispatch
def _code_segment(rest, seg: SegmentResiduals, s: EncodeSettings, box: Box, cand: tuple, fps: float, basis,
                  seg_scales: dict) -> tuple:
    """(DT scales, DT video, corrections, basis coefficients) of a segment for one candidate (each
    None when the rest domain or the settings have none), by rest domain."""
    raise TypeError(f"no stream coding for {type(rest).__name__}")


@_code_segment.register
def _(rest: VertexRest, seg: SegmentResiduals, s: EncodeSettings, box: Box, cand: tuple, fps: float, basis,
      seg_scales: dict) -> tuple:
    coefs, fix = _vertex_stream(seg, box, basis)
    return None, None, fix, coefs


@_code_segment.register
def _(rest: GimRest, seg: SegmentResiduals, s: EncodeSettings, box: Box, cand: tuple, fps: float, basis,
      seg_scales: dict) -> tuple:
    use_dt, q = cand
    if use_dt not in seg_scales:  # the same for every quality
        seg_scales[use_dt] = _scales(seg, s, box, use_dt)
    scales = seg_scales[use_dt]
    with io.BytesIO() as fh:
        encode_video(_dt_images(seg, rest, scales, use_dt), s.codec, q, fps, out=fh)
        video = fh.getvalue()
    fix = _corrections(seg, rest, s, box, scales, video) if box.tau is not None else None
    return scales, video, fix, None


def stream_stage(frames, s: EncodeSettings, box: Box, sk, rest: RestStage, V: np.ndarray, fps: float,
                 report, total: int | None = None, basis=None,
                 pose_cache: dict | None = None) -> StreamStage:
    """Encode the stream, segment by segment.

    Parameters
    ----------
    frames : iterable of (first, P (f,n,3) float64) blocks, one per segment, in frame order
    sk : SkeletonStage (its `poses` gives each segment's bone transforms)
    V : (n,3) the rest pose (the bone centers, origins of the pose translations, are over it)
    fps : playback rate of the video
    total : frame count when known (progress only)
    basis : ResidualBasis (rest domain "vertices") or None
    pose_cache : {first frame: `coded_segment` result} of segments already coded (the basis training)
    """
    t0 = time.perf_counter()
    cands = _segment_candidates(rest, s, box)
    coding = pose_coding(s, sk, V, rest)
    spools = {c: _Spool() for c in cands}
    segs = {c: [] for c in cands}
    nbytes = dict.fromkeys(cands, 0)
    k = 0
    try:
        for a, P in frames:
            if a != k:
                raise ValueError(f"segment starts at frame {a}, expected {k}")
            pose_bytes, header, seg = coded_segment(sk, rest, a, P, coding, pose_cache)
            seg_scales = {}  # use_dt -> the segment's DT scales (the same for every quality)
            for cand in cands:
                sp = spools[cand]
                scales, video, fix, coefs = _code_segment(rest, seg, s, box, cand, fps, basis, seg_scales)
                segs[cand].append(StreamSegment(
                    a, len(P), pose_bytes, header, scales, sp, None if video is None else sp.put(video),
                    None if fix is None else sp.put(fix), coefs))
                nbytes[cand] += len(video or b"") + len(fix or b"")
            k += len(P)
            report(k, max(k, total or 0), "DT frames")
    except BaseException:
        for sp in spools.values():
            sp.close()
        raise
    if k == 0:
        for sp in spools.values():
            sp.close()
        raise SkingimError("no frames to encode")
    best = min(cands, key=lambda c: nbytes[c])  # the first of equal sizes, as listed
    search = {str(q) if d else "no_dt": nbytes[(d, q)] for d, q in cands} if len(cands) > 1 else None
    for c, sp in spools.items():
        if c != best:
            sp.close()
    use_dt, quality = best
    first = segs[best][0].pose_header
    common = {key: v for key, v in first.items() if key in COMMON_POSE_KEYS}
    fix_info = None if box.tau is None else {
        "member": "dt_fix", "step": box.tau * FIX_STEP, "threshold": box.tau,
        "domain": rest.correction_domain(), "prediction": "previous-frame"}
    return StreamStage(segs[best], common, fix_info, quality, bool(use_dt), search,
                       time.perf_counter() - t0, k, basis)
