"""Member ``dt_fix``: the closed-loop corrections of the texels or output vertices whose decoded
error exceeds the encoder's threshold.

A correction rounds each axis of the remaining error to a grid of ``step`` = `FIX_STEP` times the
threshold tau, which leaves at most step * sqrt(3) / 2 = 0.95 tau: the coarsest grid that keeps the
bound. Layout (int64 values, zigzag, 4 byte planes, lzma with `packing.pack_symbols`): the k
per-frame counts, then the id deltas within each frame (ids ascending), then the x, y and z values
of all corrections (three planes). With "previous-frame" prediction each value is coded against
the same id's value in the previous frame when that id was corrected there too (the errors left by
skinning drift slowly).
The manifest's ``stream.dt_fix`` holds step, threshold, domain ("texel": added before the vertex
map, "vertex": after it) and prediction.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from skingim.codec.packing import LZMA_PRESET, byte_planes, pack_symbols, unpack, unzigzag, zigzag
from skingim.errors import FormatError

__all__ = ["FIX_STEP", "encode_corrections", "Corrections", "corrections_size", "bounds"]

FIX_STEP = 1.1  # correction step / threshold: sqrt(3) / 2 * 1.1 = 0.95 of the threshold remains at most


def encode_corrections(per_frame: list, k: int, bound: int | None = None, preset: int = LZMA_PRESET) -> bytes:
    """Per-frame corrections [(ids (p,) ascending, values (p,3) int)] -> bytes. With `bound` (the id
    range) values use "previous-frame" prediction; `preset` is the lzma preset."""
    counts = np.array([len(i) for i, _ in per_frame] + [0] * (k - len(per_frame)), dtype=np.int64)
    ids = np.concatenate([np.diff(i, prepend=0) for i, _ in per_frame] + [np.zeros(0, np.int64)])
    res = []
    if bound is not None:
        prev = np.zeros((bound, 3), dtype=np.int64)
        has = np.zeros(bound, dtype=bool)
        last = np.zeros(0, dtype=np.int64)
    for i, v in per_frame:
        v = np.asarray(v, dtype=np.int64).reshape(-1, 3)
        if bound is not None:
            res.append(v - np.where(has[i][:, None], prev[i], 0))
            has[last] = False
            has[i] = True
            prev[i] = v
            last = i
        else:
            res.append(v)
    vals = np.concatenate(res + [np.zeros((0, 3), np.int64)])
    body = np.concatenate([counts, ids, vals.T.ravel()])
    return pack_symbols(byte_planes(zigzag(body)[None, :]), preset)


class Corrections:
    """The decoder of `encode_corrections`, frame by frame.

    Only the decompressed member is kept (16 bytes per correction), so the decoder's memory does
    not grow with the frame count. `frames()` yields (ids (p,), corrections (p,3) float64) in frame
    order; with "previous-frame" prediction every frame must be read in order, which `frames` does.
    """

    def __init__(self, data: bytes, k: int, nv: int, step: float, temporal: bool = False):
        raw = unpack(data, "DT corrections", max_size=corrections_size(k, nv))
        if len(raw) % 4:
            raise FormatError("DT corrections have a bad size")
        self.raw = np.frombuffer(raw, dtype=np.uint8)
        self.N = len(raw) // 4
        counts = self._values(0, k) if self.N >= k else np.zeros(0, np.int64)
        total = int(counts.sum()) if counts.size == k else -1
        if counts.size != k or counts.min(initial=0) < 0 or self.N != k + 4 * total:
            raise FormatError("DT corrections are inconsistent with the frame count")
        self.counts, self.total, self.k, self.nv = counts, total, k, nv
        self.step, self.temporal = float(step), bool(temporal)

    def _values(self, a: int, b: int) -> np.ndarray:
        """Elements a..b-1 of the zigzag body (4 byte planes of N elements, most significant first)."""
        N = self.N
        planes = [self.raw[s * N + a: s * N + b].astype(np.uint64) for s in range(4)]
        z = ((planes[0] << np.uint64(24)) | (planes[1] << np.uint64(16))
             | (planes[2] << np.uint64(8)) | planes[3])
        return unzigzag(z)

    def frames(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        k, T, nv = self.k, self.total, self.nv
        prev = np.zeros((nv, 3), dtype=np.int64) if self.temporal else None
        has = np.zeros(nv, dtype=bool) if self.temporal else None
        last = np.zeros(0, dtype=np.int64)
        pos = 0
        for c in self.counts:
            c = int(c)
            i = np.cumsum(self._values(k + pos, k + pos + c))
            if c and (i.min() < 0 or i.max() >= nv):
                raise FormatError("DT corrections refer to texels outside the image")
            base = k + T + pos
            v = np.stack([self._values(base + a * T, base + a * T + c) for a in range(3)], axis=1)
            if self.temporal:
                v = v + np.where(has[i][:, None], prev[i], 0)
                has[last] = False
                has[i] = True
                prev[i] = v
                last = i
            pos += c
            yield i, v * self.step


def corrections_size(k: int, count: int) -> int:
    """Largest decompressed bytes of k frames with at most `count` ids corrected each (k counts and
    4 values per correction)."""
    return 4 * (k + 4 * k * count)


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`) and the manifest's ``stream.dt_fix``: every output
    vertex (domain "vertex") or texel of every frame corrected."""
    fx = m.get("stream", {}).get("dt_fix")
    if not isinstance(fx, dict):
        return {}
    count = s["vertices"] if fx.get("domain") == "vertex" else s.get("texels", s["vertices"])
    return {str(fx.get("member", "dt_fix")): ("lzma", corrections_size(s["frames"], count), False)}
