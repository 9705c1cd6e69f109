"""Every member of every fuzz seed edited by a hostile writer (CRCs and digests recomputed), then
decoded: how many edits are refused, decode to the same frames, or decode silently to other frames.

Edits per member: a bit flipped at 8 offsets spread over it, cut to half its length, 4 bytes
appended, and the manifest's numbers each moved by one step. A silent change is only possible where
the format keeps no check of its own below the container's digests (which a hostile writer
recomputes): `python tests/sweep_members.py [SEED_DIR]` prints one JSON line per member and a total.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
sys.path.insert(0, str(REPO_ROOT / "tests"))


def _decode(path: Path, out: Path):
    from skingim.cli import main

    if out.exists():
        out.unlink()
    with contextlib.redirect_stderr(io.StringIO()) as err, contextlib.redirect_stdout(io.StringIO()):
        code = main(["decode", str(path), "-o", str(out), "--force"])
    lines = err.getvalue().strip().splitlines()
    assert code in (0, 2) and (code == 0 or len(lines) == 1), (code, lines)
    return np.load(out)["vertices"] if code == 0 else None


def _rewrite(src: Path, dst: Path, name: str | None, fn, manifest=None) -> None:
    from conftest import rewrite_container

    rewrite_container(src, dst, {} if name is None else {name: fn}, manifest)


def _edits(n: int):
    for i in range(8):
        off = (2 * i + 1) * n // 16
        yield f"flip@{off}", lambda d, off=off: d[:off] + bytes([d[off] ^ 0x10]) + d[off + 1:] if d else d
    yield "half", lambda d: d[: len(d) // 2]
    yield "append", lambda d: d + b"junk"


def sweep(seeds: list[Path], work: Path) -> dict:
    from fuzz_sgim import _number_paths, _set
    from skingim.container import ContainerReader

    total: Counter = Counter()
    silent = []
    for seed in seeds:
        ref = _decode(seed, work / "ref.npz")
        with ContainerReader(seed) as r:
            names = list(r.manifest["members"]) + [n for sg in r.segments for n in r.segment(sg.index)]
            sizes = {n: len(r.read(n)) for n in names}
            man = r.manifest
        per: dict[str, Counter] = {}
        for name in names:
            for label, fn in _edits(sizes[name]):
                _rewrite(seed, work / "e.sgim", name, fn)
                V = _decode(work / "e.sgim", work / "e.npz")
                kind = "refused" if V is None else "same" if np.array_equal(V, ref) else "other_frames"
                per.setdefault(name, Counter())[kind] += 1
                if kind == "other_frames":
                    silent.append((seed.name, name, label))
        for path in _number_paths(man):
            m = json.loads(json.dumps(man))
            v = m
            for k in path:
                v = v[k]
            _set(m, path, v + (1 if isinstance(v, int) else max(abs(v) * 1e-3, 1e-6)))
            try:
                _rewrite(seed, work / "e.sgim", None, None, manifest=m)
            except ValueError:
                continue
            V = _decode(work / "e.sgim", work / "e.npz")
            kind = "refused" if V is None else "same" if np.array_equal(V, ref) else "other_frames"
            per.setdefault("manifest", Counter())[kind] += 1
            if kind == "other_frames":
                silent.append((seed.name, "manifest:" + ".".join(map(str, path)), "+1 step"))
        for name, c in per.items():
            print(json.dumps({"seed": seed.name, "member": name, **c}), flush=True)  # noqa: T201
            total.update(c)
    return {"total": dict(total), "silent": silent}


if __name__ == "__main__":
    import fuzz_sgim

    with tempfile.TemporaryDirectory(prefix="skingim-sweep-") as tmp:
        folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tmp)
        res = sweep(fuzz_sgim.build_corpus(folder), Path(tmp))
    print(json.dumps(res))  # noqa: T201
