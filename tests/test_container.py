""".sgim container: golden bytes, round trip, streaming members, and every malformed-file case
(truncation at every offset, a flipped bit at every offset, wrong magic / version, missing members)."""

import hashlib
import os
import struct

import numpy as np
import pytest
from skingim.container import MAGIC, ContainerReader, ContainerWriter
from skingim.errors import FormatError, SkingimError
from skingim.video import decode_video, encode_video

# The tiny container written by `write_golden` (version 4: the manifest one .xz stream), byte for byte.
GOLDEN_HEX = (
    "895347494d0d0a1a0400000000000000834d6b234d454d42000008008c000000000000006d616e6966657374b63c2126"
    "fd377a585a000004e6d6b446020021011c00000010cf58cce00050004e5d003d8889a6543fe08d3572e88c3f08e290b1"
    "bde77608734b62f78178f65a137bced85e110febe615ccecd092dc6002cf1e49a6a15d2da20c2784877ed1a07fa79575"
    "b51797c75907cccd4bdbc59100000000910216662695041b00016a516457f8a31fb6f37d010000000004595a0dfce2bd"
    "4d454d4201000300030000000000000069736dd8a7bef578797a67ba8eeb52454e4401000000ea56578b1fbe7343ea15"
    "be8083596346b981aa1e42fdee288f60615ea734358c0de31ba75345474d000000000000000003000000010000002500"
    "000000000000bf37625c8b101a824e9257bfc80576b8c20bf254d0832ca574abf2d1d476b922c9b9b1224d454d420200"
    "0800050000000000000073302f706f7365730cf451cf0001020304ccd35a515345474d01000000030000000200000002"
    "00000047000000000000001f69c63333ac505b32f63466dc3707df17774c127decaab26d98b3652c2bd90d1cca63654d"
    "454d4202000800020000000000000073312f706f736573cd07df9461626d48839e4d454d420200040009000000000000"
    "0073312f7644ea5ecb070707070707070707008f92ab53454e44020000002a0200000000000072d27ec0883e1291b275"
    "5d7c927bf328763fa3104a2ff4e227579c2cdd5a971dfdd09001"
)
# The same container as version 3 wrote it (the manifest as plain JSON): still read.
GOLDEN_V3_HEX = (
    "895347494d0d0a1a03000000000000009a44ae294d454d420000080051000000000000006d616e69666573747f5bcfbb"
    "7b226d616e69666573745f76657273696f6e223a312c226d656d62657273223a5b2269736d225d2c226d6f64656c223a"
    "7b226f6666736574223a5b302e352c2d312c325d2c2273697a65223a312e357d7d55be53204d454d4201000300030000"
    "000000000069736dd8a7bef578797a67ba8eeb52454e4401000000d23c04ba2cc0edd2b9ae42ff2320155b0ee803be06"
    "ab25f7c77e7186ecd5079f6f8be9075345474d000000000000000003000000010000002500000000000000c59caa7e93"
    "e133bba0afedbf37af78c1c93f327e9bf841588169df7d64e0eba7712d43254d454d4202000800050000000000000073"
    "302f706f7365730cf451cf0001020304ccd35a515345474d010000000300000002000000020000004700000000000000"
    "83619acbe6133829db080694209a3b71a37eadc851c21d3a21c9c6c5407efbce80fc7a204d454d420200080002000000"
    "0000000073312f706f736573cd07df9461626d48839e4d454d4202000400090000000000000073312f7644ea5ecb0707"
    "07070707070707008f92ab53454e4402000000ef010000000000009c8fb96de4e4126f3b928e1319d54a8bebafff0db6"
    "49a12d9b0463e374d8342c7f6e4656"
)
GOLDEN_MANIFEST = {"manifest_version": 1, "members": ["ism"], "model": {"offset": [0.5, -1, 2], "size": 1.5}}
GOLDEN_MEMBERS = {"ism": b"xyz", "s0/poses": bytes(range(5)), "s1/poses": b"ab", "s1/v": b"\7" * 9}


def write_golden(path):
    with ContainerWriter(path, {"model": {"offset": [0.5, -1, 2], "size": 1.5}, "members": ["ism"]}) as w:
        w.add("ism", b"xyz")
        w.begin_segment(0, 3)
        w.add("s0/poses", bytes(range(5)), section="stream")
        w.begin_segment(3, 2)
        w.add("s1/poses", b"ab", section="stream")
        w.add("s1/v", b"\7" * 9, section="stream")


def content(path):
    """Everything in a file, strictly: every segment verified, an incomplete file refused."""
    with ContainerReader(path) as r:
        r.verify()
        return r.manifest, {n: r.read(n) for n in r.names()}, r.names("rest"), r.names("stream")


def test_golden_bytes(tmp_path):
    p = tmp_path / "g.sgim"
    write_golden(p)
    data = p.read_bytes()
    assert data.hex() == GOLDEN_HEX
    assert data[:8] == MAGIC and struct.unpack("<HH", data[8:12]) == (4, 0)
    # the rest digest is the SHA-256 of every byte before it (and the REND tag and count)
    rend = data.index(b"REND")
    assert data[rend + 8:rend + 40] == hashlib.sha256(data[:rend + 8]).digest()
    # segment 0: its digest covers the rest digest, its records and its header fields
    seg = rend + 44
    tag, index, first, frames, members, body = struct.unpack("<4sIIIIQ", data[seg:seg + 28])
    assert (tag, index, first, frames, members) == (b"SEGM", 0, 0, 3, 1)
    fields = struct.pack("<IIIIQ", index, first, frames, members, body)
    want = hashlib.sha256(data[rend + 8:rend + 40] + data[seg + 64:seg + 64 + body] + fields).digest()
    assert data[seg + 28:seg + 60] == want


def test_reads_version_3(tmp_path):
    p = tmp_path / "g3.sgim"
    p.write_bytes(bytes.fromhex(GOLDEN_V3_HEX))
    manifest, members, _, _ = content(p)
    assert manifest == GOLDEN_MANIFEST and members == GOLDEN_MEMBERS
    with ContainerReader(p) as r:
        assert r.version == (3, 0)


def test_read_golden(tmp_path):
    p = tmp_path / "g.sgim"
    p.write_bytes(bytes.fromhex(GOLDEN_HEX))
    manifest, members, rest, stream = content(p)
    assert manifest == GOLDEN_MANIFEST
    assert members == GOLDEN_MEMBERS
    assert rest == ["ism"] and stream == ["s0/poses", "s1/poses", "s1/v"]
    with ContainerReader(p) as r:
        assert r.version == (4, 0) and r.complete and r.tail_error is None
        assert [(s.index, s.first, s.frames, s.members) for s in r.segments] == [(0, 0, 3, 1), (1, 3, 2, 2)]
        assert r.names() == ["ism"]  # segment members appear once their segment is read
        assert r.segment(1) == ["s1/poses", "s1/v"] and r.segment_of(4) == 1
        ss = r.section_sizes()
        assert ss["total"] == len(GOLDEN_HEX) // 2
        assert ss["stream"] == 64 * 2 + (20 + 8 + 5 + 4) + (20 + 8 + 2 + 4) + (20 + 4 + 9 + 4)
        assert r.section("s1/v") == "stream"


def test_every_truncation_raises_strictly_and_keeps_whole_segments(tmp_path):
    good = bytes.fromhex(GOLDEN_HEX)
    p = tmp_path / "t.sgim"
    with ContainerReader(_write(tmp_path / "g.sgim", good)) as r:
        rest_end = r.segments[0].start
        seg_ends = [s.start + s.size for s in r.segments]
    for n in range(len(good)):
        p.write_bytes(good[:n])
        with pytest.raises(FormatError, match="t.sgim"):
            content(p)
        if n < rest_end:  # the rest package is needed whole
            with pytest.raises(FormatError, match="t.sgim"):
                ContainerReader(p)
            continue
        with ContainerReader(p) as r:  # a cut inside the segments: the whole ones still read
            whole = sum(e <= n for e in seg_ends)
            assert not r.complete and len(r.segments) == whole and r.tail_error
            for i in range(whole):
                assert {m: r.read(m) for m in r.segment(i)} == {
                    m: v for m, v in GOLDEN_MEMBERS.items() if m.startswith(f"s{i}/")}
            with pytest.raises(FormatError, match=f"t.sgim: segment {whole} is not in the file"):
                r.segment(whole)
            if whole < 2:
                with pytest.raises(FormatError, match="t.sgim: frame 4 is not in the file"):
                    r.segment_of(4)
    p.write_bytes(good + b"\0")  # trailing bytes are rejected too
    with pytest.raises(FormatError, match="file size"):
        content(p)


def _write(p, data):
    p.write_bytes(data)
    return p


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
    # Versions 4.0, 2.0 and 1.0 with a correct header checksum: refused by version, not by checksum.
    import zlib

    for major, msg in ((5, "unsupported container version 5.0"), (2, "version 2.0 has no segments"),
                       (1, "version 1.0 has no segments")):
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
        with pytest.raises(SkingimError, match="outside a segment"):
            w.add("s", b"3", section="stream")
        w.begin_segment(0, 2)
        w.add("s", b"3", section="stream")
        with pytest.raises(SkingimError, match="after stream"):
            w.add("b", b"4")
        with pytest.raises(SkingimError, match="do not follow"):
            w.begin_segment(3, 1)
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
    manifest["members"] = ["mcgim"]
    with ContainerWriter(p, manifest) as w:
        w.add("mcgim", b"\1" * 1000)
        w.begin_segment(0, 4)
        with w.add_stream("dt_video") as m:  # the muxer writes (and seeks) inside the member
            n = encode_video(fr, "vp9", out=m)
    with ContainerReader(p) as r:
        r.segment(0)
        assert r.sizes()["dt_video"] == n
        assert r.read("dt_video") == encode_video(fr, "vp9")
        v = r.manifest["video"]
        out = np.stack(list(decode_video(r.open_stream("dt_video"), v["codec"], v["shape"])))
        r.verify()
    assert np.abs(out - fr).max() <= 0.025
    # A corrupted video byte is caught when its segment is read, before any member of it is served.
    data = bytearray(p.read_bytes())
    data[len(data) - 100] ^= 0x10
    p.write_bytes(bytes(data))
    with ContainerReader(p) as r, pytest.raises(FormatError, match="segment 0 .* fails its digest"):
        r.segment(0)


def test_reading_one_segment_reads_only_it(tmp_path):
    """Bytes requested through the reader: the rest package, 64 bytes per segment header, and the
    one segment asked for."""
    p = tmp_path / "many.sgim"
    rng = np.random.default_rng(3)
    segs = [rng.bytes(1000 + 10 * i) for i in range(20)]
    with ContainerWriter(p, {"members": ["r"]}) as w:
        w.add("r", rng.bytes(5000))
        for i, b in enumerate(segs):
            w.begin_segment(5 * i, 5)
            w.add(f"s{i}/a", b, section="stream")
    with ContainerReader(p) as r:
        opened = r.bytes_read
        rest = r.segments[0].start
        assert opened == rest + 64 * 20 + 52  # rest package, segment headers, end record
        assert r.read("r") and r.bytes_read == opened  # kept from the opening pass
        r.segment(r.segment_of(97))
        assert r.read("s19/a") == segs[19]
        assert r.bytes_read - opened == r.segments[19].body
