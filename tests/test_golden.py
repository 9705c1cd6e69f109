"""The encoder's output is pinned: re-encoding the golden cases gives the committed bytes.

The files were written by tests/data/golden/make_golden.py before the codec was split into
`skingim.codec`, rewritten when the container gained its SHA-256 end record (every member and the
manifest compared equal across that change) and when the stream was cut into segments (format and
container version 3: each case is one segment; every rest member and the segment's poses, DT
video, scales and corrections compared equal to the version-2 members, the manifest differs in its
version, members list, pose header and segments entry); a refactoring that changes any byte of
any member fails here. The cheapest case
runs in the default suite, the others with ``-m slow``.
"""

from __future__ import annotations

import importlib.util

import pytest

from tests.conftest import REPO_ROOT

GOLDEN = REPO_ROOT / "tests" / "data" / "golden"
_spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
make_golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_golden)

FAST = {"elastic_cow_30_gim", "elastic_cow_30_original_gim"}
CASES = [pytest.param(name, marks=() if name in FAST else pytest.mark.slow) for name in make_golden.CASES]


@pytest.mark.parametrize("name", CASES)
def test_reencode_is_byte_identical(name, datasets, tmp_path):
    out = tmp_path / f"{name}.sgim"
    make_golden.encode_case(datasets, name, out)
    golden = (GOLDEN / f"{name}.sgim").read_bytes()
    data = out.read_bytes()
    assert len(data) == len(golden)
    assert data == golden


@pytest.mark.parametrize("name", list(make_golden.CASES))
def test_golden_files_decode_to_the_committed_frames(name):
    """Every golden file decodes to the same float32 frames (pinned by digest in frames.json) on
    every machine: the decoder's output does not depend on the BLAS kernel (docs/format.md)."""
    import json

    digests = json.loads((GOLDEN / "frames.json").read_text())
    assert make_golden.frames_digest(GOLDEN / f"{name}.sgim") == digests[name]


@pytest.mark.slow
def test_encoding_twice_gives_the_same_bytes(datasets, tmp_path):
    """The encoder is deterministic (the premise of the golden files)."""
    a, b = tmp_path / "a.sgim", tmp_path / "b.sgim"
    make_golden.encode_case(datasets, "elastic_cow_30_gim", a)
    make_golden.encode_case(datasets, "elastic_cow_30_gim", b)
    assert a.read_bytes() == b.read_bytes()
