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
# the error bounds of the summary: largest HD of any measured frame (% of that frame's diagonal)
BOUND_KEY = "hd_max_max_pct"
BOUNDS = (0.3, 0.1, 0.03)
OURS_CURVES = {"original": "ours: original mesh (--target-error)",
               "traversal": "ours: original mesh, traversal order (--target-error --vertex-order traversal)",
               "gim": "ours: gim mesh (--target-error)"}
# short names of our curves in the headline table
OURS_SHORT = {"original": "ours original", "traversal": "ours traversal order", "gim": "ours gim"}
# the baseline families of the summary (groups of `collect`)
OTHERS = ("Draco per frame (q7-q14)", "decomposition + residual (6-12 bit)", "PCA (Alexa & Mueller, CoDDyaC)",
          "SMA (James & Twigg 2005)")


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
    default = (params.get("codec") is None and params.get("quality") is None and params.get("bones") is None
               and params.get("connectivity", "gim") == "gim" and params.get("corrections", True))
    if params.get("bones") is not None:
        group = f"ours: {params['bones']} bones, DT on (paper setting, W={params.get('width')})"
    elif params.get("target_error") is not None and params.get("vertex_order") == "traversal":
        group = OURS_CURVES["traversal"]
    elif params.get("target_error") is not None:
        group = OURS_CURVES[params.get("connectivity", "gim")]
    elif default:
        group = "ours: gim mesh (width)"
    elif params.get("quality") is not None:
        group = "ours: svtav1 crf (W=128)"
    elif params.get("codec") == "mpeg4":
        group = "ours: mpeg4, no corrections (paper setting)"
    else:
        group = "ours: original connectivity (width)"
    label = f"W={s['width']}" + (f" crf {s['quality']}" if params.get("quality") else "")
    if params.get("target_error") is not None:
        label = f"target {params['target_error']} (W={s['width']})"
    # the input's own images (CesiumMan's JPEG) are left out, as no other method codes them
    size = s["bytes_total"] - s.get("bytes_images", 0)
    return {"dataset": ds, "method": "ours", "group": group, "label": label, "width": s["width"],
            "height": s["height"], "codec": s["codec"], "quality": s.get("quality"),
            "bpvf": s.get("bpvf_total_without_images", s["bpvf_total"]), "bpvf_stream": s["bpvf_stream"],
            "total_bytes": size, "ratio_vs_ply": compression_ratio(ply * k, size),
            "ratio_rest_vs_ply": s["ratio_rest_vs_ply"], "ratio_stream_vs_ply": s["ratio_stream_vs_ply"],
            "stream_kBps": s["stream_kBps"], "bytes_dt": res["bytes_dt"],
            "basis_components": s.get("basis_components", 0),
            "seconds": res.get("seconds"), "target_error": params.get("target_error"),
            "vertex_max_pct": res.get("vertex_max_pct"), "vertex_mean_pct": res.get("vertex_mean_pct"),
            "kg": res.get("kg"), **hd}


def _scene_row(ds, params, res) -> dict:
    s = res["summary"]
    how = f"{params['skeleton']} skeleton" if params.get("skeleton") else "decomposition"
    keep = ("vertex_max_pct", "vertex_mean_pct", "kg", "hd_frames", "hd_mean_pct", "hd_max_pct",
            "hd_max_max_pct", "hd_distortion")
    return {"dataset": ds, "method": "ours", "group": f"ours: from {params['source']}, {how}",
            "label": f"defaults, {s['bones']} bones", "width": s["width"], "height": s["height"],
            "codec": s["codec"], "bpvf": s["bpvf_total"], "bpvf_stream": s["bpvf_stream"],
            "total_bytes": s["bytes_total"], "ratio_rest_vs_ply": s["ratio_rest_vs_ply"],
            "ratio_stream_vs_ply": s["ratio_stream_vs_ply"], "seconds": res.get("seconds"),
            "source": params["source"], "skeleton": params.get("skeleton"), "frames": res["frames"],
            "fps": res["fps"], "bones": s["bones"], "skinning": s["skinning"],
            **{k: res.get(k) for k in keep}}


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
        raw[(kind, json.dumps(p, sort_keys=True))] = res
        if kind == "scene":  # measured against its own reading of the source: no npz needed
            rows.append(_scene_row(ds, p, res))
            continue
        if kind == "ours" and "unreached" in res:  # the encoder's one line: no point on the curve
            continue
        anim = R.load(ds, frames)
        if kind == "ours":
            rows.append(_ours_row(ds, p, res, anim))
            if "hd_skin" in res:
                from skingim.metrics import compression_ratio, ply_frame_bytes

                b = res["summary"]["bytes_total"] - res["bytes_dt"]
                r = _ours_row(ds, p, res, anim)
                r.update(R.summarize_hd(anim, res["hd_skin"]))
                few = f"{p['bones']} bones, " if p.get("bones") is not None else ""
                r.update({"group": f"ours: {few}skinning only, no DT (W={p.get('width')})", "label": "no DT",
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
        elif kind == "pca":
            for x in res["rows"]:
                r = _same_row(ds, "pca", "PCA (Alexa & Mueller, CoDDyaC)",
                              f"{x['layout']} c={x['components']} {x['bits']}-bit", x)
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


def envelope(points, key: str) -> list:
    """(bpvf, error) of the points no other point of the curve beats in both, by increasing rate."""
    out = []
    for b, e in sorted((p["bpvf"], p[key]) for p in points if p.get(key) is not None):
        if not out or e < out[-1][1]:
            out.append((b, e))
    return out


def rate_at(points, key: str, thr: float):
    """Smallest bpvf at which the curve reaches error <= thr, or None when no point does.

    Along the curve's lower envelope (`envelope`), log rate interpolated linearly in log error.
    Returns (bpvf, exact): exact is False when the cheapest point already meets the bound (the rate
    needed is then at most that)."""
    pts = envelope(points, key)
    if not pts:
        return None
    if pts[0][1] <= thr:
        return pts[0][0], False
    for (b0, e0), (b1, e1) in zip(pts, pts[1:], strict=False):
        if e0 > thr >= e1:
            t = (np.log(e0) - np.log(thr)) / (np.log(e0) - np.log(e1))
            return float(np.exp(np.log(b0) + t * (np.log(b1) - np.log(b0)))), True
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


def fig5(out: Path, raw, frames, bones: int | None = None) -> tuple[str, dict] | None:
    """Figure 5 of the job at the codec's defaults (bones None) or at `bones` bones with the DT on."""
    from skingim.metrics import ply_frame_bytes

    ds, w = R.FIG5["dataset"], R.FIG5["width"]
    for (kind, pj), res in raw.items():
        p = json.loads(pj)
        if (kind == "ours" and p["dataset"] == ds and p.get("width") == w and "hd_skin" in res
                and p.get("bones") == bones):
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
            "width": s["width"], "height": s["height"], "dataset": ds, "frames": k, "bones": s["bones"],
            "dt": bool(s["dt"])}
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=100)
    ax.plot(res["hd_skin"]["frame"], res["hd_skin"]["mean_pct"], label="skinning only (no DT)")
    ax.plot(res["hd"]["frame"], res["hd"]["mean_pct"], label="skinning + DT")
    ax.set_xlabel("frame")
    ax.set_ylabel("mean HD [% of bbox diagonal]")
    ax.set_title(f"{ds}, {s['bones']} bones, W={s['width']} x {s['height']}: stream ratio "
                 f"{info['ratio_stream_skin']:.0f}:1 without DT, {info['ratio_stream_dt']:.0f}:1 with DT",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    name = "fig5_dt.png" if bones is None else f"fig5_dt_{bones}bones.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name, info


def rd_figure(out: Path, rows, ds) -> str | None:
    plt = _plt()
    mine = [r for r in rows if r["dataset"] == ds]
    if not mine:
        return None
    groups = list(dict.fromkeys(r["group"] for r in mine))
    fig, axs = plt.subplots(1, 2, figsize=(11, 5.0), dpi=90)
    for ax, key, thrs, name in ((axs[0], "hd_mean_pct", (), "average mean HD"),
                                (axs[1], BOUND_KEY, BOUNDS, "max HD over the measured frames")):
        for g in groups:
            pts = sorted((r["bpvf"], r[key]) for r in mine if r["group"] == g and r.get(key) is not None)
            if not pts:
                continue
            style = "o-" if g.startswith("ours") else "s--"
            lw = 2.0 if g in OURS_CURVES.values() else 1.0
            ax.plot(*zip(*pts, strict=True), style, label=g, markersize=4, lw=lw)
        for thr in thrs:
            ax.axhline(thr, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("bpvf (everything included)")
        ax.set_ylabel(f"{name} [% of bbox diagonal]")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=3, frameon=False)
    fig.suptitle(f"{ds}: rate-distortion (dotted: the bounds of the summary table)", fontsize=10)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    name = f"rd_{ds}.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


def headline(rows, datasets) -> list:
    """Per dataset and bound: the rate of every summary method, the best other and our ratios."""
    out = []
    for ds in datasets:
        mine = [r for r in rows if r["dataset"] == ds]
        if not any(r["group"] in OTHERS for r in mine):
            continue  # no baseline measured on it (Figure 3 only)
        for thr in BOUNDS:
            rate = {}
            for g in (*OURS_CURVES.values(), *OTHERS):
                pts = [r for r in mine if r["group"] == g]
                if pts:
                    rate[g] = rate_at(pts, BOUND_KEY, thr)
            others = [(v[0], g) for g, v in rate.items() if g in OTHERS and v is not None]
            best = min(others) if others else None
            row = {"dataset": ds, "bound": thr, "rates": rate, "best_other": best}
            for c, g in OURS_CURVES.items():
                v = rate.get(g)
                row[f"ratio_{c}"] = (v[0] / best[0]) if (v is not None and best is not None) else None
            out.append(row)
    return out


def _cell(v) -> str:
    if v is None:
        return "not reached"
    return f"{v[0]:.2f}" if v[1] else f"<= {v[0]:.2f}"


def _short(g: str) -> str:
    return {"Draco per frame (q7-q14)": "Draco", "decomposition + residual (6-12 bit)": "skin+residual",
            "PCA (Alexa & Mueller, CoDDyaC)": "PCA", "SMA (James & Twigg 2005)": "SMA"}.get(g, g)


def reading(head) -> str:
    """The comparison in words, generated from the headline table (so it cannot drift from it)."""
    out = ["## Reading (generated from the table above)\n"]
    for c in OURS_CURVES:
        met = [f"{h['dataset']} {h['bound']}" for h in head
               if h[f"ratio_{c}"] is not None and h[f"ratio_{c}"] <= 0.5]
        miss = [f"{h['dataset']} {h['bound']} ({h[f'ratio_{c}']:.2f}x)" for h in head
                if h[f"ratio_{c}"] is not None and h[f"ratio_{c}"] > 0.5]
        nr = [f"{h['dataset']} {h['bound']}" for h in head
              if h["rates"].get(OURS_CURVES[c]) is None and OURS_CURVES[c] in h["rates"]]
        out.append(f"- **{OURS_CURVES[c]}**: at most half the best other's rate at "
                   f"{', '.join(met) if met else 'no bound'}; more than half at "
                   f"{', '.join(miss) if miss else 'no bound'}"
                   + (f"; bound not reached at {', '.join(nr)}" if nr else "") + ".")
    out.append("\nCaveats: horse_gallop frames 24-47 repeat 0-23 almost exactly, which favours the temporal "
               "coders (PCA, our pose stream); the Hausdorff distances of long animations are measured on "
               "evenly spaced frames (see the top of this page); our points share one decomposition per "
               "dataset (its computing time, not its bytes); SMA and PCA are our reimplementations "
               "(evaluation/baselines/), not the authors' code; the paper's rows are on its own "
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
              "needs included but the input's own image files (CesiumMan's JPEG, which no other method "
              "codes); ratios against one binary PLY frame of the input "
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
    heads = {None: "the codec's defaults (the DT video where it pays)",
             R.FIG5.get("few_bones"): "the paper's setting (few bones, the DT video on)"}
    for bones, head in heads.items():
        f5 = fig5(out, raw, frames, bones)
        if not f5:
            continue
        name, info = f5
        if bones is None:
            md.append("## Figure 5: the differential texture\n")
        md.append(f"At {head}: {info['dataset']}, {info['bones']} bones, W = {info['width']} x "
                  f"{info['height']}, all {info['frames']} frames, DT video {'on' if info['dt'] else 'off'}: "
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
    # ---- inputs as they ship (scene readers)
    scene = [r for r in rows if r.get("source")]
    if scene:
        md.append("## Inputs as they ship: the scene readers\n")
        md.append("The codec at its defaults on animations read from the files they ship as "
                  "(`skingim.io`: Alembic through PyAlembic, FBX through Blender's importer), with the "
                  "skin of the dataset's own FBX as `--skeleton` (its weights and bind pose; the poses "
                  "fitted to the frames) and with the encoder's own decomposition. Errors against the same "
                  "reading of the source (the archive's transform applied, its own time sampling).\n")
        md.append(md_table(["data", "source", "skeleton", "frames", "fps", "bones", "skinning", "bytes",
                            "bpvf", "max vertex error %", "avg max HD %", "max HD %"],
                           [[r["dataset"], r["source"], r["skeleton"] or "decomposition", r["frames"],
                             r["fps"], r["bones"], r["skinning"], r["total_bytes"], r["bpvf"],
                             r["vertex_max_pct"], r["hd_max_pct"], r["hd_max_max_pct"]] for r in scene]))
    # ---- RD curves and summary
    md.append("## Rate-distortion\n")
    md.append("Our curves: `--target-error` from 0.5 down to 0.01 % at the encoder's default width, one "
              "curve per output mesh (`original`: the input's vertices and faces; `gim`: the geometry "
              "image's own mesh). Every point of every method in [runs.csv](runs.csv), with its HD (mean, "
              "max), corresponding-vertex errors and KG where the output keeps the input's vertices.\n")
    s_body, s_csv = [], []
    for ds in datasets:
        name = rd_figure(out, rows, ds)
        if name:
            md.append(f"### {ds}\n\n![rd {ds}]({name})\n")
        for g in dict.fromkeys(r["group"] for r in rows if r["dataset"] == ds):
            pts = [r for r in rows if r["dataset"] == ds and r["group"] == g]
            cells = [_cell(rate_at(pts, BOUND_KEY, thr)) for thr in BOUNDS]
            s_body.append([ds, g, len(pts), *cells])
            s_csv.append({"dataset": ds, "method": g, "points": len(pts),
                          **{f"bpvf_at_max_{thr}": c for thr, c in zip(BOUNDS, cells, strict=True)}})
    head = headline(rows, datasets)
    h_body, h_csv = [], []
    for h in head:
        best = h["best_other"]
        cells = [_cell(h["rates"].get(g)) if g in h["rates"] else "-"
                 for g in (*OURS_CURVES.values(), *OTHERS)]
        rat = [_fmt(h[f"ratio_{c}"]) if h[f"ratio_{c}"] is not None else "-" for c in OURS_CURVES]
        h_body.append([h["dataset"], f"{h['bound']} %", *cells,
                       f"{_short(best[1])} {best[0]:.2f}" if best else "none", *rat])
        keys = ["dataset", "bound_pct", *[f"ours_{c}" for c in OURS_CURVES], *[_short(g) for g in OTHERS],
                "best_other", *[f"ratio_{c}" for c in OURS_CURVES]]
        h_csv.append(dict(zip(keys, h_body[-1], strict=True)))
    hdr = ["data", "max HD bound", *OURS_SHORT.values(), *[_short(g) for g in OTHERS], "best other",
           *[f"{v} / best" for v in OURS_SHORT.values()]]
    htab = md_table(hdr, h_body)
    summ = md_table(["data", "method", "points", *[f"bpvf at max HD {thr} %" for thr in BOUNDS]], s_body)
    (out / "summary.md").write_text("## Every method at the three bounds\n\n" + htab
                                    + "\n## Every curve\n\n" + summ)
    write_csv(out / "summary.csv", h_csv)
    write_csv(out / "summary_curves.csv", s_csv)
    md.append("## Summary: the rate (bpvf) needed for max HD 0.3 / 0.1 / 0.03 %\n")
    md.append("Bound: the largest symmetric HD of any measured frame, in % of that frame's diagonal. Rate "
              "interpolated along each curve's lower envelope (log rate linear in log error); `<= x`: the "
              "curve's cheapest point already meets the bound; 'not reached': no point does; '-': not "
              "run on this animation. Ratios: ours / the best other method at the same bound (the "
              "issue's goal is 0.5 or less).\n\n" + htab)
    md.append("### Every curve at the three bounds\n\n" + summ)
    md.append(reading(head))
    missing = {}
    for kind, p in jobs:
        if load_result(kind, p) is None:
            what = kind
            if kind == "ours":
                t = p.get("target_error")
                what = f"ours target {t}" if t else "ours width sweep / paper setting"
            missing.setdefault(p["dataset"], []).append(what)
    if missing:
        md.append("## Planned jobs not in the cache (not run before this report was written)\n")
        for ds, what in missing.items():
            counts = {w: what.count(w) for w in dict.fromkeys(what)}
            md.append(f"- {ds}: " + ", ".join(f"{w} x{c}" if c > 1 else w for w, c in counts.items()))
        md.append("")
    unreached = [(json.loads(key), res["unreached"]) for (kind, key), res in raw.items()
                 if kind == "ours" and "unreached" in res]
    if unreached:
        md.append("## Bounds the encoder says it cannot reach\n")
        md.append("`--target-error B` refused in one line (no file written); the curves have no point "
                  "there.\n")
        for p, msg in sorted(unreached, key=lambda x: (x[0]["dataset"], -x[0]["target_error"])):
            md.append(f"- {p['dataset']}, connectivity {p.get('connectivity', 'gim')}, "
                      f"{p['target_error']} %: {msg.split(': ', 1)[-1]}")
        md.append("")
    if failures:
        md.append("## Failed jobs\n")
        for k, p, err in failures:
            last = err.strip().splitlines()[-1]
            md.append(f"- `{k} {json.dumps(p)}`: {last}\n")
    total_job = sum(float(r.get("seconds") or 0.0) for r in raw.values())
    total_cpu = sum(float(r.get("cpu_seconds") or 0.0) for r in raw.values())
    timing = out / "timing.json"
    old = json.loads(timing.read_text()) if timing.exists() else {}
    if seconds <= 1.0:  # report-only: keep the wall time of the run that computed the jobs
        seconds = float(old.get("seconds_jobs_not_cached", 0.0))
    timing.write_text(json.dumps({"seconds_jobs_not_cached": round(seconds, 1),
                                  "seconds_job_total": round(total_job, 1),
                                  "cpu_seconds_job_total": round(total_cpu, 1),
                                  "jobs": len(raw), "jobs_planned": len(jobs)}) + "\n")
    wall = (f"{seconds:.0f} s wall for the jobs not in the cache" if seconds > 1.0
            else "report rebuilt from the cache (the run's wall time was not recorded)")
    md.append(f"\n---\nRun: {wall}; {total_job:.0f} s of job "
              f"wall time and {total_cpu:.0f} s of job CPU time in total over {len(raw)} of {len(jobs)} "
              f"planned jobs (2 workers; CPU time = what the jobs take alone, wall time includes other "
              f"processes sharing the machine); {platform.platform()}, Python {platform.python_version()}.\n")
    (out / "README.md").write_text("\n".join(md))
