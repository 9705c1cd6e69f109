"""The export table: `skingim export` on the shared data at one bound -> results/export.md (and JSON).

    python evaluation/export_table.py [--bound 0.3] [--datasets horse_gallop ...] [--out results/export.md]
        [--screenshot results/export_three.png]

Per dataset: the bound asked, the largest vertex error the files reach (percent of each frame's bbox
diagonal; the meshopt and draco glbs measured on the positions three.js computes from them, the
usdc on UsdSkel's baked points), the morph targets, the bytes of the plain glb, the glb packed by
gltfpack with EXT_meshopt_compression, the compact glb of `--compress draco`, the usdc, the `.sgim`
of `skingim encode --target-error BOUND` and, for scale, Draco on every frame at the fewest
quantization bits that keep the same bound. The screenshot is the draco glb of horse_gallop playing
in player/three.html (three.js with its DRACOLoader and meshopt decoder, headless Chromium).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "filters"))

DATASETS = {
    "horse_gallop": "horse_gallop/anim.npz",
    "chicken_crossing": "chicken_crossing/anim.npz",
    "elastic_cow": "elastic_cow/anim.npz",
    "horse_collapse": "horse_collapse/anim.npz",
    "cesiumman": "cesiumman/CesiumMan.glb",
}


def draco_at_bound(P: np.ndarray, F: np.ndarray, bound: float) -> dict:
    """Per-frame Draco (level 10) at the fewest position bits (8..16) whose largest vertex error stays
    within the bound in every frame."""
    from skingim.export.rig import frame_diagonals

    from evaluation.baselines.draco import draco_animation

    d = frame_diagonals(P)
    for bits in range(8, 17):
        try:
            r = draco_animation(P, F, bits)
        except ValueError as exc:  # Draco splits the vertices of some meshes (CesiumMan)
            return {"bits": None, "bytes": None, "max_error_pct": None, "note": str(exc)}
        err = (100 * np.linalg.norm(r["decoded"] - P, axis=2).max(axis=1) / d).max()
        if err <= bound:
            return {"bits": bits, "bytes": r["total_bytes"], "max_error_pct": float(err)}
    return {"bits": None, "bytes": None, "max_error_pct": None}


def glb_bytes_by_kind(path) -> dict:
    """Bytes of a glb by what they hold: its JSON chunk and, per kind of accessor (vertex attributes,
    morph targets, indices, inverse binds, animation times / translations / rotations / weights,
    images), the buffer views' bytes as stored (EXT_meshopt_compression's compressed lengths)."""
    import struct

    data = Path(path).read_bytes()
    js = struct.unpack_from("<I", data, 12)[0]
    g = json.loads(data[20:20 + js])
    kind = {}
    for m in g.get("meshes", []):
        for p in m["primitives"]:
            for a, i in p["attributes"].items():
                kind[i] = a.split("_")[0].lower()
            kind[p.get("indices")] = "indices"
            for t in p.get("targets", []):
                for i in t.values():
                    kind[i] = "morph targets"
    for sk in g.get("skins", []):
        kind[sk.get("inverseBindMatrices")] = "inverse binds"
    for an in g.get("animations", []):
        for ch in an["channels"]:
            smp = an["samplers"][ch["sampler"]]
            kind[smp["input"]] = "animation times"
            kind[smp["output"]] = "animation " + ch["target"]["path"]
    view_kind = {}
    for i, a in enumerate(g.get("accessors", [])):
        views = [a.get("bufferView")] + [a.get("sparse", {}).get(x, {}).get("bufferView")
                                         for x in ("indices", "values")]
        for v in views:
            if v is not None:
                view_kind.setdefault(v, set()).add(kind.get(i, "other"))
    for im in g.get("images", []):
        if "bufferView" in im:
            view_kind[im["bufferView"]] = {"images"}
    out = {"json": js}
    for i, v in enumerate(g.get("bufferViews", [])):
        ext = v.get("extensions", {}).get("EXT_meshopt_compression")
        # gltfpack packs accessors of one stride into one view (positions with morph targets)
        k = " + ".join(sorted(_merged(view_kind.get(i, {"other"}))))
        out[k] = out.get(k, 0) + (ext["byteLength"] if ext else v["byteLength"])
    return out


def _merged(kinds: set) -> set:
    """Kinds of one buffer view, positions and morph targets counted together (`POSITION_KINDS`)."""
    return {"position + morph targets" if k in POSITION_KINDS else k for k in kinds}


POSITION_KINDS = ("position", "morph targets")


def validate(paths: list) -> list:
    """The Khronos glTF-Validator's report of each file (player/tools/gltf_validate.cjs)."""
    run = subprocess.run(["node", str(ROOT / "player" / "tools" / "gltf_validate.cjs"), *map(str, paths)],
                         capture_output=True, text=True, check=True)
    return [json.loads(line) for line in run.stdout.splitlines()]


def measure(name: str, path: Path, bound: float, folder: Path) -> dict:
    from skingim.codec.encoder import encode_animation
    from skingim.codec.settings import EncodeSettings
    from skingim.export.api import export_prepared, prepare
    from skingim.export.compress import match_errors_pct, three_positions
    from skingim.export.rig import frame_diagonals
    from skingim.export.usd import usd_positions
    from skingim.io import load_animation

    t0 = time.perf_counter()
    settings = EncodeSettings(target_error=bound)
    prep = prepare(path, settings)
    P = prep.P
    d = frame_diagonals(P)
    row = {"data": name, "frames": int(len(P)), "vertices": int(P.shape[1]), "bound_pct": bound}
    # force: a bound not reached is a row of the table too (its column says so)
    plain = export_prepared(prep, folder / f"{name}.glb", force=True)
    packed = export_prepared(prep, folder / f"{name}_meshopt.glb", compress="meshopt", force=True)
    compact = export_prepared(prep, folder / f"{name}_draco.glb", compress="draco", force=True)
    usd = export_prepared(prep, folder / f"{name}.usdc", force=True)
    # the reported errors checked by the players' own evaluation
    e_three = match_errors_pct(P, three_positions(str(folder / f"{name}_meshopt.glb")), d).max()
    e_draco = match_errors_pct(P, three_positions(str(folder / f"{name}_draco.glb")), d).max()
    e_usd = (100 * np.linalg.norm(usd_positions(str(folder / f"{name}.usdc")) - P, axis=2).max(1) / d).max()
    report = validate([folder / f"{name}{kind}.glb" for kind in ("", "_meshopt", "_draco")])
    anim = load_animation(path)
    sgim = folder / f"{name}.sgim"
    enc = encode_animation(anim, sgim, settings)  # the encoder's defaults at the same bound
    row.update({
        "joints": plain["joints"], "morph_targets": packed["morph_targets"],
        "max_error_glb_pct": plain["max_error_pct"], "max_error_meshopt_pct": packed["max_error_pct"],
        "max_error_meshopt_three_pct": float(e_three), "max_error_usdc_pct": plain["max_error_pct"],
        "max_error_usdc_usdskel_pct": float(e_usd),
        "max_error_draco_three_pct": float(e_draco), "draco_morph_targets": compact["morph_targets"],
        "bound_reached": bool(plain["bound_reached"] and packed["bound_reached"] and usd["bound_reached"]
                              and compact["bound_reached"]),
        "glb_bytes": plain["bytes"], "glb_meshopt_bytes": packed["bytes"], "usdc_bytes": usd["bytes"],
        "glb_draco_bytes": compact["bytes"], "draco_options": compact.get("packing", {}).get("options"),
        "draco_bytes_by_content": compact.get("packing", {}).get("bytes_by_content", {}),
        "sgim_bytes": int(enc["bytes_total"]), "sgim_rest_domain": enc["rest_domain"],
        "gltfpack_buffers": packed.get("packing", {}).get("gltfpack", {}),
        "gltfpack_options": packed.get("packing", {}).get("options"),
        "meshopt_bytes_by_kind": glb_bytes_by_kind(folder / f"{name}_meshopt.glb"),
        "glb_bytes_by_kind": glb_bytes_by_kind(folder / f"{name}.glb"),
        "draco": draco_at_bound(P, anim.F, bound), "seconds": time.perf_counter() - t0,
        "validator": [{key: r[key] for key in ("errors", "warnings", "infos")}
                      | {"codes": sorted({m["code"] for m in r["messages"]})} for r in report],
    })
    row["meshopt_vs_sgim"] = row["glb_meshopt_bytes"] / row["sgim_bytes"]
    row["draco_vs_sgim"] = row["glb_draco_bytes"] / row["sgim_bytes"]
    return row


def screenshot(glb: Path, png: Path, frame: int = 10) -> None:
    """player/three.html playing the glb in headless Chromium (software WebGL) -> PNG."""
    import base64
    import functools
    import http.server
    import shutil
    import threading

    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    class H(http.server.SimpleHTTPRequestHandler):
        extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".js": "text/javascript"}

        def translate_path(self, p):
            p = p.split("?", 1)[0]
            if p.startswith("/files/"):
                return str(glb.parent / Path(p).name)
            return super().translate_path(p)

        def log_message(self, *a):
            pass

    handler = functools.partial(H, directory=str(ROOT / "player"))
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-gl=angle",
              "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=960,640",
              "--hide-scrollbars"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        drv.get(f"http://127.0.0.1:{srv.server_address[1]}/three.html?src=/files/{glb.name}&frame={frame}")
        t0 = time.time()
        while time.time() - t0 < 120 and drv.execute_script("return window.exportPage && exportPage.state") \
                not in ("ready", "error"):
            time.sleep(0.2)
        state = drv.execute_script("return [exportPage.state, exportPage.error]")
        if state[0] != "ready":
            raise RuntimeError(f"three.html: {state}")
        url = drv.execute_script("return exportPage.snapshot()")
        png.write_bytes(base64.b64decode(url.split(",", 1)[1]))
    finally:
        drv.quit()
        srv.shutdown()


def provenance() -> dict:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=ROOT).stdout.strip()
    except OSError:
        commit = "?"
    from importlib.metadata import version

    return {"commit": commit, "python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "system": platform.platform(),
            "usd_core": version("usd-core"), "pygltflib": version("pygltflib"),
            "npm": json.loads((ROOT / "player" / "package.json").read_text())["devDependencies"]
            | {"three": json.loads((ROOT / "player" / "package.json").read_text())["dependencies"]["three"]}}


def write_markdown(rows: list, prov: dict, out: Path, command: str, png: str | None) -> None:
    lines = [
        "# `skingim export`: glTF 2.0 / UsdSkel at a stated bound",
        "",
        f"Measured by `{command}` at commit {prov['commit']} on {prov['system']} ({prov['cpus']} CPUs, "
        f"Python {prov['python']}; usd-core {prov['usd_core']}, three {prov['npm']['three']}, gltfpack "
        f"{prov['npm']['gltfpack']}, gltf-validator {prov['npm']['gltf-validator']}).",
        "",
        "Errors: the largest vertex error over all frames, percent of each frame's bbox diagonal (the "
        "encoder's `--target-error`), against the input frames. *glb* is the plain export (its own float32 "
        "values evaluated); *meshopt* is the glb packed by gltfpack (KHR_mesh_quantization + "
        "EXT_meshopt_compression), its error measured on the positions three.js computes from it "
        "(skinning and morph targets, `SkinnedMesh.getVertexPosition`), vertices matched after gltfpack's "
        "reordering; *draco* is `--compress draco` (`skingim.export.pack`: the mesh in "
        "KHR_draco_mesh_compression, morph targets and animation in EXT_meshopt_compression by "
        "meshoptimizer's encoder), measured the same way, three.js decoding its Draco mesh; *usdc* is "
        "checked on UsdSkel's own baked points. The meshopt glb is the first of its quantizations "
        "(`GLTFPACK_LADDER`, cheapest first) whose three.js positions keep the bound; the draco glb the "
        "smallest that keeps it of the packings its search tried (`PACK_LADDER`, each rung also with "
        "morphs fitted tighter by its quantization share; docs/export.md). Normals are written when "
        "the input has them (`--normals auto`; the vertex caches have none, CesiumMan has). *.sgim* "
        "is `skingim encode "
        "--target-error` with the encoder's defaults (CesiumMan: with its JPEG, as the glb); Draco is "
        "every frame coded alone at the fewest quantization bits that keep the bound.",
        "",
        "| data | frames x vertices | bound % | reached "
        "| max error % glb / meshopt, draco (three.js) / usdc (UsdSkel) | joints | morph targets "
        "| glb bytes "
        "| glb meshopt bytes | glb draco bytes | usdc bytes | .sgim bytes "
        "| meshopt / .sgim | draco / .sgim | Draco per frame bytes (bits) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dr = r["draco"]
        lines.append(
            f"| {r['data']} | {r['frames']} x {r['vertices']} | {r['bound_pct']:g} | "
            f"{'yes' if r['bound_reached'] else 'no'} | "
            f"{r['max_error_glb_pct']:.3f} / {r['max_error_meshopt_three_pct']:.3f}, "
            f"{_opt(r, 'max_error_draco_three_pct', '.3f')} / "
            f"{r['max_error_usdc_usdskel_pct']:.3f} | {r['joints']} | {r['morph_targets']} | "
            f"{r['glb_bytes']:,} | {r['glb_meshopt_bytes']:,} | {_opt(r, 'glb_draco_bytes', ',')} | "
            f"{r['usdc_bytes']:,} | {r['sgim_bytes']:,} | "
            f"{r['meshopt_vs_sgim']:.2f}x | {_opt(r, 'draco_vs_sgim', '.2f')}x | "
            + (f"{dr['bytes']:,} ({dr['bits']})" if dr["bytes"] else
               "n/a (Draco splits vertices)" if dr.get("note") else "not reached") + " |")
    lines += ["", "Khronos glTF-Validator (errors / warnings on the glb; the meshopt and draco glbs with "
              "their codes):", ""]
    for r in rows:
        a, b, *c = r["validator"]
        lines.append(f"* {r['data']}: glb {a['errors']} / {a['warnings']}; meshopt {b['errors']} / "
                     f"{b['warnings']} ({', '.join(b['codes']) or 'no messages'})"
                     + "".join(f"; draco {x['errors']} / {x['warnings']} ({', '.join(x['codes'])})"
                               for x in c))
    kinds = ["json", "position + morph targets", "normal", "texcoord", "joints", "weights", "indices",
             "inverse binds", "animation translation", "animation rotation", "animation scale",
             "animation weights", "animation times", "images"]
    for r in rows:  # rows measured before positions and morph targets were counted together
        b = r.get("meshopt_bytes_by_kind", {})
        if "position" in b or "morph targets" in b:
            b["position + morph targets"] = b.pop("position", 0) + b.pop("morph targets", 0)
    kinds = [k for k in kinds if any(k in r.get("meshopt_bytes_by_kind", {}) for r in rows)]
    lines += ["", "Where the meshopt glb's bytes go (its JSON chunk and its buffer views by content, "
              "compressed bytes; positions and morph targets together, as gltfpack packs them in "
              "shared buffer views; the quantization options the export chose):", "",
              "| data | gltfpack options | " + " | ".join(kinds) + " |",
              "|---|---|" + "---|" * len(kinds)]
    for r in rows:
        b = r.get("meshopt_bytes_by_kind", {})
        lines.append(f"| {r['data']} | `{r.get('gltfpack_options') or ''}` | "
                     + " | ".join(f"{b.get(k, 0):,}" for k in kinds) + " |")
    dkinds = ["json", "draco mesh", "morph targets", "inverse binds", "animation translation",
              "animation rotation", "animation weights", "animation times", "images"]
    drows = [r for r in rows if r.get("draco_bytes_by_content")]
    dkinds = [k for k in dkinds if any(k in r["draco_bytes_by_content"] for r in drows)]
    if drows:
        lines += ["", "Where the draco glb's bytes go (the mesh's Draco stream: connectivity, positions, "
                  "joints, weights and the surface attributes; the rest as stored, meshopt-compressed "
                  "but the times and images):", "",
                  "| data | options | " + " | ".join(dkinds) + " |", "|---|---|" + "---|" * len(dkinds)]
        for r in drows:
            b = r["draco_bytes_by_content"]
            lines.append(f"| {r['data']} | `{r.get('draco_options') or ''}` | "
                         + " | ".join(f"{b.get(k, 0):,}" for k in dkinds) + " |")
    if png:
        lines += ["", f"![the draco glb of horse_gallop in three.js]({png})", "",
                  f"`{png}`: the draco glb of horse_gallop, frame 10, in player/three.html (three.js "
                  "GLTFLoader with its DRACOLoader and meshopt decoder, headless Chromium, software WebGL)."]
    out.write_text("\n".join(lines) + "\n")


def _opt(r: dict, key: str, fmt: str) -> str:
    """A row's value in a format, or "-" for a row measured before the column existed."""
    return "-" if r.get(key) is None else format(r[key], fmt)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bound", type=float, default=0.3)
    ap.add_argument("--datasets", nargs="+", default=list(DATASETS))
    ap.add_argument("--out", default=str(ROOT / "results" / "export.md"))
    ap.add_argument("--screenshot", default=str(ROOT / "results" / "export_three.png"))
    ap.add_argument("--rows", help="render the table from these JSON lines (export_rows.jsonl, written "
                    "beside --out by a measuring run) instead of measuring")
    from skingim.datasets import datasets_dir

    args = ap.parse_args(argv)
    root = datasets_dir()
    rows = []
    png = None
    if args.rows:
        rows = [json.loads(line) for line in Path(args.rows).read_text().splitlines() if line.startswith("{")]
        if Path(args.screenshot).is_file():
            png = os.path.relpath(args.screenshot, Path(args.out).parent)
    else:
        rows_file = Path(args.out).with_name("export_rows.jsonl")
        with tempfile.TemporaryDirectory(prefix="skingim-export-") as tmp, \
                open(str(rows_file) + ".part", "w") as fh:
            for name in args.datasets:
                row = measure(name, root / DATASETS[name], args.bound, Path(tmp))
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                rows.append(row)
            if args.screenshot and "horse_gallop" in args.datasets:
                screenshot(Path(tmp) / "horse_gallop_draco.glb", Path(args.screenshot))
                png = os.path.relpath(args.screenshot, Path(args.out).parent)
    if not args.rows:
        os.replace(str(rows_file) + ".part", rows_file)
    prov = provenance()
    command = "python evaluation/export_table.py " + " ".join(argv if argv is not None else sys.argv[1:])
    write_markdown(rows, prov, Path(args.out), command.strip(), png)
    Path(args.out).with_suffix(".json").write_text(json.dumps({"provenance": prov, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
