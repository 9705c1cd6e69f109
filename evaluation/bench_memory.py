"""Peak memory of encoding and decoding against the frame count (issue 12: at 10,000 frames the
encoder should peak within 1.5x of 100 frames, the decoder within 1.2x).

horse_gallop is looped (forward and back) to each of `--frames` (100, 2,000 and 10,000 by default)
and written as a .npz animation; each encode and each decode runs in its own process (the peak
resident set size, `ru_maxrss`, of a fresh interpreter, imports included) with the codec defaults.
The decode pass reads every frame through `Decoder.frames` without keeping them, as a player does.
Prints one JSON line per run and the ratios of every count to the first.

Usage: python evaluation/bench_memory.py [--frames 100 2000 10000] [--bones 24]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATASETS = Path(os.environ.get("SKINGIM_DATASETS", ROOT.parent / "shared" / "datasets"))

_CHILD = r"""
import json, resource, sys, time
mode, src, out = sys.argv[1:4]
t = time.perf_counter()
if mode == "encode":
    from skingim.encoder import encode_animation
    from skingim.io import load_animation
    s = encode_animation(load_animation(src), out, **json.loads(sys.argv[4]))
    extra = {"bpvf_total": s["bpvf_total"], "seconds_static": s["seconds_static"]}
else:
    from skingim.decoder import Decoder
    with Decoder(out) as d:
        n = sum(1 for _ in d.frames())
    extra = {"frames_decoded": n}
print(json.dumps({"mode": mode, "seconds": time.perf_counter() - t,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, **extra}))
"""


def _looped(P: np.ndarray, k: int) -> np.ndarray:
    """k frames of the gallop cycle played forward and back (no jump at the loop point)."""
    cycle = np.concatenate([P, P[-2:0:-1]])
    return cycle[np.arange(k) % len(cycle)]


def _child(mode: str, src: Path, out: Path, params: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "filters"))
    r = subprocess.run([sys.executable, "-c", _CHILD, mode, str(src), str(out), json.dumps(params)],
                       capture_output=True, text=True, env=env, check=False)
    if r.returncode != 0:
        raise SystemExit(f"{mode} of {src} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[100, 2000, 10000])
    ap.add_argument("--bones", type=int, default=None, help="decomposition bones (default: encoder's)")
    args = ap.parse_args(argv)
    with np.load(DATASETS / "horse_gallop" / "anim.npz") as z:
        P, F = z["vertices"], z["faces"]
    params = {} if args.bones is None else {"bones": args.bones}
    rows = {}
    with tempfile.TemporaryDirectory(prefix="skingim-mem-") as tmp:
        for k in args.frames:
            src = Path(tmp) / f"horse_{k}.npz"
            np.savez(src, vertices=_looped(P, k).astype(np.float32), faces=F, fps=np.float64(30.0))
            out = Path(tmp) / f"horse_{k}.sgim"
            for mode in ("encode", "decode"):
                row = {"frames": k, "vertices": int(P.shape[1]), **_child(mode, src, out, params)}
                rows[(k, mode)] = row
                print(json.dumps(row), flush=True)
    short = args.frames[0]
    for mode, target in (("encode", 1.5), ("decode", 1.2)):
        a = rows[(short, mode)]["peak_rss_mb"]
        for k in args.frames[1:]:
            b = rows[(k, mode)]["peak_rss_mb"]
            print(json.dumps({"mode": mode, "frames": [short, k], "peak_rss_mb": [a, b], "ratio": b / a,
                              "target": target, "met": bool(b / a <= target)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
