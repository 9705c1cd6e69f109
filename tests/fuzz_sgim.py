"""Property-based fuzzer of the `.sgim` reader and decoder (hypothesis).

Two targets, both starting from a seed corpus of small valid streams, one per DT codec and
connectivity (`build_corpus`, encoded on the fly from a 120-vertex synthetic animation):

* `check_bytes`: arbitrary byte mutations of a seed (bit flips, overwritten runs, truncation,
  insertion, a slice duplicated). The container must refuse them with a FormatError or read the
  same members; `skingim decode` must exit 0 or 2.
* `check_hostile`: containers a hostile writer produces (CRCs and digest right): manifest numbers
  replaced by extreme or ill-typed values and member bytes flipped or replaced. `skingim decode`
  must exit 0 or 2: never another exception, never a traceback, never an allocation beyond the
  budget (tracemalloc peak per example, numpy's arrays included), never a hang (deadline).

`run(seconds)` fuzzes both for a wall-clock budget (`make fuzz`, `SKINGIM_FUZZ_SECONDS`);
tests/test_fuzz.py runs it for about a minute in the default suite.
"""

from __future__ import annotations

import collections
import contextlib
import io
import json
import os
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

PEAK_BUDGET = 300 << 20  # bytes traced per example
BATCH = 10  # examples per target between two looks at the clock
EXITS: collections.Counter = collections.Counter()  # (target, exit code) -> examples
SEEDS = [("svtav1", "original"), ("svtav1", "gim"), ("ffv1", "original"), ("vp9", "gim"),
         ("x265", "original"), ("mpeg4q", "gim"), ("mpeg4", "original"), ("none", "vertices")]


def build_corpus(folder: Path) -> list[Path]:
    """Small valid streams, one per (codec, connectivity) of `SEEDS`, written into `folder`
    ("vertices": connectivity "original" with the rest package on the vertices, no video)."""
    from skingim.animation import Animation, Skeleton
    from skingim.codec.encoder import encode_animation
    from skingim.video import available_codecs

    from datasets_scripts import synthetic as S

    avail = {c for c, i in available_codecs().items() if i["available"]}
    d = S.twisting_cylinder(n_vertices=120, frames=4)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)
    out = []
    for codec, conn in SEEDS:
        if codec not in avail and conn != "vertices":
            continue
        p = folder / f"seed_{codec}_{conn}.sgim"
        if not p.exists():
            with contextlib.redirect_stderr(io.StringIO()):
                if conn == "vertices":
                    encode_animation(anim, p, skinning="orcs", connectivity="original",
                                     rest_domain="vertices")
                else:
                    encode_animation(anim, p, width=32, skinning="orcs", codec=codec, dt=True,
                                     connectivity=conn)
        out.append(p)
    return out


def _decode_exit(path: Path, work: Path, target: str) -> int:
    """`skingim decode path -o work/out.npz` in process: its exit code (stderr swallowed)."""
    from skingim.cli import main

    out = work / "out.npz"
    if out.exists():
        out.unlink()
    tracemalloc.reset_peak()
    with contextlib.redirect_stderr(io.StringIO()) as err, contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # a warning would be a second stderr line, every time
        # hidden by Python's default filters (the CLI never prints them); skingim.codec.decoder.Decoder
        # does not close its reader when its constructor raises: a merge follow-up
        warnings.filterwarnings("ignore", category=ResourceWarning)
        code = main(["decode", str(path), "-o", str(out), "--force"])
    assert not caught, [str(w.message) for w in caught]
    EXITS[(target, code)] += 1
    peak = tracemalloc.get_traced_memory()[1]
    assert peak < PEAK_BUDGET, f"decode traced {peak >> 20} MB"
    assert code in (0, 2), code
    if code == 2:
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0], lines
    return code


# ------------------------------------------------------------------------------------------------
# byte mutations

mutation = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 1 << 30), st.integers(0, 7)),
    st.tuples(st.just("overwrite"), st.integers(0, 1 << 30), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("truncate"), st.integers(0, 1 << 30)),
    st.tuples(st.just("insert"), st.integers(0, 1 << 30), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("duplicate"), st.integers(0, 1 << 30), st.integers(1, 64)),
)


def mutate(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for op in ops:
        if not b:
            break
        i = op[1] % len(b)
        if op[0] == "flip":
            b[i] ^= 1 << op[2]
        elif op[0] == "overwrite":
            b[i:i + len(op[2])] = op[2]
        elif op[0] == "truncate":
            del b[i:]
        elif op[0] == "insert":
            b[i:i] = op[2]
        else:
            b[i:i] = b[i:i + op[2]]
    return bytes(b)


def check_bytes(seed: Path, ops, work: Path) -> None:
    from skingim.container import ContainerReader
    from skingim.errors import FormatError

    data = seed.read_bytes()
    bad = mutate(data, ops)
    p = work / "m.sgim"
    p.write_bytes(bad)
    try:
        with ContainerReader(p) as r:
            r.verify()  # every segment, and a complete file
            got = {n: r.read(n) for n in r.names()}
    except FormatError:
        got = None
    if got is not None and bad != data:  # accepted: only if the change hit no byte at all
        with ContainerReader(seed) as r:
            r.verify()
            assert got == {n: r.read(n) for n in r.names()}
    _decode_exit(p, work, "bytes")


# ------------------------------------------------------------------------------------------------
# hostile writers

_NUMBERS = st.one_of(st.integers(-3, 3), st.integers(-(1 << 40), 1 << 40), st.sampled_from(
    [0, 1, 2**31 - 1, 2**31, 2**32, 2**63 - 1, 10**9, 4096, 4097, -1]),
    st.floats(allow_nan=False, allow_infinity=False), st.none(), st.text(max_size=3), st.booleans())


def _number_paths(obj, prefix=()):
    """Paths of every int / float in a JSON value (member names and codec strings excluded)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _number_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _number_paths(v, prefix + (i,))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield prefix


def _set(obj, path, value):
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value


member_edit = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 1 << 30), st.integers(0, 7)),
    st.tuples(st.just("replace"), st.binary(max_size=64)),
    st.tuples(st.just("truncate"), st.integers(0, 1 << 30)),
)


def check_hostile(seed: Path, manifest_edits, member_edits, work: Path) -> None:
    from skingim.container import ContainerReader, ContainerWriter

    with ContainerReader(seed) as r:
        r.verify()
        m = json.loads(json.dumps(r.manifest))
        members = {n: (r.read(n), r.section(n)) for n in r.names()}
        names = r.names()  # file order: rest members before stream members
        segments = [(sg.first, sg.frames, r.segment(sg.index)) for sg in r.segments]
    paths = sorted(_number_paths(m), key=str)
    for idx, value in manifest_edits:
        if paths:
            _set(m, paths[idx % len(paths)], value)
    for idx, edit in member_edits:
        name = names[idx % len(names)]
        data, sec = members[name]
        if edit[0] == "flip" and data:
            b = bytearray(data)
            b[edit[1] % len(b)] ^= 1 << edit[2]
            data = bytes(b)
        elif edit[0] == "replace":
            data = edit[1]
        elif edit[0] == "truncate" and data:
            data = data[: edit[1] % len(data)]
        members[name] = (data, sec)
    p = work / "h.sgim"
    try:
        with ContainerWriter(p, m) as w:
            for name in names:
                if members[name][1] == "rest":
                    w.add(name, members[name][0])
            for first, frames, seg_names in segments:
                w.begin_segment(first, frames)
                for name in seg_names:
                    w.add(name, members[name][0], section="stream")
    except ValueError:  # e.g. a float that JSON cannot hold: the writer refuses, nothing to read
        return
    _decode_exit(p, work, "hostile")


# ------------------------------------------------------------------------------------------------
# driver


def make_tests(corpus: list[Path], work: Path, examples: int, deadline_ms: int = 20_000):
    """The two hypothesis tests over `corpus`, each running `examples` examples per call."""
    cfg = settings(max_examples=examples, deadline=deadline_ms, database=None, derandomize=False,
                   suppress_health_check=list(HealthCheck), print_blob=True)

    @cfg
    @given(seed=st.sampled_from(corpus), ops=st.lists(mutation, min_size=1, max_size=4))
    def fuzz_bytes(seed, ops):
        check_bytes(seed, ops, work)

    @cfg
    @given(seed=st.sampled_from(corpus),
           manifest_edits=st.lists(st.tuples(st.integers(0, 1 << 16), _NUMBERS), max_size=3),
           member_edits=st.lists(st.tuples(st.integers(0, 64), member_edit), max_size=2))
    def fuzz_hostile(seed, manifest_edits, member_edits):
        check_hostile(seed, manifest_edits, member_edits, work)

    return fuzz_bytes, fuzz_hostile


def run(seconds: float, corpus_dir: Path | None = None, log=None) -> dict:
    """Fuzz both targets for about `seconds` of wall time; returns the examples run per target and
    the decode exit codes seen (e.g. "hostile_exit_2": files refused with one line).

    Raises (hypothesis's falsifying example printed) on the first property that fails.
    """
    with tempfile.TemporaryDirectory(prefix="skingim-fuzz-") as tmp:
        tmp = Path(tmp)
        corpus = build_corpus(corpus_dir or tmp)  # untraced: tracemalloc slows the encodes ~1.5x
        tracemalloc.start()
        fuzz_bytes, fuzz_hostile = make_tests(corpus, tmp, examples=BATCH)
        counts = {"bytes": 0, "hostile": 0, "seeds": len(corpus)}
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            fuzz_bytes()
            counts["bytes"] += BATCH
            fuzz_hostile()
            counts["hostile"] += BATCH
            if log is not None:
                log(f"fuzz: {counts['bytes']} byte mutations, {counts['hostile']} hostile files, "
                    f"{max(0.0, t_end - time.monotonic()):.0f} s left")
    tracemalloc.stop()
    counts.update({f"{t}_exit_{c}": n for (t, c), n in sorted(EXITS.items())})
    return counts


if __name__ == "__main__":
    secs = float(sys.argv[1]) if len(sys.argv) > 1 else float(os.environ.get("SKINGIM_FUZZ_SECONDS", 600))
    result = run(secs, log=lambda s: print(s, file=sys.stderr))  # noqa: T201
    print(json.dumps(result))  # noqa: T201
