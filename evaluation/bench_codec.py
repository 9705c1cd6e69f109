"""Benchmark of the codec end to end on the shared data; prints one JSON line per run and a table.

For each dataset: `encode_animation` with the defaults (skeleton by decomposition, timed; output
mesh: the input's connectivity) and with connectivity "gim" (the geometry image's own mesh, as in
the paper), the `skingim eval` numbers (symmetric Hausdorff per frame, percent of each frame's bbox
diagonal; skinning only), the rate figures, decode speed in memory (frames/s, single process) and
the targets of issue 4 (mean <= 0.05 and max <= 0.30 at <= 2.0 bpvf on horse_gallop; max <= 0.30
at <= 2.5 bpvf on chicken_crossing and elastic_cow; max <= 0.5 on horse_collapse; DT lowers the
mean >= 5x; decode >= 300 fps; encode >= 30 fps per frame; static conversion <= 60 s). Extra runs:
the paper's setting (`--codec mpeg4`, no corrections) and `--target-error`.

Usage: python evaluation/bench_codec.py [--data horse_gallop,elastic_cow] [--extra] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.commands.eval import evaluate
from skingim.datasets import datasets_dir
from skingim.io import load_animation

ROOT = Path(__file__).resolve().parent.parent
DATASETS = datasets_dir()

TARGETS = {
    "horse_gallop": {"bpvf": 2.0, "max": 0.30, "mean": 0.05},
    "chicken_crossing": {"bpvf": 2.5, "max": 0.30},
    "elastic_cow": {"bpvf": 2.5, "max": 0.30},
    "horse_collapse": {"max": 0.5},
}


def run(name: str, out_dir: Path, label: str = "default", **kw) -> dict:
    anim = load_animation(DATASETS / name / "anim.npz")
    path = out_dir / f"{name}_{label}.sgim"
    t = time.perf_counter()
    enc = encode_animation(anim, path, **kw)
    seconds_encode = time.perf_counter() - t
    with Decoder(path) as d:
        t = time.perf_counter()
        n = sum(1 for _ in d.frames())
        fps_decode = n / (time.perf_counter() - t)
    ev = evaluate(anim, path)
    ev.pop("per_frame")
    row = {
        "data": name, "setting": label, "params": {k: v for k, v in kw.items() if k != "skeleton"},
        "bpvf_total": enc["bpvf_total"], "bpvf_stream": enc["bpvf_stream"],
        "bytes_rest": enc["bytes_rest"], "bytes_stream": enc["bytes_stream"],
        "ratio_stream_vs_ply": enc["ratio_stream_vs_ply"],
        "frames": enc["frames"], "dt": enc["dt"], "kg_error": ev["kg_error"],
        "hd_mean": ev["hausdorff_mean_pct"], "hd_max": ev["hausdorff_max_pct"],
        "hd_avg_max": ev["hausdorff_mean_of_max_pct"],
        "hd_mean_skinning_only": ev["skinning_only_hausdorff_mean_pct"],
        "hd_max_skinning_only": ev["skinning_only_hausdorff_max_pct"],
        "dt_gain_mean": ev["skinning_only_hausdorff_mean_pct"] / max(ev["hausdorff_mean_pct"], 1e-12),
        "seconds_static": enc["seconds_static"], "seconds_decompose": enc["seconds_decompose"],
        "seconds_encode": seconds_encode, "fps_encode": enc["frames_per_second_encode"],
        "fps_decode": fps_decode, "width": enc["width"], "bones": enc["bones"], "codec": enc["codec"],
        "quality": enc["quality"],
    }
    t = TARGETS.get(name, {})
    if label == "default" and t:
        ok = {"max": row["hd_max"] <= t["max"]}
        if "bpvf" in t:
            ok["bpvf"] = row["bpvf_total"] <= t["bpvf"]
        if "mean" in t:
            ok["mean"] = row["hd_mean"] <= t["mean"]
        row["targets_met"] = ok
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="horse_gallop,elastic_cow,chicken_crossing,horse_collapse")
    ap.add_argument("--extra", action="store_true", help="also the mpeg4 and target-error runs on horse")
    ap.add_argument("--out", default=None, help="folder for the .sgim files (default: a temp folder)")
    args = ap.parse_args()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_codec_"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.data.split(","):
        rows.append(run(name, out))
        print(json.dumps(rows[-1]), flush=True)
        # the paper's output mesh: the geometry image's own reconstruction (its resampling error
        # is part of the result)
        rows.append(run(name, out, "connectivity_gim", connectivity="gim"))
        print(json.dumps(rows[-1]), flush=True)
    if args.extra:
        sk = out / "horse_skeleton.json"
        from skingim.decompose import DecomposeParams, decompose, write_skeleton_json

        a = load_animation(DATASETS / "horse_gallop" / "anim.npz")
        dec = decompose(a.P, a.F, DecomposeParams(bones=24, iterations=10))
        write_skeleton_json(sk, dec.to_skeleton())
        paper = {"codec": "mpeg4", "max_texel_error": None, "skinning": "orcs", "position_bits": 16,
                 "pose_bits": 16}
        for label, kw in [("mpeg4_paper", paper),
                          ("mpeg4_paper_fixed_scale_2pct", {**paper, "dt_scale": 2.0}),
                          ("target_0.25", {"target_error": 0.25}),
                          ("orcs", {"skinning": "orcs"}),
                          ("width96", {"width": 96}),
                          ("no_corrections_crf30", {"quality": 30, "max_texel_error": None})]:
            rows.append(run("horse_gallop", out, label, skeleton=sk, **kw))
            print(json.dumps(rows[-1]), flush=True)
        rows.append(run("horse_collapse", out, "width256", width=256))
        print(json.dumps(rows[-1]), flush=True)
    print("| data | setting | bpvf total | HD mean | HD max | skin-only mean | DT gain | dec fps | enc fps "
          "| static s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['data']} | {r['setting']} | {r['bpvf_total']:.3f} | {r['hd_mean']:.4f} "
              f"| {r['hd_max']:.3f} "
              f"| {r['hd_mean_skinning_only']:.4f} | {r['dt_gain_mean']:.1f}x | {r['fps_decode']:.0f} "
              f"| {r['fps_encode']:.0f} | {r['seconds_static']:.1f} |")



if __name__ == "__main__":
    main()
