"""CI metric regression: a small, fast subset of the codec's rate and error against a committed baseline.

Each subset encodes the first frames of one shared animation with the codec's current defaults
(`skingim.codec.encoder.encode_animation`, only the width fixed), decodes it and measures:

* ``bpvf_total`` and ``bpvf_stream`` (bits per input vertex per frame, everything / stream only);
* ``hd_mean_pct`` and ``hd_max_pct``: symmetric Hausdorff distance (`skingim.metrics`), percent of
  each frame's bbox diagonal, the per-frame mean and max averaged over the frames (Table 1's
  "average mean" / "average max").

`compare` fails a metric when it is worse than the baseline beyond its tolerance
(``current > baseline * (1 + rel) + abs``; all four metrics are lower-is-better). The tolerances
live in `TOLERANCES` and are written into the baseline file: rates are deterministic for a given
build (the decomposition is seeded, the video encoder is run single-pass with fixed settings), so
they get 1 %; MeshLab's Hausdorff samples on edges and faces are random (about 0.1 % of the mean
between calls), so errors get 3 % plus a small absolute floor.

Usage::

    python -m evaluation.regression            # run and compare, exit 1 on a regression
    python -m evaluation.regression --update   # rewrite evaluation/metrics_baseline.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parent.parent
BASELINE = Path(__file__).resolve().parent / "metrics_baseline.json"

# name -> dataset, frame range, width (the only codec parameter fixed; the rest are the defaults)
SUBSETS: dict[str, dict] = {
    "horse_gallop_f0-12_w64": {"dataset": "horse_gallop", "frames": [0, 12], "width": 64},
    "elastic_cow_f0-30_w64": {"dataset": "elastic_cow", "frames": [0, 30], "width": 64},
}

# metric -> (relative, absolute) tolerance on the "worse" side; all metrics are lower-is-better
TOLERANCES: dict[str, tuple[float, float]] = {
    "bpvf_total": (0.01, 0.0),
    "bpvf_stream": (0.01, 0.0),
    "hd_mean_pct": (0.03, 0.0005),
    "hd_max_pct": (0.03, 0.005),
}



def run_subset(name: str, spec: dict | None = None) -> dict:
    """Encode, decode and measure one subset; returns the metrics (and seconds, not compared)."""
    from skingim.animation import Animation
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation
    from skingim.metrics import HausdorffEvaluator

    spec = spec or SUBSETS[name]
    t0 = time.perf_counter()
    src = load_animation(datasets_dir() / spec["dataset"] / "anim.npz")
    a, b = spec["frames"]
    anim = Animation(P=src.P[a:b], F=src.F, fps=src.fps, name=name, rest=src.rest)
    with tempfile.TemporaryDirectory(prefix="skingim-regression-") as tmp:
        path = Path(tmp) / "subset.sgim"
        summary = encode_animation(anim, path, width=spec["width"])
        ev = HausdorffEvaluator()
        means, maxs = [], []
        with Decoder(path) as d:
            for f, Y in enumerate(d.frames()):
                ev.set_reference(anim.P[f], anim.F)
                h = ev.compare(Y, d.faces)
                means.append(h["mean_pct"])
                maxs.append(h["max_pct"])
    return {
        "bpvf_total": float(summary["bpvf_total"]),
        "bpvf_stream": float(summary["bpvf_stream"]),
        "hd_mean_pct": float(np.mean(means)),
        "hd_max_pct": float(np.mean(maxs)),
        "width": int(summary["width"]),
        "height": int(summary["height"]),
        "seconds": time.perf_counter() - t0,
    }


def compare(current: dict, baseline: dict, tolerances: dict | None = None) -> tuple[list[str], list[str]]:
    """Compare the metrics of one subset; returns (failures, report lines), both with both numbers."""
    tol = tolerances or TOLERANCES
    fails, lines = [], []
    for key, (rel, ab) in tol.items():
        if key not in baseline:
            continue
        base, cur = float(baseline[key]), float(current[key])
        limit = base * (1.0 + rel) + ab
        change = (cur - base) / base * 100.0 if base else float("inf")
        verdict = "WORSE" if cur > limit else ("better" if cur < base * (1.0 - rel) - ab else "ok")
        line = f"{key}: current {cur:.5g} baseline {base:.5g} ({change:+.2f} %, limit {limit:.5g}) {verdict}"
        lines.append(line)
        if cur > limit:
            fails.append(line)
    return fails, lines


def load_baseline(path: Path = BASELINE) -> dict:
    return json.loads(Path(path).read_text())


def write_baseline(results: dict, path: Path = BASELINE) -> None:
    """Write the baseline file (sorted keys, rounded numbers, so that its diff reads in review)."""
    import numpy  # noqa: F401  (version recorded)

    doc = {
        "about": "CI metric baseline of tests/test_metric_regression.py; rewrite with "
                 "`make update-metrics` (python -m evaluation.regression --update)",
        "tolerances": {k: {"relative": r, "absolute": a} for k, (r, a) in TOLERANCES.items()},
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "numpy": np.__version__},
        "subsets": {
            name: {"spec": SUBSETS[name],
                   "metrics": {k: round(v, 6) for k, v in res.items() if k in TOLERANCES},
                   "width": res["width"], "height": res["height"]}
            for name, res in results.items()
        },
    }
    Path(path).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--update", action="store_true", help="rewrite the baseline file")
    ap.add_argument("--baseline", default=str(BASELINE))
    args = ap.parse_args(argv)
    results = {}
    for name in SUBSETS:
        results[name] = run_subset(name)
        sys.stderr.write(f"{name}: {json.dumps({k: round(v, 5) for k, v in results[name].items()})}\n")
    if args.update:
        old = load_baseline(args.baseline) if Path(args.baseline).exists() else {"subsets": {}}
        for name, res in results.items():
            prev = old["subsets"].get(name, {}).get("metrics")
            if prev:
                for line in compare(res, prev)[1]:
                    sys.stdout.write(f"{name} {line}\n")
        write_baseline(results, Path(args.baseline))
        sys.stdout.write(f"wrote {args.baseline}\n")
        return 0
    base = load_baseline(args.baseline)
    failed = False
    for name, res in results.items():
        fails, lines = compare(res, base["subsets"][name]["metrics"])
        for line in lines:
            sys.stdout.write(f"{name} {line}\n")
        failed |= bool(fails)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
