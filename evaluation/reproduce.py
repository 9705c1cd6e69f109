"""`make reproduce`: the paper's tables and figures and the baselines, measured in one run, into results/.

Every run of a codec or baseline is a job whose result is cached under results/cache/ by a content
hash of its inputs (sha256 of the dataset file), its parameters and the version of the code it runs
(sha256 of the source files it depends on, plus `EVAL_VERSION[kind]` for the measurement code
here), so a rerun after a small change redoes only the jobs that change touches. Jobs run in 2
worker processes (the machine has 2 cores); a progress bar counts them. The report
(`evaluation.reproduce_report`) then writes the Markdown tables, CSVs, PNG figures and
results/README.md from the cached results; last, `evaluation.export_table` measures `skingim export`
on the export datasets asked for (results/export.md, not cached; skipped with --quick).

Measurement (the same for every method; `skingim.metrics` definitions):

* rate: bpvf over the input vertex count with everything the decoder needs; compression ratio
  against the binary PLY frame of the input (`ply_frame_bytes`), times the frame count;
* symmetric Hausdorff distance per frame (pymeshlab, both ways, vertex + edge + face samples), in
  percent of that frame's bbox diagonal, averaged over the measured frames ("average mean",
  "average max"). Frames: all of them up to `HD_FRAMES` frames, else `HD_FRAMES` evenly spaced ones
  (horse_gallop: every other frame; chicken_crossing: 32 of 400). MeshLab draws
  `max(2 m, n, 30000)` samples per direction (`skingim.metrics.default_hausdorff_samples`), capped
  at `HD_SAMPLE_CAP` for the big reconstructions of wide geometry images;
* same-connectivity methods also give the corresponding-vertex errors and KG over all frames.

Our codec runs through its public API (`skingim.codec.encoder.encode_animation`, defaults unless a job
sets width, codec, quality, connectivity or the correction threshold). The skeleton comes from
`skingim.decompose.decompose` with the parameters the encoder itself uses for its internal
decomposition (`EncodeSettings().bones` bones, 10 iterations), computed once per dataset and passed as
``skeleton=`` with ``skinning="lbs"`` (what the encoder picks for its own decomposition) so that
the widths and qualities of one dataset share it (its bytes are in every stream; only its
computing time is shared).

Usage: python -m evaluation.reproduce [--datasets a,b] [--jobs 2] [--quick] [--report-only]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import pickle
import sys
import tempfile
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
CACHE = RESULTS / "cache"
# bump on a change here
EVAL_VERSION = {"decomp": 1, "ours": 3, "draco": 1, "sma": 1, "skinres": 1, "pca": 2, "scene": 1,
                "gltfpack": 1}
EXPORT_DATASETS = ("horse_gallop", "chicken_crossing", "elastic_cow", "horse_collapse", "cesiumman")
HD_FRAMES = 32
HD_FRAMES_WIDE = 12  # widths >= 512: reconstructions of ~250k vertices, ~3 s per Hausdorff frame
HD_SAMPLE_CAP = 200_000

WIDTHS = (32, 64, 128, 256, 512)  # the paper's level-of-detail sweep (connectivity gim, Table 1, Figure 3)
WIDTHS_WIDE_ONLY_FULL = 512  # W = 512 costs minutes per job: measured on FULL only
# our rate-distortion curves: the encoder's --target-error (largest error of any output vertex, % of
# each frame's diagonal) at its default width, one curve per output mesh
TARGETS = (0.5, 0.3, 0.1, 0.03, 0.01)
CONNECTIVITIES = ("original", "gim")
BOUND_TARGETS = (0.3, 0.1, 0.03)  # the summary's bounds: these points run first
FULL = ("horse_gallop", "chicken_crossing")  # Table 1, Table 2, all baselines
LIGHT = ("elastic_cow", "horse_collapse")  # Figure 3, Draco and the decomposition baselines
FIG3_ONLY = ("dembones_bone", "cesiumman", "riggedfigure", "sydney_md2")  # Figure 3 only (widths)
# file read per dataset (default anim.npz); the glTF ones bring their own skeleton (the encoder then
# skins with ORCS, its choice for authored rigs)
SOURCES = {"cesiumman": "CesiumMan.glb", "riggedfigure": "RiggedFigure.glb", "sydney_md2": "sydney.md2"}
# datasets also encoded from the files they ship as (skingim.io's scene readers), at the codec's
# defaults: with the skeleton file's skin (weights + bind pose, poses fitted) and with the encoder's
# own decomposition (None)
SCENES = {"dembones_bone": {"source": "Bone_Anim.abc", "skeletons": ("Bone_Skin.fbx", None)}}
DRACO_BITS = (8, 9, 10, 12)  # q8 is near 0.3 % max vertex error, q12 below 0.03 %
SMA_BONES = (48,)  # 16 and 32 bones were further from every bound (results/ of the earlier runs)
RESIDUAL_BITS = (6, 7, 8, 9, 10, 11, 12)
# PCA baseline grid (evaluation/baselines/pca.py): both layouts, rigid alignment; the points of the
# grid on its lower (rate, max vertex error) envelope get the Hausdorff measurement, at most PCA_POINTS
PCA_COMPONENTS = (8, 12, 16, 24, 32, 48, 64, 96)
PCA_BITS = (8, 9, 10, 11, 12, 13, 14)
PCA_POINTS = 8  # envelope points measured with the Hausdorff distance; bump EVAL_VERSION["pca"] on a change
# Figure 5 at the codec's defaults (48 bones, where the DT does little) and at the paper's setting:
# few bones and the DT video on (`dt="on"`), where skinning leaves the DT something to do
FIG5 = {"dataset": "horse_gallop", "width": 128, "few_bones": 8}
FIG4 = {"dataset": "horse_gallop", "frame": 10, "widths": (64, 128, 256)}

# the code each job kind depends on (changes to any of these files invalidate its cache entries)
CODE = {
    "codec": ["filters/skingim"],
    "decompose": ["filters/skingim/decompose.py"],
    "metrics": ["filters/skingim/metrics.py"],
    "draco": ["evaluation/baselines/draco.py"],
    "sma": ["evaluation/baselines/sma.py", "filters/skingim/decompose.py"],
    "residual": ["evaluation/baselines/skin_residual.py", "evaluation/baselines/sma.py"],
    "pca": ["evaluation/baselines/pca.py", "evaluation/baselines/draco.py"],
    "gltfpack": ["evaluation/baselines/gltfpack.py", "evaluation/baselines/meshopt_unpack.mjs",
                 "filters/skingim/io"],
}
DEPS = {
    "decomp": ("decompose",),
    "ours": ("codec", "metrics"),
    "draco": ("draco", "metrics"),
    "sma": ("sma", "metrics"),
    "skinres": ("residual", "decompose", "metrics"),
    "pca": ("pca", "metrics"),
    "scene": ("codec", "metrics"),
    "gltfpack": ("gltfpack", "metrics"),
}


_SHA: dict = {}


def source_path(dataset: str) -> Path:
    return datasets_dir() / dataset / SOURCES.get(dataset, "anim.npz")


def _sha_paths(paths) -> str:
    h = hashlib.sha256()
    for rel in paths:
        p = ROOT / rel
        files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def code_version(kind: str) -> dict:
    out = {"eval": EVAL_VERSION[kind]}
    for dep in DEPS[kind]:
        if dep not in _SHA:
            _SHA[dep] = _sha_paths(CODE[dep])
        out[dep] = _SHA[dep]
    return out


def data_sha(dataset: str) -> str:
    key = ("data", dataset)
    if key not in _SHA:
        _SHA[key] = hashlib.sha256(source_path(dataset).read_bytes()).hexdigest()
    return _SHA[key]


def _file_sha(dataset: str, name: str) -> str:
    key = ("file", dataset, name)
    if key not in _SHA:
        _SHA[key] = hashlib.sha256((datasets_dir() / dataset / name).read_bytes()).hexdigest()
    return _SHA[key]


def cache_path(kind: str, params: dict) -> Path:
    files = {n: _file_sha(params["dataset"], n) for n in (params.get("source"), params.get("skeleton")) if n}
    key = json.dumps({"kind": kind, "params": params, "code": code_version(kind),
                      "data": data_sha(params["dataset"]), **({"files": files} if files else {})},
                     sort_keys=True)
    return CACHE / f"{kind}-{params['dataset']}-{hashlib.sha256(key.encode()).hexdigest()[:20]}.pkl"


def cached(kind: str, params: dict):
    """The result of job `kind` with `params`, computed and stored on the first call."""
    path = cache_path(kind, params)
    if path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    t0, c0 = time.perf_counter(), time.process_time()
    res = JOBS[kind](**params)
    # wall time and this process's CPU time (all its threads): on a shared machine the CPU time is
    # what the job would take alone on one core
    res["seconds"] = time.perf_counter() - t0
    res["cpu_seconds"] = time.process_time() - c0
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(res, fh)
    os.replace(tmp, path)
    return res


# ------------------------------------------------------------------------------------------------
# measurement

_ANIM: dict = {}


def load(dataset: str, frames: int | None = None):
    from skingim.animation import Animation
    from skingim.io import load_animation

    if dataset not in _ANIM:
        _ANIM[dataset] = load_animation(source_path(dataset))
    a = _ANIM[dataset]
    if frames is None or frames >= a.n_frames:
        return a
    skel = a.skeleton
    if skel is not None:
        skel = dataclasses.replace(skel, R=skel.R[:frames], T=skel.T[:frames])
    return Animation(P=a.P[:frames], F=a.F, fps=a.fps, name=a.name, rest=a.rest, skeleton=skel)


def hd_frame_ids(k: int, wide: bool = False) -> np.ndarray:
    """Frames measured with the Hausdorff distance: all, or `HD_FRAMES` evenly spaced."""
    cap = HD_FRAMES_WIDE if wide else HD_FRAMES
    if k <= cap:
        return np.arange(k)
    return np.unique(np.linspace(0, k - 1, cap).round().astype(np.int64))


def _evaluator(n_test: int, m_test: int):
    from skingim.metrics import HausdorffEvaluator, default_hausdorff_samples

    s = default_hausdorff_samples(n_test, m_test)
    return HausdorffEvaluator(None if s <= HD_SAMPLE_CAP else HD_SAMPLE_CAP)


def hd_rows(anim, frames_iter, F_test, ids) -> dict:
    """Hausdorff of the decoded frames (an iterator over all frames) on the frames `ids`."""
    ids = set(int(i) for i in ids)
    ev = None
    rows = {"frame": [], "mean_pct": [], "max_pct": [], "rms": []}
    for f, Y in enumerate(frames_iter):
        if f not in ids:
            continue
        if ev is None:
            ev = _evaluator(len(Y), len(F_test))
        ev.set_reference(anim.P[f], anim.F)
        h = ev.compare(Y, F_test)
        rows["frame"].append(f)
        for key in ("mean_pct", "max_pct", "rms"):
            rows[key].append(h[key])
    return rows


def summarize_hd(anim, rows: dict) -> dict:
    from skingim.metrics import hausdorff_distortion

    idx = np.asarray(rows["frame"])
    return {
        "hd_frames": int(len(idx)),
        "hd_mean_pct": float(np.mean(rows["mean_pct"])),
        "hd_max_pct": float(np.mean(rows["max_pct"])),
        "hd_max_max_pct": float(np.max(rows["max_pct"])),
        "hd_distortion": hausdorff_distortion(anim.P[idx], np.asarray(rows["rms"])),
    }


def same_connectivity_row(anim, decoded: np.ndarray, total_bytes: float, ids) -> dict:
    from skingim.metrics import (
        bpvf,
        compression_ratio,
        kg_error,
        max_vertex_error_pct,
        mean_vertex_error_pct,
        ply_frame_bytes,
    )

    k, n = anim.P.shape[:2]
    rows = hd_rows(anim, iter(decoded), anim.F, ids)
    return {
        "total_bytes": float(total_bytes),
        "bpvf": bpvf(total_bytes, n, k),
        "ratio_vs_ply": compression_ratio(ply_frame_bytes(n, anim.n_faces) * k, total_bytes),
        "vertex_max_pct": max_vertex_error_pct(anim.P, decoded, per_frame=True),
        "vertex_mean_pct": mean_vertex_error_pct(anim.P, decoded, per_frame=True),
        "kg": kg_error(anim.P, decoded),
        **summarize_hd(anim, rows),
        "per_frame": rows,
    }


# ------------------------------------------------------------------------------------------------
# jobs (each returns a picklable dict; `cached` adds "seconds")

def job_decomp(dataset: str, frames: int | None = None, bones: int | None = None) -> dict:
    from skingim.codec.settings import EncodeSettings
    from skingim.decompose import DecomposeParams, decompose

    a = load(dataset, frames)
    b = int(bones or EncodeSettings().bones)
    d = decompose(a.P, a.F, DecomposeParams(bones=min(b, a.n_vertices), iterations=10), rest=a.rest)
    return {"decomposition": d, "metrics": d.metrics()}


def job_ours(dataset: str, frames: int | None = None, width: int | None = None, codec: str | None = None,
             quality: int | None = None, connectivity: str = "gim", corrections: bool = True,
             all_frames: bool = False, skinning_only: bool = False, keep_frame: int | None = None,
             target_error: float | None = None, bones: int | None = None, dt: str | None = None,
             vertex_order: str | None = None) -> dict:
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.codec.vertex_order import in_output_order
    from skingim.container import ContainerReader
    from skingim.errors import BoundUnreachable
    from skingim.metrics import kg_error, max_vertex_error_pct, mean_vertex_error_pct

    a = load(dataset, frames)
    kw = {"width": width, "connectivity": connectivity}
    if a.skeleton is None:
        # the encoder's own choice for a skeleton it decomposes itself: LBS (its "auto" would pick ORCS
        # for a skeleton passed in, meant for authored rigs)
        dp = {"dataset": dataset, "frames": frames, **({"bones": bones} if bones is not None else {})}
        dec = cached("decomp", dp)["decomposition"]
        kw["skeleton"] = dec.to_skeleton()
        kw["skinning"] = "lbs"
    if dt is not None:
        kw["dt"] = dt
    if codec is not None:
        kw["codec"] = codec
    if quality is not None:
        kw["quality"] = quality
    if target_error is not None:
        kw["target_error"] = float(target_error)
    if not corrections:
        kw["max_texel_error"] = None
    if vertex_order is not None:
        kw["vertex_order"] = vertex_order
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="skingim-repro-") as tmp:
        path = Path(tmp) / "x.sgim"
        t0 = time.perf_counter()
        try:
            summary = encode_animation(a, path, **kw)
        except BoundUnreachable as exc:  # a bound the encoder says it cannot reach is a result, kept
            return {"unreached": str(exc), "seconds": time.perf_counter() - t0}
        out["seconds_encode"] = time.perf_counter() - t0
        out["summary"] = {k: v for k, v in summary.items() if k != "output"}
        with ContainerReader(path) as r:
            for sg in r.segments:  # segment members are listed once their segment is read
                r.segment(sg.index)
            sizes = r.sizes()
        wide = summary["width"] >= 512
        ids = np.arange(a.n_frames) if all_frames else hd_frame_ids(a.n_frames, wide)
        with Decoder(path) as d:
            a = in_output_order(a, d.manifest)  # vertex order "traversal": the output's numbering
            # the DT's members of every segment ("s<i>/dt_video", ...)
            dt_members = {"dt_video", "dt_scales", "dt_fix"}
            out["bytes_dt"] = int(sum(v for x, v in sizes.items() if x.rsplit("/", 1)[-1] in dt_members))
            same = len(d.faces) == a.n_faces and connectivity == "original"
            kept = []
            t0 = time.perf_counter()

            def frames_iter(dt=True):
                for f, Y in enumerate(d.frames(dt=dt)):
                    if keep_frame is not None and f == keep_frame:
                        out["frame_dt" if dt else "frame_skin"] = Y
                    if dt and same:
                        kept.append(np.asarray(Y, dtype=np.float64))
                    yield Y

            out["hd"] = hd_rows(a, frames_iter(True), d.faces, ids)
            out["seconds_decode_eval"] = time.perf_counter() - t0
            if same and len(kept) == a.n_frames and kept[0].shape == a.P[0].shape:
                # the input's own vertices: corresponding-vertex errors and KG over every frame
                D = np.stack(kept)
                out["vertex_max_pct"] = max_vertex_error_pct(a.P, D, per_frame=True)
                out["vertex_mean_pct"] = mean_vertex_error_pct(a.P, D, per_frame=True)
                out["kg"] = kg_error(a.P, D)
            if skinning_only:
                out["hd_skin"] = hd_rows(a, frames_iter(False), d.faces, ids)
            if keep_frame is not None:
                out["faces"] = d.faces
    return out


def job_scene(dataset: str, source: str, skeleton: str | None = None, frames: int | None = None) -> dict:
    """The codec at its defaults on a dataset read from the file it ships as (`source`, any format
    `skingim.io.load_animation` reads), with `skeleton` (a file whose skin gives the weights and bind
    pose, the poses fitted to the frames) or the encoder's own decomposition; measured against that
    same reading of the source (its frames, coordinates and rate)."""
    from skingim.animation import Animation
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation
    from skingim.metrics import kg_error, max_vertex_error_pct, mean_vertex_error_pct

    a = load_animation(datasets_dir() / dataset / source)
    if frames is not None and frames < a.n_frames:
        a = Animation(P=a.P[:frames], F=a.F, fps=a.fps, name=a.name, rest=a.rest)
    kw = {} if skeleton is None else {"skeleton": str(datasets_dir() / dataset / skeleton)}
    out: dict = {"source": source, "skeleton": skeleton, "fps": a.fps, "frames": a.n_frames,
                 "meta": dict(a.meta)}
    with tempfile.TemporaryDirectory(prefix="skingim-repro-") as tmp:
        path = Path(tmp) / "x.sgim"
        t0 = time.perf_counter()
        summary = encode_animation(a, path, **kw)
        out["seconds_encode"] = time.perf_counter() - t0
        out["summary"] = {k: v for k, v in summary.items() if k != "output"}
        with Decoder(path) as d:
            decoded = np.stack([np.asarray(Y, dtype=np.float64) for Y in d.frames()])
            faces = d.faces
    ids = hd_frame_ids(a.n_frames)
    out["hd"] = hd_rows(a, iter(decoded), faces, ids)
    out.update(summarize_hd(a, out["hd"]))
    if decoded.shape == a.P.shape:
        out["vertex_max_pct"] = max_vertex_error_pct(a.P, decoded, per_frame=True)
        out["vertex_mean_pct"] = mean_vertex_error_pct(a.P, decoded, per_frame=True)
        out["kg"] = kg_error(a.P, decoded)
    return out


def job_draco(dataset: str, bits: int, frames: int | None = None) -> dict:
    from evaluation.baselines.draco import draco_animation

    a = load(dataset, frames)
    r = draco_animation(a.P, a.F, bits=bits, level=10)
    return same_connectivity_row(a, r["decoded"], r["total_bytes"], hd_frame_ids(a.n_frames))


def job_sma(dataset: str, bones: int, frames: int | None = None) -> dict:
    from evaluation.baselines.skin_residual import lbs_affine
    from evaluation.baselines.sma import sma, sma_rate

    a = load(dataset, frames)
    k, n = a.P.shape[:2]
    res = sma(a.P, a.F, bones=bones)
    rate = sma_rate(res["V"], a.F, res["W"], res["M"])
    dec = lbs_affine(rate["Vq"], rate["Wq"], rate["Mq"])
    row = same_connectivity_row(a, dec, rate["bpvf"] * n * k / 8.0, hd_frame_ids(k))
    row["bones"] = int(res["W"].shape[1])
    return row


def job_skinres(dataset: str, frames: int | None = None, bits=RESIDUAL_BITS) -> dict:
    from evaluation.baselines.skin_residual import skin_residual

    a = load(dataset, frames)
    d = cached("decomp", {"dataset": dataset, "frames": frames})["decomposition"]
    r = skin_residual(a.P, a.F, d.V, d.W, d.R, d.T, bits=tuple(bits))
    ids = hd_frame_ids(a.n_frames)
    out = {"bones": d.n_bones,
           "skinning": same_connectivity_row(a, r["skinning"]["decoded"], r["skinning"]["total_bytes"], ids),
           "residual": {}}
    for b, x in r["residual"].items():
        out["residual"][b] = same_connectivity_row(a, x["decoded"], x["total_bytes"], ids)
        out["residual"][b]["temporal"] = x["temporal"]
    return out


def _pareto(points: list, rate: str, err: str) -> list:
    """The points no other point beats in both rate and error, by increasing rate."""
    out = []
    for p in sorted(points, key=lambda p: (p[rate], p[err])):
        if not out or p[err] < out[-1][err]:
            out.append(p)
    return out


def job_pca(dataset: str, frames: int | None = None, components=PCA_COMPONENTS, bits=PCA_BITS,
            points: int = PCA_POINTS) -> dict:
    """The PCA grid; its lower envelope in (bpvf, max vertex error), thinned to `points` evenly
    spaced in log error, gets the full measurement (Hausdorff included)."""
    from skingim.metrics import bpvf, max_vertex_error_pct

    from evaluation.baselines.pca import encode, pca_sweep

    a = load(dataset, frames)
    k, n = a.P.shape[:2]
    P = a.P.astype(np.float64)
    grid = []
    for r in pca_sweep(P, a.F, components, bits):
        grid.append({"layout": r["layout"], "components": r["components"], "bits": r["bits"],
                     "bpvf": bpvf(r["total_bytes"], n, k), "parts": r["parts"],
                     "vertex_max_pct": max_vertex_error_pct(P, r["decoded"], per_frame=True)})
        del r
    front = _pareto(grid, "bpvf", "vertex_max_pct")
    if len(front) > points:
        e = np.log([p["vertex_max_pct"] for p in front])
        want = np.linspace(e[0], e[-1], points)
        front = [front[i] for i in sorted({int(np.argmin(np.abs(e - w))) for w in want})]
    rows = []
    for p in front:
        r = encode(P, a.F, p["components"], p["bits"], p["layout"], "rigid")
        row = same_connectivity_row(a, r["decoded"], r["total_bytes"], hd_frame_ids(k))
        row.update({key: p[key] for key in ("layout", "components", "bits", "parts")})
        rows.append(row)
    return {"grid": grid, "rows": rows}


def job_gltfpack(dataset: str, position_bits: int, rotation_bits: int, translation_bits: int,
                 frames: int | None = None) -> dict:
    """gltfpack -cc on the input glTF (evaluation.baselines.gltfpack): sizes and the symmetric
    Hausdorff distance of what it plays back, on the frames our jobs measure."""
    from skingim.metrics import bpvf

    from evaluation.baselines.gltfpack import packed_animation

    a = load(dataset, frames)
    size, geometry, b = packed_animation(source_path(dataset), position_bits=position_bits,
                                         rotation_bits=rotation_bits, translation_bits=translation_bits)
    k = min(a.n_frames, b.n_frames)  # gltfpack resamples at 30 Hz: its frame k is at time k / 30 too
    ids = [i for i in hd_frame_ids(a.n_frames) if i < k]
    rows = hd_rows(a, iter(b.P[:k]), b.F, ids)
    return {"bytes": size, "bytes_without_images": geometry, "bpvf": bpvf(geometry, a.n_vertices, a.n_frames),
            "packed_vertices": b.n_vertices, "packed_frames": b.n_frames, "hd": rows,
            "hd_max_pct": float(max(rows["max_pct"])),
            "hd_mean_of_max_pct": float(np.mean(rows["max_pct"]))}


JOBS = {"decomp": job_decomp, "ours": job_ours, "draco": job_draco, "sma": job_sma, "skinres": job_skinres,
        "pca": job_pca, "scene": job_scene, "gltfpack": job_gltfpack}


# ------------------------------------------------------------------------------------------------
# the plan

def plan(datasets, frames: int | None = None) -> tuple[list, list]:
    """(phase 1, phase 2) lists of (kind, params); phase 2 needs the decompositions of phase 1."""
    p1, p2 = [], []
    for ds in datasets:
        base = {"dataset": ds, "frames": frames}
        if load(ds).skeleton is None:
            p1.append(("decomp", dict(base)))
        for skel in SCENES.get(ds, {}).get("skeletons", ()):
            p2.append(("scene", {**base, "source": SCENES[ds]["source"], "skeleton": skel}))
        full = ds in FULL
        widths = [w for w in WIDTHS if full or w < WIDTHS_WIDE_ONLY_FULL]
        if ds in FIG3_ONLY:
            p2.extend(("ours", {**base, "width": w}) for w in widths)
            continue
        for w in widths:
            extra = {}
            if ds == FIG5["dataset"] and w == FIG5["width"]:
                extra = {"all_frames": True, "skinning_only": True}
            if ds == FIG4["dataset"] and w in FIG4["widths"]:
                extra["keep_frame"] = FIG4["frame"]
            p2.append(("ours", {**base, "width": w, **extra}))
        if ds == FIG5["dataset"]:  # Figure 5 at the paper's setting
            p1.append(("decomp", {**base, "bones": FIG5["few_bones"]}))
            p2.append(("ours", {**base, "width": FIG5["width"], "bones": FIG5["few_bones"], "dt": "on",
                                "all_frames": True, "skinning_only": True}))
        if full:
            p2.append(("ours", {**base, "width": 128, "codec": "mpeg4", "corrections": False}))
            p2.append(("ours", {**base, "width": 256, "codec": "mpeg4", "corrections": False}))
        if full:
            for b in SMA_BONES:
                p1.append(("sma", {**base, "bones": b}))
        for c in CONNECTIVITIES:
            for t in TARGETS:
                p2.append(("ours", {**base, "connectivity": c, "target_error": t}))
        for t in TARGETS:  # the output numbered as the baselines number theirs (Draco's order)
            p2.append(("ours", {**base, "connectivity": "original", "target_error": t,
                                "vertex_order": "traversal"}))
        for b in DRACO_BITS:
            p1.append(("draco", {**base, "bits": b}))
        p1.append(("pca", {**base, "components": list(PCA_COMPONENTS), "bits": list(PCA_BITS)}))
        p2.append(("skinres", {**base, "bits": list(RESIDUAL_BITS)}))
    # run order (a run cut short keeps what the summary needs most): decompositions, PCA, Draco, SMA;
    # then our target-error curves down to 0.03 % and the residual baseline, the width sweeps, and
    # the costly lowest targets last
    rank1 = {"decomp": 0, "pca": 1, "draco": 2, "sma": 3}
    p1.sort(key=lambda j: rank1[j[0]])

    def rank2(j):
        t = j[1].get("target_error")
        if j[0] == "skinres" or t in BOUND_TARGETS:
            return 0
        return {None: 2, min(TARGETS): 3}.get(t, 1)

    p2.sort(key=rank2)
    return p1, p2


def _run_one(kind: str, params: dict):
    try:
        cached(kind, params)
        return kind, params, None
    except Exception:  # one failed job must not stop the run; the report says which
        return kind, params, traceback.format_exc(limit=4)


def run_jobs(jobs: list, workers: int, label: str, failures: list) -> None:
    from tqdm import tqdm

    todo = [(k, p) for k, p in jobs if not cache_path(k, p).exists()]
    if not todo:
        return
    bar = tqdm(total=len(todo), desc=label, unit="job", file=sys.stderr)
    if workers <= 1:
        for k, p in todo:
            bar.set_postfix_str(f"{k} {p['dataset']}")
            res = _run_one(k, p)
            if res[2]:
                failures.append(res)
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = [ex.submit(_run_one, k, p) for k, p in todo]
            for fut in as_completed(futs):
                k, p, err = fut.result()
                if err:
                    failures.append((k, p, err))
                bar.set_postfix_str(f"{k} {p['dataset']}")
                bar.update()
    bar.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default=",".join(FULL + LIGHT + FIG3_ONLY))
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--quick", action="store_true", help="first 12 frames only (smoke run)")
    ap.add_argument("--report-only", action="store_true", help="only rebuild the report from the cache")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--cache", default=None, help="cache folder (default results/cache)")
    args = ap.parse_args(argv)
    if args.cache:
        global CACHE
        CACHE = Path(args.cache)
    datasets = [d for d in args.datasets.split(",") if d]
    frames = 12 if args.quick else None
    # load the code the jobs run before hashing it: the forked workers then run exactly the hashed
    # code even when files change during the run
    import importlib

    for mod in ("skingim.codec.encoder", "skingim.codec.decoder", "skingim.decompose", "skingim.metrics",
                "skingim.video", "skingim.gim", "evaluation.baselines.draco", "evaluation.baselines.sma",
                "evaluation.baselines.skin_residual", "evaluation.baselines.pca"):
        importlib.import_module(mod)
    from evaluation.assets import plan_assets, write_assets

    p1, p2 = plan(datasets, frames)
    p2 += [j for j in plan_assets(datasets, frames) if j not in p2]
    failures: list = []
    t0 = time.perf_counter()
    if not args.report_only:
        run_jobs(p1, args.jobs, "decompositions and baselines", failures)
        run_jobs(p2, args.jobs, "codec and residual baseline", failures)
    seconds = time.perf_counter() - t0
    from evaluation.reproduce_report import write_report

    write_report(Path(args.out), datasets, frames, p1 + p2, failures, seconds)
    try:
        write_assets(Path(args.out), datasets, frames, cached, source_path)
    except Exception:  # a missing job (failed above) leaves the asset table out, not the report
        failures.append(("assets", {"dataset": "-"}, traceback.format_exc(limit=4)))
    export_sets = [d for d in datasets if d in EXPORT_DATASETS]
    if export_sets and not args.report_only and frames is None:
        # results/export.md: `skingim export` on the same data (evaluation/export_table.py)
        from evaluation import export_table

        try:
            export_table.main(["--datasets", *export_sets, "--out", str(Path(args.out) / "export.md"),
                               "--screenshot", str(Path(args.out) / "export_three.png")])
        except Exception:
            failures.append(("export", {"dataset": ",".join(export_sets)}, traceback.format_exc(limit=4)))
    for k, p, err in failures:
        sys.stderr.write(f"FAILED {k} {json.dumps(p)}\n{err}\n")
    return 0


if __name__ == "__main__":
    # run in the importable module (not __main__) so that the report shares its code hashes
    from evaluation import reproduce

    raise SystemExit(reproduce.main())
