"""Tables, figures and results/README.md from the cached results of `evaluation.reproduce`.

Nothing here is typed in except the paper's own numbers, which are in `QUOTED` and printed as
"quoted" rows.
"""

from __future__ import annotations

import csv
import json
import pickle
import platform
from pathlib import Path

import numpy as np

from evaluation import reproduce as R

# The paper's reported numbers (Fusek et al. 2021, Table 1 on its snake, Table 2), quoted as printed.
QUOTED = {
    "table1_snake": [  # width, height, stream kB/s, ratio rest, ratio stream, avg max, avg mean
        (32, 132, 54.79, 28.40, 186.2, 2.31, 0.445),
        (64, 178, 63.22, 9.83, 161.3, 0.84, 0.116),
        (128, 234, 81.57, 3.54, 125.0, 0.71, 0.083),
        (256, 380, 138.10, 1.25, 73.9, 0.40, 0.041),
        (512, 646, 302.23, 0.43, 33.7, 0.32, 0.030),
    ],
    "table2": [("snake", 9179, 0.06, 32.2, 50.3), ("horse", 8431, 0.53, 15.9, 24.2)],
    "fig5_ratios": (405, 62),
}
THRESHOLDS = {"hd_max_pct": 0.3, "hd_mean_pct": 0.05}


def load_result(kind: str, params: dict):
    path = R.cache_path(kind, params)
    if not path.exists():
        return None
    with open(path, "rb") as fh:
        return pickle.load(fh)


def _ours_row(ds, params, res, anim) -> dict:
    from skingim.metrics import compression_ratio, ply_frame_bytes

    s = res["summary"]
    k, n = anim.P.shape[:2]
    ply = ply_frame_bytes(n, anim.n_faces)
    hd = R.summarize_hd(anim, res["hd"])
    default = (params.get("codec") is None and params.get("quality") is None
               and params.get("connectivity", "gim") == "gim" and params.get("corrections", True))
    if default:
        group = "ours: gim mesh (width)"
    elif params.get("quality") is not None:
        group = "ours: svtav1 crf (W=128)"
    elif params.get("codec") == "mpeg4":
        group = "ours: mpeg4, no corrections (paper setting)"
    else:
        group = "ours: original connectivity (width)"
    label = f"W={s['width']}" + (f" crf {s['quality']}" if params.get("quality") else "")
    return {"dataset": ds, "method": "ours", "group": group, "label": label, "width": s["width"],
            "height": s["height"], "codec": s["codec"], "quality": s.get("quality"),
            "bpvf": s["bpvf_total"], "bpvf_stream": s["bpvf_stream"], "total_bytes": s["bytes_total"],
            "ratio_vs_ply": compression_ratio(ply * k, s["bytes_total"]),
            "ratio_rest_vs_ply": s["ratio_rest_vs_ply"], "ratio_stream_vs_ply": s["ratio_stream_vs_ply"],
            "stream_kBps": s["stream_kBps"], "bytes_dt": res["bytes_dt"],
            "seconds": res.get("seconds"), **hd}


def _same_row(ds, method, group, label, r) -> dict:
    keep = ("bpvf", "total_bytes", "ratio_vs_ply", "vertex_max_pct", "vertex_mean_pct", "kg", "hd_frames",
            "hd_mean_pct", "hd_max_pct", "hd_max_max_pct", "hd_distortion")
    return {"dataset": ds, "method": method, "group": group, "label": label,
            **{k: r[k] for k in keep}}


def collect(datasets, frames, jobs) -> tuple[list, dict]:
    """Flat rows of every finished job and the raw results keyed by (kind, dataset, ...)."""
    rows, raw = [], {}
    for kind, p in jobs:
        res = load_result(kind, p)
        if res is None:
            continue
        ds = p["dataset"]
        anim = R.load(ds, frames)
        raw[(kind, json.dumps(p, sort_keys=True))] = res
        if kind == "ours":
            rows.append(_ours_row(ds, p, res, anim))
            if rows[-1]["group"] == "ours: gim mesh (width)" and p.get("width") == 128 and ds in R.FULL:
                rows.append(dict(rows[-1], group="ours: svtav1 crf (W=128)",
                                 label=f"W=128 crf {rows[-1]['quality']}"))
            if "hd_skin" in res:
                from skingim.metrics import compression_ratio, ply_frame_bytes

                b = res["summary"]["bytes_total"] - res["bytes_dt"]
                r = _ours_row(ds, p, res, anim)
                r.update(R.summarize_hd(anim, res["hd_skin"]))
                r.update({"group": "ours: skinning only, no DT (W=128)", "label": "no DT",
                          "bpvf": 8.0 * b / (anim.n_vertices * anim.n_frames), "total_bytes": b,
                          "ratio_vs_ply": compression_ratio(ply_frame_bytes(anim.n_vertices, anim.n_faces)
                                                            * anim.n_frames, b)})
                rows.append(r)
        elif kind == "draco":
            rows.append(_same_row(ds, "draco", "Draco per frame (q7-q14)", f"q{p['bits']}", res))
        elif kind == "sma":
            r = _same_row(ds, "sma", "SMA (James & Twigg 2005)", f"{res['bones']} bones", res)
            r["bones"] = res["bones"]
            rows.append(r)
        elif kind == "skinres":
            rows.append(_same_row(ds, "skinning", "decomposition, skinning only",
                                  f"{res['bones']} bones", res["skinning"]))
            for b, x in sorted(res["residual"].items()):
                rows.append(_same_row(ds, "skin+residual", "decomposition + residual (6-12 bit)",
                                      f"{b}-bit", x))
    return rows, raw


def _fmt(x, nd=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if abs(x) >= 100:
        return f"{x:.1f}"
    if abs(x) >= 10:
        return f"{x:.2f}"
    return f"{x:.{nd}f}"


def md_table(header, body) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in body]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list) -> None:
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def rate_at(points, key: str, thr: float):
    """Smallest bpvf at which the curve (points sorted by bpvf, linear in bpvf, log in the error)
    reaches error <= thr; None when it does not. Returns (bpvf, exact) - exact False when the
    first point is already below the threshold (then the rate is at most that)."""
    pts = sorted((p["bpvf"], p[key]) for p in points if p.get(key) is not None)
    if not pts:
        return None
    if pts[0][1] <= thr:
        return pts[0][0], False
    for (b0, e0), (b1, e1) in zip(pts, pts[1:], strict=False):
        if e0 > thr >= e1:
            t = (np.log(e0) - np.log(thr)) / (np.log(e0) - np.log(e1))
            return b0 + t * (b1 - b0), True
    return None


def interp_ratio_at(points, err_key: str, target: float):
    """Compression ratio of a curve at error `target` (interpolated in log error), None when the
    curve is never that accurate, or a ">= ..." string when all of it is more accurate."""
    pts = sorted((p[err_key], p["ratio_vs_ply"]) for p in points if p.get(err_key) is not None)
    if pts and target > pts[-1][0]:  # even our coarsest setting is more accurate
        return f">= {max(r for _, r in pts):.1f} (lower error)"
    for (e0, r0), (e1, r1) in zip(pts, pts[1:], strict=False):
        if e0 <= target <= e1:
            t = (np.log(target) - np.log(e0)) / (np.log(e1) - np.log(e0)) if e1 > e0 else 0.0
            return float(np.exp(np.log(r0) + t * (np.log(r1) - np.log(r0))))
    return None


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig3(out: Path, rows, datasets) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=100)
    for ds in datasets:
        pts = sorted((r["width"], r["hd_mean_pct"]) for r in rows
                     if r["dataset"] == ds and r["group"] == "ours: gim mesh (width)")
        if pts:
            ax.plot(*zip(*pts, strict=True), "o-", label=ds)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("geometry image width W [texels]")
    ax.set_ylabel("average mean HD [% of bbox diagonal]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig3_error_vs_width.png")
    plt.close(fig)
    return "fig3_error_vs_width.png"


def fig4(out: Path, raw, frames) -> str | None:
    from evaluation.render import render_flat, view_rotation

    ds, fr = R.FIG4["dataset"], R.FIG4["frame"]
    anim = R.load(ds, frames)
    if fr >= anim.n_frames:
        return None
    meshes = []
    for (kind, pj), res in raw.items():
        p = json.loads(pj)
        if kind == "ours" and p["dataset"] == ds and p.get("keep_frame") == fr and "frame_dt" in res:
            meshes.append((p["width"], res["frame_dt"], res["faces"]))
    if not meshes:
        return None
    meshes.sort(key=lambda m: m[0])
    rot = view_rotation(90, 10)
    X = anim.P[fr] @ rot.T
    lo, hi = X[:, :2].min(axis=0), X[:, :2].max(axis=0)
    c, half = (lo + hi) / 2, 0.525 * float((hi - lo).max())
    bounds = (c[0] - half, c[0] + half, c[1] - half, c[1] + half)
    # detail: a window of 30 % of the view around the highest point (the horse's head)
    top = X[np.argmax(X[:, 1]), :2]
    dh = 0.15 * (bounds[1] - bounds[0])
    detail = (top[0] - dh, top[0] + dh, top[1] - 1.6 * dh, top[1] + 0.4 * dh)
    allm = [(f"W = {w} ({len(Ff)} triangles)", Y, Ff) for w, Y, Ff in meshes]
    allm.append((f"original ({anim.n_faces} triangles)", anim.P[fr], anim.F))
    plt = _plt()
    fig, axs = plt.subplots(2, len(allm), figsize=(2.6 * len(allm), 5.4), dpi=100)
    for c, (title, Y, Ff) in enumerate(allm):
        for r, b in enumerate((bounds, detail)):
            ax = axs[r, c]
            ax.imshow(render_flat(Y, Ff, rotation=rot, bounds=b, size=260))
            if r == 0:
                ax.set_title(title, fontsize=8)
            ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(out / "fig4_renders.png")
    plt.close(fig)
    return "fig4_renders.png"


def fig5(out: Path, raw, frames) -> tuple[str, dict] | None:
    from skingim.metrics import ply_frame_bytes

    ds, w = R.FIG5["dataset"], R.FIG5["width"]
    for (kind, pj), res in raw.items():
        p = json.loads(pj)
        if kind == "ours" and p["dataset"] == ds and p.get("width") == w and "hd_skin" in res:
            break
    else:
        return None
    anim = R.load(ds, frames)
    s = res["summary"]
    k = anim.n_frames
    ply = ply_frame_bytes(anim.n_vertices, anim.n_faces)
    info = {"ratio_stream_dt": ply / (s["bytes_stream"] / k),
            "ratio_stream_skin": ply / ((s["bytes_stream"] - res["bytes_dt"]) / k),
            "mean_dt": float(np.mean(res["hd"]["mean_pct"])),
            "mean_skin": float(np.mean(res["hd_skin"]["mean_pct"])),
            "width": s["width"], "height": s["height"], "dataset": ds, "frames": k}
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=100)
    ax.plot(res["hd_skin"]["frame"], res["hd_skin"]["mean_pct"], label="skinning only (no DT)")
    ax.plot(res["hd"]["frame"], res["hd"]["mean_pct"], label="skinning + DT")
    ax.set_xlabel("frame")
    ax.set_ylabel("mean HD [% of bbox diagonal]")
    ax.set_title(f"{ds}, W={s['width']} x {s['height']}: stream ratio {info['ratio_stream_skin']:.0f}:1 "
                 f"without DT, {info['ratio_stream_dt']:.0f}:1 with DT", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig5_dt.png")
    plt.close(fig)
    return "fig5_dt.png", info


def rd_figure(out: Path, rows, ds) -> str | None:
    plt = _plt()
    mine = [r for r in rows if r["dataset"] == ds]
    if not mine:
        return None
    groups = list(dict.fromkeys(r["group"] for r in mine))
    fig, axs = plt.subplots(1, 2, figsize=(11, 5.0), dpi=90)
    for ax, key, thr, name in ((axs[0], "hd_mean_pct", 0.05, "average mean HD"),
                               (axs[1], "hd_max_pct", 0.3, "average max HD")):
        for g in groups:
            pts = sorted((r["bpvf"], r[key]) for r in mine if r["group"] == g)
            style = "o-" if g.startswith("ours") else "s--"
            ax.plot(*zip(*pts, strict=True), style, label=g, markersize=4)
        ax.axhline(thr, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("bpvf (everything included)")
        ax.set_ylabel(f"{name} [% of bbox diagonal]")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=3, frameon=False)
    fig.suptitle(f"{ds}: rate-distortion (dotted: the thresholds of the summary table)", fontsize=10)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    name = f"rd_{ds}.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


def reading(rows, datasets) -> str:
    """The comparison in words, generated from the summary (so it cannot drift from the numbers)."""
    names = {"hd_max_pct": "average max HD <= 0.3 %", "hd_mean_pct": "average mean HD <= 0.05 %"}
    out = ["## Reading (generated from the summary above)\n"]
    verdict = {key: {True: [], False: []} for key in THRESHOLDS}
    for ds in datasets:
        groups = list(dict.fromkeys(r["group"] for r in rows if r["dataset"] == ds))
        if not any(not g.startswith("ours") for g in groups):
            continue  # no baseline measured on it (Figure 3 only)
        for key, thr in THRESHOLDS.items():
            got = []
            for g in groups:
                v = rate_at([r for r in rows if r["dataset"] == ds and r["group"] == g], key, thr)
                if v is not None:
                    got.append((v[0], g, v[1]))
            got.sort()
            missing = [g for g in groups if g not in {x[1] for x in got}]
            ours = [x for x in got if x[1].startswith("ours")]
            base = [x for x in got if not x[1].startswith("ours")]
            line = f"- **{ds}, {names[key]}**: "
            if not got:
                line += "no method reaches it."
            else:
                line += "cheapest " + ", ".join(f"{g} {'' if ex else '<= '}{b:.2f}" for b, g, ex in got[:4])
                line += " bpvf. "
                if ours and base:
                    o, b = ours[0], base[0]
                    if o[0] < b[0]:
                        line += (f"Ours beats the best baseline ({b[1]}) by {b[0] / o[0]:.2f}x in rate. ")
                    else:
                        line += (f"The best baseline ({b[1]}) needs {o[0] / b[0]:.2f}x less rate than our "
                                 f"best ({o[1]}). ")
                elif base:
                    line += "Our codec does not reach it at any measured setting. "
            if missing:
                line += " Not reached: " + "; ".join(missing) + "."
            out.append(line.replace(".  ", ". ").rstrip())
            if ours and base:
                verdict[key][ours[0][0] < base[0][0]].append(ds)
            elif base:
                verdict[key][False].append(ds)
    for key in THRESHOLDS:
        won, lost = verdict[key][True], verdict[key][False]
        out.insert(1 + list(THRESHOLDS).index(key),
                   f"**{names[key]}**: our codec needs the least rate on "
                   f"{', '.join(won) if won else 'none of the datasets'}; a baseline needs less (or ours "
                   f"does not reach it) on {', '.join(lost) if lost else 'none'}.\n")
    out.append("\nCaveats: horse_gallop frames 24-47 repeat 0-23 almost exactly, which favours the temporal "
               "coders; the Hausdorff distances of long animations are measured on evenly spaced frames "
               "(see the top of this page); our widths and qualities share one decomposition per dataset "
               "(its computing time, not its bytes); SMA is our reimplementation "
               "(evaluation/baselines/sma.py), not the authors' code; the paper's rows are on its own "
               "non-public data.\n")
    return "\n".join(out) + "\n"


def write_report(out: Path, datasets, frames, jobs, failures, seconds) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rows, raw = collect(datasets, frames, jobs)
    write_csv(out / "runs.csv", rows)
    md = []
    quick = f" (smoke run: first {frames} frames only)" if frames else ""
    md.append(f"# Results{quick}\n")
    md.append("Generated by `make reproduce` (`python -m evaluation.reproduce`); every number below is "
              "computed by that run from the shared datasets, except rows marked **quoted** (the paper's "
              "own numbers). Errors are symmetric Hausdorff distances (pymeshlab, both ways, vertex + "
              "edge + face samples) in percent of each frame's bbox diagonal, averaged over the measured "
              f"frames (all frames up to {R.HD_FRAMES}, else {R.HD_FRAMES} evenly spaced; "
              f"{R.HD_FRAMES_WIDE} at W = 512, where MeshLab samples are capped at {R.HD_SAMPLE_CAP:,} "
              "per direction). Rates: bpvf over the input's vertex count, everything the decoder "
              "needs included; ratios against one binary PLY frame of the input "
              "(`skingim.metrics.ply_frame_bytes`). All rows: [runs.csv](runs.csv).\n")
    # ---- Table 1
    t1_body, t1_csv = [], []
    for ds in [d for d in datasets if d in R.FULL]:
        for r in sorted((r for r in rows if r["dataset"] == ds and r["group"] == "ours: gim mesh (width)"),
                        key=lambda r: r["width"]):
            row = [ds, r["width"], r["height"], r["stream_kBps"], r["ratio_rest_vs_ply"],
                   r["ratio_stream_vs_ply"], r["hd_max_pct"], r["hd_mean_pct"], r["bpvf"]]
            t1_body.append(row)
            t1_csv.append(dict(zip(["dataset", "width", "height", "stream_kBps", "ratio_rest", "ratio_stream",
                                    "avg_max_hd_pct", "avg_mean_hd_pct", "bpvf_total"], row, strict=True)))
    for q in QUOTED["table1_snake"]:
        t1_body.append(["snake (paper, **quoted**)", *q, "-"])
    header = ["data", "width", "height", "stream kB/s (30 fps)", "ratio rest", "ratio stream",
              "avg max HD %", "avg mean HD %", "bpvf total"]
    t1 = md_table(header, t1_body)
    (out / "table1.md").write_text(t1)
    write_csv(out / "table1.csv", t1_csv)
    md.append("## Table 1: level of detail (codec defaults, width varied)\n")
    md.append("Stream speed at 30 fps; the ratios compare one binary PLY frame with the rest package "
              "(sent once) and with one frame of the stream.\n\n" + t1)
    # ---- Figure 3
    if rows:
        md.append("## Figure 3: average mean HD against width\n")
        md.append("Codec defaults at each width, every shared animation (cow_gt_skeleton is left out: 7 "
                  "unrelated poses, a skinning ground truth rather than an animation). cesiumman and "
                  "riggedfigure are read from their glTF files with their own skeleton (the encoder then "
                  "uses ORCS); the others get the decomposition. Small meshes (riggedfigure 370 vertices, "
                  "sydney_md2 342) have far more texels than vertices at the large widths.\n")
        md.append(f"![fig3]({fig3(out, rows, datasets)})\n")
    f4 = fig4(out, raw, frames)
    if f4:
        md.append("## Figure 4: one frame, flat shaded (evaluation/render.py, headless)\n")
        md.append(f"{R.FIG4['dataset']} frame {R.FIG4['frame']}, widths {R.FIG4['widths']} and the "
                  f"original; bottom row: detail of the head.\n\n![fig4]({f4})\n")
    f5 = fig5(out, raw, frames)
    if f5:
        name, info = f5
        md.append("## Figure 5: the differential texture\n")
        md.append(f"{info['dataset']}, W = {info['width']} x {info['height']}, all {info['frames']} frames: "
                  f"average mean HD {info['mean_skin']:.4f} % with skinning only, {info['mean_dt']:.4f} % "
                  f"with the DT ({info['mean_skin'] / info['mean_dt']:.2f}x lower); stream compression ratio "
                  f"{info['ratio_stream_skin']:.0f}:1 without the DT and {info['ratio_stream_dt']:.0f}:1 "
                  f"with it (the paper, **quoted**, on SMPL hopping: {QUOTED['fig5_ratios'][0]}:1 and "
                  f"{QUOTED['fig5_ratios'][1]}:1).\n\n![fig5]({name})\n")
    # ---- Table 2
    t2_body = []
    for ds in [d for d in datasets if d in R.FULL]:
        ours = [r for r in rows if r["dataset"] == ds and r["group"] == "ours: gim mesh (width)"]
        for r in sorted((r for r in rows if r["dataset"] == ds and r["method"] == "sma"),
                        key=lambda r: r["bones"]):
            ro = interp_ratio_at(ours, "hd_distortion", r["hd_distortion"])
            t2_body.append([ds, r["label"], r["kg"], r["hd_distortion"], r["ratio_vs_ply"],
                            "not reached" if ro is None else ro])
    for name, _n, err, rs, ro in QUOTED["table2"]:
        t2_body.append([f"{name} (paper, **quoted**)", "-", "-", err, rs, ro])
    t2 = md_table(["data", "SMA", "SMA vertex distortion %", "HD distortion %", "SMA ratio",
                   "ours ratio at equal HD distortion"], t2_body)
    (out / "table2.md").write_text(t2)
    md.append("## Table 2: against SMA at equal error\n")
    md.append("Distortion as in the SMA paper (`skingim.metrics.sma_distortion`, per-frame centroid "
              "reading, equal to KG) and its Hausdorff variant of the skingim paper's Table 2 "
              "(`hausdorff_distortion`, on the measured frames). Our ratio is interpolated (log-log) "
              "along our width curve at the SMA row's HD distortion, so both sides use the same metric; "
              "ratios count everything (rest package included) against k binary PLY frames.\n\n" + t2)
    # ---- RD curves and summary
    md.append("## Rate-distortion\n")
    s_body, s_csv = [], []
    for ds in datasets:
        name = rd_figure(out, rows, ds)
        if name:
            md.append(f"### {ds}\n\n![rd {ds}]({name})\n")
        for g in dict.fromkeys(r["group"] for r in rows if r["dataset"] == ds):
            pts = [r for r in rows if r["dataset"] == ds and r["group"] == g]
            cells = []
            for key, thr in THRESHOLDS.items():
                v = rate_at(pts, key, thr)
                cells.append("not reached" if v is None else (f"{v[0]:.2f}" if v[1] else f"<= {v[0]:.2f}"))
            s_body.append([ds, g, len(pts), *cells])
            s_csv.append({"dataset": ds, "method": g, "points": len(pts), "bpvf_at_max_0.3": cells[0],
                          "bpvf_at_mean_0.05": cells[1]})
    summ = md_table(["data", "method", "points", "bpvf at avg max HD 0.3 %", "bpvf at avg mean HD 0.05 %"],
                    s_body)
    (out / "summary.md").write_text(summ)
    write_csv(out / "summary.csv", s_csv)
    md.append("## Summary: rate needed at HD max 0.3 % and at mean 0.05 %\n")
    md.append("Interpolated along each curve (sorted by rate, linear in bpvf, log in the error); "
              "`<= x` means the curve's cheapest point already meets the threshold; 'not reached' means "
              "no point of the curve does.\n\n" + summ)
    md.append(reading(rows, datasets))
    if failures:
        md.append("## Failed jobs\n")
        for k, p, err in failures:
            last = err.strip().splitlines()[-1]
            md.append(f"- `{k} {json.dumps(p)}`: {last}\n")
    total_job = sum(float(r.get("seconds") or 0.0) for r in raw.values())
    timing = out / "timing.json"
    if seconds > 1.0 or not timing.exists():
        timing.write_text(json.dumps({"seconds_jobs_not_cached": round(seconds, 1),
                                      "seconds_job_total": round(total_job, 1), "jobs": len(raw)}) + "\n")
    else:  # report-only: keep the timing of the run that computed the jobs
        seconds = json.loads(timing.read_text())["seconds_jobs_not_cached"]
    md.append(f"\n---\nRun: {seconds:.0f} s wall for the jobs not in the cache; {total_job:.0f} s of job "
              f"time in total over {len(raw)} cached jobs (2 workers); {platform.platform()}, "
              f"Python {platform.python_version()}.\n")
    (out / "README.md").write_text("\n".join(md))
