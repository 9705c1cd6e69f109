"""The real-asset table of `make reproduce` (results/assets.md, assets.csv).

For the shared assets (skinned glTF characters, an MD2, the Dem Bones sample) every method is
measured alike, in the same run on the same frames (`evaluation.reproduce`):

* ours: `skingim encode --target-error B` at the bounds 0.3 / 0.1 / 0.03 % (connectivity original,
  the input's own skin where it has one), bytes of the complete file less its images (the input's
  own image files, carried as they are; gltfpack's are left out alike);
* gltfpack -cc swept over position bits (`-vp`) and animation bits (`-ar`, `-at`), on the glTF
  inputs (`evaluation.baselines.gltfpack`);
* Draco per frame (positions and connectivity only: no UVs, normals or skin), for scale;
* the input file itself (the MD2's 8-bit frames are the reference a fifth of which is asked).

Errors: the symmetric Hausdorff distance per frame (pymeshlab, `evaluation.reproduce.hd_rows`) in
percent of each frame's bbox diagonal; "HD max" is the largest over the measured frames. At a bound
B, gltfpack's point is its cheapest one whose HD max is at most ours at B.
"""

from __future__ import annotations

import csv
from pathlib import Path

ASSETS = ("cesiumman", "riggedfigure", "sydney_md2", "dembones_bone")
GLTF_ASSETS = ("cesiumman", "riggedfigure")
# gltfpack sweep: (position bits, rotation bits, translation bits); its default is (14, 12, 16)
GLTFPACK_GRID = tuple(
    (vp, ar, at) for vp in (8, 9, 10, 11, 12, 13, 14, 16) for ar, at in ((12, 16), (16, 24))
)
ASSET_BOUNDS = (0.3, 0.1, 0.03)
ASSET_DRACO_BITS = (8, 10, 12)


def plan_assets(datasets, frames=None) -> list:
    """The jobs (kind, params) of the asset table for the asked datasets."""
    jobs = []
    for ds in datasets:
        if ds not in ASSETS:
            continue
        base = {"dataset": ds, "frames": frames}
        jobs.extend(("ours", {**base, "connectivity": "original", "target_error": b}) for b in ASSET_BOUNDS)
        jobs.extend(("draco", {**base, "bits": b}) for b in ASSET_DRACO_BITS)
        if ds in GLTF_ASSETS:
            jobs.extend(
                ("gltfpack", {**base, "position_bits": vp, "rotation_bits": ar, "translation_bits": at})
                for vp, ar, at in GLTFPACK_GRID
            )
    return jobs


def _hd_max(res) -> float:
    return float(max(res["hd"]["max_pct"] if "hd" in res else res["per_frame"]["max_pct"]))


def write_assets(out: Path, datasets, frames, cached, source_path) -> list:
    """Write assets.md and assets.csv from the cached jobs; returns the rows."""
    rows, md = (
        [],
        ["# Real assets: complete files at equal error\n", __doc__.split("\n\n", 1)[1].strip() + "\n"],
    )
    for ds in datasets:
        if ds not in ASSETS:
            continue
        base = {"dataset": ds, "frames": frames}
        src = Path(source_path(ds))
        md += [
            f"\n## {ds}\n",
            f"input: `{src.name}`, {src.stat().st_size:,} bytes\n",
            "| method | setting | bytes (no images) | bpvf | vertex max % | HD mean of max % | HD max % |",
            "|---|---|---|---|---|---|---|",
        ]
        ours = {}
        for b in ASSET_BOUNDS:
            r = cached("ours", {**base, "connectivity": "original", "target_error": b})
            s = r["summary"]
            size = s["bytes_total"] - s.get("bytes_images", 0)
            row = {
                "dataset": ds,
                "method": "skingim",
                "setting": f"--target-error {b}",
                "bytes": size,
                "bpvf": s["bpvf_total_without_images"]
                if "bpvf_total_without_images" in s
                else s["bpvf_total"],
                "vertex_max_pct": r.get("vertex_max_pct"),
                "hd_mean_of_max_pct": float(sum(r["hd"]["max_pct"]) / len(r["hd"]["max_pct"])),
                "hd_max_pct": _hd_max(r),
                "bound": b,
                "path": s.get("rest_domain"),
            }
            ours[b] = row
            rows.append(row)
        packs = []
        if ds in GLTF_ASSETS:
            for vp, ar, at in GLTFPACK_GRID:
                r = cached(
                    "gltfpack", {**base, "position_bits": vp, "rotation_bits": ar, "translation_bits": at}
                )
                packs.append(
                    {
                        "dataset": ds,
                        "method": "gltfpack -cc",
                        "setting": f"-vp {vp} -ar {ar} -at {at}",
                        "bytes": r["bytes_without_images"],
                        "bpvf": r["bpvf"],
                        "vertex_max_pct": None,
                        "hd_mean_of_max_pct": r["hd_mean_of_max_pct"],
                        "hd_max_pct": r["hd_max_pct"],
                    }
                )
            rows.extend(packs)
        for b in ASSET_DRACO_BITS:
            r = cached("draco", {**base, "bits": b})
            rows.append(
                {
                    "dataset": ds,
                    "method": "Draco per frame",
                    "setting": f"q{b}",
                    "bytes": r["total_bytes"],
                    "bpvf": r["bpvf"],
                    "vertex_max_pct": r["vertex_max_pct"],
                    "hd_mean_of_max_pct": float(
                        sum(r["per_frame"]["max_pct"]) / len(r["per_frame"]["max_pct"])
                    ),
                    "hd_max_pct": _hd_max(r),
                }
            )
        for row in rows:
            if row["dataset"] != ds:
                continue
            vm = "-" if row["vertex_max_pct"] is None else f"{row['vertex_max_pct']:.3f}"
            md.append(
                f"| {row['method']} | {row['setting']} | {row['bytes']:,.0f} | {row['bpvf']:.3f} | {vm} | "
                f"{row['hd_mean_of_max_pct']:.3f} | {row['hd_max_pct']:.3f} |"
            )
        md.append("")
        for b, o in ours.items():
            if packs:
                ok = [p for p in packs if p["hd_max_pct"] <= o["hd_max_pct"]]
                if ok:
                    p = min(ok, key=lambda x: x["bytes"])
                    md.append(
                        f"- bound {b} %: ours {o['bytes']:,} B (HD max {o['hd_max_pct']:.3f} %) "
                        f"against gltfpack `{p['setting']}` {p['bytes']:,} B "
                        f"(HD max {p['hd_max_pct']:.3f} %): ratio {o['bytes'] / p['bytes']:.2f}"
                    )
                else:
                    md.append(
                        f"- bound {b} %: ours {o['bytes']:,} B (HD max {o['hd_max_pct']:.3f} %); no gltfpack "
                        "point of the sweep reaches that error"
                    )
            if ds == "sydney_md2":
                md.append(
                    f"- bound {b} %: ours {o['bytes']:,} B against the MD2 file's {src.stat().st_size:,} B: "
                    f"ratio {o['bytes'] / src.stat().st_size:.3f} (asked: at most 0.2 at 0.3 %)"
                )
    (out / "assets.md").write_text("\n".join(md) + "\n")
    with open(out / "assets.csv", "w", newline="") as fh:
        keys = [
            "dataset",
            "method",
            "setting",
            "bytes",
            "bpvf",
            "vertex_max_pct",
            "hd_mean_of_max_pct",
            "hd_max_pct",
        ]
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return rows
