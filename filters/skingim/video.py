"""Video coding of Differential Texture (DT) frames.

A DT sequence is `D` (k,H,W,3) float in [0, 1] (channel c = x, y, z displacement after the per-frame
scaling ``0.5 + d / s_DT``). Each backend quantizes the values to its bit depth ``b``
(``q = round(v * (2**b - 1))``), packs them into the codec's planes, and codes the frames as one video
stream. Decoding yields one (H,W,3) float64 frame at a time, so that memory does not grow with k.

Backends (`CODECS`; `available_codecs` says which work in this build):

========  =====================  ===========  ====  ======================  =========================
name      encoder                pix_fmt      bits  layout                  quality (default, range)
========  =====================  ===========  ====  ======================  =========================
mpeg4     OpenCV VideoWriter     (BGR 8-bit)  8     x,y,z -> R,G,B          fixed by OpenCV (None)
mpeg4q    PyAV mpeg4             yuv420p      8     x,y,z stacked in luma   qscale 2, 1..31
x265      PyAV libx265           yuv444p12le  12    x,y,z -> Y,U,V planes   crf 16, 0..51
svtav1    PyAV libsvtav1         yuv420p10le  10    x,y,z stacked in luma   crf 30, 1..63
vp9       PyAV libvpx-vp9        yuv444p      8     x,y,z -> Y,U,V planes   crf 20, 0..63
ffv1      PyAV ffv1 (lossless)   yuv444pNNle  8-16  x,y,z -> Y,U,V planes   bit depth 16, 8..16
========  =====================  ===========  ====  ======================  =========================

The default codec is svtav1 (best mean error per byte on a DT-like sequence, fast; docs/format.md).
Lower quality numbers mean better quality for every lossy codec (crf / qscale). ``lossless=True``
makes x265 and vp9 lossless (ffv1 always is): the decoded values then equal the input quantized to
the codec's bit depth. Channels are written to the planes directly (no colour transform), so no
chroma subsampling touches them: 4:2:0-only codecs get the three channels stacked vertically in the
full-resolution luma plane (3H x W) with constant chroma. Odd or too small sizes are padded by edge
replication and cropped back on decoding.

The "mpeg4" backend reproduces the paper's setting (MPEG-4 Part 2 through OpenCV, RGB frames); the
OpenCV FFmpeg writer exposes no quality control, so its rate is fixed (about fps * W * H bits/s).
"""

from __future__ import annotations

import io
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

# SVT-AV1 logs banner lines to stderr at its default level; keep errors only unless the user asks.
os.environ.setdefault("SVT_LOG", "1")
# OpenCV logs warnings on stderr for a stream it cannot open; errors only (we report them ourselves).
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

from skingim.errors import FormatError, SkingimError

__all__ = [
    "CODECS",
    "CodecSpec",
    "available_codecs",
    "decode_video",
    "encode_video",
    "fill_invalid",
    "quantize",
]

DEFAULT_CODEC = "svtav1"


@dataclass(frozen=True)
class CodecSpec:
    """Static description of one backend (see the module table)."""

    name: str
    backend: str  # "opencv" or "pyav"
    encoder: str
    pix_fmt: str
    bits: int
    layout: str  # "bgr", "planes" or "luma"
    quality_default: int | None
    quality_range: tuple[int, int] | None
    muxer: str = "matroska"
    lossless_capable: bool = False
    always_lossless: bool = False
    min_size: int = 2  # smallest padded width and height
    align: int = 2  # padded width and height are multiples of this
    options: dict = field(default_factory=dict)


CODECS: dict[str, CodecSpec] = {
    "mpeg4": CodecSpec("mpeg4", "opencv", "mp4v", "bgr24", 8, "bgr", None, None, muxer="avi"),
    "mpeg4q": CodecSpec("mpeg4q", "pyav", "mpeg4", "yuv420p", 8, "luma", 2, (1, 31), muxer="m4v",
                        min_size=16),
    "x265": CodecSpec("x265", "pyav", "libx265", "yuv444p12le", 12, "planes", 16, (0, 51),
                      muxer="hevc", lossless_capable=True, min_size=64,
                      options={"preset": "medium", "tune": "psnr"}),
    "svtav1": CodecSpec("svtav1", "pyav", "libsvtav1", "yuv420p10le", 10, "luma", 30, (1, 63),
                        muxer="ivf", min_size=64, align=8, options={"preset": "8"}),
    "vp9": CodecSpec("vp9", "pyav", "libvpx-vp9", "yuv444p", 8, "planes", 20, (0, 63), muxer="ivf",
                     lossless_capable=True, min_size=16,
                     options={"deadline": "good", "cpu-used": "4", "row-mt": "1"}),
    "ffv1": CodecSpec("ffv1", "pyav", "ffv1", "yuv444p16le", 16, "planes", 16, (8, 16), muxer="nut",
                      always_lossless=True, options={"level": "3", "coder": "1", "context": "1"}),
}

_FFV1_DEPTHS = {8: "yuv444p", 9: "yuv444p9le", 10: "yuv444p10le", 12: "yuv444p12le",
                14: "yuv444p14le", 16: "yuv444p16le"}


def _spec(codec: str) -> CodecSpec:
    try:
        return CODECS[codec]
    except KeyError:
        raise SkingimError(f"unknown video codec {codec!r}; expected one of {sorted(CODECS)}") from None


def available_codecs() -> dict[str, dict]:
    """Which backends work in this build, with their pixel format, bit depth and quality range.

    Returns
    -------
    dict
        name -> {"available": bool, "encoder", "pix_fmt", "bits", "quality_default", "quality_range",
        "lossless" ("always", "optional" or "no"), "reason" (when unavailable)}.
    """
    out = {}
    for name, s in CODECS.items():
        info = {"encoder": s.encoder, "pix_fmt": s.pix_fmt, "bits": s.bits,
                "quality_default": s.quality_default, "quality_range": s.quality_range,
                "lossless": "always" if s.always_lossless else ("optional" if s.lossless_capable else "no")}
        ok, reason = True, ""
        try:
            if s.backend == "opencv":
                import cv2

                if "FFMPEG:                      YES" not in cv2.getBuildInformation():
                    ok, reason = False, "OpenCV built without FFmpeg"
            else:
                import av

                c = av.codec.Codec(s.encoder, "w")
                fmts = {f.name for f in (c.video_formats or [])}
                if s.pix_fmt not in fmts:
                    ok, reason = False, f"{s.encoder} lacks {s.pix_fmt}"
        except Exception as e:  # noqa: BLE001 - any import/lookup failure means "not available"
            ok, reason = False, f"{type(e).__name__}: {e}"
        info["available"] = ok
        if reason:
            info["reason"] = reason
        out[name] = info
    return out


# ----------------------------------------------------------------------------------------------------
# Pure array kernels


def quantize(frame: np.ndarray, bits: int) -> np.ndarray:
    """Quantize values in [0, 1] to unsigned integers of `bits` bits (round to nearest, clipped).

    Parameters
    ----------
    frame : (..., ) float array, values in [0, 1] (outside values are clipped)
    bits : int, 1..16

    Returns
    -------
    (..., ) uint16 array with values in 0 .. 2**bits - 1
    """
    m = (1 << bits) - 1
    return np.clip(np.rint(np.asarray(frame, dtype=np.float64) * m), 0, m).astype(np.uint16)


def fill_invalid(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Fill the texels outside `mask` smoothly from the valid ones (pyramid push-pull).

    Push: halve the image repeatedly, each coarse texel being the mean of its valid children.
    Pull: going back up, every invalid texel takes the bilinear upsampling of the coarser level. The
    fill is smooth and continues the charts' values, which costs few bits in a video codec and keeps
    the codec's error from leaking into the charts. Valid texels are returned unchanged.

    Parameters
    ----------
    img : (H,W,C) or (H,W) float array
    mask : (H,W) bool array, True on valid texels

    Returns
    -------
    (H,W,C) or (H,W) float64 array; equal to `img` where `mask`; if `mask` is empty, all zeros.
    """
    img = np.asarray(img, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    squeeze = img.ndim == 2
    if squeeze:
        img = img[..., None]
    if img.shape[:2] != mask.shape:
        raise ValueError(f"img {img.shape} and mask {mask.shape} differ in (H,W)")
    w0 = mask.astype(np.float64)[..., None]
    levels = [(img * w0, w0)]
    # Push: weighted 2x2 means, odd sizes padded by one zero-weight row/column.
    while max(levels[-1][1].shape[:2]) > 1:
        s, w = levels[-1]
        H, W = w.shape[:2]
        ph, pw = H % 2, W % 2
        s = np.pad(s, ((0, ph), (0, pw), (0, 0)))
        w = np.pad(w, ((0, ph), (0, pw), (0, 0)))
        s = s[0::2, 0::2] + s[1::2, 0::2] + s[0::2, 1::2] + s[1::2, 1::2]
        w = w[0::2, 0::2] + w[1::2, 0::2] + w[0::2, 1::2] + w[1::2, 1::2]
        levels.append((s, w))
    s, w = levels[-1]
    cur = np.divide(s, w, out=np.zeros_like(s), where=w > 0)
    # Pull: bilinear upsampling (texel centres at (i + 0.5) / 2 of the coarse grid).
    for s, w in reversed(levels[:-1]):
        H, W = w.shape[:2]
        up = _upsample_bilinear(cur, H, W)
        mean = np.divide(s, w, out=np.zeros_like(s), where=w > 0)
        # Weight of the own data saturates at 1 (a texel with valid content keeps its mean).
        a = np.minimum(w, 1.0)
        cur = a * mean + (1.0 - a) * up
    out = np.where(mask[..., None], img, cur)
    return out[..., 0] if squeeze else out


def _upsample_bilinear(c: np.ndarray, H: int, W: int) -> np.ndarray:
    h, w = c.shape[:2]
    y = np.clip((np.arange(H) + 0.5) / 2 - 0.5, 0, h - 1)
    x = np.clip((np.arange(W) + 0.5) / 2 - 0.5, 0, w - 1)
    y0 = np.floor(y).astype(np.int64)
    x0 = np.floor(x).astype(np.int64)
    y1 = np.minimum(y0 + 1, h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    fy = (y - y0)[:, None, None]
    fx = (x - x0)[None, :, None]
    top = c[y0][:, x0] * (1 - fx) + c[y0][:, x1] * fx
    bot = c[y1][:, x0] * (1 - fx) + c[y1][:, x1] * fx
    return top * (1 - fy) + bot * fy


def _padded_size(spec: CodecSpec, H: int, W: int) -> tuple[int, int]:
    a = spec.align
    ph = max(spec.min_size, -(-H // a) * a)
    pw = max(spec.min_size, -(-W // a) * a)
    return ph, pw


def _pack(q: np.ndarray, spec: CodecSpec, ph: int, pw: int) -> list[np.ndarray]:
    """(H,W,3) integer frame -> list of planes (edge padded to (ph,pw)) for the codec layout."""
    H, W = q.shape[:2]
    q = np.pad(q, ((0, ph - H), (0, pw - W), (0, 0)), mode="edge")
    if spec.layout == "planes":
        return [q[..., c] for c in range(3)]
    if spec.layout == "luma":
        y = np.concatenate([q[..., 0], q[..., 1], q[..., 2]], axis=0)
        mid = np.full((3 * ph // 2, pw // 2), 1 << (spec.bits - 1), dtype=q.dtype)
        return [y, mid, mid]
    raise AssertionError(spec.layout)


def _unpack(planes: list[np.ndarray], spec: CodecSpec, H: int, W: int, ph: int) -> np.ndarray:
    if spec.layout == "planes":
        q = np.stack([p[:H, :W] for p in planes[:3]], axis=-1)
    else:
        y = planes[0]
        q = np.stack([y[c * ph:c * ph + H, :W] for c in range(3)], axis=-1)
    return q


# ----------------------------------------------------------------------------------------------------
# Encoding


def _check_frame(f, k: int, shape: tuple | None) -> np.ndarray:
    f = np.asarray(f)
    if f.ndim != 3 or f.shape[2] != 3:
        raise SkingimError(f"video frame {k}: expected shape (H,W,3), got {f.shape}")
    if shape is not None and f.shape != shape:
        raise SkingimError(f"video frame {k}: shape {f.shape} differs from frame 0 {shape}")
    if not np.all(np.isfinite(f)):
        raise SkingimError(f"video frame {k}: non-finite values")
    return f


def encode_video(frames: np.ndarray | Iterable[np.ndarray], codec: str = DEFAULT_CODEC,
                 quality: int | None = None, fps: float = 30.0, lossless: bool = False,
                 out: BinaryIO | None = None) -> bytes | int:
    """Encode DT frames in [0, 1] as one video stream.

    Parameters
    ----------
    frames : (k,H,W,3) float array, or an iterable of (H,W,3) float arrays (streamed: only one frame
        is held at a time). Values outside [0, 1] are clipped.
    codec : str, a key of `CODECS` (default "svtav1").
    quality : int or None, the codec's crf / qscale (ffv1: bit depth); None takes the codec default.
        Out-of-range values raise SkingimError. Must be None for "mpeg4".
    fps : float, frame rate written in the stream (affects only rate control).
    lossless : bool, lossless coding (x265, vp9; ffv1 is always lossless).
    out : binary file object or None. If given, the stream is written there (muxed directly when
        `out` is seekable, e.g. `ContainerWriter.add_stream`) and the byte count is returned.

    Returns
    -------
    bytes (or int, the number of bytes written to `out`).
    """
    spec = _spec(codec)
    if spec.quality_range is None:
        if quality is not None:
            raise SkingimError(f"codec {codec!r} has no quality setting (OpenCV fixes its bitrate)")
    else:
        if quality is None:
            quality = spec.quality_default
        lo, hi = spec.quality_range
        if not (lo <= int(quality) <= hi) or int(quality) != quality:
            raise SkingimError(f"codec {codec!r}: quality {quality} outside the integer range {lo}..{hi}")
        quality = int(quality)
    if lossless and not (spec.lossless_capable or spec.always_lossless):
        raise SkingimError(f"codec {codec!r} has no lossless mode")
    if not fps > 0:
        raise SkingimError(f"fps must be positive, got {fps}")
    it = iter(frames)
    if spec.backend == "opencv":
        data = _encode_opencv(it, spec, fps)
    elif out is not None and out.seekable():
        # Mux straight into the target (e.g. a container member): the stream is never held in memory.
        start = out.tell()
        _encode_pyav(it, spec, quality, fps, lossless, out)
        return out.seek(0, io.SEEK_END) - start
    else:
        data = _encode_pyav(it, spec, quality, fps, lossless, io.BytesIO()).getvalue()
    if out is None:
        return data
    out.write(data)
    return len(data)


def _pyav_setup(spec: CodecSpec, quality: int, lossless: bool) -> tuple[str, int, dict]:
    opts = dict(spec.options)
    pix_fmt, bits = spec.pix_fmt, spec.bits
    if spec.encoder == "libx265":
        params = ["log-level=error"]
        if lossless:
            params.append("lossless=1")
        else:
            opts["crf"] = str(quality)
        opts["x265-params"] = ":".join(params)
    elif spec.encoder == "libsvtav1":
        opts["crf"] = str(quality)
        opts["svtav1-params"] = "lp=2" + _svtav1_extra()
    elif spec.encoder == "libvpx-vp9":
        if lossless:
            opts["lossless"] = "1"
        else:
            opts["crf"] = str(quality)
    elif spec.encoder == "ffv1":
        bits = quality
        if bits not in _FFV1_DEPTHS:
            raise SkingimError(f"codec 'ffv1': bit depth {bits} not in {sorted(_FFV1_DEPTHS)}")
        pix_fmt = _FFV1_DEPTHS[bits]
    elif spec.encoder == "mpeg4":
        opts["qmin"] = opts["qmax"] = str(quality)
    return pix_fmt, bits, opts


_REALTIME = tuple(getattr(os, n) for n in ("SCHED_FIFO", "SCHED_RR") if hasattr(os, n))


def _scheduling_policy() -> int | None:
    try:
        return os.sched_getscheduler(0)
    except (AttributeError, OSError):
        return None


def _drop_realtime_threads(policy: int | None) -> None:
    """Put this process's threads back under the time-sharing scheduler.

    libsvtav1, run by root, creates its worker threads under SCHED_FIFO priority 99 and moves the
    calling thread there too; every process started afterwards inherits it. Real-time threads are not
    time-sliced, so a busy one (a browser's renderer, a BLAS spin loop) then starves the others on a
    small machine. Unless the caller itself ran real-time (`policy`), every real-time thread of this
    process is returned to SCHED_OTHER.
    """
    if policy is None or policy in _REALTIME:
        return
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return
    for tid in tids:
        try:
            if os.sched_getscheduler(tid) in _REALTIME:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass  # the thread ended meanwhile


def _encode_pyav(it: Iterator, spec: CodecSpec, quality: int, fps: float, lossless: bool,
                 buf: BinaryIO) -> BinaryIO:
    policy = _scheduling_policy()
    try:
        return _encode_pyav_frames(it, spec, quality, fps, lossless, buf, policy)
    finally:
        _drop_realtime_threads(policy)


def _encode_pyav_frames(it: Iterator, spec: CodecSpec, quality: int, fps: float, lossless: bool,
                        buf: BinaryIO, policy: int | None) -> BinaryIO:
    from fractions import Fraction

    import av

    pix_fmt, bits, opts = _pyav_setup(spec, quality, lossless)
    dtype = np.uint8 if bits <= 8 else np.uint16
    try:
        first = next(it)
    except StopIteration:
        raise SkingimError("encode_video: no frames") from None
    f0 = _check_frame(first, 0, None)
    shape = f0.shape
    H, W = shape[:2]
    ph, pw = _padded_size(spec, H, W)
    fw, fh = (pw, 3 * ph) if spec.layout == "luma" else (pw, ph)
    rate = Fraction(fps).limit_denominator(1001)
    with av.open(buf, "w", format=spec.muxer) as container:
        st = container.add_stream(spec.encoder, rate=rate, options=opts)
        st.width, st.height, st.pix_fmt = fw, fh, pix_fmt
        if spec.encoder == "mpeg4":
            st.codec_context.qmin = st.codec_context.qmax = quality
            st.codec_context.flags |= 2  # AV_CODEC_FLAG_QSCALE: constant quantizer
            st.codec_context.global_quality = quality * 118  # FF_QP2LAMBDA
        elif spec.encoder == "libvpx-vp9":
            st.bit_rate = 0  # pure constant-quality mode
        k = 0
        f = f0
        while True:
            planes = _pack(quantize(f, bits).astype(dtype), spec, ph, pw)
            vf = av.VideoFrame(fw, fh, pix_fmt)
            for p, arr in zip(vf.planes, planes, strict=True):
                line = p.line_size // arr.itemsize
                tmp = np.zeros((arr.shape[0], line), dtype=dtype)
                tmp[:, : arr.shape[1]] = arr
                p.update(tmp.tobytes())
            vf.pts = k
            for pkt in st.encode(vf):
                container.mux(pkt)
            if k == 0:
                _drop_realtime_threads(policy)  # the encoder's threads exist after its first frame
            k += 1
            try:
                f = _check_frame(next(it), k, shape)
            except StopIteration:
                break
        for pkt in st.encode(None):
            container.mux(pkt)
    return buf


def _encode_opencv(it: Iterator, spec: CodecSpec, fps: float) -> bytes:
    import cv2

    tmpdir = tempfile.mkdtemp(prefix="skingim_mp4v_")
    path = os.path.join(tmpdir, "v.avi")
    writer = None
    try:
        shape = None
        for k, f in enumerate(it):
            f = _check_frame(f, k, shape)
            if shape is None:
                shape = f.shape
                ph, pw = _padded_size(spec, *shape[:2])
                writer = cv2.VideoWriter(path, cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*spec.encoder),
                                         float(fps), (pw, ph))
                if not writer.isOpened():
                    raise SkingimError("OpenCV VideoWriter could not open an mp4v stream")
            q = quantize(f, 8).astype(np.uint8)
            q = np.pad(q, ((0, ph - q.shape[0]), (0, pw - q.shape[1]), (0, 0)), mode="edge")
            writer.write(np.ascontiguousarray(q[..., ::-1]))  # x,y,z -> R,G,B (OpenCV wants BGR)
        if shape is None:
            raise SkingimError("encode_video: no frames")
        writer.release()
        writer = None
        with open(path, "rb") as fh:
            return fh.read()
    finally:
        if writer is not None:
            writer.release()
        shutil.rmtree(tmpdir, ignore_errors=True)


# ----------------------------------------------------------------------------------------------------
# Decoding


def decode_video(data: bytes | BinaryIO, codec: str, shape: tuple[int, int]) -> Iterator[np.ndarray]:
    """Decode a stream written by `encode_video`, one frame at a time.

    Parameters
    ----------
    data : bytes, or a readable (seekable) binary file object positioned at the stream start.
    codec : str, the codec the stream was written with.
    shape : (H, W) of the original frames (the codec's padding is cropped away).

    Yields
    ------
    (H,W,3) float64 array in [0, 1], per frame, in order.

    Raises
    ------
    FormatError if the stream cannot be decoded or its frame size does not match `shape`.
    """
    spec = _spec(codec)
    H, W = int(shape[0]), int(shape[1])
    if H < 1 or W < 1:
        raise SkingimError(f"decode_video: bad shape {shape}")
    check_framing(io.BytesIO(data) if isinstance(data, (bytes, bytearray, memoryview)) else data, spec)
    if spec.backend == "opencv":
        yield from _decode_opencv(data, spec, H, W)
    else:
        yield from _decode_pyav(data, spec, H, W)


def check_framing(fh, spec: CodecSpec) -> None:
    """Refuse bytes after the last frame where the muxer's framing says where the stream ends: IVF
    (a header giving its length, then frames each after a 12-byte header giving its size) and AVI
    (RIFF chunks giving their sizes). FFmpeg's demuxers stop there and ignore what follows. The raw
    elementary streams (m4v, hevc) and NUT mark no end: a tail there is refused by the decoder or
    decodes as stream data. `fh` is a seekable binary file, left at its start."""
    if spec.muxer not in ("ivf", "avi"):
        return
    total = fh.seek(0, io.SEEK_END)
    what = f"{spec.name} video stream"

    def at(pos: int, n: int) -> bytes:
        fh.seek(pos)
        b = fh.read(n)
        if len(b) != n:
            raise FormatError(f"{what} is truncated at byte {pos}")
        return b

    if spec.muxer == "ivf":
        head = at(0, 32)
        if head[:4] != b"DKIF":
            raise FormatError(f"{what}: not an IVF stream")
        pos = int.from_bytes(head[6:8], "little")
        while pos < total:
            pos += 12 + int.from_bytes(at(pos, 12)[:4], "little")
    else:
        pos = 0
        while pos < total:
            chunk = at(pos, 12)
            if chunk[:4] != b"RIFF" or chunk[8:12] != (b"AVIX" if pos else b"AVI "):  # OpenDML: AVIX
                raise FormatError(f"{what}: {total - pos} bytes after the AVI data")
            size = int.from_bytes(chunk[4:8], "little")
            pos += 8 + size + (size & 1)
    if pos != total:
        raise FormatError(f"{what}: its frames end at byte {pos}, the member holds {total}")
    fh.seek(0)


def _decode_pyav(data, spec: CodecSpec, H: int, W: int) -> Iterator[np.ndarray]:
    import av

    src = io.BytesIO(data) if isinstance(data, (bytes, bytearray, memoryview)) else data
    ph, pw = _padded_size(spec, H, W)
    try:
        container = av.open(src, "r", format=spec.muxer)
    except (av.FFmpegError, ValueError, OSError) as e:  # ValueError / OSError: the file object's own
        raise FormatError(f"{spec.name} video stream: cannot open ({e})") from None
    try:
        st = container.streams.video[0] if container.streams.video else None
        if st is None:
            raise FormatError(f"{spec.name} video stream: no video track")
        st.thread_type = "AUTO"
        expect_h = 3 * ph if spec.layout == "luma" else ph
        cc = st.codec_context
        if cc is None:
            raise FormatError(f"{spec.name} video stream: no decodable video track")
        if (cc.width or pw) != pw or (cc.height or expect_h) != expect_h:
            raise FormatError(f"{spec.name} video stream: frames of {cc.width}x{cc.height}, expected "
                              f"{pw}x{expect_h}")
        # the decoder itself refuses much larger frames (a bitstream may claim another size than its
        # container header), so memory stays of the order of the declared shape; the margin covers
        # decoders that check their padded picture (mpeg4 adds edges around the macroblock grid)
        cc.options = {**cc.options, "max_pixels": str(4 * pw * expect_h + (1 << 16))}
        try:
            for frame in container.decode(st):
                fmt = frame.format
                name = fmt.name
                bits = _bits_of(name)
                if frame.height != expect_h or frame.width != pw:
                    raise FormatError(f"{spec.name} video stream: frame {frame.width}x{frame.height} "
                                      f"differs from the expected {pw}x{expect_h}")
                dtype = np.uint8 if bits <= 8 else np.uint16
                planes = []
                for p in frame.planes:
                    a = np.frombuffer(p, dtype=dtype)
                    planes.append(a.reshape(-1, p.line_size // a.itemsize)[: p.height, : p.width])
                q = _unpack(planes, spec, H, W, ph)
                yield q.astype(np.float64) / ((1 << bits) - 1)
        except (av.FFmpegError, ValueError) as e:
            raise FormatError(f"{spec.name} video stream: decoding failed ({e})") from None
    finally:
        container.close()


def _bits_of(pix_fmt: str) -> int:
    for b in (16, 14, 12, 10, 9):
        if f"p{b}" in pix_fmt:
            return b
    return 8


def _decode_opencv(data, spec: CodecSpec, H: int, W: int) -> Iterator[np.ndarray]:
    import cv2

    tmpdir = tempfile.mkdtemp(prefix="skingim_mp4v_")
    path = os.path.join(tmpdir, "v.avi")
    try:
        with open(path, "wb") as fh:
            if isinstance(data, (bytes, bytearray, memoryview)):
                fh.write(data)
            else:
                shutil.copyfileobj(data, fh, 1 << 20)
        cap = cv2.VideoCapture(path, cv2.CAP_FFMPEG)
        if not cap.isOpened():
            raise FormatError(f"{spec.name} video stream: OpenCV cannot open it")
        try:
            while True:
                ok, fr = cap.read()
                if not ok:
                    break
                if fr.shape[0] < H or fr.shape[1] < W:
                    raise FormatError(f"{spec.name} video stream: frame {fr.shape[:2]} smaller than {(H, W)}")
                yield fr[:H, :W, ::-1].astype(np.float64) / 255.0
        finally:
            cap.release()
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _svtav1_extra() -> str:
    """Extra SVT-AV1 parameters from the environment (``SKINGIM_SVTAV1_ASM``: the instruction-set
    level, e.g. ``sse2``, ``avx2``; used to check that the stream does not depend on it)."""
    asm = os.environ.get("SKINGIM_SVTAV1_ASM", "")
    return f":asm={asm}" if re.fullmatch(r"[a-z0-9_]{1,12}", asm) else ""
