"""Bytes and error of the ``poses`` member, per pose coding (`skingim.codec.poses`).

Each dataset's skeleton is fitted with the codec defaults (SSDR decomposition, default bones) and
its poses are taken segment by segment as the encoder takes them (`SkeletonStage.poses` over
`frame_blocks` of `segment_seconds`, translations of the weighted bone centers), on the pose bits
the encoder uses on the vertices at the given correction threshold (`vertex_bits`). Every segment
is coded in each mode; per dataset and mode one JSON line: the member bytes summed over the
segments, bits per bone per frame, and the quantization error of the decoded poses against the
fitted ones: the largest and rms rotation error (spectral norm of R_dec - R, the displacement of a
point at unit distance from the bone center) and the largest error of the moved bone centers.

Usage: python evaluation/bench_poses.py [--datasets horse_gallop elastic_cow] [--target-error 0.3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "filters"))
from skingim.datasets import datasets_dir  # noqa: E402

DATASETS = datasets_dir()
MODES = ("quat16", "rotvec")


def run(name: str, target_error: float) -> list[dict]:
    from skingim.codec.poses import decode_poses, encode_poses
    from skingim.codec.settings import EncodeSettings
    from skingim.codec.stages.skeleton import skeleton_stage
    from skingim.codec.stages.stream import bone_centers
    from skingim.io import load_animation
    from skingim.io.frames import frame_blocks
    from skingim.progress import null_progress

    anim = load_animation(DATASETS / name / "anim.npz")
    s = EncodeSettings(target_error=target_error).validate()
    sk = skeleton_stage(anim, s, null_progress)
    c = bone_centers(sk.skel.W, np.asarray(anim.rest_pose, dtype=np.float64))
    bits = s.resolved_pose_bits(True)
    fps = float(anim.fps) if anim.fps and anim.fps > 0 else 30.0
    acc = {m: {"bytes": 0, "rot_max": 0.0, "rot_sq": 0.0, "center_max": 0.0, "n": 0} for m in MODES}
    segments = 0
    for a, P in frame_blocks(anim.P, s.segment_frames(fps, anim.n_frames)):
        R, T = sk.poses(a, P)
        segments += 1
        for mode in MODES:
            payload, header = encode_poses(R, T, mode=mode, bits=bits, centers=c)
            R2, T2, _ = decode_poses(payload, header)
            rot = np.linalg.norm(R2 - R, ord=2, axis=(-2, -1))
            moved = np.einsum("kjab,jb->kja", R, c) + T
            moved2 = np.einsum("kjab,jb->kja", R2, c) + T2
            m = acc[mode]
            m["bytes"] += len(payload)
            m["rot_max"] = max(m["rot_max"], float(rot.max()))
            m["rot_sq"] += float(np.sum(rot ** 2))
            m["n"] += rot.size
            m["center_max"] = max(m["center_max"], float(np.linalg.norm(moved2 - moved, axis=-1).max()))
    diag = float(np.linalg.norm(np.ptp(anim.P.reshape(-1, 3), axis=0)))
    out = []
    for mode in MODES:
        m = acc[mode]
        out.append({"dataset": name, "mode": mode, "bits": bits, "frames": anim.n_frames,
                    "bones": int(sk.skel.W.shape[1]), "segments": segments, "bytes": m["bytes"],
                    "bits_per_bone_frame": 8 * m["bytes"] / m["n"], "rot_err_max": m["rot_max"],
                    "rot_err_rms": (m["rot_sq"] / m["n"]) ** 0.5,
                    "center_err_max_pct": 100 * m["center_max"] / diag})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+",
                    default=["chicken_crossing", "elastic_cow", "horse_gallop", "horse_collapse"])
    ap.add_argument("--target-error", type=float, default=0.3)
    args = ap.parse_args(argv)
    for name in args.datasets:
        for row in run(name, args.target_error):
            sys.stdout.write(json.dumps(row) + "\n")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
