"""`skingim encode` as a user runs it: options checked before any work, one JSON line, progress
only on a terminal."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from skingim.animation import Animation
from skingim.io import save_animation


@pytest.fixture(scope="module")
def small(datasets, tmp_path_factory):
    """The first 4 frames of elastic_cow as an npz."""
    with np.load(datasets / "elastic_cow" / "anim.npz") as z:
        anim = Animation(P=z["vertices"][:4].astype(np.float64), F=z["faces"].astype(np.int64), fps=30.0)
    path = tmp_path_factory.mktemp("cli") / "cow4.npz"
    save_animation(anim, path)
    return path


def _run(*args, tmp_path):
    """`skingim encode ... 2>&1` in a shell pipeline's terms: stdout and stderr in one stream."""
    return subprocess.run([sys.executable, "-m", "skingim.cli", "encode", *map(str, args)], cwd=tmp_path,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)


def test_json_is_the_last_line_and_no_bar_without_a_terminal(small, tmp_path):
    out = tmp_path / "c.sgim"
    r = _run(small, "-o", out, "--bones", "6", "--json", tmp_path=tmp_path)
    assert r.returncode == 0, r.stdout
    summary = json.loads(r.stdout.strip().splitlines()[-1])  # `... --json 2>&1 | tail -1`
    assert summary["frames"] == 4 and summary["bones"] == 6
    assert summary["bytes_total"] == out.stat().st_size
    assert "it/s" not in r.stdout  # no progress bar: stderr is a pipe


def test_progress_flag_forces_the_bar(small, tmp_path):
    r = _run(small, "-o", tmp_path / "c.sgim", "--bones", "6", "--dt", "on", "--progress", "--json",
             tmp_path=tmp_path)
    assert r.returncode == 0, r.stdout
    assert "encode:" in r.stdout and "it/s" in r.stdout
    json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("options, message", [
    (["--max-texel-error", "-1"], "max_texel_error: -1 is out of range [0, 100]"),
    (["--width", "8"], "width: 8 is out of range [32, 1024]"),
    (["--position-bits", "20"], "position_bits: 20 is out of range [8, 16]"),
    (["--scale-quantile", "nan"], "scale_quantile: nan is not a finite number"),
    (["--pin-above", "-3"], "pin_above: -3 is out of range [0, 100]"),
    (["--quality", "99"], "quality: 99 is out of range [0, 63]"),
    (["--codec", "ffv1", "--quality", "40"], "codec 'ffv1': quality 40 outside 8..16"),
    (["--map-bits", "12"], "map bits must be 8 or 16, got 12"),
    (["--skeleton", "nope.json"], "nope.json: no such skeleton file"),
])
def test_bad_options_give_one_line_and_no_output(options, message, tmp_path):
    """Checked before the input is even read (missing.npz does not exist)."""
    out = tmp_path / "x.sgim"
    r = _run(tmp_path / "missing.npz", "-o", out, *options, tmp_path=tmp_path)
    assert r.returncode == 2
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stdout
    assert not out.exists() and list(tmp_path.iterdir()) == []
