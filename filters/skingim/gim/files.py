"""The geometry image's files: PNG images (OpenImageIO) and the main file's packed integer tables."""

from __future__ import annotations

import base64
import json
import os
import tempfile
import zlib
from pathlib import Path

import numpy as np

from skingim.errors import FormatError, SkingimError

__all__ = ["pack_ints", "unpack_ints", "atomic_write", "encode_png", "decode_png", "write_png", "read_png",
           "read_json"]


def pack_ints(a: np.ndarray) -> str:
    """int array -> base64 of zlib-compressed little-endian int32 deltas."""
    a = np.asarray(a, dtype=np.int64).ravel()
    d = np.diff(a, prepend=0).astype("<i4")
    return base64.b64encode(zlib.compress(d.tobytes(), 9)).decode("ascii")


def unpack_ints(s: str) -> np.ndarray:
    d = np.frombuffer(zlib.decompress(base64.b64decode(s)), dtype="<i4")
    return np.cumsum(d.astype(np.int64))


def atomic_write(path: Path, data: bytes) -> int:
    from skingim.outputs import temp_prefix  # a name `outputs.sweep` recognises after a SIGKILL

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path.name), suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return len(data)


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of an (H,W,C) uint8/uint16 image (OpenImageIO, maximum zlib compression)."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.png"
        write_png_direct(p, img)
        return p.read_bytes()


def decode_png(data: bytes, what: str = "image") -> np.ndarray:
    """Inverse of `encode_png`."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.png"
        p.write_bytes(data)
        return read_png(p, what)


def write_png_direct(path: Path, img: np.ndarray) -> None:
    import OpenImageIO as oiio

    img = np.ascontiguousarray(img if img.ndim == 3 else img[..., None])
    fmt = oiio.UINT16 if img.dtype == np.uint16 else oiio.UINT8
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], img.shape[2], fmt)
    spec.attribute("png:compressionLevel", 9)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise SkingimError(f"{path}: cannot write PNG: {oiio.geterror()}")
    ok = out.write_image(img)
    out.close()
    if not ok:
        raise SkingimError(f"{path}: cannot write PNG")


def write_png(path: Path, img: np.ndarray) -> int:
    return atomic_write(path, encode_png(img))


def read_png(path: Path, what: str | None = None) -> np.ndarray:
    import OpenImageIO as oiio

    name = what or str(path)
    if not Path(path).exists() and what is None:
        raise FormatError(f"{path}: file is missing")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise FormatError(f"{name}: cannot read PNG ({oiio.geterror().strip()})")
    spec = inp.spec()
    fmt = oiio.UINT16 if spec.format == oiio.TypeDesc("uint16") else oiio.UINT8
    pixels = inp.read_image(0, 0, 0, spec.nchannels, fmt)
    inp.close()
    if pixels is None or not isinstance(pixels, np.ndarray):
        raise FormatError(f"{name}: truncated or corrupted PNG")
    return pixels.reshape(spec.height, spec.width, spec.nchannels)


def read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FormatError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{path}: not a valid JSON main file ({exc})") from None


# --------------------------------------------------------------------------------------------------
