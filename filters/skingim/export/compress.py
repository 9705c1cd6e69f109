"""Compression of a glTF export with the standard extensions, by gltfpack (npm ``gltfpack``), and the
positions of a compressed file as three.js computes them (npm ``three``, its MeshoptDecoder).

``quantize`` is KHR_mesh_quantization alone; ``meshopt`` adds EXT_meshopt_compression (``-cc -ce
ext``). gltfpack is told not to resample the animation (``-af 0``: one keyframe per frame stays), to
keep the joints' names (``-kn``); the caller picks the position bits (``-vp``, `skingim.export.api`
tries 12, 14, 16: morph targets share the position grid); it quantizes positions,
morph targets, joints and morph weights
(unsigned bytes: the rig's weights are already on that grid) and may reorder, merge or drop vertices
and degenerate triangles, so its output is compared with the input vertex by vertex after a match
(`match_errors_pct`).

The tools are found in ``$SKINGIM_NODE_MODULES`` or the repository's ``player/node_modules`` (``make
setup`` installs them from player/package-lock.json); node from ``$PATH``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from skingim.errors import SkingimError

__all__ = ["COMPRESS", "node_modules", "node_executable", "gltfpack", "three_positions", "match_errors_pct"]

COMPRESS = ("none", "quantize", "meshopt", "draco")  # draco: skingim.export.pack
PLAYER = Path(__file__).resolve().parents[3] / "player"


def node_modules() -> Path:
    """The npm packages' folder (gltfpack, three, gltf-validator)."""
    env = os.environ.get("SKINGIM_NODE_MODULES")
    p = Path(env) if env else PLAYER / "node_modules"
    if not (p / "gltfpack").is_dir() or not (p / "three").is_dir():
        raise SkingimError(f"{p}: gltfpack / three not installed (run `npm ci --prefix player`, part of "
                           "`make setup`)")
    return p


def node_executable() -> str:
    node = shutil.which("node")
    if node is None:
        raise SkingimError("node not found on PATH (Debian package nodejs): gltfpack runs on it")
    return node


def gltfpack(src: str, dst: str, mode: str, extra: list | None = None) -> dict:
    """Run gltfpack on an uncompressed export: mode "quantize" or "meshopt", `extra` options (e.g.
    ``["-vp", "14"]``). Returns its report."""
    if mode not in ("quantize", "meshopt"):
        raise SkingimError(f"compression must be one of {', '.join(COMPRESS)}, got {mode!r}")
    cli = node_modules() / "gltfpack" / "cli.js"
    args = [node_executable(), str(cli), "-i", src, "-o", dst, "-af", "0", "-kn"]
    if mode == "meshopt":
        args += ["-cc", "-ce", "ext"]
    report = dst + ".report.json"
    args += ["-r", report] + list(extra or [])
    try:
        run = subprocess.run(args, capture_output=True, text=True, timeout=600)
        if run.returncode != 0 or not os.path.exists(dst):
            msg = (run.stderr or run.stdout).strip().splitlines()
            raise SkingimError(f"gltfpack failed: {msg[-1] if msg else run.returncode}")
        with open(report) as fh:
            return json.load(fh)
    finally:
        if os.path.exists(report):
            os.unlink(report)


def three_positions(path: str, frames: tuple[int, int] | None = None) -> np.ndarray:
    """(k,n,3) float64 world positions of every keyframe of a glTF/GLB as three.js computes them
    (AnimationMixer, SkinnedMesh.getVertexPosition) in node; n is the file's own vertex count."""
    tool = PLAYER / "tools" / "gltf_positions.mjs"
    node_modules()
    out = path + ".positions.f32"
    try:
        args = [node_executable(), str(tool), path, out] + ([f"{frames[0]}:{frames[1]}"] if frames else [])
        run = subprocess.run(args, capture_output=True, text=True, timeout=1800)
        if run.returncode != 0:
            raise SkingimError(f"{path}: three.js could not load it ({run.stderr.strip()[-300:]})")
        head = json.loads(run.stdout.strip().splitlines()[-1])
        Y = np.fromfile(out, dtype=np.float32).astype(np.float64)
        return Y.reshape(head["frames"], head["vertices"], 3)
    finally:
        if os.path.exists(out):
            os.unlink(out)


def match_errors_pct(P, Y: np.ndarray, diags: np.ndarray, candidates: int = 8) -> np.ndarray:
    """(k,) largest vertex error per frame (percent of the frame's diagonal) between the input P
    (k,n,3) and a file's positions Y (k,n',3) whose vertices were reordered or merged.

    Both ways: every file vertex is matched to the input vertex among its `candidates` nearest in
    frame 0 whose trajectory is closest, and every input vertex to a file vertex alike, so a vertex
    dropped or moved by the compressor counts as well as one it distorts.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(P, dtype=np.float64)

    def one_way(A, B):  # every vertex of B matched into A
        c = min(candidates, A.shape[1])
        _, cand = cKDTree(A[0]).query(B[0], k=c)
        cand = cand.reshape(len(B[0]), c)
        worst = np.stack([np.linalg.norm(B - A[:, cand[:, j]], axis=2).max(axis=0) for j in range(c)], axis=1)
        best = cand[np.arange(len(cand)), worst.argmin(axis=1)]
        return np.linalg.norm(B - A[:, best], axis=2).max(axis=1)

    e = np.maximum(one_way(P, Y), one_way(Y, P))
    return 100.0 * e / np.asarray(diags, dtype=np.float64)
