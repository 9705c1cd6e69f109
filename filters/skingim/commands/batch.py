"""`skingim batch INPUTS... -o DIR`: encode a corpus of animations, one `.sgim` per input.

The encoder options are the ones of `skingim encode` (generated from
`skingim.codec.settings.EncodeSettings`), applied to every input. The work runs on a local process
pool, or on a Dask distributed cluster with ``--scheduler``; the planning, the skip rules and the
summary are in `skingim.batch`.
"""

from __future__ import annotations


def register(sub) -> None:
    from skingim.codec.settings import cli_arguments

    p = sub.add_parser("batch", help="encode many animations into a folder of .sgim files",
                       description="Each input becomes DIR/<name>.sgim; inputs whose output is up to "
                       "date (same input content, settings and format version) are skipped. A failing "
                       "input is reported in DIR/batch_summary.csv and .jsonl and does not stop the "
                       "others (exit code 2 when any input failed).")
    p.add_argument("inputs", nargs="+", help="animations (OBJ/PLY folders, .tar.gz, .npz, .glb, ...)")
    p.add_argument("-o", "--output", required=True, help="output folder (created if missing)")
    p.add_argument("--force", action="store_true",
                   help="replace outputs and summaries of the same names that this batch did not write")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of CPUs, at most one per input)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the Dask distributed scheduler at ADDRESS (e.g. tcp://host:8786); its "
                        "workers must see the inputs and the output folder at the same paths")
    cli_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line at the end")
    bars = p.add_mutually_exclusive_group()
    bars.add_argument("--progress", action="store_true", default=None,
                      help="progress bar on stderr even when it is not a terminal")
    bars.add_argument("--no-progress", dest="progress", action="store_false",
                      help="no progress bar (default: a bar only when stderr is a terminal)")
    p.set_defaults(func=run)


def run(args) -> None:
    import dataclasses
    import os

    from skingim.batch import check_summary, plan_batch, run_batch, write_summary
    from skingim.cli import emit
    from skingim.codec.settings import settings_from_args
    from skingim.errors import SkingimError
    from skingim.outputs import install_signal_handlers
    from skingim.progress import TqdmProgress, null_progress

    if args.workers is not None and args.workers < 1:
        raise SkingimError(f"--workers must be at least 1, got {args.workers}")
    settings = settings_from_args(args)
    settings.validate()  # before hashing any input: a bad option costs nothing
    if isinstance(settings.skeleton, str):  # workers may run in another folder
        settings = dataclasses.replace(settings, skeleton=os.path.abspath(settings.skeleton))
    install_signal_handlers()
    jobs = plan_batch(args.inputs, args.output, settings, force=args.force)
    check_summary(args.output, force=args.force)
    bar = null_progress if args.progress is False else TqdmProgress("batch", force=bool(args.progress))
    try:
        rows = run_batch(jobs, settings, workers=args.workers, scheduler=args.scheduler, progress=bar)
    finally:
        if isinstance(bar, TqdmProgress):
            bar.close()
    csv_path, jsonl_path = write_summary(rows, args.output)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("encoded", "skipped", "failed")}
    failed = [r for r in rows if r["status"] == "failed"]
    result = {"inputs": len(rows), **counts, "summary_csv": str(csv_path), "summary_jsonl": str(jsonl_path),
              "runner": "dask" if args.scheduler else "processes", "results": rows}
    emit(result, args.json)
    if failed:
        first = failed[0]
        why = first["error"]
        if not why.startswith(first["input"]):
            why = f"{first['input']}: {why}"
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise SkingimError(f"{len(failed)} of {len(rows)} inputs failed: {why}{more}; see {csv_path}")
