"""Benchmark the DT video backends on a DT-like sequence built from the shared horse_gallop.

Data: the rest mesh (frame 0) is cut into charts and packed by xatlas; each texel of a 256 x 256 atlas
gets, by barycentric interpolation, the frame-to-frame vertex displacement d_k = P[k+1] - P[k]
(47 frames), scaled per frame as DT = 0.5 + d / s_k with s_k = 2 max |d_k| (so DT is in [0, 1]);
texels outside the charts are filled by `fill_invalid` (push-pull). Errors are measured on the valid
texels only, in DT units ([0, 1]) and in percent of the bounding-box diagonal (error * s_k / diag).

Usage: python evaluation/bench_video.py [--size 256] [--repeat 1] [--quick]
Prints one JSON object per line: machine info first, then one row per (codec, quality).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir
from skingim.video import available_codecs, decode_video, encode_video, fill_invalid

ROOT = Path(__file__).resolve().parents[1]
DATASETS = datasets_dir()


def dt_sequence(size: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Return DT frames (k,size,size,3) in [0,1] (invalid texels filled), mask, scales s_k, diagonal."""
    import matplotlib.tri as mtri
    import xatlas

    d = np.load(DATASETS / "horse_gallop" / "anim.npz")
    P = d["vertices"].astype(np.float64)
    F = d["faces"].astype(np.int64)
    diag = float(np.linalg.norm(P[0].max(0) - P[0].min(0)))
    atlas = xatlas.Atlas()
    atlas.add_mesh(P[0].astype(np.float32), F.astype(np.uint32))
    po = xatlas.PackOptions()
    po.resolution = size
    po.padding = 2
    atlas.generate(xatlas.ChartOptions(), po)
    vmap, ind, uv = atlas[0]
    tri = mtri.Triangulation(uv[:, 0] * size, uv[:, 1] * size, ind.astype(np.int64))
    ys, xs = np.mgrid[0:size, 0:size] + 0.5
    disp = P[1:] - P[:-1]  # (k, n, 3)
    finder = tri.get_trifinder()
    tri_id = finder(xs.ravel(), ys.ravel())
    mask = (tri_id >= 0).reshape(size, size)
    frames, scales = [], []
    for dk in disp:
        img = np.zeros((size, size, 3))
        for c in range(3):
            interp = mtri.LinearTriInterpolator(tri, dk[vmap, c], trifinder=finder)
            img[..., c] = np.ma.filled(interp(xs, ys), 0.0)
        s = 2.0 * np.abs(img[mask]).max()
        scales.append(s)
        frames.append(fill_invalid(0.5 + img / s, mask))
    return np.stack(frames), mask, np.array(scales), diag


SETTINGS = {
    "mpeg4": [None],
    "mpeg4q": [2, 4, 8],
    "x265": [4, 10, 16, 22, 28, "lossless"],
    "svtav1": [10, 20, 30, 40],
    "vp9": [5, 20, 35, "lossless"],
    "ffv1": [10, 12, 16],
}


def run(frames, mask, scales, diag, codec, quality, repeat=1):
    lossless = quality == "lossless"
    q = None if lossless else quality
    H, W = frames.shape[1:3]
    best_enc = best_dec = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        data = encode_video(iter(frames), codec, quality=q, lossless=lossless)
        best_enc = min(best_enc, time.perf_counter() - t)
        t = time.perf_counter()
        emax = esum = epct = 0.0
        cnt = 0
        for k, f in enumerate(decode_video(data, codec, (H, W))):
            e = np.abs(f - frames[k])[mask]
            emax = max(emax, float(e.max()))
            epct = max(epct, float(e.max()) * scales[k] / diag * 100)
            esum += float(e.sum())
            cnt += e.size
        best_dec = min(best_dec, time.perf_counter() - t)
    k = len(frames)
    return {"codec": codec, "quality": quality, "bytes": len(data), "bits_per_texel_frame":
            8 * len(data) / (k * int(mask.sum())), "max_err": emax, "mean_err": esum / cnt,
            "max_err_pct_diag": epct, "enc_fps": k / best_enc, "dec_fps": k / best_dec}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=1, help="best-of-N timing")
    ap.add_argument("--quick", action="store_true", help="default quality of each codec only")
    args = ap.parse_args()
    t = time.perf_counter()
    frames, mask, scales, diag = dt_sequence(args.size)
    info = {"machine": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "frames": len(frames), "size": args.size, "valid_fraction": float(mask.mean()),
            "build_s": time.perf_counter() - t}
    print(json.dumps(info))
    avail = available_codecs()
    for codec, qs in SETTINGS.items():
        if not avail[codec]["available"]:
            print(json.dumps({"codec": codec, "skipped": avail[codec].get("reason", "")}))
            continue
        if args.quick:
            qs = [avail[codec]["quality_default"]]
        for q in qs:
            row = run(frames, mask, scales, diag, codec, q, args.repeat)
            row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()}),
                  flush=True)
    # The value of filling: the default codec with the invalid texels left flat (0.5) instead.
    flat = np.where(mask[None, ..., None], frames, 0.5)
    row = run(flat, mask, scales, diag, "x265", avail["x265"]["quality_default"])
    row["note"] = "invalid texels flat 0.5 (no fill_invalid)"
    print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()}))


if __name__ == "__main__":
    main()
