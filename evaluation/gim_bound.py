"""Rate-distortion points of the paper's mesh (`--connectivity gim`) at an error bound.

For every animation and bound B: `skingim encode --connectivity gim --target-error B` (the width
chosen by the bound, `skingim.gim.bound`), then per frame the exact largest distance between the
decoded surface and the input (decoded vertices to the input's triangles and input vertices to the
decoded triangles, `skingim.gim.bound.point_mesh_distance`) and skingim eval's symmetric Hausdorff
maximum (pymeshlab samples), percent of each frame's bbox diagonal. Rows go to a JSON-lines file; a
bound no width reaches is a row with its one-line message.

Usage::

    python evaluation/gim_bound.py -o results/gim_bound.jsonl horse_gallop:48 elastic_cow:48 \
        --bounds 0.3 0.1 0.03
    python evaluation/gim_bound.py -o r.jsonl elastic_cow:12 --probe 80 160 320 640

`--probe` only measures the resampling distance r at the given widths (the geometry image as the
encoder builds it, r over the rest pose and every other one of 8 sampled frames, as the search does).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path


def measure(name: str, frames: int, bound: float, work: Path) -> dict:
    import numpy as np
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.commands.eval import evaluate
    from skingim.datasets import datasets_dir
    from skingim.errors import SkingimError
    from skingim.gim.bound import point_mesh_distance
    from skingim.io import load_animation

    anim = load_animation(datasets_dir() / name / "anim.npz")
    anim = dataclasses.replace(anim, P=anim.P[:frames])
    out = work / f"{name}_{bound}.sgim"
    row = {"data": name, "frames": anim.n_frames, "vertices": anim.n_vertices, "bound_pct": bound}
    t0 = time.perf_counter()
    try:
        summary = encode_animation(anim, out, connectivity="gim", target_error=bound)
    except SkingimError as exc:
        row.update(reachable=False, message=str(exc), seconds=round(time.perf_counter() - t0, 1))
        return row
    row.update(reachable=True, seconds=round(time.perf_counter() - t0, 1), width=summary["width"],
               height=summary["height"], texels=summary["texels"], bytes_total=summary["bytes_total"],
               bpvf_total=summary["bpvf_total"], bytes_rest=summary["bytes_rest"],
               bytes_stream=summary["bytes_stream"])
    worst = 0.0
    with Decoder(out) as d:
        for k, Y in enumerate(d.frames()):
            X = np.asarray(anim.P[k], dtype=np.float64)
            Y = np.asarray(Y, dtype=np.float64)
            diag = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
            e = max(point_mesh_distance(Y, X, anim.F, exact=True).max(),
                    point_mesh_distance(X, Y, d.faces, exact=True).max())
            worst = max(worst, float(e) / diag * 100)
    ev = evaluate(anim, out)
    row.update(exact_max_pct=worst, hausdorff_max_pct=ev["hausdorff_max_pct"],
               hausdorff_mean_of_max_pct=ev["hausdorff_mean_of_max_pct"])
    return row


def probe(name: str, frames: int, widths: list[int]) -> list[dict]:
    import numpy as np
    from skingim.datasets import datasets_dir
    from skingim.gim import generate_gim
    from skingim.gim.bound import resampling_distance
    from skingim.io import load_animation

    anim = load_animation(datasets_dir() / name / "anim.npz")
    P = np.asarray(anim.P[:frames], dtype=np.float64)
    F = np.asarray(anim.F, dtype=np.int64)
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    lo, hi = P.reshape(-1, 3).min(axis=0), P.reshape(-1, 3).max(axis=0)
    unit = min(float(np.linalg.norm(X.max(axis=0) - X.min(axis=0))) for X in P) / 100
    sample = P[np.unique(np.linspace(0, len(P) - 1, min(8, len(P))).astype(int))]
    rows = []
    for w in widths:
        gi = generate_gim(V, F, w, bbox=(lo, hi - lo), adapt=False, error_frames=sample)
        r = resampling_distance(gi, F, [V, *sample[::2]])
        rows.append({"data": name, "frames": len(P), "width": w, "height": gi.height, "r_pct": r / unit})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cases", nargs="+", help="dataset:frames")
    p.add_argument("--bounds", type=float, nargs="+", default=[0.3, 0.1, 0.03])
    p.add_argument("--probe", type=int, nargs="+", default=None, help="only r at these widths")
    p.add_argument("-o", "--output", required=True, help="JSON-lines file (appended)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="skingim-gim-bound-") as tmp:
        for case in args.cases:
            name, _, frames = case.partition(":")
            if args.probe:
                for row in probe(name, int(frames or 0) or 10**9, args.probe):
                    print(json.dumps(row), file=sys.stderr)
                    with open(args.output, "a") as f:
                        f.write(json.dumps(row) + "\n")
                continue
            for bound in args.bounds:
                row = measure(name, int(frames or 0) or 10**9, bound, Path(tmp))
                print(json.dumps(row), file=sys.stderr)
                with open(args.output, "a") as f:
                    f.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
