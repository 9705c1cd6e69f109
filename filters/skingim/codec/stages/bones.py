"""The bone count of the decomposition chosen by the file's size at the error bound (``bones`` 0,
"auto" on the command line).

The bytes of a file as a function of the bone count have no closed form: more bones cost more
pose bytes per frame (6 numbers a bone) and more weight bytes, and leave a smaller skinning
residual, so fewer corrections and basis bytes; where the balance lies depends on the animation and
the bound (horse_gallop at 0.3 %: 48 bones 45.3 kB, 32 and 64 bones 49 kB; elastic_cow at 0.1 %: 96
bones 11 % smaller than 48). The search therefore encodes, and the decomposition dominates the cost
(horse_gallop, 48 bones: 3.2 s of the 3.8 s static conversion, `make bench`), so:

1. quick sizes: each candidate of `LADDER` is encoded with a quick decomposition (`QUICK_ITERATIONS`
   alternations instead of 10, `QUICK_INIT_ITERATIONS` reassignment rounds per split stage instead
   of 6; the same frames and vertices), the whole pipeline after it as usual (rest package, basis,
   stream, container) into a temporary file whose size is the candidate's quick size. From the
   default count (`START`) the search walks the ladder (a discrete descent on log bones): both
   neighbours, then on in a direction while a count is not larger than the best so far by more than
   `SLACK` (the quick sizes are that noisy: horse_gallop at 0.03 %, 48 and 64 bones quick within 0.1
   %, 96 bones 3 % below 48 in full). Fitting the weights on fewer frames instead (16 of
   horse_gallop's 48, and 2048 sampled vertices) was cheaper but ranked wrongly: it favours fewer
   bones, which generalize better to the frames left out (horse_gallop at 0.3 %: 32 bones 5 % below
   48 quick, 10 % above in full); the quick decomposition here ranked horse_gallop at 0.3 % (32 / 48
   / 64 / 96 bones) and elastic_cow at 0.1 % (48 / 64 / 96 / 128) as the full one does, its files
   1-4 % larger, in 40-60 % of its time;
2. the default count is encoded with the full decomposition;
3. when the quick size of another count is smaller by more than `MIN_GAIN`, that count is encoded
   with the full decomposition too. The full over quick ratio of the default count is reported
   (``scale``): how much the quick decomposition costs (horse_gallop 0.94-0.96, elastic_cow
   0.97-1.0, but chicken_crossing 1.003-1.03: there the quick decomposition's files are smaller);
4. every file encoded meets the bound, so the smallest of them all is kept, quick or full (a full
   one, then fewer bones, on a tie).

So the file is never larger than the default count's; when a full decomposition's file is kept
(``decomposition`` "full") it is the file ``bones`` fixed at the chosen count gives, byte for byte.
The search is deterministic (every encode is).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["BoneSearch", "LADDER", "MIN_GAIN", "QUICK_INIT_ITERATIONS", "QUICK_ITERATIONS", "SLACK",
           "START", "ladder", "search_bones"]

LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)  # candidate counts, about half an octave apart
START = 48  # the default count (`EncodeSettings.bones`), where the search starts
QUICK_ITERATIONS = 3  # alternations of the quick decomposition (`DecomposeParams.iterations`)
QUICK_INIT_ITERATIONS = 2  # its reassignment rounds per split stage (`DecomposeParams.init_iterations`)
MIN_GAIN = 0.01  # share of the quick size another count must save to be encoded in full
SLACK = 0.01  # the walk goes on past counts up to this share above the best (the quick sizes' noise)


def ladder(n_vertices: int, most: int) -> tuple[int, ...]:
    """The candidate counts for a mesh of `n_vertices`: `LADDER` up to min(n, most), with that
    cap itself when it falls between two rungs (or below the first)."""
    cap = max(1, min(int(n_vertices), int(most)))
    rungs = [b for b in LADDER if b <= cap]
    between = cap < LADDER[-1] and cap not in rungs
    return tuple(rungs + ([cap] if between else []))


@dataclass
class BoneSearch:
    """What the search measured (the summary's ``bones_search``)."""

    chosen: int
    quick: dict = field(default_factory=dict)  # count -> bytes with the quick decomposition
    full: dict = field(default_factory=dict)  # count -> bytes with the full decomposition
    scale: float = 1.0  # full / quick bytes of the start count
    decomposition: str = "full"  # of the file kept: "full" or "quick"

    def to_dict(self) -> dict:
        return {"chosen": self.chosen, "decomposition": self.decomposition,
                "quick": {str(b): v for b, v in sorted(self.quick.items())},
                "full": {str(b): v for b, v in sorted(self.full.items())}, "scale": round(self.scale, 4)}


def search_bones(size: Callable[[int, bool], int], rungs: tuple[int, ...], start: int = START,
                 report=None) -> BoneSearch:
    """Choose the bone count among `rungs` (increasing).

    Parameters
    ----------
    size : size(b, quick) -> bytes of the file with b bones, quick or full decomposition (the caller
        keeps the full files so that the chosen one is not encoded again)
    rungs : the candidate counts, increasing (`ladder`)
    start : the count the search starts from and compares against with the full decomposition
        (the largest rung at most `start` when it is not one)
    report : callback report(done, total, message)

    Returns
    -------
    BoneSearch, ``chosen`` the count whose full file is the smallest of those encoded in full
    """
    rungs = tuple(sorted(set(int(b) for b in rungs)))
    i0 = max([i for i, b in enumerate(rungs) if b <= start] or [0])
    quick: dict[int, int] = {}

    def q(i: int) -> int:
        b = rungs[i]
        if b not in quick:
            if report is not None:
                report(len(quick), len(quick) + 2, f"bones {b}: quick size")
            quick[b] = int(size(b, True))
        return quick[b]

    best = i0
    q(i0)
    for step in (-1, 1):  # the neighbours, then on while the size is not above the best by SLACK
        i = i0 + step
        while 0 <= i < len(rungs) and q(i) <= (1.0 + SLACK) * quick[rungs[best]]:
            best = i if quick[rungs[i]] < quick[rungs[best]] else best
            i += step
        if best != i0:
            break
    b0 = rungs[i0]
    full = {b0: int(size(b0, False))}
    scale = full[b0] / max(quick[b0], 1)
    out = BoneSearch(b0, quick, full, scale)
    b1 = rungs[best]
    if b1 != b0 and quick[b1] < (1.0 - MIN_GAIN) * quick[b0]:
        full[b1] = int(size(b1, False))
    # the smallest file of all (every one meets the bound); on a tie full before quick, fewer bones
    files = [(v, 0, b) for b, v in full.items()] + [(v, 1, b) for b, v in quick.items()]
    _, kind, out.chosen = min(files)
    out.decomposition = ("full", "quick")[kind]
    return out
