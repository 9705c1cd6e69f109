"""Larger versions of a shared animation by midpoint subdivision (a synthetic scaling generator).

Every triangle (a, b, c) is split into four by its edge midpoints: (a, ab, ca), (ab, b, bc),
(ca, bc, c), (ab, bc, ca). A new vertex is the midpoint of its edge in every frame, so the motion
is the same animation on a mesh with about four times the vertices per level (horse_gallop:
8,431 -> 33,703 -> 134,776 vertices); the shape does not change (the new vertices lie on the
old faces), only the sampling does. Vertex ids keep the originals first, then one per edge in
the order of the sorted unique edges; faces are orientation-preserving.

Usage as a script::

    python datasets_scripts/subdivide.py ../shared/datasets/horse_gallop/anim.npz -o big.npz \
        [--levels 2] [--frames 12]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

__all__ = ["midpoint_subdivide", "subdivide_animation"]


def midpoint_subdivide(P: np.ndarray, F: np.ndarray, levels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint (1-to-4) subdivision applied `levels` times to every frame.

    Parameters
    ----------
    P : (k,n,3) or (n,3) float vertex positions (every frame)
    F : (m,3) int triangles
    levels : subdivision steps, >= 0

    Returns
    -------
    P' : (k,n',3) (or (n',3)) same dtype as P, n' = n + edges at each level; the first n rows
        are P
    F' : (4^levels m, 3) int64
    """
    P = np.asarray(P)
    F = np.asarray(F, dtype=np.int64)
    if levels < 0:
        raise ValueError(f"midpoint_subdivide: levels must be >= 0, got {levels}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"midpoint_subdivide: faces must be (m,3), got {F.shape}")
    single = P.ndim == 2
    if single:
        P = P[None]
    if P.ndim != 3 or P.shape[2] != 3:
        raise ValueError(f"midpoint_subdivide: frames must be (k,n,3), got {P.shape}")
    for _ in range(int(levels)):
        n = P.shape[1]
        half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # (3m,2) ab, bc, ca
        E, inv = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
        mid = n + inv.reshape(3, -1).T  # (m,3) ids of the midpoints of ab, bc, ca
        # float64 sum then cast: the midpoint of two float32 values rounds once
        Pm = (0.5 * (P[:, E[:, 0]].astype(np.float64) + P[:, E[:, 1]])).astype(P.dtype)
        P = np.concatenate([P, Pm], axis=1)
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
        F = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                            np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    return (P[0] if single else P), F


def subdivide_animation(src, levels: int = 1, frames: int | None = None) -> dict:
    """A shared-schema npz (`vertices`, `faces`, `fps`) subdivided: a dict in the same schema.

    `frames` keeps only the first that many frames (a benchmark that needs fewer)."""
    with np.load(src) as z:
        P = z["vertices"]
        F = z["faces"]
        fps = float(z["fps"]) if "fps" in z else 30.0
    if frames is not None:
        P = P[: int(frames)]
    Ps, Fs = midpoint_subdivide(P.astype(np.float32), F, levels)
    return {"vertices": Ps.astype(np.float32), "faces": Fs.astype(np.int32), "fps": np.float64(fps)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", help="input anim.npz")
    ap.add_argument("-o", "--out", required=True, help="output .npz")
    ap.add_argument("--levels", type=int, default=1, help="subdivision steps (default 1)")
    ap.add_argument("--frames", type=int, default=None, help="keep the first N frames")
    a = ap.parse_args(argv)
    src = Path(a.src)
    if not src.exists():
        sys.stderr.write(f"{src}: file does not exist\n")
        return 2
    if a.levels < 0:
        sys.stderr.write(f"--levels must be >= 0, got {a.levels}\n")
        return 2
    try:
        data = subdivide_animation(src, a.levels, a.frames)
    except (OSError, KeyError, ValueError) as exc:
        sys.stderr.write(f"{src}: cannot read a shared-schema animation ({exc})\n")
        return 2
    out = Path(a.out)
    tmp = out.with_name("." + out.name + ".tmp.npz")
    np.savez_compressed(tmp, **data)
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
