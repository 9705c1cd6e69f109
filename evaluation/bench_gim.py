"""Benchmark: time and peak memory of `generate_gim` + reconstruction (prints one JSON line per case).

Cases: horse_gallop frame 0 at W = 256 (target: <= 10 s on the 2-core machine) and a 40,000+ vertex
mesh (horse_gallop frame 0 subdivided twice with pymeshlab's midpoint subdivision).
"""

import json
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from skingim.datasets import datasets_dir

ROOT = Path(__file__).resolve().parents[1]
DATASETS = datasets_dir()


def run(name, V, F, width, repeats=2):
    from skingim.gim import generate_gim, gim_report

    best = np.inf
    for _ in range(repeats):  # timed without tracing (tracemalloc slows numpy-heavy code)
        t0 = time.perf_counter()
        gi = generate_gim(V, F, width=width)
        gi.reconstruct()
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    generate_gim(V, F, width=width).reconstruct()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    r = gim_report(gi, V, F)
    return {"case": name, "vertices": len(V), "faces": len(F), "width": width, "height": gi.height,
            "seconds_best": round(best, 3), "peak_python_MiB": round(peak / 2**20, 1),
            "charts": gi.charts, "l2_stretch": round(gi.l2_stretch, 4),
            "hausdorff_mean_pct": round(r["hausdorff_mean_pct"], 4),
            "hausdorff_max_pct": round(r["hausdorff_max_pct"], 4),
            "topology_kept": r["components_in"] == r["components_out"]
            and r["boundary_loops_in"] == r["boundary_loops_out"] and r["nonmanifold_edges_out"] == 0,
            "machine": f"{platform.machine()} {os.cpu_count()} cores, Python {sys.version.split()[0]}"}


def main():
    import pymeshlab

    d = np.load(DATASETS / "horse_gallop" / "anim.npz")
    V, F = d["vertices"][0].astype(np.float64), d["faces"].astype(np.int64)
    print(json.dumps(run("horse_gallop", V, F, 256)), flush=True)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    ms.meshing_surface_subdivision_midpoint(iterations=2, threshold=pymeshlab.PercentageValue(0.0))
    m = ms.current_mesh()
    Vs, Fs = m.vertex_matrix(), m.face_matrix().astype(np.int64)
    print(json.dumps(run("horse_gallop_subdivided", Vs, Fs, 1024, repeats=1)), flush=True)


if __name__ == "__main__":
    main()
