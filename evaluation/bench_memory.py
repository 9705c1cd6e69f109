"""Peak memory of encoding and decoding against the frame count (issue 4: a 2,000-frame animation
should peak within 1.5x of a 100-frame one).

horse_gallop is looped to 100 and to `--long` frames (2,000 by default) and written as a .npz
animation; each encode and each decode runs in its own process (the peak resident set size,
`ru_maxrss`, of a fresh interpreter, imports included) with the codec defaults. The decode pass
reads every frame through `Decoder.frames` without keeping them, as a player does. Prints one JSON
line per run and the ratios.

Usage: python evaluation/bench_memory.py [--long 2000] [--short 100] [--bones 24]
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
    ap.add_argument("--short", type=int, default=100)
    ap.add_argument("--long", type=int, default=2000)
    ap.add_argument("--bones", type=int, default=None, help="decomposition bones (default: encoder's)")
    args = ap.parse_args(argv)
    with np.load(DATASETS / "horse_gallop" / "anim.npz") as z:
        P, F = z["vertices"], z["faces"]
    params = {} if args.bones is None else {"bones": args.bones}
    rows = {}
    with tempfile.TemporaryDirectory(prefix="skingim-mem-") as tmp:
        for k in (args.short, args.long):
            src = Path(tmp) / f"horse_{k}.npz"
            np.savez(src, vertices=_looped(P, k).astype(np.float32), faces=F, fps=np.float64(30.0))
            out = Path(tmp) / f"horse_{k}.sgim"
            for mode in ("encode", "decode"):
                row = {"frames": k, "vertices": int(P.shape[1]), **_child(mode, src, out, params)}
                rows[(k, mode)] = row
                print(json.dumps(row), flush=True)
    for mode in ("encode", "decode"):
        a, b = rows[(args.short, mode)]["peak_rss_mb"], rows[(args.long, mode)]["peak_rss_mb"]
        ratio = b / a
        print(json.dumps({"mode": mode, "frames": [args.short, args.long], "peak_rss_mb": [a, b],
                          "ratio": ratio, "target": 1.5, "met": bool(ratio <= 1.5)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
