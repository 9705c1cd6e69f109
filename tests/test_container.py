""".sgim container: golden bytes, round trip, streaming members, and every malformed-file case
(truncation at every offset, a flipped bit at every offset, wrong magic / version, missing members)."""

import hashlib
import os

import numpy as np
import pytest
from skingim.container import MAGIC, ContainerReader, ContainerWriter
from skingim.errors import FormatError, SkingimError
from skingim.video import decode_video, encode_video

# The tiny container written by `write_golden`, byte for byte (249 bytes; layout in docs/format.md).
GOLDEN_HEX = (
    "895347494d0d0a1a0200000000000000044404e54d454d420000080051000000000000006d616e69666573747f5bcfbb"
    "7b226d616e69666573745f76657273696f6e223a312c226d656d62657273223a5b2269736d225d2c226d6f64656c223a"
    "7b226f6666736574223a5b302e352c2d312c325d2c2273697a65223a312e357d7d55be53204d454d4201000300030000"
    "000000000069736dd8a7bef578797a67ba8eeb4d454d42020005000500000000000000706f7365737ce20e2100010203"
    "04ccd35a5153454e4402000000f900000000000000578c9f9d8a0eaface1be8215d0b369a704c8decb3cb9f07441582a"
    "c0659213829f987019"
)
GOLDEN_MANIFEST = {"manifest_version": 1, "members": ["ism"], "model": {"offset": [0.5, -1, 2], "size": 1.5}}
GOLDEN_MEMBERS = {"ism": b"xyz", "poses": bytes(range(5))}


def write_golden(path):
    with ContainerWriter(path, {"model": {"offset": [0.5, -1, 2], "size": 1.5}, "members": ["ism"]}) as w:
        w.add("ism", b"xyz")
        w.add("poses", bytes(range(5)), section="stream")


def content(path):
    with ContainerReader(path) as r:
        return r.manifest, {n: r.read(n) for n in r.names()}, r.names("rest"), r.names("stream")


def test_golden_bytes(tmp_path):
    p = tmp_path / "g.sgim"
    write_golden(p)
    assert p.read_bytes().hex() == GOLDEN_HEX
    assert p.read_bytes()[:8] == MAGIC


def test_read_golden(tmp_path):
    p = tmp_path / "g.sgim"
    p.write_bytes(bytes.fromhex(GOLDEN_HEX))
    manifest, members, rest, stream = content(p)
    assert manifest == GOLDEN_MANIFEST
    assert members == GOLDEN_MEMBERS
    assert rest == ["ism"] and stream == ["poses"]
    with ContainerReader(p) as r:
        assert r.version == (2, 0)
        assert r.sizes() == {"manifest": 81, "ism": 3, "poses": 5}
        ss = r.section_sizes()
        assert ss["total"] == 249 and ss["stream"] == 16 + 5 + 4 + 5 + 4
        # the file digest is the SHA-256 of every byte before it
        assert r.digest == hashlib.sha256(p.read_bytes()[:-36]).hexdigest()
        assert r.section("poses") == "stream"


def test_every_truncation_raises(tmp_path):
    good = bytes.fromhex(GOLDEN_HEX)
    p = tmp_path / "t.sgim"
    for n in range(len(good)):
        p.write_bytes(good[:n])
        with pytest.raises(FormatError, match="t.sgim"):
            content(p)
    p.write_bytes(good + b"\0")  # trailing bytes are rejected too
    with pytest.raises(FormatError, match="file size"):
        content(p)


def test_every_bit_flip_raises_or_is_harmless(tmp_path):
    good = bytes.fromhex(GOLDEN_HEX)
    ref = content_of_bytes(tmp_path, good)
    rng = np.random.default_rng(7)
    p = tmp_path / "f.sgim"
    raised = 0
    for i in range(len(good)):
        bad = bytearray(good)
        bad[i] ^= 1 << int(rng.integers(0, 8))
        p.write_bytes(bytes(bad))
        try:
            got = content(p)
        except FormatError:
            raised += 1
            continue
        assert got == ref  # only possible if the flip hit slack; this format has none
    assert raised == len(good)


def content_of_bytes(tmp_path, data):
    p = tmp_path / "ref.sgim"
    p.write_bytes(data)
    return content(p)


def test_wrong_magic_version_and_missing_member(tmp_path):
    good = bytearray(bytes.fromhex(GOLDEN_HEX))
    p = tmp_path / "m.sgim"
    p.write_bytes(b"PK\x03\x04" + bytes(good[4:]))
    with pytest.raises(FormatError, match="wrong magic"):
        ContainerReader(p)
    # Versions 3.0 and 1.0 with a correct header checksum: refused by version, not by checksum.
    import struct
    import zlib

    for major, msg in ((3, "unsupported container version 3.0"), (1, "version 1.0 has no file digest")):
        head = MAGIC + struct.pack("<HHI", major, 0, 0)
        p.write_bytes(head + struct.pack("<I", zlib.crc32(head)) + bytes(good[20:]))
        with pytest.raises(FormatError, match=msg):
            ContainerReader(p)
    p.write_bytes(bytes(good))
    with ContainerReader(p) as r, pytest.raises(FormatError, match="missing member 'wsm'"):
        r.read("wsm")
    # A file whose manifest promises a member the file lacks.
    q = tmp_path / "promise.sgim"
    w = ContainerWriter(q, {"members": ["ism"]})
    w.add("other", b"1")
    w.manifest = {"members": []}  # bypass the writer's own check to forge such a file
    w.close()
    with pytest.raises(FormatError, match=r"missing member\(s\) \['ism'\]"):
        ContainerReader(q)
    with pytest.raises(FormatError, match="cannot open"):
        ContainerReader(tmp_path / "nope.sgim")


def test_writer_checks_and_atomicity(tmp_path):
    p = tmp_path / "w.sgim"
    write_golden(p)
    with pytest.raises(SkingimError, match="never added"):
        with ContainerWriter(p, {"members": ["mcgim"]}) as w:
            w.add("ism", b"1")
    with pytest.raises(RuntimeError):
        with ContainerWriter(p, {}) as w:
            w.add("ism", b"2")
            raise RuntimeError("caller failed")
    assert p.read_bytes().hex() == GOLDEN_HEX  # the old file is untouched
    assert sorted(os.listdir(tmp_path)) == ["w.sgim"]  # no temp files left
    with ContainerWriter(tmp_path / "x.sgim", {}) as w:
        w.add("a", b"1")
        with pytest.raises(SkingimError, match="duplicate"):
            w.add("a", b"2")
        w.add("s", b"3", section="stream")
        with pytest.raises(SkingimError, match="after stream"):
            w.add("b", b"4")
        m = w.add_stream("v")
        with pytest.raises(SkingimError, match="still open"):
            w.add("c", b"5", section="stream")
        m.close()
    with pytest.raises(SkingimError, match="JSON"):
        ContainerWriter(tmp_path / "y.sgim", {"x": np.float32(1)})
    assert sorted(os.listdir(tmp_path)) == ["w.sgim", "x.sgim"]


def test_streamed_video_member_round_trip(tmp_path):
    y, x = np.mgrid[0:33, 0:47] / 64.0
    fr = np.stack([np.stack([np.sin(6 * x + t * 0.2), np.cos(5 * y - t * 0.1), x * y], -1) * 0.4 + 0.5
                   for t in range(4)])
    p = tmp_path / "v.sgim"
    manifest = {"video": {"member": "dt_video", "codec": "vp9", "shape": [33, 47], "frames": 4},
                "members": ["dt_video"]}
    with ContainerWriter(p, manifest) as w:
        w.add("mcgim", b"\1" * 1000)
        with w.add_stream("dt_video") as m:  # the muxer writes (and seeks) inside the member
            n = encode_video(fr, "vp9", out=m)
    with ContainerReader(p) as r:
        assert r.sizes()["dt_video"] == n
        assert r.read("dt_video") == encode_video(fr, "vp9")
        v = r.manifest["video"]
        out = np.stack(list(decode_video(r.open_stream("dt_video"), v["codec"], v["shape"])))
        r.verify()
    assert np.abs(out - fr).max() <= 0.025
    # A corrupted video byte is caught when the file is opened, whatever is read afterwards.
    data = bytearray(p.read_bytes())
    data[len(data) - 100] ^= 0x10
    p.write_bytes(bytes(data))
    with pytest.raises(FormatError, match="member 'dt_video' fails its checksum"):
        ContainerReader(p)
