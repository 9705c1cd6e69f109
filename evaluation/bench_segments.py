"""Start-up bytes and rate cost of cutting the stream into segments (issue 12).

Each dataset is encoded with the codec defaults at several `segment_seconds` (0: one segment for
the whole animation, the reference). Per run it prints one JSON line: the bytes of the rest package
(header, manifest, rest members, rest-end and end records), of the first segment (its header
included), their sum (what a player needs before it shows the first frame), of the whole stream,
the total rate in bits per vertex per frame (bpvf, every byte of the file over the input vertex
count), and the stream's extra bytes against the one-segment reference ("rate_cost_pct"). Each
segment starts with a key frame of its DT video and restarts the temporal prediction of its poses
and corrections; that is the cost measured. The skeleton (SSDR decomposition with the default
bones) is fitted once per dataset and given to every encode, so the runs differ only in their
segmentation.

Usage: python evaluation/bench_segments.py [--datasets horse_gallop elastic_cow]
       [--seconds 0.5 1 4]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "filters"))
from skingim.datasets import datasets_dir  # noqa: E402

DATASETS = datasets_dir()


def run(name: str, seconds: list[float], tmp: Path) -> list[dict]:
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.codec.settings import EncodeSettings
    from skingim.codec.stages.skeleton import skeleton_stage
    from skingim.io import load_animation
    from skingim.progress import null_progress

    anim = load_animation(DATASETS / name / "anim.npz")
    sk = skeleton_stage(anim, EncodeSettings(), null_progress)
    rows, ref = [], None
    for sec in [0.0] + [s for s in seconds if s]:
        out = tmp / f"{name}_{sec:g}.sgim"
        summary = encode_animation(anim, out, segment_seconds=sec, skeleton=sk.skel, skinning=sk.skinning)
        with Decoder(out) as d:
            segs = d.reader.segments
            rest = d.reader.section_sizes()["rest"]
        row = {"dataset": name, "frames": anim.n_frames, "vertices": anim.n_vertices, "fps": anim.fps,
               "segment_seconds": sec if sec else None, "segments": len(segs),
               "segment_frames": segs[0].frames, "bytes_rest": rest, "bytes_first_segment": segs[0].size,
               "bytes_startup": rest + segs[0].size, "bytes_stream": summary["bytes_stream"],
               "bytes_total": summary["bytes_total"], "bpvf_total": summary["bpvf_total"],
               "dt": summary["dt"], "quality": summary["quality"]}
        if ref is None:
            ref = row
        row["rate_cost_pct"] = 100.0 * (row["bytes_stream"] / ref["bytes_stream"] - 1.0)
        row["total_cost_pct"] = 100.0 * (row["bytes_total"] / ref["bytes_total"] - 1.0)
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+", default=["horse_gallop", "elastic_cow"])
    ap.add_argument("--seconds", nargs="+", type=float, default=[0.5, 1.0, 4.0])
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="skingim-seg-") as tmp:
        for name in args.datasets:
            run(name, args.seconds, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
