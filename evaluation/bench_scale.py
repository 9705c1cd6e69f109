"""Scaling benchmark of the encoder's static conversion: time per stage against the vertex count.

horse_gallop and its midpoint subdivisions (`datasets_scripts/subdivide.py`: 8,431 / 33,705 /
134,782 vertices, the same motion) are encoded with the defaults (`encode_animation`, connectivity
original, 48 bones by decomposition, corrections above 0.3 %), each size in its own process so that
its peak memory (ru_maxrss) is its own. Per size one JSON line: the seconds of every stage of the
static conversion, read off a timeline of the encoder's own calls

* decomposition: `_decompose_long` (SSDR weights and every frame's transforms);
* geometry image: every `_rest_gim` call (the second one when vertices get pinned);
* vertex map: connectivity original, from the first geometry image to the skinning maps, minus
  the second geometry image (faces, the texel targets of 16 frames, `original_vertex_map`, the
  coded map and its decoded matrix);
* skinning maps: texel weights, pruning, ISM / WSM coding and decoding;
* rest members: poses and the coding of the rest textures, up to the end of the static part;

then the per-frame part (DT video, quality search and corrections: `encode_video` separately),
peak memory, the rate (bpvf, everything included) and the error: decoded output vertices against
the input, percent of each frame's bbox diagonal (max and mean; with connectivity original an upper
bound of the Hausdorff distance), plus each stage's own quality figure (decomposition RMSE, texels,
vertex-map fit). The last line gives the log-log slope of time against vertices per stage and for
the static conversion (least squares over the sizes).

Usage: python evaluation/bench_scale.py [--levels 0,1,2] [--frames 48] [--out DIR] [--threads 1]

Timings on a shared machine are upper bounds. The stage names follow the codec stages' functions:
after a refactor of the encoder, `_HOOKS` is the one place to update.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DATASETS = datasets_dir()
STAGES = ("decomposition", "geometry_image", "vertex_map", "skinning_maps", "rest_members")
REST_DOMAINS = ("auto", "vertices", "gim")
# (module, attribute) of the calls the timeline records
_REST = "skingim.codec.stages.rest"
_HOOKS = [("skingim.codec.stages.skeleton", "_decompose_long"), (_REST, "_rest_gim"),
          (_REST, "original_vertex_map"), (_REST, "prune_weights"), (_REST, "decode_wsm"),
          ("skingim.codec.stages.stream", "encode_video"), ("skingim.codec.encoder", "stream_stage")]


def _hook(events: list, results: dict):
    import importlib

    def wrap(name, fn):
        def timed(*a, **kw):
            t, c = time.perf_counter(), time.process_time()
            out = fn(*a, **kw)
            events.append((name, t, time.perf_counter(), c, time.process_time()))
            results[name] = out
            return out
        return timed

    saved = []
    for mod, attr in _HOOKS:
        m = importlib.import_module(mod)
        fn = getattr(m, attr)
        saved.append((m, attr, fn))
        setattr(m, attr, wrap(attr, fn))
    return saved


def _stage_seconds(events: list, t0: float, t_static: float, t_end: float, cpu: bool = False) -> dict:
    """Seconds per stage from the call timeline (wall clock, or with `cpu` process CPU time)."""
    def spans(name):
        return [(e[3], e[4]) if cpu else (e[1], e[2]) for e in events if e[0] == name]

    dec = sum(b - a for a, b in spans("_decompose_long"))
    gims = spans("_rest_gim")
    video = sum(b - a for a, b in spans("encode_video"))
    common = {"decomposition": dec, "static": t_static - t0, "per_frame": t_end - t_static,
              "video_encode": video, "geometry_images_built": len(gims)}
    if not gims:  # rest domain "vertices": the rest members (Draco mesh, weights) follow the decomposition
        return {**common, "geometry_image": 0.0, "vertex_map": 0.0, "skinning_maps": 0.0,
                "rest_members": t_static - t0 - dec}
    gim = sum(b - a for a, b in gims)
    maps_start = spans("prune_weights")[0][0]
    maps_end = spans("decode_wsm")[0][1]
    vmap = maps_start - gims[0][1] - sum(b - a for a, b in gims[1:])
    return {**common, "geometry_image": gim, "vertex_map": vmap, "skinning_maps": maps_end - maps_start,
            "rest_members": t_static - maps_end}


def child(level: int, frames: int | None, out_dir: Path, rest_domain: str = "auto") -> dict:
    from skingim.animation import Animation
    from skingim.decompose import decomposition_errors, lbs

    from datasets_scripts.subdivide import subdivide_animation

    data = subdivide_animation(DATASETS / "horse_gallop" / "anim.npz", level, frames)
    anim = Animation(P=data["vertices"], F=data["faces"].astype(np.int64), fps=float(data["fps"]),
                     name=f"horse_gallop_sub{level}")
    del data
    events, results = [], {}
    _hook(events, results)
    from skingim.codec.encoder import encode_animation

    path = out_dir / f"scale_{level}.sgim"
    t0, c0 = time.perf_counter(), time.process_time()
    enc = encode_animation(anim, path, rest_domain=rest_domain)
    t_end, c_end = time.perf_counter(), time.process_time()
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux
    sec = _stage_seconds(events, t0, t0 + enc["seconds_static"], t_end)
    # CPU seconds (all threads of the process): less disturbed than wall time by the other
    # processes of a shared machine. The static part ends where the stream stage starts.
    first_stream = next(e for e in events if e[0] == "stream_stage")
    cpu = _stage_seconds(events, c0, first_stream[3], c_end, cpu=True)

    # quality beside the time: the decomposition's LBS error, the vertex-map fit, the output error
    skel = results["_decompose_long"]
    P = np.asarray(anim.P, dtype=np.float64)
    dec_err = decomposition_errors(P, lbs(P[0], skel.W, skel.R, skel.T))
    fit = results["original_vertex_map"][2] if "original_vertex_map" in results else None
    from skingim.codec.decoder import Decoder

    vmax, vmean = [], []
    with Decoder(path) as d:
        for f, Y in enumerate(d.frames()):
            fd = float(np.linalg.norm(P[f].max(axis=0) - P[f].min(axis=0)))
            e = np.linalg.norm(np.asarray(Y, dtype=np.float64) - P[f], axis=1) * 100.0 / fd
            vmax.append(float(e.max()))
            vmean.append(float(e.mean()))
    frame_diag = float(np.linalg.norm(P.max(axis=1) - P.min(axis=1), axis=1).min())
    return {
        "level": level, "vertices": anim.n_vertices, "faces": anim.n_faces, "frames": anim.n_frames,
        "seconds": {k: round(v, 2) if isinstance(v, float) else v for k, v in sec.items()},
        "cpu_seconds": {k: round(v, 2) if isinstance(v, float) else v for k, v in cpu.items()},
        "seconds_total": round(t_end - t0, 2), "peak_memory_gb": round(peak_gb, 3),
        "bpvf_total": enc["bpvf_total"], "bpvf_stream": enc["bpvf_stream"], "bytes_total": enc["bytes_total"],
        "vertex_error_max_pct": max(vmax), "vertex_error_mean_pct": float(np.mean(vmean)),
        "bound_pct": enc["max_texel_error_pct"], "dt": enc["dt"], "width": enc["width"],
        "texels": enc["texels"], "quality_search": enc.get("quality_search"),
        "decomposition_rmse_pct": dec_err["rmse_pct"], "decomposition_kg": dec_err["kg_error"],
        "rest_domain": enc.get("rest_domain"),
        "vertex_map_fit_max_pct": None if fit is None else float(fit.max()) * 100.0 / frame_diag,
        "vertex_map_fit_mean_pct": None if fit is None else float(fit.mean()) * 100.0 / frame_diag,
    }


def slopes(rows: list, what: str = "seconds") -> dict:
    """Least-squares slope of log(seconds) against log(vertices), per stage."""
    n = np.log([r["vertices"] for r in rows])
    out = {}
    for key in (*STAGES, "static", "per_frame"):
        t = np.array([max(r[what][key], 1e-3) for r in rows])
        out[key] = round(float(np.polyfit(n, np.log(t), 1)[0]), 3)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="0,1,2", help="subdivision levels (default 0,1,2)")
    ap.add_argument("--frames", type=int, default=None, help="first N frames only (default all 48)")
    ap.add_argument("--out", default=None, help="folder for the .sgim files (default a temp folder)")
    ap.add_argument("--threads", type=int, default=1,
                    help="BLAS threads of each run (default 1: CPU seconds then count work, not spinning)")
    ap.add_argument("--rest-domain", choices=REST_DOMAINS, default="auto",
                    help="the encoder's rest domain (default auto: vertices for the input's mesh)")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child is not None:
        sys.stdout.write(json.dumps(child(a.child, a.frames, Path(a.out), a.rest_domain)) + "\n")
        return 0
    levels = [int(x) for x in a.levels.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out or tmp)
        for lv in levels:
            cmd = [sys.executable, __file__, "--child", str(lv), "--out", str(out),
                   "--rest-domain", a.rest_domain]
            if a.frames:
                cmd += ["--frames", str(a.frames)]
            env = dict(os.environ)
            for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
                env[var] = str(a.threads)
            res = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
            if res.returncode != 0:
                sys.stderr.write(res.stderr)
                return 1
            row = json.loads(res.stdout.strip().splitlines()[-1])
            rows.append(row)
            sys.stdout.write(json.dumps(row) + "\n")
            sys.stdout.flush()
    if len(rows) >= 2:
        info = {"machine": platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version(),
                "blas_threads": a.threads}
        sys.stdout.write(json.dumps({"slope_log_time_vs_log_vertices": slopes(rows),
                                     "slope_log_cpu_vs_log_vertices": slopes(rows, "cpu_seconds"),
                                     **info}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
