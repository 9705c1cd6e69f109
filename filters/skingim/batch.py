"""Corpus encoding: many animations into one folder of `.sgim` files (`skingim batch`).

`plan_batch` turns the inputs into jobs before any work is done: each input gets the output
``DIR/<stem>.sgim`` (two inputs with one stem are refused) and a key, the SHA-256 of the input's
bytes (every file of an input folder, by relative path; a `.gltf`'s external buffers), the
encoder settings (a skeleton file by content) and the container / stream format versions. Beside
each output, ``<stem>.sgim.batch.json`` (the record) keeps that key, the digest of the output it
describes and the encode summary. What happens to an existing output:

* record present, same key, output digest matches: up to date, skipped (the summary row repeats
  the recorded figures);
* record present, output digest matches, key differs (input or settings changed): a stale output
  of batch itself, encoded again and replaced;
* no record, or an output that is not the one the record describes (a foreign or edited file):
  refused for that input unless `force`.

An input that failed leaves no output and no record, so a rerun tries it again (its cause may be
fixed); the summary files DIR/batch_summary.csv and .jsonl are rewritten by every run.

`run_batch` encodes the jobs on a local process pool (`workers` processes) or on a Dask
distributed cluster (`scheduler` address; workers must see the same file system). Each job runs
`encode_job` on a worker, which catches its own failure: a bad input becomes a row with status
"failed" and a one-line error and never stops the others. A worker process that dies (SIGKILL from
the OOM killer, a segfault in a native library) loses only the input it held: the local pool gives
each process one job at a time, runs that input once more in a fresh process, then reports it
failed ("worker killed by signal 9 while encoding it, also on its retry in a fresh worker"); on
Dask the scheduler reruns the task on other workers (`distributed.scheduler.allowed-failures`,
default 3 reruns) and batch reports the `KilledWorker` it ends in for that input alone.
After each encode the output is decoded and compared with the input (vertex errors in percent of
each frame's bbox diagonal with connectivity "original", symmetric Hausdorff with "gim"). Outputs
are written atomically by the encoder, records and summaries through `skingim.outputs.atomic_file`.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skingim.codec.settings import EncodeSettings
from skingim.errors import SkingimError

__all__ = ["Job", "plan_batch", "run_batch", "encode_job", "input_digest", "settings_key", "output_stem",
           "write_summary", "RECORD_SUFFIX", "SUMMARY_NAME", "COLUMNS"]

RECORD_SUFFIX = ".batch.json"
SUMMARY_NAME = "batch_summary"  # DIR/batch_summary.csv and DIR/batch_summary.jsonl
COLUMNS = ["input", "output", "status", "error", "seconds", "frames", "vertices", "bytes_total",
           "bpvf_total", "bpvf_stream", "max_error_pct", "mean_error_pct", "error_measure"]
_SUFFIXES = (".tar.gz", ".tgz", ".tar", ".npz", ".glb", ".gltf", ".md2", ".obj", ".ply", ".off", ".stl")
_CHUNK = 1 << 20


@dataclass
class Job:
    """One input: where it goes, its key, and what to do (encode, skip or refuse, with why)."""

    input: str  # as the user gave it (the summary's name)
    output: str
    key: str
    action: str  # "encode" | "skip" | "refuse"
    reason: str = ""
    record: dict | None = None
    # absolute input and output, fixed where the batch is planned: a worker's current folder need
    # not be the caller's
    src: str = ""
    dst: str = ""

    def __post_init__(self):
        self.src = self.src or os.path.abspath(self.input)
        self.dst = self.dst or os.path.abspath(self.output)


# -------------------------------------------------------------------------------------------------
# keys
def _hash_file(h, path: Path) -> None:
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)


def _gltf_buffers(path: Path) -> list[Path]:
    """External files (buffers, images) a .gltf names by relative uri."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return []  # the loader reports it
    uris = [b.get("uri") for key in ("buffers", "images") for b in doc.get(key, []) if isinstance(b, dict)]
    return [path.parent / u for u in uris if isinstance(u, str) and not u.startswith("data:")
            and (path.parent / u).is_file()]


def input_digest(path) -> str:
    """SHA-256 of an input's content: a file's bytes (plus a .gltf's external buffers), or every
    regular file under a folder, each preceded by its relative path (so a rename changes it)."""
    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        files = sorted(f for f in p.rglob("*") if f.is_file())
        for f in files:
            h.update(f.relative_to(p).as_posix().encode() + b"\0")
            _hash_file(h, f)
    elif p.is_file():
        _hash_file(h, p)
        if p.suffix.lower() == ".gltf":
            for f in _gltf_buffers(p):
                h.update(f.name.encode() + b"\0")
                _hash_file(h, f)
    else:
        raise SkingimError(f"{p}: no such file or folder")
    return h.hexdigest()


def settings_key(settings: EncodeSettings) -> dict:
    """The settings as JSON values, a skeleton file replaced by the SHA-256 of its content, plus the
    container and stream format versions: everything besides the input that decides the output."""
    from skingim.codec.manifest import FORMAT, FORMAT_VERSION
    from skingim.container import MANIFEST_VERSION, VERSION

    values = dataclasses.asdict(settings)
    if values.get("skeleton") is not None:
        values["skeleton"] = "sha256:" + input_digest(values["skeleton"])
    return {"settings": values, "format": [FORMAT, FORMAT_VERSION], "container": list(VERSION),
            "manifest": MANIFEST_VERSION}


def job_key(input_sha: str, skey: dict) -> str:
    text = json.dumps({"input": input_sha, **skey}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def output_stem(path) -> str:
    """The output name of an input: its file name without the animation suffix (a folder: its name;
    a folder holding anim.npz, as the shared datasets: the folder's name)."""
    p = Path(path)
    name = p.name if p.name not in ("anim.npz",) else p.parent.name
    low = name.lower()
    for suf in _SUFFIXES:
        if low.endswith(suf) and len(name) > len(suf):
            return name[: -len(suf)]
    return name


def _file_sha(path: Path) -> str:
    h = hashlib.sha256()
    _hash_file(h, path)
    return h.hexdigest()


def _read_record(path: Path) -> dict | None:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return rec if isinstance(rec, dict) and rec.get("tool") == "skingim batch" else None


# -------------------------------------------------------------------------------------------------
# planning
def plan_batch(inputs: Sequence, out_dir, settings: EncodeSettings, force: bool = False) -> list[Job]:
    """Jobs for `inputs` into `out_dir` (see the module notes for the skip / replace / refuse rules).

    Raises SkingimError (one line) for problems of the whole batch: no inputs, an input named twice,
    two inputs with the same output name, an output folder that cannot be made. A missing input or
    an output that would overwrite an input is a per-input refusal, reported in the summary.
    """
    from skingim.outputs import claim_file

    if not inputs:
        raise SkingimError("batch: no inputs given")
    out = Path(os.fspath(out_dir)).expanduser()
    if out.exists() and not out.is_dir():
        raise SkingimError(f"{out}: exists and is not a folder; -o takes a folder")
    claim_file(summary_paths(out)[0], force=True)  # makes the folder, checks that it is writable
    skey = settings_key(settings)
    stems: dict[str, str] = {}
    seen: set[str] = set()
    jobs: list[Job] = []
    for raw in inputs:
        inp = str(raw)
        real = os.path.realpath(inp)
        if real in seen:
            raise SkingimError(f"{inp}: given twice")
        seen.add(real)
        stem = output_stem(inp)
        if stem in stems:
            raise SkingimError(f"{inp}: same output name {stem}.sgim as {stems[stem]}; rename one of them")
        stems[stem] = inp
        target = out / f"{stem}.sgim"
        job = Job(inp, str(target), "", "encode")
        jobs.append(job)
        try:
            claim_file(target, inputs=[inp, settings.skeleton], force=True)  # not an input, a file
            job.key = job_key(input_digest(inp), skey)
        except (SkingimError, OSError) as e:
            job.action, job.reason = "refuse", _one_line(e)
            continue
        rec_path = Path(str(target) + RECORD_SUFFIX)
        if not (target.exists() or target.is_symlink()):
            continue
        rec = _read_record(rec_path)
        ours = rec is not None and rec.get("output_sha256") == _file_sha(target)
        if ours and rec.get("key") == job.key:
            job.action, job.record = "skip", rec
        elif not ours and not force:
            job.action = "refuse"
            job.reason = (f"{target}: exists and was not written by this batch (or was changed since); "
                          "use --force to replace it")
    return jobs


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    msg = text[0] if text else ""
    if isinstance(exc, SkingimError | OSError):
        return msg or type(exc).__name__
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


# -------------------------------------------------------------------------------------------------
# the worker side
def _errors(anim, path) -> dict:
    """Decode `path` and compare it with `anim`, frame by frame."""
    from skingim.codec.decoder import Decoder

    mx, mean = [], []
    with Decoder(path) as d:
        if d.connectivity == "original":
            measure = "vertex"
            for f, Y in enumerate(d.frames()):
                ref = anim.P[f]
                diag = float(np.linalg.norm(ref.max(axis=0) - ref.min(axis=0)))
                e = 100.0 * np.linalg.norm(Y - ref, axis=1) / diag
                mx.append(float(e.max()))
                mean.append(float(e.mean()))
        else:
            from skingim.metrics import HausdorffEvaluator

            measure = "hausdorff"
            ev = HausdorffEvaluator()
            for f, Y in enumerate(d.frames()):
                ev.set_reference(anim.P[f], anim.F)
                h = ev.compare(Y, d.faces)
                mx.append(float(h["max_pct"]))
                mean.append(float(h["mean_pct"]))
    return {"max_error_pct": max(mx), "mean_error_pct": float(np.mean(mean)), "error_measure": measure}


def encode_job(job: Job, settings: EncodeSettings) -> dict:
    """Encode one job on a worker and write its record; never raises for a bad input.

    Returns the summary row: status "encoded" with the encoder's figures, the errors and the
    seconds, or status "failed" with a one-line error (a SkingimError's message, otherwise the
    exception's type and message).
    """
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation
    from skingim.outputs import atomic_file

    _test_kill_hook(job)
    t0 = time.perf_counter()
    row = {"input": job.input, "output": job.output}
    src, dst = job.src, job.dst
    try:
        anim = load_animation(src, lazy=True)  # frames read per segment, then per frame by _errors
        summary = encode_animation(anim, dst, settings)
        summary.update(_errors(anim, dst))
        summary["output"] = job.output
        rec = {"tool": "skingim batch", "input": job.input, "key": job.key,
               "output_sha256": _file_sha(Path(dst)), "summary": summary}
        with atomic_file(dst + RECORD_SUFFIX, "w") as fh:
            json.dump(rec, fh, default=_jsonable, separators=(",", ":"))
        row.update(status="encoded", error="", **_row_figures(summary))
    except Exception as e:  # one bad input must not stop the others: reported in its row
        row.update(status="failed", error=_one_line(e))
    row["seconds"] = time.perf_counter() - t0
    return row


KILL_HOOK = "SKINGIM_TEST_KILL_WORKER"  # tests: input file names (os.pathsep-separated) whose worker dies
KILL_ONCE = "SKINGIM_TEST_KILL_ONCE"  # tests: a folder; with it each named input kills its worker once


def _test_kill_hook(job: Job) -> None:
    """The tests' way to kill a real worker process: a worker (never the process that runs the
    batch) given an input named in $SKINGIM_TEST_KILL_WORKER sends itself SIGKILL, as the kernel's OOM
    killer would; with $SKINGIM_TEST_KILL_ONCE only the first time (a mark file in that folder)."""
    import multiprocessing
    import signal

    names = os.environ.get(KILL_HOOK)
    if not names or multiprocessing.parent_process() is None:
        return
    name = Path(job.input).name
    if name not in names.split(os.pathsep):
        return
    marks = os.environ.get(KILL_ONCE)
    if marks:
        try:
            open(os.path.join(marks, name + ".killed"), "x").close()
        except FileExistsError:
            return
    os.kill(os.getpid(), signal.SIGKILL)


def _row_figures(summary: dict) -> dict:
    return {k: summary.get(k) for k in COLUMNS if k in summary and k not in ("input", "output", "seconds")}


def _jsonable(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


# -------------------------------------------------------------------------------------------------
# running
def run_batch(jobs: list[Job], settings: EncodeSettings, *, workers: int | None = None,
              scheduler: str | None = None, progress: Callable[[int, int, str], None] | None = None
              ) -> list[dict]:
    """Run the jobs (local process pool, or the Dask cluster at `scheduler`); one row per job, in
    the order of `jobs`."""
    rows: dict[int, dict] = {}
    todo = []
    for i, job in enumerate(jobs):
        if job.action == "skip":
            rec = job.record or {}
            rows[i] = {"input": job.input, "output": job.output, "status": "skipped", "error": "",
                       "seconds": 0.0, **_row_figures(rec.get("summary", {}))}
        elif job.action == "refuse":
            rows[i] = {"input": job.input, "output": job.output, "status": "failed", "error": job.reason,
                       "seconds": 0.0}
        else:
            todo.append(i)
    report = progress or (lambda done, total, message="": None)
    total = len(todo)
    if total:
        runner = _run_dask if scheduler else _run_pool
        items = [(i, jobs[i]) for i in todo]
        for n_done, (i, row) in enumerate(runner(items, settings, workers, scheduler), 1):
            rows[i] = row
            report(n_done, total, Path(row["input"]).name)
    return [{c: rows[i].get(c) for c in COLUMNS} for i in range(len(jobs))]


def _run_pool(items, settings, workers, scheduler):
    """Jobs on `workers` spawned processes of our own, one job at a time per process, so a process
    that dies (SIGKILL from the OOM killer, a segfault in a native library) is known to have died on
    the job it held: that job is retried once in a fresh process, then reported failed with the
    cause; the other jobs go on (a `ProcessPoolExecutor` would fail every pending job)."""
    import multiprocessing
    from collections import deque
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")  # workers start clean (no copied threads of libraries)
    n = max(1, min(workers or os.cpu_count() or 1, len(items)))
    queue = deque(items)
    attempts: dict[int, int] = {}
    pool: list[_Worker] = []
    try:
        while queue or any(w.job for w in pool):
            for w in pool:
                if not (w.job or w.alive()):
                    w.close()
            pool = [w for w in pool if w.job or w.alive()]
            while queue and len(pool) < n:  # a fresh process for every one that ended
                pool.append(_Worker(ctx, settings))
            for w in pool:
                if w.job is None and queue:
                    i, job = queue.popleft()
                    if not w.give(i, job):  # the idle process died: the job goes to a new one
                        queue.appendleft((i, job))
            busy = [w for w in pool if w.job]
            if not busy:
                continue  # every idle process had died: new ones next round
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy])
            for w in busy:
                i, job = w.job
                row = w.result()
                if row is not None:
                    yield i, row
                    continue
                if w.alive():
                    continue  # still encoding
                attempts[i] = attempts.get(i, 0) + 1
                w.job = None
                if attempts[i] < 2:  # once more, in a process started for it
                    fresh = _Worker(ctx, settings)
                    pool.append(fresh)
                    if not fresh.give(i, job):
                        queue.appendleft((i, job))
                else:
                    yield i, {"input": job.input, "output": job.output, "status": "failed",
                              "error": f"{w.cause()} while encoding it, also on its retry in a fresh "
                                       "worker", "seconds": None}
    finally:
        for w in pool:
            w.close()


class _Worker:
    """One spawned process running `_worker_loop`, with the (i, job) it is encoding."""

    def __init__(self, ctx, settings):
        self.conn, child = ctx.Pipe()
        # not a daemon: an encoder may start processes of its own; a worker whose batch died ends
        # at its pipe's EOF
        self.proc = ctx.Process(target=_worker_loop, args=(child, settings))
        self.proc.start()
        child.close()
        self.job: tuple[int, Job] | None = None

    def alive(self) -> bool:
        return self.proc.is_alive()

    def give(self, i: int, job: Job) -> bool:
        try:
            self.conn.send((i, job))
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            return False
        self.job = (i, job)
        return True

    def result(self) -> dict | None:
        """The finished job's row (and the process is idle again), or None."""
        try:
            if not self.conn.poll():
                return None
            i, row = self.conn.recv()
        except (EOFError, OSError):
            return None
        self.job = None
        return row

    def cause(self) -> str:
        self.proc.join(5)
        code = self.proc.exitcode
        if code is not None and code < 0:
            return f"worker killed by signal {-code}"
        return f"worker exited with code {code}"

    def close(self) -> None:
        if self.proc.is_alive():
            with contextlib.suppress(OSError):
                self.conn.send(None)
            self.proc.join(2)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _worker_loop(conn, settings) -> None:
    """A pool process: encode the (i, job) pairs it is sent until it gets None (or EOF). Ctrl-C is
    the batch's to handle: it stops the workers."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        i, job = msg
        conn.send((i, encode_job(job, settings)))


def _run_dask(items, settings, workers, scheduler):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SkingimError("--scheduler needs dask.distributed (pip install distributed)") from None
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise SkingimError(f"cannot reach the Dask scheduler {scheduler} ({_one_line(e)})") from None
    try:
        futures = {}
        for i, job in items:
            fut = client.submit(encode_job, job, settings, key=f"skingim-encode-{i}-{job.key[:16]}",
                                pure=False)
            futures[fut] = (i, job)
        for fut in as_completed(list(futures), loop=client.loop):
            i, job = futures[fut]
            yield i, _result_or_failure(fut, job)
    finally:
        client.close()


def _result_or_failure(fut, job: Job) -> dict:
    """A Dask worker's row, or a failed row when the task itself failed. A worker that dies
    (SIGKILL, segfault) makes the scheduler run its tasks again on other workers; a task whose
    workers died `distributed.scheduler.allowed-failures` + 1 times (default 4) ends in
    `KilledWorker`, reported for that input alone."""
    try:
        return fut.result()
    except Exception as e:
        if type(e).__name__ == "KilledWorker":
            why = ("worker killed while encoding it, on every worker Dask tried (KilledWorker; the "
                   "scheduler's distributed.scheduler.allowed-failures sets the retries)")
        else:
            why = f"worker failed: {_one_line(e)}"
        return {"input": job.input, "output": job.output, "status": "failed", "error": why, "seconds": None}


# -------------------------------------------------------------------------------------------------
# summary
def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in COLUMNS})
    return buf.getvalue()


def summary_paths(out_dir) -> tuple[Path, Path]:
    out = Path(os.fspath(out_dir))
    return out / f"{SUMMARY_NAME}.csv", out / f"{SUMMARY_NAME}.jsonl"


def check_summary(out_dir, force: bool = False) -> None:
    """The summary files may be replaced when batch wrote them (the CSV header or the first JSON
    line is ours) or with `force`; anything else of those names is refused before any work."""
    csv_path, jsonl_path = summary_paths(out_dir)
    for path, ok in ((csv_path, lambda t: t.startswith(",".join(COLUMNS) + "\n")),
                     (jsonl_path, lambda t: t == "" or t.startswith('{"input":'))):
        if not (path.exists() or path.is_symlink()) or force:
            continue
        try:
            with open(path, encoding="utf-8") as fh:
                head = fh.read(4096)
        except (OSError, UnicodeDecodeError):
            head = None
        if head is None or not path.is_file() or not ok(head):
            raise SkingimError(f"{path}: exists and is not a skingim batch summary; use --force to "
                               "replace it")


def write_summary(rows: list[dict], out_dir) -> tuple[Path, Path]:
    """Write DIR/batch_summary.csv and DIR/batch_summary.jsonl (one JSON object per input)."""
    from skingim.outputs import atomic_file

    csv_path, jsonl_path = summary_paths(out_dir)
    with atomic_file(csv_path, "w") as fh:
        fh.write(_csv_text(rows))
    with atomic_file(jsonl_path, "w") as fh:
        for r in rows:
            fh.write(json.dumps(r, default=_jsonable, separators=(",", ":")) + "\n")
    return csv_path, jsonl_path
