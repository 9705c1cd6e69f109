"""Where the shared mesh-animation datasets live (tests, benchmarks, `make reproduce`).

The datasets are never copied into the repository: they are read from the folder named by the
environment variable ``SKINGIM_DATASETS``, by default ``../shared/datasets`` beside the repository.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["REPO_ROOT", "datasets_dir"]

# filters/skingim/datasets.py -> the repository root (an editable install keeps this layout)
REPO_ROOT = Path(__file__).resolve().parents[2]


def datasets_dir() -> Path:
    """The shared datasets folder: env ``SKINGIM_DATASETS``, else ``<repo>/../shared/datasets``."""
    return Path(os.environ.get("SKINGIM_DATASETS", REPO_ROOT.parent / "shared" / "datasets"))
