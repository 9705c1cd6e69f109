"""The bone count at the summary's three bounds: `--bones auto` against the default 48 and against
every count of a ladder (issue 26, "the bone count per animation as a rate-distortion choice").

    .venv/bin/python -m evaluation.bone_points [--datasets a,b] [--ladder 32,64,96] [-o results/bones.md]

For every dataset and bound B in 0.3 / 0.1 / 0.03 % it encodes the whole animation (connectivity
original, input vertex order, ``--target-error B``) at 48 bones and with ``bones`` auto, each timed
on its own (one process, one thread: `encode_animation`), decodes both and checks the bound: the
largest error of any vertex of any frame, percent of that frame's bbox diagonal (the measure of
`make reproduce` and evaluation/bound_points.py). Then it encodes at every other count of the
ladder (the decomposition of a count computed once and reused for the three bounds: the bytes are
those of ``--bones b``, the seconds are not measured) to find the true best count of the ladder.
Rows go to a JSON-lines file as they are measured (``--rows``), the table to ``-o``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from evaluation import reproduce as R

BOUNDS = (0.3, 0.1, 0.03)


class _MemoDecompose:
    """`skingim.decompose.decompose` remembered by its inputs (frames, faces, parameters, rest):
    the same result, computed once for the three bounds."""

    def __init__(self):
        import skingim.decompose as D

        self.module, self.real, self.memo = D, D.decompose, {}

    def __enter__(self):
        def decompose(P, F, params=None, progress=None, rest=None):
            key = (hashlib.sha256(np.ascontiguousarray(P, dtype=np.float64).tobytes()).hexdigest(),
                   hashlib.sha256(np.ascontiguousarray(F).tobytes()).hexdigest(), repr(params),
                   None if rest is None else hashlib.sha256(np.ascontiguousarray(rest).tobytes()).hexdigest())
            if key not in self.memo:
                self.memo[key] = self.real(P, F, params, progress, rest)
            return self.memo[key]

        self.module.decompose = decompose
        return self

    def __exit__(self, *exc):
        self.module.decompose = self.real
        self.memo.clear()


def _encode(anim, bound: float, bones, tmp: Path) -> dict:
    """Encode at `bones` (None: auto), decode, and the bytes, seconds and largest vertex error."""
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.metrics import max_vertex_error_pct

    path = tmp / "x.sgim"
    t0, c0 = time.perf_counter(), time.process_time()
    s = encode_animation(anim, path, target_error=bound, bones=bones, connectivity="original")
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    with Decoder(path) as d:
        D = np.stack([np.asarray(Y, dtype=np.float64) for Y in d.frames()])
    row = {"bytes": int(s["bytes_total"]), "bpvf": float(s["bpvf_total"]), "bones": int(s["bones"]),
           "seconds": seconds, "cpu_seconds": cpu, "seconds_static": float(s["seconds_static"]),
           "vertex_max_pct": max_vertex_error_pct(anim.P, D, per_frame=True)}
    if "bones_search" in s:
        row["search"] = s["bones_search"]
        row["seconds_search"] = float(s["seconds_bones_search"])  # all candidates, the kept one's too
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default="horse_gallop,elastic_cow,horse_collapse,chicken_crossing")
    ap.add_argument("--ladder", default="32,64,96", help="the other counts encoded (besides 48)")
    ap.add_argument("--rows", default=str(R.RESULTS / "bones_rows.jsonl"))
    ap.add_argument("-o", "--out", default=str(R.RESULTS / "bones.md"))
    ap.add_argument("--table-only", action="store_true", help="write the table from --rows")
    args = ap.parse_args(argv)
    rows_path = Path(args.rows)
    if not args.table_only:
        from threadpoolctl import threadpool_limits

        ladder = [int(b) for b in args.ladder.split(",") if b]
        done = set()  # rows already measured (a run that stopped goes on where it was)
        if rows_path.exists():
            for line in rows_path.read_text(encoding="utf-8").splitlines():
                if line.strip():
                    r = json.loads(line)
                    done.add((r["dataset"], r["bound"], r["run"]))
        with tempfile.TemporaryDirectory(prefix="skingim-bones-") as tmp, threadpool_limits(limits=1):
            for ds in args.datasets.split(","):
                anim = R.load(ds)
                for bound in BOUNDS:
                    for what, bones in (("48", 48), ("auto", None)):
                        if (ds, bound, what) in done:
                            continue
                        row = {"dataset": ds, "bound": bound, "run": what,
                               **_encode(anim, bound, bones, Path(tmp))}
                        _append(rows_path, row)
                with _MemoDecompose():
                    for b in ladder:
                        for bound in [x for x in BOUNDS if (ds, x, str(b)) not in done]:
                            row = {"dataset": ds, "bound": bound, "run": str(b),
                                   **_encode(anim, bound, b, Path(tmp))}
                            for key in ("seconds", "cpu_seconds", "seconds_static"):
                                row.pop(key)
                            _append(rows_path, row)
    _table(rows_path, Path(args.out), args)
    return 0


def _append(path: Path, row: dict) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(row, sort_keys=True) + "\n")
    sys.stderr.write(json.dumps(row, sort_keys=True) + "\n")


def _table(rows_path: Path, out: Path, args) -> None:
    rows = [json.loads(x) for x in rows_path.read_text(encoding="utf-8").splitlines() if x.strip()]
    got: dict = {}
    for r in rows:  # the last row of each (dataset, bound, run) counts
        got[(r["dataset"], r["bound"], r["run"])] = r
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=R.ROOT).stdout.strip()
    lines = ["# The bone count at the three bounds: 48 against auto (issue 26)\n",
             f"Measured at commit {commit} on {platform.machine()} ({platform.platform()}), "
             f"{datetime.now(UTC):%Y-%m-%d}, `python -m evaluation.bone_points` (rows in "
             f"{rows_path.name}); one process, one thread, on a machine shared with other jobs "
             "(wall seconds under that load, and the process's CPU seconds: what the encode takes alone "
             "on one core; bytes and errors do not depend on it). "
             "Connectivity original, input vertex order, `--target-error B`; \"max err\" is the largest "
             "error of any vertex of any frame, % of that frame's bbox diagonal (every frame decoded). "
             "\"ladder\" is every count encoded with the full decomposition (bytes of "
             "`--bones b`); \"quick\" the sizes auto's search measured with its quick decompositions; "
             "auto keeps the smallest file it encoded (\"q\" after its bones: a quick decomposition's).\n",
             "| data | bound | 48 bones B | 48 s wall (cpu) | auto B | auto / 48 | auto bones "
             "| auto s wall (cpu) | max err 48 / auto % "
             "| ladder bytes (best marked) | auto's quick sizes |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    datasets = list(dict.fromkeys(r["dataset"] for r in rows))
    for ds in datasets:
        for bound in BOUNDS:
            a, f = got.get((ds, bound, "auto")), got.get((ds, bound, "48"))
            if a is None or f is None:
                continue
            lad = {int(run): r["bytes"] for (d, b, run), r in got.items() if d == ds and b == bound
                   and run.isdigit()}
            best = min(lad, key=lambda b: (lad[b], b))
            lad_txt = ", ".join(f"{'**' if b == best else ''}{b}: {v:,}{'**' if b == best else ''}"
                                for b, v in sorted(lad.items()))
            qs = sorted(a["search"]["quick"].items(), key=lambda t: int(t[0]))
            quick = ", ".join(f"{b}: {v:,}" for b, v in qs)
            lines.append(
                f"| {ds} | {bound} % | {f['bytes']:,} | {f['seconds']:.0f} ({f['cpu_seconds']:.0f}) | "
                f"{a['bytes']:,} | {a['bytes'] / f['bytes']:.3f} | {a['bones']}"
                f"{' q' if a['search'].get('decomposition') == 'quick' else ''} | "
                f"{a['seconds']:.0f} ({a['cpu_seconds']:.0f}) | "
                f"{f['vertex_max_pct']:.4f} / {a['vertex_max_pct']:.4f} | {lad_txt} | {quick} |")
    lines += ["", *_findings(got, datasets)]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _findings(got: dict, datasets: list) -> list[str]:
    """Sentences over the table: auto against 48, against the ladder's best, its cost, the bound."""
    pts = [(ds, b) for ds in datasets for b in BOUNDS if (ds, b, "auto") in got and (ds, b, "48") in got]
    if not pts:
        return []
    ratio = [got[(ds, b, "auto")]["bytes"] / got[(ds, b, "48")]["bytes"] for ds, b in pts]
    loss, moved = [], []
    for ds, b in pts:
        lad = {int(run): r["bytes"] for (d, bb, run), r in got.items()
               if d == ds and bb == b and run.isdigit()}
        best = min(lad.values())
        loss.append((got[(ds, b, "auto")]["bytes"] / best - 1.0, ds, b, min(lad, key=lad.get)))
        if got[(ds, b, "auto")]["bones"] != 48:
            moved.append(f"{ds} {b} % ({got[(ds, b, 'auto')]['bones']})")
    cpu = [got[(ds, b, "auto")]["cpu_seconds"] / got[(ds, b, "48")]["cpu_seconds"] for ds, b in pts]
    worst = max(loss)
    held = all(max(got[(ds, b, r)]["vertex_max_pct"] for r in ("48", "auto")) <= b for ds, b in pts)
    return [
        f"- Points: {len(pts)}. auto / 48 bytes: mean {np.mean(ratio):.3f}, min {min(ratio):.3f}, max "
        f"{max(ratio):.3f} (never above 1 by construction). auto chose another count than 48 at "
        f"{len(moved)}: {', '.join(moved) or 'none'}.",
        "- Against the best count of the ladder (each encoded in full): auto is "
        f"{np.mean([x[0] for x in loss]):.1%} larger on average, at most {worst[0]:.1%} "
        f"({worst[1]} {worst[2]} %, best {worst[3]} bones); "
        f"no larger than it at {sum(x[0] <= 0 for x in loss)} of {len(pts)} (auto may pick a count "
        "beyond the ladder, or keep a quick decomposition's file).",
        f"- Cost: auto's CPU seconds over 48's: mean {np.mean(cpu):.1f}x, max {max(cpu):.1f}x.",
        f"- Bound: every vertex of every frame within B in every file: {'yes' if held else 'NO'}.",
    ]


if __name__ == "__main__":
    sys.exit(main())
