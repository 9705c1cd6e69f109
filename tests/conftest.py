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


def headless_chromium(chromium: str, driver: str, window: str, script_timeout: float):
    """A Selenium driver of headless Chromium with software WebGL2 (SwiftShader), as the player and
    export tests run it."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-gl=angle",
              "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--window-size={window}",
              "--hide-scrollbars"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(driver), options=opts)
    drv.set_script_timeout(script_timeout)
    return drv


def rewrite_container(src, dst, replace: dict, manifest: dict | None = None) -> None:
    """Copy a container with some members (rest or segment) replaced, each by the bytes given or
    by fn(its bytes) for a callable (and optionally another manifest); the checksums and digests
    are valid, so only the members' content differs."""
    from skingim.container import ContainerReader, ContainerWriter

    def content(name: str) -> bytes:
        data = r.read(name)
        if name not in replace:
            return data
        new = replace[name]
        return new(data) if callable(new) else new

    with ContainerReader(src) as r, ContainerWriter(dst, manifest or r.manifest) as w:
        for name in r.manifest["members"]:
            w.add(name, content(name))
        for sg in r.segments:
            w.begin_segment(sg.first, sg.frames)
            for name in r.segment(sg.index):
                w.add(name, content(name), "stream")


# ------------------------------------------------------------------------------------------------
# test lanes and scheduling (Makefile: test-fast, test, test-all)

# Modules whose tests encode real clips (several per test or per fixture), drive Chromium, Blender,
# node or MeshLab, or fuzz for a time budget: marker "heavy", which `make test-fast` leaves out. The
# default suite (`make test`) runs them; `make test-all` runs the slow tests too.
HEAVY_MODULES = {
    "test_player", "test_export", "test_plugin", "test_fuzz", "test_gim", "test_safety",
    "test_metric_regression", "test_encode_cli", "test_readers", "test_memory", "test_golden",
    "test_basis", "test_decompose", "test_batch", "test_determinism", "test_newcomer", "test_codec",
    "test_rest_vertices", "test_poses", "test_vertex_fit", "test_surface", "test_segments",
    "test_trailing_bytes", "test_reliability", "test_vertex_order", "test_gim_bound", "test_readme",
    "test_bones_auto",
}

# The longest modules first (seconds of one serial run on 2 cores, ~2x CI's), so that pytest-xdist
# (`--dist loadscope --no-loadscope-reorder`: a module stays on one worker, its module fixtures are
# computed once) starts them at once and the short ones fill in around them; the rest keep their order.
LONGEST_FIRST = ["test_player", "test_fuzz", "test_gim", "test_export", "test_safety",
                 "test_metric_regression", "test_encode_cli", "test_readers", "test_memory",
                 "test_golden", "test_basis", "test_decompose", "test_batch"]


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    for item in items:
        if item.path.stem in HEAVY_MODULES:
            item.add_marker(pytest.mark.heavy)
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: file order kept
