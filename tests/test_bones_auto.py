"""`--bones auto` (bones 0): the bone count searched by the file's size at the bound
(`skingim.codec.stages.bones`)."""

from __future__ import annotations

import argparse
import math
import subprocess
import sys

import numpy as np
import pytest
from skingim.animation import Animation
from skingim.codec.settings import EncodeSettings, cli_arguments, settings_from_args
from skingim.codec.stages.bones import LADDER, MIN_GAIN, ladder, search_bones
from skingim.errors import SkingimError


def _sizes(best: float, quick_cost: float = 1.02, full_of=None):
    """A size function convex in log2(bones) with its minimum at `best` (closed form), the quick
    decomposition `quick_cost` times the full size; `calls` records every (bones, quick) asked."""
    calls = []

    def full(b):
        return 100_000 * (1.0 + 0.1 * math.log2(b / best) ** 2)

    def size(b, quick):
        calls.append((b, quick))
        f = full_of(b) if full_of is not None else full(b)
        return int(round(f * quick_cost)) if quick else int(round(f))

    return size, calls


@pytest.mark.parametrize("best, chosen, walked", [
    (48, 48, {32, 48, 64}),  # both neighbours, neither smaller
    (96, 96, {32, 48, 64, 96, 128}),  # up until a count is not smaller
    (128, 128, {32, 48, 64, 96, 128, 192}),
    (20, 24, {12, 16, 24, 32, 48}),  # down (not up once down is smaller); 16 within SLACK of 24
    (8, 8, {8, 12, 16, 24, 32, 48}),  # to the ladder's end
    (256, 256, {32, 48, 64, 96, 128, 192, 256}),
])
def test_search_finds_the_smallest_count_of_a_convex_size(best, chosen, walked):
    size, calls = _sizes(best)
    out = search_bones(size, LADDER)
    assert out.chosen == chosen
    quick = [b for b, q in calls if q]
    assert len(quick) == len(set(quick)) and set(quick) == walked  # each quick size once
    assert sorted(b for b, q in calls if not q) == sorted({48, chosen})  # full: 48 and the winner
    assert out.full[chosen] == min(out.full.values())
    assert out.scale == pytest.approx(1 / 1.02, abs=1e-4)  # full over quick bytes of 48


def test_search_keeps_the_smallest_file_quick_or_full():
    """The quick sizes say 64, the full decomposition at 64 is larger than at 48 and than the quick
    file of 64: that quick file is kept (every candidate meets the bound)."""
    def full_of(b):
        return {32: 110_000, 48: 100_000, 64: 101_000, 96: 120_000}[b]

    def size(b, quick):
        calls.append((b, quick))
        return (90_000 if b == 64 else full_of(b) + 500) if quick else full_of(b)

    calls = []
    out = search_bones(size, (32, 48, 64, 96))
    assert (out.chosen, out.decomposition) == (64, "quick") and out.full == {48: 100_000, 64: 101_000}
    assert out.quick == {32: 110_500, 48: 100_500, 64: 90_000, 96: 120_500}
    assert out.to_dict()["decomposition"] == "quick"


def test_search_skips_the_full_encode_of_a_gain_below_min_gain():
    def size(b, quick):
        calls.append((b, quick))
        return {32: 100_000, 48: 100_000 * (1 + MIN_GAIN / 2), 64: 120_000}[b] if quick else 99_000

    calls = []
    out = search_bones(size, (32, 48, 64))
    assert (out.chosen, out.decomposition) == (48, "full") and [b for b, q in calls if not q] == [48]


def test_ladder_is_capped_by_the_vertices_and_the_maps():
    assert ladder(100_000, 64) == (8, 12, 16, 24, 32, 48, 64)  # max_bones(8) of the skinning maps
    assert ladder(40, 512) == (8, 12, 16, 24, 32, 40)
    assert ladder(5, 512) == (5,)
    assert ladder(100_000, 512)[-1] == 256


def test_auto_in_the_settings_the_cli_and_the_filter_value():
    assert EncodeSettings(bones="auto").validate().bones is None
    assert EncodeSettings.from_options(bones=0).bones is None  # the filter's / CLI's off value
    assert EncodeSettings().bones == 48
    p = argparse.ArgumentParser()
    cli_arguments(p)
    assert settings_from_args(p.parse_args(["--bones", "auto"])).bones is None
    assert settings_from_args(p.parse_args(["--bones", "0"])).bones is None
    assert settings_from_args(p.parse_args(["--bones", "64"])).bones == 64
    with pytest.raises(SkingimError, match=r"bones: 'many' is not a number"):
        EncodeSettings(bones="many").validate()
    with pytest.raises(SkingimError, match=r"bones: 600 is out of range \[1, 512\] \(0: automatic"):
        EncodeSettings(bones=600).validate()


def _quick(summary: dict, kind: str):
    """The decomposition parameters of the file `bones_search` kept (None: the full decomposition)."""
    from skingim.codec.stages.bones import QUICK_INIT_ITERATIONS, QUICK_ITERATIONS
    from skingim.decompose import DecomposeParams

    if kind == "full":
        return None
    return DecomposeParams(bones=summary["bones"], iterations=QUICK_ITERATIONS,
                           init_iterations=QUICK_INIT_ITERATIONS)


def _run(*args, tmp_path):
    return subprocess.run([sys.executable, "-m", "skingim.cli", "encode", *map(str, args)], cwd=tmp_path,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)


@pytest.mark.parametrize("value, message", [
    ("many", "argument --bones: 'many' is neither an integer nor auto"),
    ("600", "bones: 600 is out of range [1, 512] (0: automatic"),
    ("-2", "bones: -2 is out of range [1, 512] (0: automatic"),
])
def test_bad_bones_give_one_line_exit_2_and_no_output(value, message, tmp_path):
    out = tmp_path / "x.sgim"
    r = _run(tmp_path / "missing.npz", "-o", out, "--bones", value, tmp_path=tmp_path)
    assert r.returncode == 2
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stdout
    assert list(tmp_path.iterdir()) == []


def test_auto_on_a_real_clip_keeps_the_bound_and_is_no_larger_than_48(datasets, tmp_path):
    """elastic_cow, 24 frames, bound 0.1 %: the search's file is within the bound at every vertex of
    every frame, the smallest of the candidates, so no larger than the 48-bone file, and the file
    `bones` fixed at the chosen count (and decomposition) gives, byte for byte; the hidden folder of
    the candidates is gone."""
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.metrics import max_vertex_error_pct

    with np.load(datasets / "elastic_cow" / "anim.npz") as z:
        anim = Animation(P=z["vertices"][:24].astype(np.float64), F=z["faces"].astype(np.int64), fps=30.0)
    auto, fixed = tmp_path / "auto.sgim", tmp_path / "fixed48.sgim"
    s = encode_animation(anim, auto, target_error=0.1, bones=None)
    search = s["bones_search"]
    assert s["bones"] == search["chosen"] and s["bytes_total"] == auto.stat().st_size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["auto.sgim"]
    f48 = encode_animation(anim, fixed, target_error=0.1, bones=48)
    assert search["full"]["48"] == f48["bytes_total"]
    assert s["bytes_total"] <= f48["bytes_total"]
    with Decoder(auto) as d:
        D = np.stack([np.asarray(Y, dtype=np.float64) for Y in d.frames()])
    assert max_vertex_error_pct(anim.P, D, per_frame=True) <= 0.1
    kind = search["decomposition"]
    assert s["bytes_total"] == min([*search["full"].values(), *search["quick"].values()])
    assert search[kind][str(s["bones"])] == s["bytes_total"]
    if (s["bones"], kind) == (48, "full"):
        assert auto.read_bytes() == fixed.read_bytes()
    else:  # the chosen file, as `bones` fixed (and the quick decomposition's parameters) write it
        again = tmp_path / "again.sgim"
        encode_animation(anim, again, target_error=0.1, bones=s["bones"], decompose_params=_quick(s, kind))
        assert again.read_bytes() == auto.read_bytes()


def test_auto_on_an_open_ended_stream_searches_on_the_first_frames(datasets, tmp_path):
    """encode_stream: the counts are compared on the first frames, then the whole stream is coded
    once at the chosen count (the same file as that count fixed); every frame keeps the bound."""
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_stream
    from skingim.io import load_animation
    from skingim.metrics import max_vertex_error_pct

    anim = load_animation(datasets / "sydney_md2" / "sydney.md2")
    P = np.asarray(anim.P[:40], dtype=np.float64)
    auto, fixed = tmp_path / "auto.sgim", tmp_path / "fixed.sgim"
    s = encode_stream(iter(P), anim.F, auto, first_frames=20, target_error=0.3, bones="auto")
    search = s["bones_search"]
    assert s["frames"] == 40 and s["bones"] == search["chosen"]
    assert set(search["full"]) >= {"48"} and len(search["quick"]) >= 3
    encode_stream(iter(P), anim.F, fixed, first_frames=20, target_error=0.3, bones=s["bones"],
                  decompose_params=_quick(s, search["decomposition"]))
    assert auto.read_bytes() == fixed.read_bytes()
    with Decoder(auto) as d:
        D = np.stack([np.asarray(Y, dtype=np.float64) for Y in d.frames()])
    assert max_vertex_error_pct(P, D, per_frame=True) <= 0.3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["auto.sgim", "fixed.sgim"]
