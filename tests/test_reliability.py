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
from skingim.outputs import TEMP_PREFIX

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from datasets_scripts import synthetic as S  # noqa: E402


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.fixture(scope="module")
def long_sgim(tmp_path_factory) -> Path:
    """300 frames of 1986 vertices with a given skeleton (no decomposition): a decode into PLY
    frames takes about half a second, long enough to be killed in the middle."""
    from skingim.encoder import encode_animation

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
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT / "filters"),
                                                       os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "skingim.cli", "decode", str(long_sgim), "-o", str(frames)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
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
