"""Progress reporting: library code takes a `progress` callback; the CLI renders a tqdm bar on stderr."""

from __future__ import annotations

import sys
from collections.abc import Callable

# progress(done, total, message) -> None
Progress = Callable[[int, int, str], None]


def null_progress(done: int, total: int, message: str = "") -> None:
    """A progress callback that does nothing."""


class TqdmProgress:
    """A progress callback that draws a tqdm bar on stderr (used by the CLI).

    The bar is drawn only when stderr is a terminal, or with ``force=True`` (``--progress``), so
    that redirected output (``--json 2>&1 | tail -1``) holds no bar.
    """

    def __init__(self, desc: str = "", force: bool = False):
        self.desc = desc
        self.bar = None
        self.enabled = bool(force) or sys.stderr.isatty()

    def __call__(self, done: int, total: int, message: str = "") -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        if self.bar is None or self.bar.total != total:
            if self.bar is not None:
                self.bar.close()
            self.bar = tqdm(total=total, desc=self.desc, leave=False, file=sys.stderr)
        self.bar.n = done
        if message:
            self.bar.set_postfix_str(message, refresh=False)
        self.bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
