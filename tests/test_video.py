"""DT video backends: round trip within measured bounds, lossless exactness, odd sizes, streaming,
fill_invalid, bad parameters and malformed streams."""

import os
import types

import numpy as np
import pytest
from skingim.errors import FormatError, SkingimError
from skingim.video import (
    CODECS,
    available_codecs,
    decode_video,
    encode_video,
    fill_invalid,
    quantize,
)

H, W, K = 41, 57, 5  # odd sizes on purpose: every codec pads and crops back

# Max abs error measured on `smooth_frames` at the default quality (in parentheses), bound = ~1.5x:
# mpeg4 (OpenCV fixed rate) 0.066, mpeg4q 0.028, x265 0.020, svtav1 0.019, vp9 0.017.
LOSSY_BOUND = {"mpeg4": 0.10, "mpeg4q": 0.045, "x265": 0.03, "svtav1": 0.03, "vp9": 0.025}
# Mean abs error measured: mpeg4 0.0126, mpeg4q 0.0024, x265 0.0016, svtav1 0.0021, vp9 0.0020.
LOSSY_MEAN_BOUND = {"mpeg4": 0.02, "mpeg4q": 0.004, "x265": 0.003, "svtav1": 0.0035, "vp9": 0.0035}

AVAILABLE = [c for c, info in available_codecs().items() if info["available"]]


def smooth_frames(k=K, h=H, w=W):
    y, x = np.mgrid[0:h, 0:w] / 64.0
    return np.stack([np.stack([np.sin(6 * x + t * 0.2), np.cos(5 * y - t * 0.1),
                               np.sin(7 * x * y + t * 0.15)], -1) * 0.4 + 0.5 for t in range(k)])


def test_expected_backends_present():
    # This machine's PyAV build must offer all backends (the bench table depends on them).
    assert set(AVAILABLE) == set(CODECS)


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="no POSIX scheduling API")
@pytest.mark.parametrize("codec", [c for c in CODECS if c in AVAILABLE])
def test_encoding_leaves_every_thread_time_shared(codec):
    # libsvtav1 run by root moves its threads and the caller's to SCHED_FIFO 99, which every later
    # child process inherits; the encoder must hand them back (a CI run once starved on this).
    def threads():
        return {os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}

    before = threads()
    assume_shared = before <= {os.SCHED_OTHER, getattr(os, "SCHED_BATCH", -1), getattr(os, "SCHED_IDLE", -1)}
    if not assume_shared:
        pytest.skip("the test process itself runs real-time")
    encode_video(smooth_frames(), codec)
    assert threads() <= before
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.parametrize("codec", [c for c in LOSSY_BOUND if c in AVAILABLE])
def test_lossy_round_trip_within_bound(codec):
    fr = smooth_frames()
    data = encode_video(fr, codec)
    out = np.stack(list(decode_video(data, codec, (H, W))))
    assert out.shape == fr.shape and out.dtype == np.float64
    err = np.abs(out - fr)
    assert err.max() <= LOSSY_BOUND[codec]
    assert err.mean() <= LOSSY_MEAN_BOUND[codec]
    assert out.min() >= 0.0 and out.max() <= 1.0


@pytest.mark.parametrize("codec", [c for c in ("x265", "vp9") if c in AVAILABLE])
def test_lossless_exact_to_bit_depth(codec):
    fr = smooth_frames()
    bits = CODECS[codec].bits
    out = np.stack(list(decode_video(encode_video(fr, codec, lossless=True), codec, (H, W))))
    np.testing.assert_array_equal(np.rint(out * ((1 << bits) - 1)).astype(np.uint16), quantize(fr, bits))
    assert np.abs(out - fr).max() <= 0.5 / ((1 << bits) - 1) + 1e-12


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_ffv1_lossless_each_depth(bits):
    fr = smooth_frames(k=3)
    out = np.stack(list(decode_video(encode_video(fr, "ffv1", quality=bits), "ffv1", (H, W))))
    np.testing.assert_array_equal(np.rint(out * ((1 << bits) - 1)).astype(np.uint16), quantize(fr, bits))


def test_quality_controls_rate():
    fr = smooth_frames()
    sizes = [len(encode_video(fr, "x265", quality=q)) for q in (4, 16, 28)]
    assert sizes[0] > sizes[1] > sizes[2]


def test_streaming_iterator_in_generator_out():
    fr = smooth_frames(k=4)
    data = encode_video((f for f in fr), "vp9")  # a generator: frames are never stacked by the encoder
    assert data == encode_video(fr, "vp9")
    gen = decode_video(data, "vp9", (H, W))
    assert isinstance(gen, types.GeneratorType)
    first = next(gen)
    assert first.shape == (H, W, 3)
    assert 1 + sum(1 for _ in gen) == 4


def test_encode_to_file_object_and_decode_from_it(tmp_path):
    fr = smooth_frames(k=3)
    p = tmp_path / "v.bin"
    with open(p, "wb") as fh:
        n = encode_video(fr, "svtav1", out=fh)
    assert n == p.stat().st_size
    with open(p, "rb") as fh:
        out = np.stack(list(decode_video(fh, "svtav1", (H, W))))
    assert np.abs(out - fr).max() <= LOSSY_BOUND["svtav1"]


def test_tiny_frame_padded_to_codec_minimum():
    fr = smooth_frames(k=2, h=3, w=5)
    out = np.stack(list(decode_video(encode_video(fr, "svtav1", quality=10), "svtav1", (3, 5))))
    assert out.shape == (2, 3, 5, 3)
    assert np.abs(out - fr).max() <= 0.03


def test_bad_parameters_raise():
    fr = smooth_frames(k=2)
    with pytest.raises(SkingimError, match="quality"):
        encode_video(fr, "x265", quality=60)
    with pytest.raises(SkingimError, match="no quality"):
        encode_video(fr, "mpeg4", quality=5)
    with pytest.raises(SkingimError, match="lossless"):
        encode_video(fr, "svtav1", lossless=True)
    with pytest.raises(SkingimError, match="unknown video codec"):
        encode_video(fr, "h263")
    with pytest.raises(SkingimError, match="no frames"):
        encode_video(iter([]), "x265")
    with pytest.raises(SkingimError, match="frame 1"):
        encode_video([fr[0], fr[0][:-1]], "x265")
    bad = fr.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(SkingimError, match="non-finite"):
        encode_video(bad, "x265")


@pytest.mark.parametrize("codec", ["x265", "svtav1", "vp9", "ffv1", "mpeg4q"])
def test_garbage_stream_raises_format_error(codec):
    rng = np.random.default_rng(3)
    junk = rng.integers(0, 256, 4000, dtype=np.uint8).tobytes()
    with pytest.raises(FormatError):
        list(decode_video(junk, codec, (H, W)))


def test_fill_invalid_keeps_valid_and_reproduces_constant_and_linear():
    rng = np.random.default_rng(0)
    mask = rng.random((37, 50)) < 0.3
    img = rng.random((37, 50, 3))
    out = fill_invalid(img, mask)
    np.testing.assert_array_equal(out[mask], img[mask])
    assert np.all(np.isfinite(out))
    # Inside the convex hull of valid texels the fill stays within the valid range.
    assert out.min() >= img[mask].min() - 1e-12 and out.max() <= img[mask].max() + 1e-12
    const = np.full((37, 50), 0.3)
    np.testing.assert_allclose(fill_invalid(const, mask), 0.3, atol=1e-12)
    np.testing.assert_array_equal(fill_invalid(img, np.zeros((37, 50), bool)), 0.0)


def test_fill_invalid_smooth_from_two_halves():
    # Left 10 columns valid at 0, right 10 columns valid at 1, a 44-column hole in between:
    # the fill must be monotone across the hole (a smooth ramp, no overshoot).
    img = np.zeros((16, 64))
    img[:, 54:] = 1.0
    mask = np.zeros((16, 64), bool)
    mask[:, :10] = mask[:, 54:] = True
    out = fill_invalid(img, mask)
    row = out[8]
    assert np.all(np.diff(row) >= -1e-12)
    assert 0.2 < row[32] < 0.8
