"""Helpers shared by the dataset scripts: paths, hashing, the npz schema, downloads (internet only)."""

from __future__ import annotations

import hashlib
import json
import urllib.request
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
MANIFEST = HERE / "manifest.json"


def shared_root() -> Path:
    """The shared datasets folder (`skingim.datasets.datasets_dir`: env SKINGIM_DATASETS)."""
    from skingim.datasets import datasets_dir

    return datasets_dir()


def sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def load_manifest() -> dict:
    return json.loads(MANIFEST.read_text())


def write_npz(path, P: np.ndarray, F: np.ndarray, fps: float, **extra) -> None:
    """Write the shared schema: vertices (k,n,3) float32, faces (m,3) int32, fps float64 (+ extras)."""
    np.savez_compressed(
        path,
        vertices=np.asarray(P, dtype=np.float32),
        faces=np.asarray(F, dtype=np.int32),
        fps=np.float64(fps),
        **extra,
    )


def download(url: str, dest: Path) -> Path:
    """Fetch ``url`` to ``dest``. NEEDS THE INTERNET; never called by tests."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with urllib.request.urlopen(url, timeout=60) as r, open(dest, "wb") as fh:
        while block := r.read(1 << 20):
            fh.write(block)
    return dest


def github_raw(repo: str, commit: str, path: str) -> str:
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{path}"


def github_tarball(repo: str, commit: str) -> str:
    return f"https://codeload.github.com/{repo}/tar.gz/{commit}"


def fetch_github_paths(repo: str, commit: str, paths: list[str], dest: Path) -> list[Path]:
    """Download ``repo`` at ``commit`` (codeload tarball) and extract ``paths`` (files or folders) to
    ``dest``. NEEDS THE INTERNET; never called by tests."""
    import tarfile
    import tempfile

    dest = Path(dest)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tgz = download(github_tarball(repo, commit), Path(tmp) / "repo.tar.gz")
        with tarfile.open(tgz) as tar:
            for member in tar.getmembers():
                rel = member.name.split("/", 1)[1] if "/" in member.name else ""
                wanted = any(rel == p or (p.endswith("/") and rel.startswith(p)) for p in paths)
                if member.isfile() and wanted:
                    member.name = rel
                    tar.extract(member, dest, filter="data")
                    out.append(dest / rel)
    return out


def convert_with_skingim(src, out, fps: float = 30.0) -> dict:
    """Read an original file or folder with ``skingim.io.load_animation`` and write the npz schema."""
    from skingim.io import load_animation

    anim = load_animation(src, fps=fps)
    write_npz(out, anim.P, anim.F, anim.fps)
    return {"frames": anim.P.shape[0], "vertices": anim.P.shape[1], "faces": len(anim.F)}


def dataset_cli(name: str, doc: str, convert, fetch=None, argv=None) -> int:
    """``<script> fetch DEST`` (internet) | ``<script> convert SRC OUT.npz`` | ``<script> info``."""
    import argparse

    from datasets_scripts.sources import SOURCES

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    if fetch is not None:
        f = sub.add_parser("fetch", help="download the upstream files (NEEDS THE INTERNET)")
        f.add_argument("dest", type=Path)
    c = sub.add_parser("convert", help="convert the original format to the shared npz schema")
    c.add_argument("src", type=Path)
    c.add_argument("out", type=Path)
    sub.add_parser("info", help="print where the data comes from")
    args = ap.parse_args(argv)
    if args.cmd == "fetch":
        for p in fetch(args.dest):
            print(p)
    elif args.cmd == "convert":
        print(json.dumps(convert(args.src, args.out)))
    else:
        print(json.dumps(SOURCES[name], indent=1))
    return 0
