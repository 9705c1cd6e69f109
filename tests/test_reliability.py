"""Reliability, third round (issue 24): a decode killed inside an existing frame folder, one input
validation on every entry point, archive members bounded, one-line argparse errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.errors import SkingimError
from skingim.outputs import TEMP_PREFIX

from datasets_scripts import synthetic as S


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.fixture(scope="module")
def long_sgim(tmp_path_factory) -> Path:
    """300 frames of 1986 vertices with a given skeleton (no decomposition): a decode into PLY
    frames takes about half a second, long enough to be killed in the middle."""
    from skingim.codec.encoder import encode_animation

    d = S.twisting_cylinder(n_vertices=2000, frames=300)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)
    out = tmp_path_factory.mktemp("long") / "long.sgim"
    encode_animation(anim, out, width=32, skinning="lbs", dt=False)
    return out


def test_sigkill_during_decode_into_existing_folder(long_sgim, tmp_path, capsys):
    """A real `skingim decode` subprocess killed by SIGKILL while it writes into a folder of earlier
    frames leaves its temporary inside that folder: the next decode into the folder works (the
    temporary is ours, not a foreign file), and once the killed process's temporary is a minute old
    the next claim sweeps it."""
    frames = tmp_path / "frames"
    assert main(["decode", str(long_sgim), "-o", str(frames), "--frames", "0:10"]) == 0
    before = sorted(p.name for p in frames.iterdir())
    assert len(before) == 10
    cmd = [sys.executable, "-m", "skingim.cli", "decode", str(long_sgim), "-o", str(frames)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    tmp = []
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and proc.poll() is None:
        tmp = [p for p in frames.iterdir() if p.name.startswith(TEMP_PREFIX)]
        if tmp and any(tmp[0].iterdir()):  # it is writing frames into its temporary
            break
        time.sleep(0.001)
    assert tmp and proc.poll() is None, "the decode ended before it wrote a frame"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    left = sorted(p.name for p in frames.iterdir())
    assert left == sorted(before + [tmp[0].name])  # the frames untouched, the temporary left over
    # the next decode into the folder is not refused by the leftover
    capsys.readouterr()
    assert main(["decode", str(long_sgim), "-o", str(frames), "--frames", "0:3", "--json"]) == 0
    assert sorted(p.name for p in frames.iterdir()) == sorted(
        [f"frame_{k:04d}.ply" for k in range(3)] + [tmp[0].name])
    # a minute later (its process is gone) the next claim of the folder removes it
    old = time.time() - 120
    os.utime(tmp[0], (old, old))
    assert main(["decode", str(long_sgim), "-o", str(frames), "--frames", "0:2"]) == 0
    assert sorted(p.name for p in frames.iterdir()) == [f"frame_{k:04d}.ply" for k in range(2)]


@pytest.fixture
def degenerate_npz(tmp_path) -> Path:
    """Four frames of ten collinear vertices: every triangle has zero area."""
    from skingim.io import save_animation

    P = np.zeros((4, 10, 3))
    P[:, :, 0] = np.arange(10.0)
    path = tmp_path / "flat.npz"
    save_animation(Animation(P=P, F=np.array([[0, 1, 2], [2, 3, 4], [5, 6, 7]]), fps=30.0), path)
    return path


def test_python_api_checks_its_input(degenerate_npz, tmp_path):
    """encode_animation refuses what the CLI refuses, naming the file load_animation read."""
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation

    for lazy in (False, True):
        anim = load_animation(degenerate_npz, lazy=lazy)
        assert anim.source == str(degenerate_npz)
        with pytest.raises(SkingimError, match=r"flat\.npz: every triangle has zero area"):
            encode_animation(anim, tmp_path / "flat.sgim", width=32, bones=2, dt="off")
    assert not list(tmp_path.glob("*.sgim*"))
    # an Animation built in memory: bad faces, NaN, a skeleton of the wrong size, all one line
    good = S.twisting_cylinder(n_vertices=200, frames=4)
    P, F = good["vertices"].astype(np.float64), good["faces"].astype(np.int64)
    n = P.shape[1]
    cases = {"out of range 0..": Animation(P=P, F=np.vstack([F, [[0, 1, n]]])),
             "NaN or infinite": Animation(P=np.where(np.arange(n)[None, :, None] == 7, np.nan, P), F=F),
             "expected (m, 3)": Animation(P=P, F=F[:, :2]),
             "expected (frames, n, 3)": Animation(P=P[0], F=F),
             "do not fit 4 frames": Animation(P=P, F=F, skeleton=Skeleton(
                 R=good["rotations"][:2], T=good["translations"][:2], W=good["weights"])),
             "fps must be a positive": Animation(P=P, F=F, fps=-1.0)}
    for msg, anim in cases.items():
        anim.name = "clip"
        with pytest.raises(SkingimError, match=r"^clip.*" + msg.replace("(", r"\(").replace(")", r"\)")):
            encode_animation(anim, tmp_path / "c.sgim", width=32, bones=2, dt="off")


def test_batch_checks_its_inputs(degenerate_npz, tmp_path, capsys):
    """batch runs the same checks in its workers: the row names the file and the problem."""
    import json

    out = tmp_path / "out"
    args = ["batch", str(degenerate_npz), "-o", str(out), "--workers", "1", "--width", "32", "--bones", "2",
            "--dt", "off", "--no-progress", "--json"]
    assert main(args) == 2
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row = res["results"][0]
    assert row["status"] == "failed"
    assert row["error"] == f"{degenerate_npz}: every triangle has zero area (nothing to parameterize)"


def test_archive_bomb_is_refused_with_bounded_memory(tmp_path, capsys):
    """A .tar.gz of a few hundred kB whose one frame expands to 100 MiB: `info` refuses it from the
    member's header, before reading it (today's main held the whole frame: 1 GiB for a 1 GiB one)."""
    import io
    import tarfile
    import tracemalloc

    size = 100 << 20
    bomb = tmp_path / "bomb.tar.gz"
    with tarfile.open(bomb, "w:gz", compresslevel=1) as tf:
        ti = tarfile.TarInfo("frames/frame_0000.obj")
        ti.size = size
        tf.addfile(ti, io.BytesIO(b" " * size))
    assert bomb.stat().st_size < 1 << 20
    tracemalloc.start()
    try:
        assert main(["info", str(bomb)]) == 2
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20, peak
    line = _one_line(capsys)
    assert str(bomb) in line and "expand to more than" in line and "frame_0000.obj holds 104857600" in line
    # frames that add up past the bound are refused alike: many members, each small
    many = tmp_path / "many.tar.gz"
    with tarfile.open(many, "w:gz", compresslevel=1) as tf:
        for k in range(66):
            ti = tarfile.TarInfo(f"frames/frame_{k:04d}.obj")
            ti.size = 1 << 20
            tf.addfile(ti, io.BytesIO(b" " * ti.size))
    assert main(["info", str(many)]) == 2
    assert "expand to more than 67108864 bytes" in _one_line(capsys)


@pytest.mark.parametrize("argv", [["encode", "x.npz", "-o", "y.sgim", "--codec", "foo"],
                                  ["decode", "a.sgim"], ["view", "a.sgim", "--port", "abc"], ["bogus"], []])
def test_usage_errors_are_one_line(argv, capsys):
    """argparse's errors are one line and exit 2 like every other user error (no 20-line usage)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("skingim") and ": error: " in lines[0], lines
    assert "--help" in lines[0]
