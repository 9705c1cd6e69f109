"""Frame sources: the frames of an animation read on demand, so a long input is not held in memory.

`FrameSource` is what `Animation.P` holds when `load_animation(..., lazy=True)` reads a `.npz` or
a folder of OBJ/PLY frames: indexing it (an int, a slice, an array of frame indices) reads those
frames as float64 arrays, `blocks` reads consecutive runs of frames, `bounds` the per-frame
bounding boxes in one pass. The encoder touches the frames only through these, so its memory
follows the block size, not the frame count.

* `NpyFrames`: the ``vertices`` member of an npz. A stored (uncompressed) member is read in place
  by offset; a deflated one is first inflated, in one streaming pass, into an unlinked temporary
  file and read from there. Frames are read with positioned reads into fresh buffers rather than a
  memory map, so pages already used do not stay mapped into the process (a map's pages count as
  the process's resident memory until it is closed).
* `FileFrames`: one mesh file per frame, parsed when the frame is read and checked against the
  first frame (vertex count, faces, finite coordinates) with the same one-line errors as
  `skingim.io.validate_frames`.

`frame_bounds` and `frame_blocks` accept either a FrameSource or an ndarray.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator

import numpy as np

from skingim.errors import FormatError, SkingimError

__all__ = ["FrameSource", "NpyFrames", "FileFrames", "frame_bounds", "frame_blocks", "npz_frames"]

BLOCK = 64  # frames per read in the whole-animation passes (bounds, materialization)


class FrameSource:
    """k frames of n vertices, (k,n,3) float64, read on demand (subclasses implement `_read`)."""

    ndim = 3
    dtype = np.dtype(np.float64)

    def __init__(self, k: int, n: int):
        self.shape = (int(k), int(n), 3)
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return self.shape[0]

    def _read(self, a: int, b: int) -> np.ndarray:
        """Frames a..b-1, (b-a,n,3) float64 (0 <= a < b <= k)."""
        raise NotImplementedError

    def __getitem__(self, key):
        rest = ()
        if isinstance(key, tuple):
            key, rest = key[0], key[1:]
        k = self.shape[0]
        if isinstance(key, int | np.integer):
            f = int(key) + (k if key < 0 else 0)
            if not 0 <= f < k:
                raise IndexError(f"frame {int(key)} out of range for {k} frames")
            out = self._read(f, f + 1)[0]
        elif isinstance(key, slice):
            a, b, step = key.indices(k)
            if step == 1:
                out = self._read(a, b) if b > a else np.empty((0,) + self.shape[1:])
            else:
                out = self[np.arange(a, b, step)]
        else:
            idx = np.asarray(key)
            if idx.dtype == bool:
                idx = np.flatnonzero(idx)
            idx = idx.astype(np.int64).ravel()
            idx = np.where(idx < 0, idx + k, idx)
            if len(idx) and (idx.min() < 0 or idx.max() >= k):
                raise IndexError(f"frame index out of range for {k} frames")
            out = np.empty((len(idx),) + self.shape[1:])
            for i, f in enumerate(idx):  # over the requested frames (a handful of samples)
                out[i] = self._read(int(f), int(f) + 1)[0]
            out = out.reshape(np.shape(key) + self.shape[1:]) if np.ndim(key) > 1 else out
        return out[rest] if rest else out

    def __iter__(self) -> Iterator[np.ndarray]:
        for _, block in self.blocks(BLOCK):
            yield from block

    def blocks(self, size: int, a: int = 0, b: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """(first, (f,n,3) frames) of consecutive runs of `size` frames over [a, b)."""
        b = self.shape[0] if b is None else b
        for s in range(a, b, max(1, int(size))):
            yield s, self._read(s, min(b, s + size))

    def __array__(self, dtype=None, copy=None):
        """Every frame at once: for the consumers that need them (not the encoder)."""
        out = np.empty(self.shape)
        for a, block in self.blocks(BLOCK):
            out[a:a + len(block)] = block
        return out if dtype is None else out.astype(dtype)

    def astype(self, dtype, copy=True):
        return np.asarray(self, dtype=dtype)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(k,3) per-frame minima and maxima, read once and kept."""
        if self._bounds is None:
            lo = np.empty((self.shape[0], 3))
            hi = np.empty((self.shape[0], 3))
            for a, block in self.blocks(BLOCK):
                lo[a:a + len(block)] = block.min(axis=1)
                hi[a:a + len(block)] = block.max(axis=1)
            self._bounds = (lo, hi)
        return self._bounds


def frame_bounds(P) -> tuple[np.ndarray, np.ndarray]:
    """(k,3) per-frame minima and maxima of an ndarray (k,n,3) or a FrameSource."""
    if isinstance(P, FrameSource):
        return P.bounds()
    P = np.asarray(P)
    return P.min(axis=1).astype(np.float64), P.max(axis=1).astype(np.float64)


def frame_blocks(P, size: int, a: int = 0, b: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """(first, (f,n,3) float64 frames) of runs of `size` frames of an ndarray or a FrameSource."""
    if isinstance(P, FrameSource):
        yield from P.blocks(size, a, b)
        return
    b = len(P) if b is None else b
    for s in range(a, b, max(1, int(size))):
        yield s, np.asarray(P[s:min(b, s + size)], dtype=np.float64)


def _check_finite(block: np.ndarray, where: Callable[[int], str], first: int) -> None:
    bad = ~np.isfinite(block).all(axis=2)
    if bad.any():
        f, i = np.argwhere(bad)[0]
        raise SkingimError(f"{where(first + int(f))}: vertex {int(i)} has a NaN or infinite coordinate "
                           f"({int(bad[f].sum())} such vertices)")


class NpyFrames(FrameSource):
    """Frames of a C-ordered (k,n,3) float array at byte `offset` of an open binary file."""

    def __init__(self, fh, offset: int, shape: tuple, dtype, where: str, keep=None):
        super().__init__(shape[0], shape[1])
        self._fh, self._offset, self._dtype = fh, int(offset), np.dtype(dtype)
        self._frame_bytes = int(shape[1]) * 3 * self._dtype.itemsize
        self._where = where
        self._keep = keep  # an object whose lifetime the file's follows (the temporary file)

    def _read(self, a: int, b: int) -> np.ndarray:
        nbytes = (b - a) * self._frame_bytes
        data = os.pread(self._fh.fileno(), nbytes, self._offset + a * self._frame_bytes)
        if len(data) != nbytes:
            f = a + len(data) // self._frame_bytes
            raise FormatError(f"{self._where}: truncated vertices array (frame {f})")
        block = np.frombuffer(data, dtype=self._dtype).reshape(b - a, self.shape[1], 3).astype(np.float64)
        _check_finite(block, lambda f: f"{self._where} (frame {f})", a)
        return block


def _member_offset(fh, info: zipfile.ZipInfo) -> int:
    """Byte offset of a stored zip member's data: after its local header, name and extra field."""
    head = os.pread(fh.fileno(), 30, info.header_offset)
    if len(head) != 30 or head[:4] != b"PK\x03\x04":
        raise FormatError("bad local header")
    name_len = int.from_bytes(head[26:28], "little")
    extra_len = int.from_bytes(head[28:30], "little")
    return info.header_offset + 30 + name_len + extra_len


def npz_frames(path) -> NpyFrames:
    """The ``vertices`` member of an npz as frames read on demand (FormatError when it is not a
    little- or big-endian float (k,n,3) array in C order)."""
    path = os.fspath(path)
    fh = open(path, "rb")  # noqa: SIM115 - owned by the returned source
    keep = None
    try:
        with zipfile.ZipFile(fh) as z:
            info = z.getinfo("vertices.npy")
            if info.compress_type == zipfile.ZIP_STORED:
                data_fh, start = fh, _member_offset(fh, info)
            else:  # inflate once into an unlinked temporary file
                keep = tempfile.TemporaryFile(prefix="skingim-frames-")  # noqa: SIM115
                with z.open(info) as m:
                    shutil.copyfileobj(m, keep, 1 << 22)
                keep.flush()
                data_fh, start = keep, 0
        data_fh.seek(start)
        version = np.lib.format.read_magic(data_fh)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, fortran, dtype = read_header(data_fh)
        header_end = data_fh.tell()
    except (KeyError, OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        fh.close()
        if keep is not None:
            keep.close()
        raise FormatError(f"{path}: unreadable npz vertices ({exc})") from None
    if fortran or dtype.kind != "f" or len(shape) != 3 or shape[-1] != 3:
        fh.close()
        raise FormatError(f"{path}: vertices has shape {shape} dtype {dtype}, expected (frames, n, 3) "
                          "floats in C order")
    if data_fh is keep:
        fh.close()
    return NpyFrames(data_fh, header_end, shape, dtype, path, keep=(fh, keep))


class FileFrames(FrameSource):
    """One mesh file per frame, parsed when read and checked against the first frame's mesh.

    `parse(i)` returns (V, F) of frame i; `label(i)` names its file in the messages."""

    def __init__(self, count: int, parse: Callable[[int], tuple], label: Callable[[int], str],
                 V0: np.ndarray, F0: np.ndarray):
        super().__init__(count, len(V0))
        self._parse, self._label, self._F0 = parse, label, F0

    def _read(self, a: int, b: int) -> np.ndarray:
        out = np.empty((b - a,) + self.shape[1:])
        n = self.shape[1]
        for i in range(a, b):
            V, F = self._parse(i)
            where = self._label(i)
            if len(V) != n:
                raise SkingimError(f"{where}: {len(V)} vertices, but {self._label(0)} has {n}")
            if F.shape != self._F0.shape or not np.array_equal(F, self._F0):
                if len(F) != len(self._F0):
                    raise SkingimError(f"{where}: {len(F)} faces, but {self._label(0)} has {len(self._F0)}")
                bad = int(np.argmax((F != self._F0).any(axis=1)))
                raise SkingimError(f"{where}: face {bad} is {F[bad].tolist()}, but {self._F0[bad].tolist()} "
                                   f"in {self._label(0)} (the faces must be the same in every frame)")
            out[i - a] = V
        _check_finite(out, self._label, a)
        return out
