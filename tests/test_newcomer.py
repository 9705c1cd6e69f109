"""What a newcomer meets first in the commands (issue #25, items 1-5), each checked on real output:

1. a skingim filter looked up on a pymeshlab MeshSet without the built plugin says to run
   `make plugin` (one line), and `make setup` says the plugin is built apart;
2. `eval` reports the vertex error in percent of each frame's own diagonal (the encoder's bound,
   `batch`'s figure) and checks it against the file's bound;
3. `--target-error 0` is refused with the smallest accepted bound, which the encoder does meet;
4. `encode --help` is grouped, the default pipeline first; an out-of-range width names 0 = automatic;
5. `decode -o out.glb` is refused, `info` describes a .sgim, `view` refuses a non-.sgim and a cut
   file's decode names the whole frames and the `--frames` that gets them.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from skingim.animation import Animation
from skingim.cli import build_parser, main
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.codec.settings import MIN_TARGET_ERROR, SECTIONS, EncodeSettings, options, settings_from_args
from skingim.errors import SkingimError
from skingim.metrics import max_vertex_error_pct

from datasets_scripts import synthetic as S

REPO_ROOT = Path(__file__).resolve().parent.parent
GOLDEN = REPO_ROOT / "tests" / "data" / "golden"


def _one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"skingim {command}: error: ")
    return err[0]


@pytest.fixture(scope="module")
def horse12(datasets):
    from skingim.io import load_animation

    a = load_animation(datasets / "horse_gallop" / "anim.npz")
    return dataclasses.replace(a, P=a.P[:12])  # the source of tests/data/golden/horse_gallop_12_*


@pytest.fixture(scope="module")
def twist():
    d = S.twisting_cylinder(n_vertices=600, frames=24)
    return Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0)


# -------------------------------------------------------------------------------------------------
# 1. pymeshlab without the plugin
@pytest.mark.skipif(importlib.util.find_spec("pymeshlab") is None, reason="pymeshlab not installed")
@pytest.mark.parametrize("imports", ["import skingim, pymeshlab", "import pymeshlab, skingim"])
def test_a_skingim_filter_without_the_plugin_says_make_plugin(tmp_path, imports):
    code = (f"{imports}\n"
            "ms = pymeshlab.MeshSet()\n"
            "print(hasattr(ms, 'apply_skingim_encode'), hasattr(ms, 'load_new_mesh'))\n"
            "for name in ('apply_skingim_encode', 'no_such_thing'):\n"
            "    try:\n"
            "        getattr(ms, name)\n"
            "    except AttributeError as e:\n"
            "        print(e)\n")
    env = dict(os.environ, SKINGIM_PLUGIN=str(tmp_path / "missing.so"),
               PYTHONPATH=os.pathsep.join([str(REPO_ROOT / "filters"), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "False True"
    assert lines[1].startswith("MeshSet has no apply_skingim_encode: skingim: the MeshLab plugin is not "
                               "built: run `make plugin`") and "missing.so" in lines[1]
    assert lines[2] == "'MeshSet' object has no attribute 'no_such_thing'"  # others as before
    assert len(lines) == 3


def test_make_setup_builds_no_plugin_and_says_how():
    r = subprocess.run(["make", "-n", "setup", "PY=python3"], cwd=REPO_ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "build.sh" not in r.stdout and "run 'make plugin'" in r.stdout


# -------------------------------------------------------------------------------------------------
# 2. eval's vertex error: per frame, as the encoder's bound and batch
def test_eval_reports_the_per_frame_vertex_error_that_batch_reports(horse12, capsys, tmp_path):
    from skingim.batch import _errors
    from skingim.commands.eval import evaluate

    path = GOLDEN / "horse_gallop_12_default.sgim"
    ev = evaluate(horse12, path, samples=2000)
    with Decoder(path) as d:
        Y = np.stack(list(d.frames()))
    frame = max_vertex_error_pct(horse12.P, Y, per_frame=True)
    whole = max_vertex_error_pct(horse12.P, Y)
    assert "max_vertex_error_pct" not in ev  # the ambiguous name is gone
    assert ev["max_vertex_error_pct_frame_diag"] == pytest.approx(frame, rel=1e-12)
    assert ev["max_vertex_error_pct_animation_diag"] == pytest.approx(whole, rel=1e-12)
    assert 0.29 < frame <= 0.3 and whole < 0.26  # measured 0.2972 and 0.2533
    b = _errors(horse12, path)  # what `skingim batch` reports for the same file
    assert b["error_measure"] == "vertex"
    assert b["max_error_pct"] == pytest.approx(ev["max_vertex_error_pct_frame_diag"], rel=1e-9)
    assert ev["error_bound_pct"] == pytest.approx(0.3, rel=1e-9) and ev["within_bound"] is True
    assert max(r["vertex_max_pct"] for r in ev["per_frame"]) == pytest.approx(frame, rel=1e-12)


def test_eval_within_bound_is_false_when_the_errors_exceed_it(horse12, tmp_path):
    from skingim.commands.eval import evaluate

    # the same stream against a source moved by 1 % of the diagonal: its errors exceed the bound
    moved = dataclasses.replace(horse12, P=horse12.P + 0.01 * horse12.bbox_diagonal() / np.sqrt(3))
    ev = evaluate(moved, GOLDEN / "horse_gallop_12_default.sgim", frames=(0, 2), samples=500)
    assert ev["max_vertex_error_pct_frame_diag"] > 0.7 and ev["within_bound"] is False


# -------------------------------------------------------------------------------------------------
# 3. --target-error 0
def test_target_error_zero_is_refused_with_the_smallest_bound(capsys, tmp_path, twist):
    src = tmp_path / "t.npz"
    np.savez(src, vertices=twist.P.astype(np.float32), faces=twist.F, fps=30.0)
    out = tmp_path / "t.sgim"
    assert main(["encode", str(src), "-o", str(out), "--target-error", "0", "--no-progress"]) == 2
    line = _one_error_line(capsys, "encode")
    assert "--target-error 0: the smallest accepted value is 0.001 % of each frame's bbox diagonal" in line
    assert "--max-texel-error, default 0.3 %" in line
    assert not out.exists() and list(tmp_path.iterdir()) == [src]
    with pytest.raises(SkingimError, match=r"^target_error: 0 is out of range \[0.001, 100\]$"):
        EncodeSettings(target_error=0).validate()
    ns = argparse.Namespace(**{name: default for name, default, _ in options()})
    assert settings_from_args(ns) == EncodeSettings()  # the defaults unchanged
    # the filter, which cannot leave a parameter out, still takes 0 for "not given"
    assert EncodeSettings.from_options(target_error=0).target_error is None


def test_the_smallest_target_error_is_met(twist, tmp_path):
    out = tmp_path / "tight.sgim"
    s = encode_animation(twist, out, target_error=MIN_TARGET_ERROR)
    with Decoder(out) as d:
        Y = np.stack(list(d.frames()))
    err = max_vertex_error_pct(twist.P, Y, per_frame=True)
    assert 0 < err <= MIN_TARGET_ERROR
    loose = encode_animation(twist, tmp_path / "loose.sgim")
    assert s["bytes_total"] > loose["bytes_total"]  # a tighter bound costs bytes: it is not "off"


def test_target_error_and_correction_threshold_helps_name_each_other():
    opts = {name: opt for name, _, opt in options()}
    assert "max_texel_error" in opts["target_error"].help and "replaces" in opts["target_error"].help
    assert "target error" in opts["max_texel_error"].help and "replaces it" in opts["max_texel_error"].help
    assert "0.001" in opts["target_error"].help


# -------------------------------------------------------------------------------------------------
# 4. encode --help
def _help(command: str) -> str:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command].format_help()


def test_encode_help_groups_the_options_default_pipeline_first():
    text = _help("encode")
    titles = ["input and output:", *[f"{t}:" for t in SECTIONS]]
    at = [text.index("\n" + t + "\n") for t in titles]
    assert at == sorted(at)
    desc = text[text.index("By default"):text.index("positional arguments")]
    assert desc.index("input's own vertices") < desc.index("geometry image")
    gim = text.index("geometry image and DT video (the paper's pipeline")
    assert text.index("\n  --width WIDTH ") > gim and text.index("\n  --codec {") > gim
    assert text.index("\n  --target-error PCT ") < text.index("\n  --bones N|auto ") < gim
    named = [n for names in SECTIONS.values() for n in names]
    assert sorted(named) == sorted(name for name, _, _ in options())  # each option in one section
    assert "error bound and quality:" in _help("batch")


def test_out_of_range_width_names_zero_automatic(capsys, tmp_path):
    assert main(["encode", str(tmp_path / "a.npz"), "-o", str(tmp_path / "a.sgim"), "--width", "-5"]) == 2
    line = _one_error_line(capsys, "encode")
    assert line.endswith("width: -5 is out of range [32, 1024] (0: automatic from the vertex count)")
    with pytest.raises(SkingimError, match=r"quality: 99 is out of range \[0, 63\] \(-1: the codec's def"):
        EncodeSettings(quality=99).validate()


# -------------------------------------------------------------------------------------------------
# 5. decode, info, view
@pytest.mark.parametrize("name, extra", [("out.glb", []), ("out.usdz", []), ("out.ply", []),
                                         ("frames.obj", ["--format", "obj"]),
                                         ("x.gltf", ["--format", "npz"])])
def test_decode_refuses_an_output_named_as_another_format(capsys, tmp_path, name, extra):
    out = tmp_path / name
    assert main(["decode", str(GOLDEN / "horse_gallop_12_default.sgim"), "-o", str(out), *extra]) == 2
    line = _one_error_line(capsys, "decode")
    assert str(out) in line and "`skingim export`" in line and "--format" in line
    assert list(tmp_path.iterdir()) == []


def test_info_describes_a_sgim(capsys):
    path = GOLDEN / "horse_gallop_12_default.sgim"
    assert main(["info", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    r = json.loads(out)
    assert (r["frames"], r["vertices"], r["faces"], r["fps"]) == (12, 8431, 16843, 30.0)
    assert (r["rest_domain"], r["connectivity"]) == ("vertices", "original")
    assert (r["bones"], r["skinning"], r["dt_video"]) == (48, "lbs", False)
    assert r["complete"] is True and r["whole_frames"] == 12 and r["segments"] == 1
    assert r["bytes_total"] == path.stat().st_size == r["bytes_rest"] + sum(r["segment_bytes"])
    assert set(r["members"]) == {"manifest", "mesh", "weights"} and r["members"]["mesh"] > 10000
    assert r["bpvf_total"] == pytest.approx(8 * path.stat().st_size / (12 * 8431))
    assert r["correction_threshold_pct_of_animation_diag"] == pytest.approx(0.2535, abs=1e-4)
    assert "surface" in r and r["surface"] is None
    assert main(["info", str(GOLDEN / "elastic_cow_30_gim.sgim")]) == 0
    text = capsys.readouterr().out
    assert "rest_domain: gim" in text and "dt_video: True" in text and "codec: svtav1" in text


def test_view_refuses_a_file_that_is_not_sgim(datasets, tmp_path):
    src = datasets / "horse_gallop" / "anim.npz"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT / "filters"),
                                                       os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "skingim.cli", "view", str(src), "--no-browser", "--port", "0"]
    try:  # a subprocess: a server that starts would otherwise serve forever
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"skingim view served {src}: {exc.stdout}")
    assert r.returncode == 2 and r.stdout == ""  # no "playing"
    assert r.stderr.strip().splitlines() == [
        f"skingim view: error: {src}: not a .sgim file (the player plays only .sgim; make one with "
        f"`skingim encode {src} -o OUT.sgim`)"]


def test_a_cut_file_names_its_whole_frames_and_the_option(capsys, tmp_path, twist):
    seg = tmp_path / "seg.sgim"
    encode_animation(twist, seg, segment_seconds=0.2)  # 24 frames in segments of 6
    with Decoder(seg) as d:
        s2 = d.reader.segments[2]
        full = np.stack(list(d.frames()))
    cut = tmp_path / "cut.sgim"
    cut.write_bytes(seg.read_bytes()[:s2.start + s2.size // 2])  # inside segment 2 (frames 12:18)
    assert main(["decode", str(cut), "-o", str(tmp_path / "all.npz")]) == 2
    line = _one_error_line(capsys, "decode")
    assert f"{cut}: frames 0:24 asked" in line and "segment 2" in line
    assert line.endswith("only frames 0:12 are whole; decode them with --frames 0:12")
    assert not (tmp_path / "all.npz").exists()
    assert main(["decode", str(cut), "-o", str(tmp_path / "ok.npz"), "--frames", "0:12"]) == 0
    with np.load(tmp_path / "ok.npz") as z:
        np.testing.assert_allclose(z["vertices"], full[:12].astype(np.float32))
    capsys.readouterr()
    assert main(["info", "--json", str(cut)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["complete"] is False and (r["whole_frames"], r["frames"]) == (12, 24)
    assert "segment 2" in r["tail_error"]
