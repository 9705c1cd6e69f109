"""Member ``seam``: the seam strip triangles and the excluded cells of the geometry image.

Layout (int32 little-endian, then lzma): the canonical strip (each triangle rotated to start at its
smallest texel index, sorted) as three planes - first-index deltas, second minus first, third minus
first - followed by the deltas of the excluded cell indices. The counts travel in the manifest
(``rest.strip_triangles``, ``rest.excluded_cells``). The member is written only when the
reconstructed mesh is the output (connectivity "gim") or the decoder recomputes the ORCS centers
over it.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError

__all__ = ["encode_seam", "decode_seam", "seam_size", "bounds"]


def encode_seam(strip: np.ndarray, excluded: np.ndarray) -> bytes:
    """strip (t,3) canonical texel triangles, excluded (e,) ascending cell indices -> bytes."""
    a = np.stack([np.diff(strip[:, 0], prepend=0), strip[:, 1] - strip[:, 0], strip[:, 2] - strip[:, 0]])
    e = np.diff(np.asarray(excluded, dtype=np.int64), prepend=0)
    return pack(a.astype("<i4").tobytes() + e.astype("<i4").tobytes())


def decode_seam(data: bytes | None, n_strip: int, n_excluded: int,
                valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode_seam` -> (strip (t,3) int64, excluded (e,) int64); `data` None (member
    absent) gives empty tables. `valid` (H*W,) bool: every strip texel must be valid."""
    if data is None:
        n_strip = n_excluded = 0
        raw = np.zeros(0, dtype="<i4")
    else:
        need = seam_size(n_strip, n_excluded)
        raw = np.frombuffer(unpack(data, "seam table", max_size=need), dtype="<i4")
    if raw.size != 3 * n_strip + n_excluded:
        raise FormatError("seam table has the wrong size")
    a = raw[: 3 * n_strip].reshape(3, n_strip).T.astype(np.int64)
    first = np.cumsum(a[:, 0])
    strip = np.stack([first, first + a[:, 1], first + a[:, 2]], axis=1)
    excluded = np.cumsum(raw[3 * n_strip:].astype(np.int64))
    if strip.size and (strip.min() < 0 or strip.max() >= valid.size or not valid[strip].all()):
        raise FormatError("seam table refers to texels that are not valid")
    return strip, excluded


def seam_size(n_strip: int, n_excluded: int) -> int:
    """Decompressed bytes of the seam member."""
    return 4 * (3 * n_strip + n_excluded)


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`)."""
    return {"seam": ("lzma", seam_size(s["strip_triangles"], s["excluded_cells"]), True)}
