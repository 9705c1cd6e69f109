"""Benchmark of the skinning kernels on horse_gallop-sized data; prints one JSON object.

Rest mesh: horse_gallop frame 0 (8431 vertices, 16843 triangles). Weights: 40 bones from k-means of
the vertices, Gaussian falloff from the cluster centers (5 % of the bbox diagonal), pruned to 4
influences. Transforms: 48 frames of random rotations and translations. Also times orcs_centers on
the cow_gt_skeleton ground-truth weights (11666 vertices, 15 bones, dense).

Usage: python evaluation/bench_skinning.py [--repeat 3] [--bones 40]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.cluster.vq import kmeans2
from skingim.datasets import datasets_dir
from skingim.skinning import lbs, orcs_centers, prune_weights, quat_to_matrix, skin_sparse, sparse_to_dense

ROOT = Path(__file__).resolve().parent.parent
DATASETS = datasets_dir()


def best_of(fn, repeat):
    """(best wall time in s, peak traced memory in MiB of one run, result)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return min(times), peak / 2**20, out


def horse_setup(n_bones, n_frames, seed=0):
    d = np.load(DATASETS / "horse_gallop" / "anim.npz")
    V = d["vertices"][0].astype(np.float64)
    F = d["faces"].astype(np.int64)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    centers, _ = kmeans2(V, n_bones, seed=seed + 1, minit="++")
    D2 = ((V[:, None] - centers[None]) ** 2).sum(-1)
    h = 0.05 * diag
    W = np.exp(-(D2 - D2.min(axis=1, keepdims=True)) / (2 * h * h))
    idx, w = prune_weights(W, 4)
    rng = np.random.default_rng(seed)
    R = quat_to_matrix(rng.normal(size=(n_frames, n_bones, 4)))
    T = rng.normal(size=(n_frames, n_bones, 3)) * 0.1 * diag
    return V, F, idx, w, R, T


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs, best kept (default 3, >= 1)")
    ap.add_argument("--bones", type=int, default=40, help="bone count (default 40)")
    ap.add_argument("--frames", type=int, default=48, help="frames skinned (default 48)")
    args = ap.parse_args()
    repeat = max(1, args.repeat)

    V, F, idx, w, R, T = horse_setup(args.bones, args.frames)
    n, k = len(V), len(R)
    W4 = sparse_to_dense(idx, w, args.bones)
    out = {
        "bench": "skinning",
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
        },
        "data": {
            "mesh": "horse_gallop frame 0",
            "vertices": n,
            "faces": len(F),
            "bones": args.bones,
            "frames": k,
            "influences": 4,
        },
    }
    t, mem, C = best_of(lambda: orcs_centers(V, F, W4), repeat)
    out["orcs_centers"] = {"time_s": round(t, 3), "peak_mib": round(mem, 1)}

    # Independent reference: gather each influence's transform and apply it.
    ref = sum(
        w[None, :, s, None] * (np.einsum("kiab,ib->kia", R[:, idx[:, s]], V) + T[:, idx[:, s]])
        for s in range(4)
    )
    for method in ("lbs", "dqs", "orcs"):
        t, mem, P = best_of(lambda m=method: skin_sparse(V, idx, w, R, T, m, C), repeat)
        rec = {"time_s": round(t, 4), "peak_mib": round(mem, 1), "mpoints_per_s": round(n * k / t / 1e6, 2)}
        if method == "lbs":
            rec["max_abs_diff_vs_gather_reference"] = float(np.abs(P - ref).max())
        out[f"skin_sparse_{method}"] = rec
    t, mem, _ = best_of(lambda: lbs(V, W4, R, T), repeat)
    out["lbs_dense"] = {"time_s": round(t, 4), "peak_mib": round(mem, 1)}

    cow = DATASETS / "cow_gt_skeleton"
    if cow.is_dir():
        from skingim.io.obj import read_obj
        from skingim.skinning.skeleton_io import read_dmat

        Vc, Fc = read_obj(cow / "cow.obj")
        Wc = read_dmat(cow / "cow.DMAT")
        t, mem, _ = best_of(lambda: orcs_centers(Vc, Fc, Wc), repeat)
        out["orcs_centers_cow_dense"] = {
            "vertices": len(Vc),
            "bones": Wc.shape[1],
            "time_s": round(t, 3),
            "peak_mib": round(mem, 1),
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
