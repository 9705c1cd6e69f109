"""Byte-level building blocks of the stream members: zigzag, byte planes, lzma.

Integer residuals are zigzag-mapped to unsigned integers (0, -1, 1, -2, ... -> 0, 1, 2, 3, ...) and
split into byte planes, most significant first: small residuals leave the high planes almost all
zero, which lzma then codes in a few bytes. Every lzma member goes through `pack` / `unpack`, so a
corrupt, truncated or oversized member always ends in one `FormatError` naming it.
"""

from __future__ import annotations

import lzma
import zlib

import numpy as np

from skingim.errors import FormatError

__all__ = ["LZMA_PRESET", "portable", "pack", "pack_symbols", "unpack", "bounded_decompress", "zigzag",
           "unzigzag", "byte_planes", "from_byte_planes"]

LZMA_PRESET = 9 | lzma.PRESET_EXTREME
_CHUNK = 1 << 20  # bounded_decompress(keep=False) expands in pieces of this size
_UNBOUNDED = 1 << 62  # unpack without a bound


def portable(x) -> list[float] | float:
    """`x` (a float or an array) as the shortest decimals that round-trip through float32.

    Floats that the encoder writes into a header or the manifest (ranges, scales) come from float64
    arithmetic whose last bits depend on the BLAS kernel (the CPU) and on its thread count; rounded
    to float32 they are the same on every machine unless a value falls within a few float64 ulps of
    a float32 rounding boundary (about 1 in 10^8). The encoder then quantizes with the rounded
    values, which the decoder reads back exactly (9 significant digits at most in the JSON).
    """
    a = np.asarray(x, dtype=np.float64)
    out = [float(str(v)) for v in a.astype(np.float32).ravel()]
    return out[0] if a.ndim == 0 else np.reshape(out, a.shape).tolist()


def pack(data: bytes, preset: int = LZMA_PRESET) -> bytes:
    """lzma (xz container, preset 9 extreme unless told) of `data`."""
    return lzma.compress(data, preset=preset)


def pack_symbols(data: bytes, preset: int = LZMA_PRESET) -> bytes:
    """`pack` with lzma's literal context cut to the previous byte's top bit and no position bits
    (lc=1, lp=0, pb=0): for streams of small per-vertex symbols, whose bytes predict their
    neighbours little; `unpack` reads it like any other (the properties are in the stream)."""
    return lzma.compress(data, format=lzma.FORMAT_XZ, filters=[
        {"id": lzma.FILTER_LZMA2, "preset": preset, "lc": 1, "lp": 0, "pb": 0}])


def unpack(data: bytes, what: str, max_size: int | None = None) -> bytes:
    """Inverse of `pack`: at most `max_size` bytes (`bounded_decompress`, lzma); raises FormatError
    naming `what` when the data is corrupt, truncated, or would expand beyond its declared shape.
    Every member decoder gives `max_size`; None (no bound) is for tests and tools."""
    return bounded_decompress(data, _UNBOUNDED if max_size is None else int(max_size), what)


def bounded_decompress(data: bytes, max_size: int, what: str, method: str = "lzma",
                       keep: bool = True, exact: bool = False) -> bytes:
    """Decompress `data` (one lzma / xz stream, or zlib) to at most `max_size` bytes.

    The one bounded decompressor of the package (the member decoders through `unpack`, the poses'
    zlib streams, `skingim.limits.preflight`). Raises FormatError when the data is corrupt, when its
    output would exceed `max_size` (the decompressor stops at max_size + 1 bytes, so a bomb costs no
    more), when it is shorter than `max_size` with exact=True, or when bytes follow the end of the
    stream (concatenated streams are refused: `lzma.decompress` would expand them all). keep=False
    expands in 1 MiB pieces and discards them (checks only); keep=True expands in one call (peak
    memory: the output).
    """
    if method == "lzma":
        d = lzma.LZMADecompressor()
        errors: tuple = (lzma.LZMAError,)
    elif method == "zlib":
        d = zlib.decompressobj()
        errors = (zlib.error,)
    else:
        raise FormatError(f"{what}: unknown compression {method!r}")
    step = max_size + 1 if keep else min(_CHUNK, max_size + 1)
    out, total = [], 0
    try:
        buf = d.decompress(bytes(data), step)
        while True:
            total += len(buf)
            if total > max_size:
                break
            if keep:
                out.append(buf)
            if d.eof:
                break
            if method == "lzma":  # lzma keeps its unread input inside
                if not buf and d.needs_input:
                    break
                more = b""
            else:  # zlib hands the unread input back
                if not d.unconsumed_tail:
                    break
                more = d.unconsumed_tail
            buf = d.decompress(more, min(step, max_size + 1 - total))
    except errors as exc:
        raise FormatError(f"{what} is corrupt: {exc}") from None
    if total > max_size:
        raise FormatError(f"{what} decompresses to more than the {max_size} bytes its declared shape "
                          "allows (corrupt or hostile)")
    if not d.eof:
        raise FormatError(f"{what} is corrupt: compressed data ends early")
    if exact and total != max_size:
        raise FormatError(f"{what} holds {total} bytes, its declared shape {max_size}")
    if d.unused_data:
        raise FormatError(f"{what} is corrupt: {len(d.unused_data)} bytes after the compressed data")
    return b"".join(out) if keep else b""


def zigzag(x: np.ndarray) -> np.ndarray:
    """Signed integers -> uint64 (0, -1, 1, -2 ... -> 0, 1, 2, 3 ...)."""
    x = np.asarray(x, dtype=np.int64)
    return np.where(x >= 0, 2 * x, -2 * x - 1).astype(np.uint64)


def unzigzag(z: np.ndarray) -> np.ndarray:
    """Inverse of `zigzag` (int64)."""
    z = z.astype(np.int64)
    return np.where(z & 1, -((z + 1) >> 1), z >> 1)


def byte_planes(z: np.ndarray) -> bytes:
    """(c, p) uint64 (< 2^32) -> 4 byte planes per channel, most significant first."""
    z = z.astype(np.uint64)
    return b"".join(((z >> np.uint64(8 * s)) & np.uint64(0xFF)).astype(np.uint8).tobytes()
                    for s in (3, 2, 1, 0))


def from_byte_planes(data: bytes, c: int, p: int, what: str = "texture residuals") -> np.ndarray:
    """Inverse of `byte_planes`: (c, p) uint64."""
    a = np.frombuffer(data, dtype=np.uint8)
    if a.size != 4 * c * p:
        raise FormatError(f"{what} hold {a.size} bytes, expected {4 * c * p}")
    a = a.reshape(4, c, p).astype(np.uint64)
    return (a[0] << np.uint64(24)) | (a[1] << np.uint64(16)) | (a[2] << np.uint64(8)) | a[3]
