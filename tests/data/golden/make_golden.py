"""Regenerate the golden `.sgim` files that pin the encoder's output byte for byte.

    .venv/bin/python tests/data/golden/make_golden.py          # rewrite the files
    .venv/bin/python tests/data/golden/make_golden.py --check  # re-encode and compare, exit 1 on a diff

Cases: the first 12 frames of horse_gallop and the first 30 of elastic_cow (the shared datasets'
anim.npz), each with the encoder defaults and with connectivity "gim". tests/test_golden.py
re-encodes them and asserts the bytes are identical: a refactoring of the codec must not change
its output. Rewrite the files only on a deliberate format or encoder change.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

# name -> (dataset, frames, encoder keyword arguments)
CASES = {
    "horse_gallop_12_default": ("horse_gallop", 12, {}),
    "horse_gallop_12_gim": ("horse_gallop", 12, {"connectivity": "gim"}),
    "elastic_cow_30_default": ("elastic_cow", 30, {}),
    "elastic_cow_30_gim": ("elastic_cow", 30, {"connectivity": "gim"}),
}


def load_case(datasets: Path, name: str):
    """The animation of a case: the dataset's anim.npz cut to its first frames."""
    from skingim.io import load_animation

    dataset, frames, _ = CASES[name]
    anim = load_animation(datasets / dataset / "anim.npz")
    return dataclasses.replace(anim, P=anim.P[:frames])


def encode_case(datasets: Path, name: str, out: Path) -> None:
    from skingim.encoder import encode_animation

    encode_animation(load_case(datasets, name), out, **CASES[name][2])


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE.parents[2] / "filters"))
    from skingim.datasets import datasets_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare instead of rewriting")
    ap.add_argument("cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)
    bad = 0
    for name in args.cases:
        golden = HERE / f"{name}.sgim"
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / golden.name
            encode_case(datasets_dir(), name, out)
            data = out.read_bytes()
        if args.check:
            same = golden.read_bytes() == data
            bad += not same
            sys.stdout.write(f"{name}: {'identical' if same else 'DIFFERENT'} ({len(data)} bytes)\n")
        else:
            golden.write_bytes(data)
            sys.stdout.write(f"{name}: wrote {len(data)} bytes\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
