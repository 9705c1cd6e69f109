"""gltfpack baseline: what a user ships for a skinned glTF today.

gltfpack (meshoptimizer, the npm package pinned in player/package.json) is run on the input file
itself, ``gltfpack -i IN.glb -o OUT.glb -cc`` plus the quantization options swept (``-vp`` position
bits, ``-ar`` / ``-at`` rotation and translation bits of the animation; UVs and normals at its
defaults, 12 and 8 bits). Its size is the file's bytes less its images (``bytes_without_images``:
the bufferViews the images use, 4-byte padded), as ours is counted without ``image_<i>``.

To measure what it plays back the same way as ours, the EXT_meshopt_compression buffers are decoded
with meshoptimizer's own decoder (`meshopt_unpack.mjs`, lossless on the quantized data) and the plain
glb is read by `skingim.io.load_animation` (skin and keyframes baked at 30 fps, as the input is).
gltfpack renumbers and merges vertices, so only the symmetric Hausdorff distance compares it.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

__all__ = ["gltfpack_command", "run_gltfpack", "bytes_without_images", "unpack_meshopt"]

ROOT = Path(__file__).resolve().parents[2]
MODULES = ROOT / "player" / "node_modules"


def gltfpack_command() -> list[str]:
    """The gltfpack command (``GLTFPACK`` in the environment, else the player's node_modules)."""
    env = os.environ.get("GLTFPACK")
    if env:
        return [env]
    script = MODULES / "gltfpack" / "cli.js"
    if script.is_file() and shutil.which("node"):
        return ["node", str(script)]
    raise FileNotFoundError("gltfpack not found: run `make setup` (npm ci in player/) or set GLTFPACK")


def _modules() -> Path:
    env = os.environ.get("GLTFPACK")
    return Path(env).resolve().parents[1] if env else MODULES


def run_gltfpack(src, out, position_bits: int = 14, rotation_bits: int = 12, translation_bits: int = 16,
                 extra=("-cc",)) -> int:
    """Pack `src` into `out` and return the size of `out` in bytes."""
    cmd = [*gltfpack_command(), "-i", str(src), "-o", str(out), "-vp", str(int(position_bits)),
           "-ar", str(int(rotation_bits)), "-at", str(int(translation_bits)), *extra]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    return Path(out).stat().st_size


def _glb_json(data: bytes) -> dict:
    if data[:4] != b"glTF":
        raise ValueError("not a glb")
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20: 20 + n])


def bytes_without_images(path) -> int:
    """The glb's size less the bufferViews its images use (each padded to 4 bytes as stored)."""
    data = Path(path).read_bytes()
    doc = _glb_json(data)
    views = doc.get("bufferViews", [])
    img = sum(views[im["bufferView"]]["byteLength"] + (-views[im["bufferView"]]["byteLength"]) % 4
              for im in doc.get("images", []) if "bufferView" in im)
    return len(data) - img


def unpack_meshopt(src, out) -> None:
    """Decode EXT_meshopt_compression (meshoptimizer's decoder in node) into a plain glb."""
    script = Path(__file__).with_name("meshopt_unpack.mjs")
    subprocess.run(["node", str(script), str(src), str(out), str(_modules())], check=True,
                   capture_output=True, timeout=600)


def packed_animation(src, **bits):
    """(bytes of the -cc file, bytes without images, the Animation it plays back)."""
    from skingim.io import load_animation

    with tempfile.TemporaryDirectory(prefix="skingim-gltfpack-") as tmp:
        packed, plain = Path(tmp) / "packed.glb", Path(tmp) / "plain.glb"
        size = run_gltfpack(src, packed, **bits)
        geometry = bytes_without_images(packed)
        unpack_meshopt(packed, plain)
        return size, geometry, load_animation(plain)
