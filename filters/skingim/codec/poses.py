"""Member ``poses``: quantization and compression of the per-frame bone poses.

A pose is, per frame k and bone j, a rotation R_kj and a translation T_kj (v' = R v + T).

Coding ("quat16", the default for rigid bones):

* rotations as unit quaternions (w, x, y, z), signs made temporally continuous (q_k and q_{k-1}
  have a non-negative dot product), each component quantized to a signed 16-bit integer
  round(32767 q); the decoder renormalizes. Angular error <= about 2 * sqrt(4) * 0.5 / 32767
  = 6e-5 rad, i.e. 6e-5 of the distance to the bone's origin;
* translations quantized to 16 bits over their own per-axis range [lo, hi] (stored in the
  header): error <= (hi - lo) / (2 * 65535) per axis;
* translations optionally of the bones' centers (R c + T, see `encode_poses`);
* temporal prediction: the integers of frame k are coded as the difference to frame k-1, or to the
  linear extrapolation of frames k-1 and k-2, whichever compresses better (modulo 2^16), split
  into a high-byte and a low-byte plane (smooth motion makes the high plane almost constant) and
  compressed with lzma or zlib, whichever is smaller.

`bits` (8..16, default 16 here; the encoder uses 12) sets both quantizers.

Bones whose linear part is not a rotation (scaled glTF joints) use "affine32": the 3x4 matrices as
float32 with the same temporal differencing of their bit patterns, then lzma/zlib.

`encode_poses` returns the payload and a small JSON-able header kept in the manifest;
`decode_poses` gives back exactly what the decoder will use (the encoder skins with it: closed loop).
"""

from __future__ import annotations

import zlib

import numpy as np

from skingim.codec.packing import pack, unpack
from skingim.errors import FormatError, SkingimError
from skingim.skinning.quaternion import quat_from_matrix, quat_to_matrix

__all__ = ["encode_poses", "decode_poses", "pose_error_bound"]



def _compress(planes: bytes) -> tuple[str, bytes]:
    z = zlib.compress(planes, 9)
    x = pack(planes)
    return ("lzma", x) if len(x) < len(z) else ("zlib", z)


def _decompress(method: str, data: bytes, size: int) -> bytes:
    """The delta planes of `size` bytes (longer output is refused)."""
    if method == "lzma":
        return unpack(data, "pose stream", max_size=size)
    if method != "zlib":
        raise FormatError(f"unknown pose compression {method!r}")
    try:
        dec = zlib.decompressobj()
        raw = dec.decompress(data, size)
        if not dec.eof and dec.decompress(dec.unconsumed_tail, 1):
            raise FormatError(f"pose stream holds more than the {size} bytes expected")
    except zlib.error as exc:
        raise FormatError(f"pose stream is corrupt: {exc}") from None
    if not dec.eof:
        raise FormatError("pose stream is corrupt: compressed data ended early")
    return raw


def _delta_planes(U: np.ndarray, order: int = 1) -> bytes:
    """(k, c) uint16 -> temporal differences (order 1: U_k - U_{k-1}; order 2: linear extrapolation
    residuals) mod 2^16 as [high bytes | low bytes]."""
    D = U.astype(np.int64)
    for _ in range(order):
        D = np.diff(D, axis=0, prepend=0)
    D = D % 65536
    D = D.astype("<u2")
    return (D >> 8).astype(np.uint8).tobytes() + (D & 0xFF).astype(np.uint8).tobytes()


def _undelta_planes(data: bytes, k: int, c: int, order: int = 1) -> np.ndarray:
    if len(data) != 2 * k * c:
        raise FormatError(f"pose stream has {len(data)} bytes, expected {2 * k * c}")
    a = np.frombuffer(data, dtype=np.uint8)
    D = ((a[: k * c].astype(np.int64) << 8) | a[k * c:].astype(np.int64)).reshape(k, c)
    for _ in range(order):
        D = np.cumsum(D, axis=0) % 65536
    return D.astype(np.uint16)


def is_rigid(R: np.ndarray, tol: float = 1e-4) -> bool:
    """True if every R (...,3,3) is a proper rotation to within `tol`."""
    R = np.asarray(R, dtype=np.float64)
    E = np.einsum("...ba,...bc->...ac", R, R) - np.eye(3)
    return bool(np.all(np.abs(E) < tol) and np.all(np.linalg.det(R) > 0))


def encode_poses(R: np.ndarray, T: np.ndarray, mode: str | None = None, bits: int = 16,
                 centers: np.ndarray | None = None) -> tuple[bytes, dict]:
    """Quantize and compress poses.

    Parameters
    ----------
    R : (k,b,3,3) float rotations (or general linear parts for mode "affine32")
    T : (k,b,3) float translations
    mode : "quat16", "affine32" or None (quat16 when every R is a rotation)
    bits : quat16 only: bits per quaternion component and translation, 8..16 (default 16)
    centers : (b,3) optional bone centers c_j (quat16 only): the translation coded is then the moved
        center R_kj c_j + T_kj, which changes less from frame to frame than T_kj when bones rotate
        about points far from the origin; the decoder recovers T = coded - R_dec c

    Returns
    -------
    payload : bytes
    header : dict (JSON-able) with mode, frames, bones, compression and the translation range
    """
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3) or T.shape != R.shape[:2] + (3,):
        raise SkingimError(f"poses must be R (k,b,3,3) and T (k,b,3), got {R.shape} and {T.shape}")
    k, b = R.shape[:2]
    if mode is None:
        mode = "quat16" if is_rigid(R) else "affine32"
    header = {"mode": mode, "frames": int(k), "bones": int(b)}
    if not 8 <= int(bits) <= 16:
        raise SkingimError(f"pose bits must be 8 to 16, got {bits}")
    qmax, tmax = (1 << (int(bits) - 1)) - 1, (1 << int(bits)) - 1
    if mode == "quat16":
        header["bits"] = int(bits)
        q = quat_from_matrix(R)  # (k,b,4), w >= 0
        # temporally continuous signs
        for f in range(1, k):
            flip = np.sum(q[f] * q[f - 1], axis=-1) < 0
            q[f, flip] *= -1
        qi = np.clip(np.rint(q * qmax), -qmax, qmax).astype(np.int64)
        if centers is not None:
            # 7 significant digits: short in the JSON header, and the decoder uses the same values
            c = np.array([[float(f"{x:.7g}") for x in row] for row in np.reshape(centers, (b, 3))])
            T = T + np.einsum("kjab,jb->kja", R, c)
            header["centers"] = c.tolist()
        lo = T.min(axis=(0, 1))
        hi = T.max(axis=(0, 1))
        span = np.where(hi - lo > 0, hi - lo, 1.0)
        ti = np.clip(np.rint((T - lo) / span * tmax), 0, tmax).astype(np.int64)
        U = np.concatenate([(qi % 65536).reshape(k, b * 4), ti.reshape(k, b * 3)], axis=1)
        header.update(t_lo=[float(x) for x in lo], t_span=[float(x) for x in span])
    elif mode == "affine32":
        A = np.concatenate([R, T[..., None]], axis=-1).astype("<f4")  # (k,b,3,4)
        bits = A.view("<u4").reshape(k, b * 12).astype(np.uint64)
        U = np.concatenate([(bits >> 16).astype(np.uint16), (bits & 0xFFFF).astype(np.uint16)], axis=1)
    else:
        raise SkingimError(f"unknown pose mode {mode!r}; expected quat16 or affine32")
    best = None
    for order in (1, 2):
        method, payload = _compress(_delta_planes(U.astype(np.uint16), order))
        if best is None or len(payload) < len(best[2]):
            best = (order, method, payload)
    header["order"], header["compression"], payload = best
    return payload, header


def decode_poses(payload: bytes, header: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Inverse of `encode_poses`.

    Returns
    -------
    R : (k,b,3,3) float64, T : (k,b,3) float64, q : (k,b,4) unit quaternions or None (affine32)
    """
    try:
        mode, k, b = header["mode"], int(header["frames"]), int(header["bones"])
        method = header["compression"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"pose header is malformed: {exc}") from None
    if mode not in ("quat16", "affine32"):
        raise FormatError(f"unknown pose mode {mode!r}")
    raw = _decompress(method, payload, 2 * k * b * (7 if mode == "quat16" else 24))
    if mode == "quat16":
        order = int(header.get("order", 1))
        U = _undelta_planes(raw, k, b * 7, order).astype(np.int64)
        qi = U[:, : b * 4].reshape(k, b, 4)
        qi = np.where(qi >= 32768, qi - 65536, qi).astype(np.float64)
        norm = np.linalg.norm(qi, axis=-1, keepdims=True)
        if np.any(norm == 0):
            raise FormatError("pose stream holds a zero quaternion")
        q = qi / norm
        ti = U[:, b * 4:].reshape(k, b, 3).astype(np.float64)
        tmax = (1 << int(header.get("bits", 16))) - 1
        T = ti / tmax * np.asarray(header["t_span"]) + np.asarray(header["t_lo"])
        R = quat_to_matrix(q)
        if header.get("centers") is not None:
            c = np.asarray(header["centers"], dtype=np.float64).reshape(b, 3)
            T = T - np.einsum("kjab,jb->kja", R, c)
        return R, T, q
    if mode == "affine32":
        U = _undelta_planes(raw, k, b * 24, int(header.get("order", 1))).astype(np.uint32)
        bits = (U[:, : b * 12] << 16) | U[:, b * 12:]
        A = bits.astype("<u4").view("<f4").reshape(k, b, 3, 4).astype(np.float64)
        return np.ascontiguousarray(A[..., :3]), np.ascontiguousarray(A[..., 3]), None
    raise FormatError(f"unknown pose mode {mode!r}")


def pose_error_bound(header: dict, radius: float) -> float:
    """Upper bound of the position error the pose quantization causes at distance `radius` from
    a bone's origin (quat16: rotation + translation; affine32: float32 rounding)."""
    if header.get("mode") == "quat16":
        bits = int(header.get("bits", 16))
        rot = 4.0 * 0.5 / ((1 << (bits - 1)) - 1) * 2.0 * radius
        tr = float(np.linalg.norm(np.asarray(header["t_span"]) / (2 * ((1 << bits) - 1))))
        return rot + tr
    return 2.0 ** -23 * 4 * radius
