"""The bad-input catalogue: every case exits 2 with one stderr line naming the offending file, and
leaves the working folder exactly as it was (a snapshot of names, sizes and contents before and
after). Each case builds its inputs in a fresh folder and runs the CLI there."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import struct
import tarfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.codec.encoder import encode_animation
from skingim.container import ContainerReader, ContainerWriter

from datasets_scripts import synthetic as S


def snapshot(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = ("dir", 0, "") if p.is_dir() else ("file", p.stat().st_size,
                                                      hashlib.sha256(p.read_bytes()).hexdigest())
    return out


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> dict:
    """Valid small inputs the cases start from: an npz, its .sgim, and its arrays."""
    d = S.twisting_cylinder(n_vertices=120, frames=4)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)
    root = tmp_path_factory.mktemp("lib")
    sgim = root / "a.sgim"
    encode_animation(anim, sgim, width=32, skinning="lbs", dt=True)
    out = {"sgim": sgim.read_bytes(), "P": anim.P.astype(np.float32), "F": anim.F.astype(np.int32)}
    for codec in ("mpeg4q", "mpeg4"):  # their demuxers seek backwards / go through OpenCV
        encode_animation(anim, root / f"{codec}.sgim", width=32, skinning="lbs", dt=True, codec=codec)
        out[codec] = (root / f"{codec}.sgim").read_bytes()
    return out


def _video_cut(lib: dict, codec: str, n: int, dst: Path) -> None:
    """The stream of `codec` with its DT video member cut to n bytes (digest rewritten)."""
    src = dst.with_suffix(".src")
    src.write_bytes(lib[codec])
    with ContainerReader(src) as r, ContainerWriter(dst, r.manifest) as w:
        for name in r.names():
            w.add(name, r.read(name), section=r.section(name))
        for sg in r.segments:
            w.begin_segment(sg.first, sg.frames)
            for name in r.segment(sg.index):
                data = r.read(name)
                w.add(name, data[:n] if name.endswith("/dt_video") else data, section="stream")
    src.unlink()


def _npz(path: Path, lib: dict, **override) -> None:
    arrays = {"vertices": lib["P"], "faces": lib["F"], "fps": np.float64(30.0)}
    arrays.update(override)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


def _ply(n: str, body: bytes = b"") -> bytes:
    return (b"ply\nformat binary_little_endian 1.0\nelement vertex " + n.encode()
            + b"\nproperty float x\nproperty float y\nproperty float z\n"
            b"element face 1\nproperty list uchar int vertex_indices\nend_header\n" + body)


def _gltf(w: Path, uri: str) -> None:
    doc = {"asset": {"version": "2.0"}, "buffers": [{"uri": uri, "byteLength": 36}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 1]}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
           "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0}
    (w / "m.gltf").write_text(json.dumps(doc))


def _v1(data: bytes) -> bytes:
    head = data[:8] + struct.pack("<HHI", 1, 0, 0)
    return head + struct.pack("<I", zlib.crc32(head)) + data[20:]


def _rewrite_manifest(data: bytes, dst: Path, edit) -> None:
    src = dst.with_suffix(".src")
    src.write_bytes(data)
    with ContainerReader(src) as r:
        m = edit(json.loads(json.dumps(r.manifest)))
        with ContainerWriter(dst, m) as w:
            for name in r.names():
                w.add(name, r.read(name), section=r.section(name))
    src.unlink()


def _zero_area(w: Path, lib: dict, name: str = "flat.npz") -> None:
    P = lib["P"].copy()
    P[..., :] = P[..., :1]  # every vertex on the line x = y = z: no triangle has area
    _npz(w / name, lib, vertices=P)


def _empty_tar_gz(w: Path) -> None:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz"):
        pass
    (w / "none.tar.gz").write_bytes(buf.getvalue())


# name -> (setup(work, lib), argv, token the error line must contain)
CASES = {
    # decode: the stream
    "decode_missing": (lambda w, lib: None, ["decode", "nope.sgim", "-o", "out"], "nope.sgim"),
    "decode_empty": (lambda w, lib: (w / "e.sgim").write_bytes(b""), ["decode", "e.sgim", "-o", "out"],
                     "e.sgim"),
    "decode_text": (lambda w, lib: (w / "t.sgim").write_text("hello\n"), ["decode", "t.sgim", "-o", "out"],
                    "t.sgim"),
    "decode_truncated": (lambda w, lib: (w / "h.sgim").write_bytes(lib["sgim"][: len(lib["sgim"]) // 2]),
                         ["decode", "h.sgim", "-o", "out"], "h.sgim"),
    "decode_flipped": (lambda w, lib: (w / "f.sgim").write_bytes(
        lib["sgim"][:999] + bytes([lib["sgim"][999] ^ 4]) + lib["sgim"][1000:]),
        ["decode", "f.sgim", "-o", "out"], "f.sgim"),
    "decode_trailing": (lambda w, lib: (w / "p.sgim").write_bytes(lib["sgim"] + b"\0"),
                        ["decode", "p.sgim", "-o", "out"], "p.sgim"),
    "decode_version1": (lambda w, lib: (w / "v1.sgim").write_bytes(_v1(lib["sgim"])),
                        ["decode", "v1.sgim", "-o", "out"], "v1.sgim"),
    "decode_folder_input": (lambda w, lib: (w / "d.sgim").mkdir(), ["decode", "d.sgim", "-o", "out"],
                            "d.sgim"),
    "decode_other_container": (lambda w, lib: ContainerWriter(w / "o.sgim", {"format": "x"}).close(),
                               ["decode", "o.sgim", "-o", "out"], "o.sgim"),
    "decode_huge_height": (lambda w, lib: _rewrite_manifest(
        lib["sgim"], w / "hh.sgim", lambda m: {**m, "gim": {**m["gim"], "height": 10**7}}),
        ["decode", "hh.sgim", "-o", "out"], "hh.sgim"),
    "decode_overflowing_scale": (lambda w, lib: _rewrite_manifest(
        lib["sgim"], w / "big.sgim", lambda m: {**m, "model": {**m["model"], "size": [-1.7e308] * 3}}),
        ["decode", "big.sgim", "-o", "out"], "big.sgim: manifest model.size[0] = -1.7e+308 is beyond"),
    "decode_mpeg4q_empty_video": (lambda w, lib: _video_cut(lib, "mpeg4q", 0, w / "q.sgim"),
                                  ["decode", "q.sgim", "-o", "out"], "q.sgim: "),
    "decode_mpeg4_cut_video": (lambda w, lib: _video_cut(lib, "mpeg4", 17, w / "c.sgim"),
                               ["decode", "c.sgim", "-o", "out"], "c.sgim: mpeg4 video stream"),
    "decode_frames_outside": (lambda w, lib: (w / "a.sgim").write_bytes(lib["sgim"]),
                              ["decode", "a.sgim", "-o", "out", "--frames", "7:9"], "a.sgim"),
    "decode_frames_garbage": (lambda w, lib: (w / "a.sgim").write_bytes(lib["sgim"]),
                              ["decode", "a.sgim", "-o", "out", "--frames", "x:y"], "a.sgim"),
    # decode: the output
    "decode_into_cwd": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]),
                                        (w / "notes.txt").write_text("mine")),
                        ["decode", "a.sgim", "-o", "."], "."),
    "decode_into_input_folder": (lambda w, lib: ((w / "p").mkdir(), (w / "p" / "a.sgim").write_bytes(lib["sgim"])),
                                 ["decode", "p/a.sgim", "-o", "p"], "p"),
    "decode_over_input": (lambda w, lib: (w / "a.sgim").write_bytes(lib["sgim"]),
                          ["decode", "a.sgim", "-o", "a.sgim", "--format", "npz", "--force"], "a.sgim"),
    "decode_existing_npz": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]),
                                            (w / "o.npz").write_bytes(b"old")),
                            ["decode", "a.sgim", "-o", "o.npz"], "o.npz"),
    "decode_foreign_folder": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]), (w / "f").mkdir(),
                                              (w / "f" / "frame_0000.ply").write_bytes(b"x"),
                                              (w / "f" / "keep.txt").write_text("k")),
                              ["decode", "a.sgim", "-o", "f"], "keep.txt"),
    "decode_file_as_folder": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]),
                                              (w / "n.txt").write_text("n")),
                              ["decode", "a.sgim", "-o", "n.txt"], "n.txt"),
    "decode_under_a_file": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]),
                                            (w / "n.txt").write_text("n")),
                            ["decode", "a.sgim", "-o", "n.txt/sub/o.npz"], "n.txt"),
    # encode: inputs (refused before any work) and outputs
    "encode_missing": (lambda w, lib: None, ["encode", "nope.npz", "-o", "o.sgim", "--no-progress"], "nope.npz"),
    "encode_empty_file_targz": (lambda w, lib: (w / "e.tar.gz").write_bytes(b""),
                                ["encode", "e.tar.gz", "-o", "o.sgim", "--no-progress"], "e.tar.gz"),
    "encode_targz_without_frames": (lambda w, lib: _empty_tar_gz(w),
                                    ["encode", "none.tar.gz", "-o", "o.sgim", "--no-progress"], "none.tar.gz"),
    "encode_gzip_garbage": (lambda w, lib: (w / "g.tar.gz").write_bytes(gzip.compress(b"not a tar" * 100)),
                            ["encode", "g.tar.gz", "-o", "o.sgim", "--no-progress"], "g.tar.gz: unreadable archive (not a tar"),
    "encode_npz_array_fps": (lambda w, lib: _npz(w / "a.npz", lib, fps=np.array([30.0, 25.0])),
                             ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_nan_fps": (lambda w, lib: _npz(w / "a.npz", lib, fps=np.float64("nan")),
                           ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_negative_fps": (lambda w, lib: _npz(w / "a.npz", lib, fps=np.float64(-5)),
                                ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_string_fps": (lambda w, lib: _npz(w / "a.npz", lib, fps=np.array("fast")),
                              ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_no_faces": (lambda w, lib: _npz(w / "a.npz", lib, faces=None),
                            ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_faces_out_of_range": (lambda w, lib: _npz(w / "a.npz", lib, faces=lib["F"] + 10**6),
                                      ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_npz_nan_vertices": (lambda w, lib: _npz(w / "a.npz", lib, vertices=lib["P"] * np.nan),
                                ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "a.npz"),
    "encode_over_input": (lambda w, lib: _npz(w / "a.npz", lib), ["encode", "a.npz", "-o", "a.npz",
                                                                 "--no-progress"], "a.npz"),
    "encode_existing_output": (lambda w, lib: (_npz(w / "a.npz", lib), (w / "o.sgim").write_bytes(b"x")),
                               ["encode", "a.npz", "-o", "o.sgim", "--no-progress"], "o.sgim"),
    "encode_output_folder": (lambda w, lib: (_npz(w / "a.npz", lib), (w / "o").mkdir()),
                             ["encode", "a.npz", "-o", "o", "--no-progress"], "o"),
    "encode_ply_float_count": (lambda w, lib: ((w / "f").mkdir(), (w / "f" / "frame_0000.ply").write_bytes(
        _ply("1e3", bytes(100)))), ["encode", "f", "-o", "o.sgim", "--no-progress"], "frame_0000.ply"),
    "encode_ply_huge_count": (lambda w, lib: ((w / "f").mkdir(), (w / "f" / "frame_0000.ply").write_bytes(
        _ply("99999999999", bytes(100)))), ["encode", "f", "-o", "o.sgim", "--no-progress"], "frame_0000.ply"),
    "encode_obj_garbage": (lambda w, lib: (w / "m.obj").write_bytes(b"v 1 2\nf 1 2 9\n\xff\xfe"),
                           ["encode", "m.obj", "-o", "o.sgim", "--no-progress"], "m.obj"),
    "encode_gltf_parent_uri": (lambda w, lib: _gltf(w, "../../../../../../etc/passwd"),
                               ["encode", "m.gltf", "-o", "o.sgim", "--no-progress"], "m.gltf"),
    "encode_gltf_absolute_uri": (lambda w, lib: _gltf(w, "/etc/passwd"),
                                 ["encode", "m.gltf", "-o", "o.sgim", "--no-progress"], "m.gltf"),
    "encode_gltf_dev_zero": (lambda w, lib: _gltf(w, "file:///dev/zero"),
                             ["encode", "m.gltf", "-o", "o.sgim", "--no-progress"], "m.gltf"),
    "encode_gltf_fifo_like": (lambda w, lib: (_gltf(w, "sub"), (w / "sub").mkdir()),
                              ["encode", "m.gltf", "-o", "o.sgim", "--no-progress"], "m.gltf"),
    "encode_gltf_bad_json": (lambda w, lib: (w / "m.gltf").write_text('{"asset": {"version": "2.0"}, "meshes": 7}'),
                             ["encode", "m.gltf", "-o", "o.sgim", "--no-progress"], "m.gltf"),
    # info
    "info_missing": (lambda w, lib: None, ["info", "nope.npz", "--json"], "nope.npz"),
    "info_nan_fps": (lambda w, lib: _npz(w / "a.npz", lib, fps=np.float64("nan")), ["info", "a.npz", "--json"],
                     "a.npz"),
    "info_fps_option_nan": (lambda w, lib: _npz(w / "a.npz", lib), ["info", "a.npz", "--fps", "nan"], "a.npz"),
    "info_fps_option_negative": (lambda w, lib: _npz(w / "a.npz", lib), ["info", "a.npz", "--fps=-3"], "a.npz"),
    "info_gltf_parent_uri": (lambda w, lib: _gltf(w, "../secret.bin"), ["info", "m.gltf"], "m.gltf"),
    # gim
    "gim_zero_area": (lambda w, lib: _zero_area(w, lib), ["gim", "flat.npz", "-o", "g"], "flat.npz"),
    "gim_foreign_folder": (lambda w, lib: (_npz(w / "a.npz", lib), (w / "g").mkdir(), (w / "g" / "x.txt").write_text("x")),
                           ["gim", "a.npz", "-o", "g"], "x.txt"),
    "gim_width": (lambda w, lib: _npz(w / "a.npz", lib), ["gim", "a.npz", "-o", "g", "--width", "5"], "a.npz: --width"),
    # decompose
    "decompose_too_many_bones": (lambda w, lib: _npz(w / "a.npz", lib),
                                 ["decompose", "a.npz", "--bones", "5000", "-o", "s.json", "--no-progress"],
                                 "a.npz"),
    "decompose_existing_output": (lambda w, lib: (_npz(w / "a.npz", lib), (w / "s.json").write_text("{}")),
                                  ["decompose", "a.npz", "--bones", "2", "-o", "s.json", "--no-progress"],
                                  "s.json"),
    "decompose_over_input": (lambda w, lib: _npz(w / "a.npz", lib),
                             ["decompose", "a.npz", "--bones", "2", "-o", "a.npz", "--no-progress"], "a.npz"),
    "decompose_missing_folder": (lambda w, lib: _npz(w / "a.npz", lib),
                                 ["decompose", "a.npz", "--bones", "2", "-o", "no/s.json", "--no-progress"],
                                 "s.json"),
    "decompose_zero_area": (lambda w, lib: _zero_area(w, lib), ["decompose", "flat.npz", "--bones", "2", "-o", "s.json", "--no-progress"], "flat.npz"),
    # eval
    "eval_missing_stream": (lambda w, lib: _npz(w / "a.npz", lib), ["eval", "a.npz", "nope.sgim", "--no-progress"],
                            "nope.sgim"),
    "eval_other_source": (lambda w, lib: ((w / "a.sgim").write_bytes(lib["sgim"]),
                                          _npz(w / "b.npz", lib, vertices=lib["P"][:2])),
                          ["eval", "b.npz", "a.sgim", "--no-progress"], "a.sgim"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input(case, lib, tmp_path, monkeypatch, capfd):
    setup, argv, token = CASES[case]
    work = tmp_path / "work"
    work.mkdir()
    setup(work, lib)
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    capfd.readouterr()
    code = main(list(argv))
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"skingim {argv[0]}: error: "), lines[0]
    assert token in lines[0], lines[0]
    assert out == ""
    assert snapshot(tmp_path) == before


def test_zero_area_mesh_encode(lib, tmp_path, monkeypatch, capfd):
    _zero_area(tmp_path, lib)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    code = main(["encode", "flat.npz", "-o", "o.sgim", "--no-progress"])
    lines = capfd.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "flat.npz" in lines[0] and "zero area" in lines[0]
    assert snapshot(tmp_path) == before
