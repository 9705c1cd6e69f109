"""Benchmark of the SSDR skinning decomposition (skingim.decompose) on the shared data; prints JSON.

Cases (targets from Dem Bones, EA's SSDR, on this machine; see /work/shared/ANCHORS.md):
  horse40   horse_gallop, 40 bones       rmse_pct <= 0.23 in <= 37 s
  horse20   horse_gallop, 20 bones       rmse_pct <= 0.29
  chicken24 chicken_crossing, 24 bones   kg_error <= 5 (Dem Bones at defaults: 24)
  cow24     elastic_cow, 24 bones        kg_error <= 1.7
  cowgt15   cow_gt_skeleton, 7 LBS poses of cow.obj, 15 bones (the true count)   rmse_pct <= 0.05
Optionally the SMA baseline (evaluation/baselines/sma.py) on horse_gallop (--sma).

Every case prints one JSON line (machine, parameters, seconds, peak traced memory is not measured:
tracemalloc would slow the numpy loops). Usage:
  python evaluation/bench_decompose.py [--cases horse40,cow24] [--iterations 30] [--sma]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parent.parent
DATASETS = datasets_dir()

# case: (data, bones, target metric, target, parameter overrides)
CASES = {
    "horse40": ("horse_gallop", 40, "rmse_pct", 0.23, {}),
    "horse20": ("horse_gallop", 20, "rmse_pct", 0.29, {}),
    "chicken24": ("chicken_crossing", 24, "kg_error", 5.0, {}),
    "cow24": ("elastic_cow", 24, "kg_error", 1.7, {}),
    # 7 poses only: two bone sweeps per iteration and 10 candidates (defaults give 0.054)
    "cowgt15": ("cow_gt_skeleton", 15, "rmse_pct", 0.05, {"trans_iterations": 2, "candidates": 10}),
}


def load(name):
    """(P (k,n,3), F (m,3), rest (n,3) or None)."""
    if name == "cow_gt_skeleton":
        from skingim.io import read_mesh

        base = DATASETS / name
        V, F = read_mesh(base / "cow.obj")
        P = np.stack([read_mesh(base / "poses" / f"cow-{q}.obj")[0] for q in range(1, 8)])
        return P, F, V
    z = np.load(DATASETS / name / "anim.npz")
    return z["vertices"].astype(np.float64), z["faces"].astype(np.int64), None


def machine():
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    }


def run_case(case, iterations, max_influences):
    from skingim.decompose import DecomposeParams, decompose, params_dict

    name, bones, metric, target, over = CASES[case]
    P, F, rest = load(name)
    p = DecomposeParams(bones=bones, iterations=iterations, max_influences=max_influences, **over)
    dec = decompose(P, F, p, rest=rest)
    out = {
        "case": case,
        "data": name,
        "frames": int(P.shape[0]),
        "vertices": int(P.shape[1]),
        **dec.metrics(),
        "target_metric": metric,
        "target": target,
        "meets_target": bool(getattr(dec, metric) <= target),
        "history": [round(h, 5) for h in dec.history],
        "params": params_dict(p),
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine": machine(),
    }
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--max-influences", type=int, default=4)
    ap.add_argument("--sma", action="store_true", help="also run the SMA baseline on horse_gallop")
    args = ap.parse_args(argv)
    for case in [c for c in args.cases.split(",") if c]:
        if case not in CASES:
            sys.exit(f"unknown case {case!r}")
        print(json.dumps(run_case(case, args.iterations, args.max_influences)), flush=True)
    if args.sma:
        sys.path.insert(0, str(ROOT))
        from evaluation.baselines.sma import sma_benchmark

        P, F, _ = load("horse_gallop")
        print(json.dumps({"case": "sma_horse", **sma_benchmark(P, F), "machine": machine()}), flush=True)


if __name__ == "__main__":
    main()
