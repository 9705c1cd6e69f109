"""Benchmark: per-frame Draco (DracoPy, compression level 10) on the shared datasets; prints JSON rows.

    python evaluation/bench_draco.py [--bits 7 8 10 12] [--datasets horse_gallop ...] [--hd-frames 12]

One JSON line of machine info, then one line per (dataset, bits): bpvf, ratio vs binary PLY, vertex
errors (percent of each frame's bbox diagonal), KG, Hausdorff (symmetric, on ``--hd-frames`` evenly
spaced frames; 0 = all, -1 = skip), encode time and peak memory.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skingim.datasets import datasets_dir  # noqa: E402

from evaluation.baselines.draco import draco_animation  # noqa: E402
from evaluation.metrics import evaluate  # noqa: E402

DEFAULT = ["horse_gallop", "chicken_crossing", "elastic_cow", "horse_collapse", "dembones_bone"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bits", type=int, nargs="+", default=[7, 8, 10, 12])
    ap.add_argument("--level", type=int, default=10)
    ap.add_argument("--datasets", nargs="+", default=DEFAULT)
    ap.add_argument("--hd-frames", type=int, default=12, help="frames for Hausdorff (0 all, -1 none)")
    args = ap.parse_args(argv)
    root = datasets_dir()
    from importlib.metadata import version


    info = {"machine": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()}
    print(json.dumps(info | {"dracopy": version("DracoPy"), "level": args.level}))
    for name in args.datasets:
        with np.load(root / name / "anim.npz") as z:
            P, F = z["vertices"].astype(np.float64), z["faces"].astype(np.int64)
        k = len(P)
        for bits in args.bits:
            t = time.perf_counter()
            r = draco_animation(P, F, bits, args.level)
            t_codec = time.perf_counter() - t
            if args.hd_frames < 0:
                hd = None
            elif args.hd_frames == 0:
                hd = np.arange(k)
            else:
                hd = np.unique(np.linspace(0, k - 1, args.hd_frames).round().astype(int))
            t = time.perf_counter()
            row = evaluate(
                P, F, r["decoded"], F, total_bytes=r["total_bytes"], hausdorff=hd is not None, hd_frames=hd
            )
            row.update({"dataset": name, "bits": bits, "codec_s": round(t_codec, 3),
                        "metrics_s": round(time.perf_counter() - t, 3),
                        "bytes_per_frame_mean": float(np.mean(r["bytes_per_frame"])),
                        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
            print(json.dumps({key: (round(v, 4) if isinstance(v, float) else v) for key, v in row.items()}),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
