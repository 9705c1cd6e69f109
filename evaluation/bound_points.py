"""Our rate at the summary's three bounds, measured now, beside the other methods of the last full
`make reproduce` run (results/summary.csv).

    .venv/bin/python -m evaluation.bound_points [--datasets a,b] [--jobs 2] [-o results/bounds.md]

For every dataset and bound B in 0.3 / 0.1 / 0.03 % it runs `make reproduce`'s own job ("ours",
connectivity original, ``--target-error B``) with the output in the input's vertex order and in
the traversal order (``--vertex-order traversal``, the order the baselines' outputs have), through
the same cache, and writes a table: bytes, bpvf, the largest vertex error in percent of each
frame's diagonal, the largest Hausdorff distance (the summary's key), and our bpvf over the best
other method's at B. The other methods' rates are read from results/summary.csv, so the table
says which run they come from; their code's hash is in the cache key, and `make reproduce` reruns
everything in one run.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from evaluation import reproduce as R

BOUNDS = (0.3, 0.1, 0.03)
ORDERS = ("input", "traversal")


def _job(args) -> tuple:
    ds, bound, order = args
    params = {"dataset": ds, "frames": None, "connectivity": "original", "target_error": bound}
    if order != "input":
        params["vertex_order"] = order
    res = R.cached("ours", params)
    s = res["summary"]
    return ds, bound, order, {"bytes": s["bytes_total"], "bpvf": s["bpvf_total"],
                              "vertex_max_pct": res.get("vertex_max_pct"),
                              "hd_max_max_pct": R.summarize_hd(R.load(ds), res["hd"])["hd_max_max_pct"]}


def _best_others(path: Path) -> dict:
    """(dataset, bound) -> (best other's bpvf, its name) from a summary.csv of `make reproduce`."""
    out = {}
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            name, _, value = row["best_other"].rpartition(" ")
            out[(row["dataset"], float(row["bound_pct"].split()[0]))] = (float(value), name)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default="horse_gallop,chicken_crossing,elastic_cow,horse_collapse")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--summary", default=str(R.RESULTS / "summary.csv"))
    ap.add_argument("-o", "--out", default=str(R.RESULTS / "bounds.md"))
    args = ap.parse_args(argv)
    todo = [(ds, b, o) for ds in args.datasets.split(",") for b in BOUNDS for o in ORDERS]
    with ProcessPoolExecutor(max_workers=args.jobs) as ex:
        got = {(ds, b, o): r for ds, b, o, r in ex.map(_job, todo)}
    best = _best_others(Path(args.summary))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=R.ROOT).stdout.strip()
    lines = ["# Our rate at the three bounds (input and traversal vertex order)\n",
             f"Measured at commit {commit} on {platform.machine()} ({platform.platform()}), "
             f"`python -m evaluation.bound_points`; the other methods from {Path(args.summary).name} "
             "of the last full `make reproduce` run (results/summary.md; the baselines' code unchanged "
             "since).\n",
             "| data | bound | order | bytes | bpvf | max vertex error % | max HD % | best other "
             "| ours / best |",
             "|---|---|---|---|---|---|---|---|---|"]
    for ds, b, o in todo:
        r = got[(ds, b, o)]
        bo = best.get((ds, b))
        ratio = f"{r['bpvf'] / bo[0]:.3f}" if bo else "-"
        lines.append(f"| {ds} | {b} % | {o} | {r['bytes']:,} | {r['bpvf']:.3f} | {r['vertex_max_pct']:.4f} | "
                     f"{r['hd_max_max_pct']:.4f} | {f'{bo[1]} {bo[0]:.2f}' if bo else '-'} | {ratio} |")
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    sys.stdout.write(json.dumps({f"{ds} {b} {o}": r for (ds, b, o), r in got.items()}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
