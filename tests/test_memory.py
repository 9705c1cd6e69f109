"""Bounded encoder memory: frames are read per segment from a lazy source, so the encoder's peak
(numpy allocations, counted by tracemalloc) does not grow with the frame count; `encode_stream`
codes frames from a generator; `FrameSource` reads what an array would hold."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation, encode_stream
from skingim.errors import SkingimError
from skingim.io import load_animation, save_animation
from skingim.io.frames import FrameSource, frame_bounds

from datasets_scripts import synthetic as S

OPTS = dict(width=32, bones=3, decompose_frames=12, codec="vp9", segment_seconds=0.5, dt="on",
            max_texel_error=0.5)


@pytest.fixture(scope="module")
def cycle():
    """(P (24,n,3) float64 twisting cylinder, F) played forward and back when looped."""
    d = S.twisting_cylinder(n_vertices=600, frames=24, fps=20.0)
    return d["vertices"].astype(np.float64), d["faces"].astype(np.int64)


def _looped(P: np.ndarray, k: int) -> np.ndarray:
    cycle = np.concatenate([P, P[-2:0:-1]])
    return cycle[np.arange(k) % len(cycle)]


def _held_encode(P, F, path: Path) -> tuple[int, dict]:
    """Largest memory (tracemalloc's current traced bytes) held by the encoder at the end of the
    static stages and of every segment, while loading `P` lazily from an npz and encoding it.

    The state between segments is what would grow with the frame count; transient peaks inside a
    segment are bounded by the segment (and dominated by lzma's fixed compressor tables, ~0.7 GB
    of address space at preset 9e, which would hide a growth of a few MB in tracemalloc's peak)."""
    from skingim.animation import Animation

    src = path.with_suffix(".npz")
    save_animation(Animation(P=P, F=F, fps=20.0), src)
    held = []

    def progress(done, total, message):
        if message in ("static done", "DT frames"):
            held.append(tracemalloc.get_traced_memory()[0])

    tracemalloc.start()
    try:
        anim = load_animation(src, lazy=True)
        assert isinstance(anim.P, FrameSource)
        summary = encode_animation(anim, path, progress=progress, **OPTS)
    finally:
        tracemalloc.stop()
    assert len(held) == 1 + -(-len(P) // 10)  # the static stages, then every segment of 10 frames
    return max(held), summary


def test_encoder_memory_does_not_grow_with_frames(cycle, tmp_path):
    P, F = cycle
    k1, k2 = 30, 180
    _held_encode(_looped(P, k1), F, tmp_path / "warm.sgim")  # imports and caches: once per process
    held1, s1 = _held_encode(_looped(P, k1), F, tmp_path / "short.sgim")
    held2, s2 = _held_encode(_looped(P, k2), F, tmp_path / "long.sgim")
    assert (s1["frames"], s2["frames"]) == (k1, k2)
    # Holding the input once as float64 would add (k2 - k1) frames x n x 24 bytes (2.2 MB here);
    # the per-frame state the encoder keeps (DT scales, bounds, segment records) is ~0.2 kB a frame.
    extra_frames = (k2 - k1) * P.shape[1] * 3 * 8
    assert held2 - held1 < 0.1 * extra_frames, (held1, held2, extra_frames)
    # and the long file decodes within the correction threshold everywhere
    Pl = _looped(P, k2)
    with Decoder(tmp_path / "long.sgim") as d:
        bound = 0.5 / 100 * d.header.source["diag"]
        err = max(float(np.linalg.norm(Y - Pl[f], axis=1).max()) for f, Y in enumerate(d.frames()))
    assert err <= bound * (1 + 1e-9), (err, bound)


def test_lazy_npz_and_folder_read_the_same_frames(cycle, tmp_path):
    from skingim.animation import Animation

    P, F = cycle
    anim = Animation(P=P[:7], F=F, fps=20.0)
    save_animation(anim, tmp_path / "a.npz")
    save_animation(anim, tmp_path / "frames", format="ply")
    eager = load_animation(tmp_path / "a.npz")
    for src in (tmp_path / "a.npz", tmp_path / "frames"):
        lazy = load_animation(src, lazy=True)
        assert isinstance(lazy.P, FrameSource) and lazy.P.shape == eager.P.shape
        np.testing.assert_array_equal(lazy.P[3], eager.P[3])
        np.testing.assert_array_equal(lazy.P[2:5], eager.P[2:5])
        np.testing.assert_array_equal(lazy.P[[6, 0, 4]], eager.P[[6, 0, 4]])
        np.testing.assert_array_equal(np.asarray(lazy.P), eager.P)
        lo, hi = frame_bounds(lazy.P)
        np.testing.assert_array_equal(lo, eager.P.min(axis=1))
        np.testing.assert_array_equal(hi, eager.P.max(axis=1))


def test_lazy_frames_report_a_bad_frame_when_read(cycle, tmp_path):
    from skingim.animation import Animation

    P, F = cycle
    bad = P[:5].copy()
    bad[3, 17, 1] = np.nan
    save_animation(Animation(P=bad, F=F), tmp_path / "bad.npz")
    lazy = load_animation(tmp_path / "bad.npz", lazy=True)  # frame 0 checked at once
    np.testing.assert_array_equal(lazy.P[2], bad[2].astype(np.float32))
    with pytest.raises(SkingimError, match=r"bad\.npz \(frame 3\): vertex 17 has a NaN"):
        lazy.P[3]
    save_animation(Animation(P=P[:4], F=F), tmp_path / "fr")
    Fb = F.copy()
    Fb[5] = Fb[5][::-1]
    save_animation(Animation(P=P[2:3], F=Fb), tmp_path / "fr" / "frame_0002.obj")
    lazy = load_animation(tmp_path / "fr", lazy=True)
    with pytest.raises(SkingimError, match=r"frame_0002\.obj \(frame 2\): face 5 is"):
        lazy.P[1:3]


def test_encode_stream_from_a_generator(cycle, tmp_path):
    P, F = cycle
    k = 70
    Pl = _looped(P, k)
    produced = []

    def frames():  # a simulation that yields frames one at a time
        for f in range(k):
            produced.append(f)
            yield Pl[f].astype(np.float32)

    out = tmp_path / "stream.sgim"
    s = encode_stream(frames(), F, out, fps=20.0, first_frames=24, **OPTS)
    assert produced == list(range(k)) and s["frames"] == k
    with Decoder(out) as d:
        assert d.n_frames == k
        assert [(g.first, g.frames) for g in d.reader.segments] == [(10 * i, 10) for i in range(7)]
        # the threshold is relative to the first 24 frames' smallest diagonal; every frame keeps it
        fd = np.linalg.norm(Pl[:24].max(axis=1) - Pl[:24].min(axis=1), axis=1).min()
        err = max(float(np.linalg.norm(Y - Pl[f], axis=1).max()) for f, Y in enumerate(d.frames()))
    assert err <= 0.5 / 100 * fd * (1 + 1e-9)
    with pytest.raises(SkingimError, match="frame 30 has shape"):
        encode_stream((Pl[f] if f != 30 else Pl[f][:-1] for f in range(k)), F, tmp_path / "x.sgim",
                      fps=20.0, first_frames=24, **OPTS)
    assert not (tmp_path / "x.sgim").exists()


def test_encode_stream_with_a_given_skeleton(tmp_path):
    """A given skeleton fixes the bones and weights; every frame's transforms are fitted to them,
    within a few percent of the rate with the skeleton's own poses."""
    from skingim.animation import Animation, Skeleton

    d = S.twisting_cylinder(n_vertices=600, frames=40, fps=20.0)
    P, F = d["vertices"].astype(np.float64), d["faces"].astype(np.int64)
    opts = dict(skinning="lbs", width=32, codec="vp9", segment_seconds=0.5, max_texel_error=0.5)
    head = Skeleton(R=d["rotations"][:10], T=d["translations"][:10], W=d["weights"])
    s = encode_stream(iter(P), F, tmp_path / "s.sgim", fps=20.0, first_frames=10, rest=d["rest_vertices"],
                      skeleton=head, **opts)
    full = Animation(P=P, F=F, fps=20.0, rest=d["rest_vertices"],
                     skeleton=Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"]))
    ref = encode_animation(full, tmp_path / "ref.sgim", **opts)
    assert s["frames"] == 40 and s["bones"] == 2
    assert s["bpvf_total"] <= 1.1 * ref["bpvf_total"], (s["bpvf_total"], ref["bpvf_total"])
    with Decoder(tmp_path / "s.sgim") as dec:
        bound = 0.5 / 100 * dec.header.source["diag"]
        err = max(float(np.linalg.norm(Y - P[f], axis=1).max()) for f, Y in enumerate(dec.frames()))
    assert err <= bound * (1 + 1e-9), (err, bound)


def test_encode_stream_at_a_bound_with_fewer_first_frames_than_a_segment(cycle, tmp_path):
    """The residual basis is trained on the first frames, whose last segment is then only the head of
    the stream's (first 10 frames, segments of 20): the stream codes that segment whole (it wrote
    10 frames of poses for a 20-frame segment, a file the decoder refused), and every frame of every
    segment keeps the bound."""
    from skingim.metrics import max_vertex_error_pct

    P, F = cycle
    Pl = _looped(P, 50)
    out = tmp_path / "s.sgim"
    s = encode_stream(iter(Pl), F, out, fps=20.0, first_frames=10, target_error=0.3, bones=3,
                      segment_seconds=1.0)
    with Decoder(out) as d:
        assert [(g.first, g.frames) for g in d.reader.segments] == [(0, 20), (20, 20), (40, 10)]
        D = np.stack([np.asarray(Y, dtype=np.float64) for Y in d.frames()])
    assert s["frames"] == 50 and len(D) == 50
    assert max_vertex_error_pct(Pl, D, per_frame=True) <= 0.3
