"""Segmented streams: each segment decodes on its own given the rest package, a frame range reads
only its segments (bytes counted through the container reader), and a file cut off after segment k
still decodes the frames before the cut."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.errors import FormatError

from datasets_scripts import synthetic as S

K, PER = 40, 6  # 40 frames at 30 fps, segments of 0.2 s = 6 frames: 7 segments, the last of 4


@pytest.fixture(scope="module")
def twist40():
    d = S.twisting_cylinder(n_vertices=800, frames=K)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    return Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)


@pytest.fixture(scope="module")
def encoded(twist40, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("seg")
    seg, one = tmp / "seg.sgim", tmp / "one.sgim"
    opts = dict(width=48, skinning="lbs", codec="vp9", max_texel_error=0.2, dt=True,
                connectivity="original")
    s_seg = encode_animation(twist40, seg, segment_seconds=0.2, **opts)
    s_one = encode_animation(twist40, one, segment_seconds=0, **opts)
    return seg, one, s_seg, s_one


def test_segments_layout_and_error_bound(twist40, encoded):
    seg, one, s_seg, s_one = encoded
    with Decoder(seg) as d, Decoder(one) as d1:
        assert [(s.first, s.frames) for s in d.reader.segments] == [(6 * i, 6) for i in range(6)] + [(36, 4)]
        assert d.header.segment_frames == PER and d.header.segment_count == 7
        assert [(s.first, s.frames) for s in d1.reader.segments] == [(0, K)]
        Y, Y1 = np.stack(list(d.frames())), np.stack(list(d1.frames()))
        bound = 0.2 / 100 * d.header.source["diag"]
    # the corrections bound every vertex's error by the threshold (0.2 % of the diagonal) either way
    for out in (Y, Y1):
        err = np.linalg.norm(out - twist40.P, axis=2).max()
        assert err <= bound * (1 + 1e-9), err
    # the rest package does not depend on the segmentation (but for the manifest's segment count)
    assert abs(s_seg["bytes_rest"] - s_one["bytes_rest"]) <= 4
    assert s_seg["bytes_stream"] > s_one["bytes_stream"]  # seven key frames cost more than one


def test_frame_range_reads_rest_and_its_segments_only(encoded):
    seg = encoded[0]
    with Decoder(seg) as d:
        full = np.stack(list(d.frames()))
    with Decoder(seg) as d:
        opened = d.reader.bytes_read
        rest = d.reader.section_sizes()["rest"]
        assert opened <= rest + 64 * len(d.reader.segments)  # rest package and segment headers
        part = np.stack(list(d.frames(32, 38)))  # frames of segments 5 (30:36) and 6 (36:40)
        read = d.reader.bytes_read - opened
        segs = d.reader.segments
        assert read == segs[5].body + segs[6].body
        assert read < 0.4 * sum(s.body for s in segs)
    np.testing.assert_array_equal(part, full[32:38])  # a segment decodes alike alone or in a run


def test_truncated_file_decodes_the_segments_before_the_cut(encoded, tmp_path, capsys):
    seg = encoded[0]
    with Decoder(seg) as d:
        full = np.stack(list(d.frames()))
        s3 = d.reader.segments[3]
    cut = tmp_path / "cut.sgim"
    cut.write_bytes(seg.read_bytes()[:s3.start + s3.size // 2])  # inside segment 3 (frames 18:24)
    with Decoder(cut) as d:
        assert d.available_frames == 18 and not d.reader.complete
        np.testing.assert_array_equal(np.stack(list(d.frames(0, 18))), full[:18])
        with pytest.raises(FormatError, match=r"cut.sgim: frame 23 is not in the file.*inside segment 3"):
            list(d.frames(10, 24))
    assert main(["decode", str(cut), "-o", str(tmp_path / "ok.npz"), "--frames", "6:18"]) == 0
    with np.load(tmp_path / "ok.npz") as z:
        np.testing.assert_allclose(z["vertices"], full[6:18].astype(np.float32))
    capsys.readouterr()
    assert main(["decode", str(cut), "-o", str(tmp_path / "bad.npz"), "--frames", "12:30"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cut.sgim" in err[0] and "segment 3" in err[0]
    assert not (tmp_path / "bad.npz").exists()
