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
