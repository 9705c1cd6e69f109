"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
from skingim.datasets import datasets_dir

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def datasets() -> Path:
    """The shared datasets folder (`skingim.datasets.datasets_dir`); skip if absent."""
    path = datasets_dir()
    if not path.is_dir():
        pytest.skip(f"shared datasets not found at {path} (set SKINGIM_DATASETS)")
    return path


def rewrite_container(src, dst, replace: dict, manifest: dict | None = None) -> None:
    """Copy a container with some rest members replaced (and optionally another manifest); the
    checksums and digests are valid, so only the members' content differs."""
    from skingim.container import ContainerReader, ContainerWriter

    with ContainerReader(src) as r, ContainerWriter(dst, manifest or r.manifest) as w:
        for name in r.manifest["members"]:
            w.add(name, replace.get(name, r.read(name)))
        for sg in r.segments:
            w.begin_segment(sg.first, sg.frames)
            for name in r.segment(sg.index):
                w.add(name, r.read(name), "stream")
