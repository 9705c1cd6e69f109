"""Peak memory of encoding and decoding against the frame count (issue 12: at 10,000 frames the
encoder should peak within 1.5x of 100 frames, the decoder within 1.2x).

horse_gallop is looped (forward and back) to each of `--frames` (100 and 10,000 by default) and
written as an uncompressed .npz animation; each encode and each decode runs in its own process
with the codec defaults. The peak is the resident high-water mark of that fresh interpreter,
imports included: ``VmHWM``, not ``ru_maxrss``, which Linux carries over from this parent process
through fork and exec (a parent that once held the looped frames would be counted). The encoder
reads the input as `skingim encode` does (`load_animation(..., lazy=True)`: frames read per
segment). The decode pass reads every frame through `Decoder.frames` without keeping them, as a
player does. Prints one JSON line per run and the ratios of every count to the first.

Seeking: on the longest file, the last 10 frames are decoded alone (`Decoder.frames(k - 10, k)`,
what `skingim decode --frames A:B` runs), with the bytes the container reader was asked for
(`ContainerReader.bytes_read`) against the file size; and `skingim decode --frames A:B -o x.npz`
is timed against a full `skingim decode -o x.npz` (wall seconds of the whole command).

With ``--tiled`` only the decoder is measured, without encoding the long animations: horse_gallop's
48 frames are encoded once in segments of 12 frames, and files of each frame count (rounded down to
whole segments) are written by repeating those segments (each decodes on its own given the rest
package, so the tiled file is a valid stream of the gallop played in a loop).

Usage: python evaluation/bench_memory.py [--frames 100 10000] [--bones 24] [--tiled]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parent.parent
DATASETS = datasets_dir()

_CHILD = r"""
import json, resource, sys, time
mode, src, out = sys.argv[1:4]

def peak_mb():
    # VmHWM: the high-water resident size of this process's own address space, new at exec.
    # ru_maxrss is not: Linux carries the parent's high-water mark through fork and exec, so a
    # child of a parent that once held a long animation would report the parent's peak.
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

t = time.perf_counter()
if mode == "encode":
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation
    s = encode_animation(load_animation(src, lazy=True), out, **json.loads(sys.argv[4]))
    extra = {"bpvf_total": s["bpvf_total"], "seconds_static": s["seconds_static"],
             "bytes_total": s["bytes_total"], "quality": s["quality"], "dt": s["dt"]}
elif mode == "seek":
    from skingim.codec.decoder import Decoder
    a, b = json.loads(sys.argv[4])["frames"]
    with Decoder(out) as d:
        n = sum(1 for _ in d.frames(a, b))
        extra = {"frames_decoded": n, "first": a, "bytes_read": d.reader.bytes_read,
                 "bytes_rest": d.reader.section_sizes()["rest"],
                 "bytes_segment_max": max(sg.size for sg in d.reader.segments)}
else:
    from skingim.codec.decoder import Decoder
    with Decoder(out) as d:
        n = sum(1 for _ in d.frames())
    extra = {"frames_decoded": n}
print(json.dumps({"mode": mode, "seconds": time.perf_counter() - t,
                  "peak_rss_mb": peak_mb(), **extra}))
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


def tiled(src: Path, out: Path, k: int) -> int:
    """Write `out`: the rest package of `src` and its segments repeated to about k frames (whole
    segments); returns the frame count written."""
    sys.path.insert(0, str(ROOT / "filters"))
    from skingim.codec.manifest import segment_member
    from skingim.container import ContainerReader, ContainerWriter

    with ContainerReader(src) as r:
        m = json.loads(json.dumps(r.manifest))
        per, n = m["segments"]["frames"], len(r.segments)
        segs = [{name.split("/", 1)[1]: r.read(name) for name in r.segment(i)} for i in range(n)]
        rest = {name: r.read(name) for name in r.names("rest")}
    count = max(1, k // per)
    m["video"]["frames"] = m["source"]["frames"] = count * per
    m["segments"]["count"] = count
    with ContainerWriter(out, m) as w:
        for name, data in rest.items():
            w.add(name, data)
        for i in range(count):
            w.begin_segment(i * per, per)
            seg = dict(segs[i % n])
            head = json.loads(seg["header"])
            head["first"] = i * per
            seg["header"] = json.dumps(head, sort_keys=True, separators=(",", ":")).encode()
            for name in m["segments"]["members"]:
                w.add(segment_member(i, name), seg[name], section="stream")
    return count * per


def main_tiled(args, P, F) -> int:
    rows = {}
    with tempfile.TemporaryDirectory(prefix="skingim-mem-") as tmp:
        src = Path(tmp) / "horse_48.npz"
        np.savez(src, vertices=P.astype(np.float32), faces=F, fps=np.float64(30.0))
        base = Path(tmp) / "horse_48.sgim"
        _child("encode", src, base, {"segment_seconds": 0.4})
        for k in args.frames:
            out = Path(tmp) / f"horse_{k}.sgim"
            frames = tiled(base, out, k)
            row = {"frames": frames, "vertices": int(P.shape[1]), "tiled": True,
                   "bytes": out.stat().st_size, **_child("decode", src, out, {})}
            rows[k] = row
            print(json.dumps(row), flush=True)
    a = rows[args.frames[0]]["peak_rss_mb"]
    for k in args.frames[1:]:
        b = rows[k]["peak_rss_mb"]
        print(json.dumps({"mode": "decode", "frames": [rows[args.frames[0]]["frames"], rows[k]["frames"]],
                          "peak_rss_mb": [a, b], "ratio": b / a, "target": 1.2, "met": bool(b / a <= 1.2)}))
    return 0


def _cli_seconds(*argv: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "filters"))
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "skingim.cli", *argv], capture_output=True, text=True,
                       env=env, check=False)
    if r.returncode != 0:
        raise SystemExit(f"skingim {' '.join(argv)} failed:\n{r.stderr[-2000:]}")
    return time.perf_counter() - t


def seek(tmp: Path, k: int) -> dict:
    """The last 10 frames of the k-frame file: bytes read and seconds, against a full decode."""
    src, out = tmp / f"horse_{k}.npz", tmp / f"horse_{k}.sgim"
    row = {"frames": k, "file_bytes": out.stat().st_size, **_child("seek", src, out, {"frames": [k - 10, k]})}
    row["read_fraction"] = row["bytes_read"] / row["file_bytes"]
    part = _cli_seconds("decode", str(out), "--frames", f"{k - 10}:{k}", "-o", str(tmp / "part.npz"))
    full = _cli_seconds("decode", str(out), "-o", str(tmp / "full.npz"))
    (tmp / "full.npz").unlink()
    row.update({"cli_seconds_range": part, "cli_seconds_full": full, "time_fraction": part / full})
    print(json.dumps(row), flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[100, 10000])
    ap.add_argument("--bones", type=int, default=None, help="decomposition bones (default: encoder's)")
    ap.add_argument("--tiled", action="store_true", help="decoder only, on files of repeated segments")
    args = ap.parse_args(argv)
    with np.load(DATASETS / "horse_gallop" / "anim.npz") as z:
        P, F = z["vertices"], z["faces"]
    if args.tiled:
        return main_tiled(args, P, F)
    params = {} if args.bones is None else {"bones": args.bones}
    rows = {}
    with tempfile.TemporaryDirectory(prefix="skingim-mem-") as tmp:
        for k in args.frames:
            src = Path(tmp) / f"horse_{k}.npz"
            np.savez(src, vertices=np.asarray(_looped(P, k), dtype=np.float32), faces=F, fps=np.float64(30.0))
            out = Path(tmp) / f"horse_{k}.sgim"
            for mode in ("encode", "decode"):
                row = {"frames": k, "vertices": int(P.shape[1]), **_child(mode, src, out, params)}
                rows[(k, mode)] = row
                print(json.dumps(row), flush=True)
        seek(Path(tmp), max(args.frames))
    short = args.frames[0]
    for mode, target in (("encode", 1.5), ("decode", 1.2)):
        a = rows[(short, mode)]["peak_rss_mb"]
        for k in args.frames[1:]:
            b = rows[(k, mode)]["peak_rss_mb"]
            print(json.dumps({"mode": mode, "frames": [short, k], "peak_rss_mb": [a, b], "ratio": b / a,
                              "target": target, "met": bool(b / a <= target)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
