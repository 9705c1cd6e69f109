"""Output safety: nothing the user did not ask to replace is deleted or overwritten (skingim.outputs)."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.codec.encoder import encode_animation
from skingim.errors import SkingimError
from skingim.outputs import TEMP_PREFIX, FrameFolder, atomic_file, claim_file, claim_frame_folder, sweep

from datasets_scripts import synthetic as S


def snapshot(folder: Path) -> dict:
    """Every path under `folder` -> (kind, size, sha256 of the content)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_dir():
            out[rel] = ("dir", 0, "")
        else:
            out[rel] = ("file", p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


@pytest.fixture(scope="module")
def small_sgim(tmp_path_factory) -> Path:
    d = S.twisting_cylinder(n_vertices=300, frames=5)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)
    out = tmp_path_factory.mktemp("safety") / "a.sgim"
    encode_animation(anim, out, width=32, skinning="lbs", dt=True)
    return out


@pytest.fixture
def proj(tmp_path, small_sgim) -> Path:
    """A project folder holding the stream and an unrelated file."""
    p = tmp_path / "proj"
    p.mkdir()
    (p / "a.sgim").write_bytes(small_sgim.read_bytes())
    (p / "notes.txt").write_text("keep me\n")
    return p


def _one_error_line(capsys, name: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert name in err[0], err
    return err[0]


def test_decode_into_working_folder_is_refused(proj, capsys, monkeypatch):
    before = snapshot(proj)
    monkeypatch.chdir(proj)
    assert main(["decode", "a.sgim", "-o", "."]) == 2
    assert "holds the input" in _one_error_line(capsys, ".")
    (proj / "a.sgim").rename(proj.parent / "a.sgim")
    before = snapshot(proj)
    assert main(["decode", "../a.sgim", "-o", "."]) == 2
    assert "not skingim frames ('notes.txt')" in _one_error_line(capsys, ".")
    assert snapshot(proj) == before


def test_decode_into_input_folder_is_refused(proj, capsys):
    before = snapshot(proj.parent)
    assert main(["decode", str(proj / "a.sgim"), "-o", str(proj)]) == 2
    _one_error_line(capsys, str(proj))
    assert snapshot(proj.parent) == before


def test_output_that_is_the_input_is_refused(proj, capsys):
    before = snapshot(proj)
    assert main(["decode", str(proj / "a.sgim"), "-o", str(proj / "a.sgim"), "--format", "npz",
                 "--force"]) == 2
    assert "overwrite the input" in _one_error_line(capsys, "a.sgim")
    assert snapshot(proj) == before


def test_existing_file_needs_force(proj, capsys):
    target = proj / "out.npz"
    target.write_bytes(b"user data")
    before = snapshot(proj)
    assert main(["decode", str(proj / "a.sgim"), "-o", str(target)]) == 2
    assert "--force" in _one_error_line(capsys, "out.npz")
    assert snapshot(proj) == before
    assert main(["decode", str(proj / "a.sgim"), "-o", str(target), "--force"]) == 0
    with np.load(target) as z:
        assert z["vertices"].shape == (5, 290, 3)  # twisting_cylinder(300) has 290 vertices
    assert not [p for p in proj.iterdir() if p.name.startswith(TEMP_PREFIX)]


def test_decode_folder_new_empty_or_own_frames(proj, tmp_path, capsys):
    src = str(proj / "a.sgim")
    new = tmp_path / "new" / "frames"
    assert main(["decode", src, "-o", str(new)]) == 0
    assert sorted(p.name for p in new.iterdir()) == [f"frame_{k:04d}.ply" for k in range(5)]
    # our own earlier frames are replaced, the stale extra ones removed
    assert main(["decode", src, "-o", str(new), "--frames", "-2:"]) == 0
    assert sorted(p.name for p in new.iterdir()) == ["frame_0000.ply", "frame_0001.ply"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["decode", src, "-o", str(empty), "--format", "obj"]) == 0
    assert len(list(empty.iterdir())) == 5
    # one foreign file: refused, nothing touched
    (new / "mine.txt").write_text("x")
    before = snapshot(new)
    capsys.readouterr()
    assert main(["decode", src, "-o", str(new)]) == 2
    assert "mine.txt" in _one_error_line(capsys, str(new))
    assert snapshot(new) == before
    # a file where a folder is wanted
    assert main(["decode", src, "-o", str(proj / "notes.txt")]) == 2
    _one_error_line(capsys, "notes.txt")
    assert (proj / "notes.txt").read_text() == "keep me\n"


def test_unwritable_output_folder(proj, tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root ignores folder permissions")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["decode", str(proj / "a.sgim"), "-o", str(ro / "x.npz")]) == 2
        assert "not writable" in _one_error_line(capsys, "ro")
    finally:
        ro.chmod(0o700)


def test_outputs_honour_the_umask(proj, tmp_path):
    old = os.umask(0o027)
    try:
        assert main(["decode", str(proj / "a.sgim"), "-o", str(tmp_path / "o.npz")]) == 0
        assert main(["decode", str(proj / "a.sgim"), "-o", str(tmp_path / "f")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "o.npz").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "f" / "frame_0000.ply").stat().st_mode & 0o777 == 0o640


def test_writers_leave_nothing_on_failure(tmp_path):
    (tmp_path / "keep").write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_file(tmp_path / "keep") as fh:
            fh.write(b"new, partial")
            raise RuntimeError("boom")
    assert (tmp_path / "keep").read_bytes() == b"old"
    d = tmp_path / "frames"
    d.mkdir()
    (d / "frame_0000.ply").write_bytes(b"old frame")
    with pytest.raises(KeyboardInterrupt):
        with FrameFolder(d) as f:
            f.write("frame_0000.ply", b"new")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["frame_0000.ply", "frames", "keep"]
    assert (d / "frame_0000.ply").read_bytes() == b"old frame"


def test_claims_are_checked_before_work(tmp_path):
    inp = tmp_path / "in.npz"
    inp.write_bytes(b"x")
    with pytest.raises(SkingimError, match="overwrite the input"):
        claim_file(tmp_path / "." / "in.npz", inputs=[inp], force=True)
    link = tmp_path / "link.npz"
    link.symlink_to(inp)
    with pytest.raises(SkingimError, match="overwrite the input"):
        claim_file(link, inputs=[inp], force=True)
    with pytest.raises(SkingimError, match="is a folder"):
        claim_file(tmp_path, force=True)
    with pytest.raises(SkingimError, match="not a folder"):
        claim_frame_folder(inp / "sub")
    assert claim_file(tmp_path / "deep" / "new.sgim") == tmp_path / "deep" / "new.sgim"


def test_sweep_removes_only_dead_temporaries(tmp_path):
    import subprocess

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    stale = tmp_path / f"{TEMP_PREFIX}{dead}-x.sgim.abc.tmp"
    live = tmp_path / f"{TEMP_PREFIX}{os.getpid()}-y.sgim.abc.tmp"
    young = tmp_path / f"{TEMP_PREFIX}{dead}-z.sgim.abc.tmp"
    other = tmp_path / ".hidden-user-file"
    for p in (stale, live, young, other):
        p.write_bytes(b"t")
    old = os.stat(stale).st_mtime - 3600
    for p in (stale, live, other):
        os.utime(p, (old, old))
    assert sweep(tmp_path) == [stale.name]
    assert live.exists() and young.exists() and other.exists()


def test_encode_refuses_its_input_and_existing_outputs(proj, capsys):
    from skingim.io import save_animation

    src = proj / "in.npz"
    d = S.twisting_cylinder(n_vertices=100, frames=3)
    save_animation(Animation(P=d["vertices"], F=d["faces"], fps=30.0), src)
    before = snapshot(proj)
    assert main(["encode", str(src), "-o", str(src), "--no-progress"]) == 2
    assert "overwrite the input" in _one_error_line(capsys, "in.npz")
    assert main(["encode", str(src), "-o", str(proj / "a.sgim"), "--no-progress"]) == 2
    assert "--force" in _one_error_line(capsys, "a.sgim")
    assert main(["encode", str(src), "-o", str(proj), "--no-progress"]) == 2
    assert "is a folder" in _one_error_line(capsys, "proj")
    assert snapshot(proj) == before


# -------------------------------------------------------------------------------------------------
# Integrity: every flipped byte and every member from another file is refused (container version 2)


def _records(data: bytes) -> tuple[bytes, list[tuple[str, bytes]], bytes]:
    """Split a container into (header, [(name, whole record bytes)] of the rest package and
    segment 0 (its header as "SEGM"), the rest of the file from the next segment on)."""
    import struct

    pos, out = 20, []
    while data[pos:pos + 4] in (b"MEMB", b"REND", b"SEGM"):
        tag = data[pos:pos + 4]
        if tag == b"MEMB":
            nlen, size = struct.unpack_from("<HQ", data, pos + 6)
            name = data[pos + 16: pos + 16 + nlen].decode()
            end = pos + 16 + nlen + 4 + size + 4
        elif tag == b"REND":
            name, end = "REND", pos + 44
        else:
            if any(n == "SEGM" for n, _ in out):
                break  # only segment 0
            name, end = "SEGM", pos + 64
        out.append((name, data[pos:end]))
        pos = end
    return data[:20], out, data[pos:]


def _splice(header: bytes, records: list[tuple[str, bytes]], end: bytes) -> bytes:
    """Reassemble records the way a careful splicer would: the segment header's member count, size
    and CRC and the end record's size and CRC fixed up, the digests (which the splicer cannot know
    without rehashing) kept."""
    import struct
    import zlib

    names = [n for n, _ in records]
    i = names.index("SEGM")
    seg = records[i][1]
    body = b"".join(r for _, r in records[i + 1:])
    fields = seg[:16] + struct.pack("<IQ", len(records) - i - 1, len(body)) + seg[28:60]
    segm = fields + struct.pack("<I", zlib.crc32(fields))
    out = header + b"".join(r for _, r in records[:i]) + segm + body
    tail = end
    if end[:4] == b"SEND":
        f = end[:8] + struct.pack("<Q", len(out) + len(end)) + end[16:48]
        tail = f + struct.pack("<I", zlib.crc32(f))
    return out + tail


@pytest.fixture(scope="module")
def cow_pair(datasets, tmp_path_factory):
    """Two streams of 8 cow frames (same layout; frames 0-7 and 1-8, different DT quality), and one
    ffv1 stream of 16 frames whose DT video is larger than 1 MiB."""
    from skingim.decompose import DecomposeParams
    from skingim.io import load_animation

    a = load_animation(datasets / "elastic_cow" / "anim.npz")
    cow = Animation(P=a.P[:8].copy(), F=a.F, fps=a.fps)
    d = tmp_path_factory.mktemp("integrity")
    kw = dict(decompose_params=DecomposeParams(bones=6, iterations=3), connectivity="original", dt=True,
              width=64)
    encode_animation(cow, d / "a.sgim", quality=40, **kw)
    encode_animation(Animation(P=a.P[1:9].copy(), F=a.F, fps=a.fps), d / "b.sgim", quality=60, **kw)
    encode_animation(Animation(P=a.P[:16].copy(), F=a.F, fps=a.fps), d / "big.sgim", codec="ffv1",
                     quality=16, **{**kw, "width": 128})
    return d / "a.sgim", d / "b.sgim", d / "big.sgim"


def test_flips_inside_a_large_dt_video_are_refused(cow_pair, tmp_path, capsys):
    from skingim.codec.decoder import Decoder
    from skingim.container import ContainerReader
    from skingim.errors import FormatError

    big = cow_pair[2]
    data = big.read_bytes()
    with ContainerReader(big) as r:
        assert len(r.segments) == 1
        r.segment(0)
        _, start, size, _ = r._index["s0/dt_video"]
    assert size > 1 << 20  # beyond the 1 MiB buffer after which the old reader lost track
    rng = np.random.default_rng(3)
    offsets = np.concatenate([rng.integers(start + (1 << 20), start + size, 40),
                              rng.integers(start, start + size, 10)])
    p = tmp_path / "flip.sgim"
    for off in offsets:
        bad = bytearray(data)
        bad[int(off)] ^= 1 << int(rng.integers(0, 8))
        p.write_bytes(bytes(bad))
        with pytest.raises(FormatError, match=r"segment 0 \(frames 0:16\) fails its digest"):
            with Decoder(p) as dec:
                for _ in dec.frames():
                    pass
    assert main(["decode", str(p), "-o", str(tmp_path / "o.npz")]) == 2
    assert "flip.sgim" in _one_error_line(capsys, "fails its digest")
    assert not (tmp_path / "o.npz").exists()


def test_members_from_another_file_are_refused(cow_pair, tmp_path, capsys):

    from skingim.codec.decoder import Decoder
    from skingim.errors import FormatError

    a, b = (_records(p.read_bytes()) for p in cow_pair[:2])
    ha, ra, ea = a
    rb = dict(b[1])
    names = [n for n, _ in ra]
    assert {"s0/poses", "s0/dt_scales", "s0/dt_fix", "s0/dt_video"} <= set(names)
    cases = {}
    for member in ("s0/poses", "s0/dt_scales", "s0/dt_fix", "s0/dt_video", "mcgim", "manifest"):
        assert rb[member] != dict(ra)[member]
        cases[f"swap_{member.replace('/', '_')}"] = _splice(
            ha, [(n, rb[n] if n == member else r) for n, r in ra], ea)
    cases["drop_dt_fix"] = _splice(ha, [(n, r) for n, r in ra if n != "s0/dt_fix"], ea)
    # a whole segment of another file, its own digest right: bound to the other rest package
    cases["swap_segment"] = _splice(ha, [(n, rb[n] if n == "SEGM" or n.startswith("s0/") else r)
                                         for n, r in ra], ea)
    for name, blob in cases.items():
        p = tmp_path / f"{name}.sgim"
        p.write_bytes(blob)
        msg = r"segment 0 \(frames 0:8\) fails its digest"
        if name in ("swap_mcgim", "swap_manifest"):
            msg = "rest digest does not match"
        elif name == "swap_segment":  # its digest is not the one the end record lists
            msg = "end digest does not match the segment digests"
        with pytest.raises(FormatError, match=msg):
            with Decoder(p) as dec:
                list(dec.frames())
        assert main(["decode", str(p), "-o", str(tmp_path / f"{name}.npz")]) == 2
        _one_error_line(capsys, f"{name}.sgim")
        assert not (tmp_path / f"{name}.npz").exists()
    # the splicer itself is right: splicing a file's own records back gives the same bytes
    assert _splice(ha, ra, ea) == cow_pair[0].read_bytes()


def rewrite(src: Path, dst: Path, manifest=None, members: dict | None = None) -> Path:
    """A valid container (digests and CRCs right) with the manifest and some members replaced: what a
    hostile writer produces. A segment member is replaced by its name without the segment prefix
    ("dt_fix" for "s0/dt_fix")."""
    from skingim.container import ContainerReader, ContainerWriter

    members = members or {}
    with ContainerReader(src) as r:
        m = manifest(dict(r.manifest)) if manifest else r.manifest
        with ContainerWriter(dst, m) as w:
            for name in r.names():
                w.add(name, members.get(name, r.read(name)), section=r.section(name))
            for sg in r.segments:
                w.begin_segment(sg.first, sg.frames)
                for name in r.segment(sg.index):
                    base = name.split("/", 1)[1]
                    w.add(name, members.get(base, r.read(name)), section="stream")
    return dst


# -------------------------------------------------------------------------------------------------
# Memory bombs: files whose members or manifest claim huge sizes are refused at a small peak memory


def _set(m: dict, path: str, value) -> dict:
    import copy

    m = copy.deepcopy(m)
    cur = m
    keys = path.split(".")
    for k in keys[:-1]:
        cur = cur[k]
    cur[keys[-1]] = value
    return m


def _lzma_bomb(gib: float) -> bytes:
    """Concatenated xz streams of 16 MiB of zeros each: `lzma.decompress` expands them all."""
    import lzma

    one = lzma.compress(bytes(16 << 20), preset=0)
    return one * int(gib * 64)


def _peak_decode(path: Path, out: Path) -> tuple[int, int, str]:
    """(exit code, peak RSS in MB, stderr) of `skingim decode path -o out` in a fresh process."""
    import subprocess

    probe = ("import resource, subprocess, sys\n"
             "r = subprocess.run([sys.executable, '-m', 'skingim.cli', 'decode', sys.argv[1], '-o',"
             " sys.argv[2]], capture_output=True, text=True)\n"
             "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss // 1024)\n"
             "sys.stderr.write(r.stderr)\n")
    p = subprocess.run([sys.executable, "-c", probe, str(path), str(out)], capture_output=True, text=True,
                       timeout=300)
    code, mb = map(int, p.stdout.split())
    return code, mb, p.stderr


def test_memory_bombs_are_refused_with_bounded_memory(small_sgim, tmp_path):
    from skingim.container import ContainerReader
    from skingim.video import encode_video

    with ContainerReader(small_sgim) as r:
        m = r.manifest
    bomb = _lzma_bomb(1.0)  # ~150 kB expanding to 1 GiB
    assert len(bomb) < 200_000
    big_video = encode_video(np.full((2, 1024, 1024, 3), 0.5), "ffv1", 8)  # frames far above the shape
    cases = {
        "lzma_bomb_mcgim": ({}, {"mcgim": bomb}, "member 'mcgim' decompresses to more than"),
        "lzma_bomb_dt_fix": ({}, {"dt_fix": bomb}, "DT corrections decompresses to more than"),
        "lzma_bomb_vertex_map": ({}, {"vertex_map": bomb}, "member 'vertex_map' decompresses to more than"),
        "gim_height": ({"gim.height": 10**6}, {}, "gim.height = 1000000 is outside"),
        "gim_width": ({"gim.width": 40000, "video.shape": [m["gim"]["height"], 40000]}, {},
                      "gim.width = 40000 is outside"),
        "frames": ({"video.frames": 10**9, "stream.poses.frames": 10**9}, {}, "video.frames = 1000000000"),
        "bones": ({"skeleton.bones": 10**7, "stream.poses.bones": 10**7}, {}, "skeleton.bones = 10000000"),
        "chart_rows": ({"gim.chart_rows": m["gim"]["height"] + 5}, {}, "gim.chart_rows"),
        "n_seam": ({"gim.n_seam": 10**9}, {}, "gim.n_seam = 1000000000"),
        "video_frame_size": ({"video.codec": "ffv1"}, {"dt_video": big_video}, "frames of 1024x1024"),
        "height_as_float": ({"gim.height": 1e6}, {}, "gim.height is not an integer"),
    }
    for name, (edits, members, msg) in cases.items():
        man = m
        for key, value in edits.items():
            man = _set(man, key, value)
        p = rewrite(small_sgim, tmp_path / f"{name}.sgim", manifest=lambda _m, man=man: man, members=members)
        code, mb, err = _peak_decode(p, tmp_path / f"{name}.npz")
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, (name, code, err[-2000:])
        assert f"{name}.sgim" in lines[0] and msg in lines[0], (name, lines)
        assert mb < 300, (name, mb)
        assert not (tmp_path / f"{name}.npz").exists()


@pytest.mark.slow  # about 30 s: the decomposition runs before the first temporary exists
def test_sigterm_during_encode_leaves_no_temporary(tmp_path):
    """SIGTERM while the encoder holds its temporaries (DT video, container): they are removed and
    the output never appears (the signal becomes SystemExit, so every cleanup runs)."""
    import signal
    import subprocess
    import time

    from skingim.io import save_animation

    d = S.twisting_cylinder(n_vertices=4000, frames=40)
    src = tmp_path / "twist.npz"
    save_animation(Animation(P=d["vertices"], F=d["faces"], fps=30.0), src)
    out = tmp_path / "out"
    out.mkdir()
    cmd = ["encode", str(src), "-o", str(out / "c.sgim"), "--no-progress", "--bones", "4", "--width", "64"]
    proc = subprocess.Popen([sys.executable, "-m", "skingim.cli", *cmd], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    seen = []
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None and not seen:
        seen = [p.name for p in out.iterdir()]
        time.sleep(0.01)
    assert seen and proc.poll() is None, "the encoder finished before writing a temporary"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, proc.stderr.read()
    assert list(out.iterdir()) == [], (seen, list(out.iterdir()))


def test_x265_small_frames_do_not_corrupt_the_heap():
    """libx265 corrupted its heap (glibc abort) on 3 or more frames smaller than 64 x 64; the
    backend now pads x265 frames to at least 64 (run in a subprocess: an abort kills the process)."""
    import subprocess

    code = ("import numpy as np\n"
            "from skingim.video import decode_video, encode_video\n"
            "fr = np.random.default_rng(0).random((8, 40, 40, 3))\n"
            "out = np.stack(list(decode_video(encode_video(fr, 'x265'), 'x265', (40, 40))))\n"
            "print(out.shape, float(np.abs(out - fr).mean()))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-500:]
    shape, err = r.stdout.rsplit(" ", 1)
    assert shape == "(8, 40, 40, 3)" and float(err) < 0.02
