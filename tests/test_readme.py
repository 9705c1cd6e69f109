"""The README's Python example runs as written (from the repository root, on the shared data) and
does what its comments say."""

from __future__ import annotations

import contextlib
import io
import os
import textwrap

import numpy as np
from skingim.datasets import REPO_ROOT


def _python_example() -> str:
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("From Python:\n", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in block.splitlines() if line.startswith("    ") or not line]
    return textwrap.dedent("\n".join(lines))


def test_the_readme_python_example_runs(datasets, tmp_path, monkeypatch):
    code = _python_example()
    assert "encode_animation" in code and "Decoder" in code
    out = tmp_path / "horse.sgim"
    code = code.replace("/tmp/horse.sgim", str(out))
    monkeypatch.chdir(REPO_ROOT)
    if not os.path.exists("../shared/datasets/horse_gallop/anim.npz"):  # datasets elsewhere: follow them
        code = code.replace("../shared/datasets", str(datasets))
    env: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        exec(compile(code, "README.md", "exec"), env)  # noqa: S102 - the README's own example
    assert out.exists()
    frames, summary = env["frames"], env["summary"]
    assert len(frames) == 48 and frames[0].shape == (8431, 3) and frames[0].dtype == np.float64
    assert 0.5 < summary["bpvf_total"] < 3.0  # horse_gallop at 0.1 %: about 1.4 bpvf
    assert printed.getvalue().split()[0] == repr(summary["bpvf_total"])
