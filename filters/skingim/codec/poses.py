"""Member ``poses``: quantization and compression of the per-frame bone poses.

A pose is, per frame k and bone j, a rotation R_kj and a translation T_kj (v' = R v + T).

Coding "rotvec" (what the encoder writes for rigid bones):

* rotations as rotation vectors v = theta * axis (3 numbers instead of a quaternion's 4), taken from
  the unit quaternion with temporally continuous signs (q_k . q_{k-1} >= 0, so theta may exceed pi
  and v stays continuous through half turns), quantized with the step 2 / qmax, qmax = 2^(bits-1) - 1
  (one step is the rotation angle of one step of a quaternion component on the quat16 grid). The
  exponential map does not lengthen distances (|d exp| <= 1), so the rotation error is at most
  |v_quantized - v| <= sqrt(3) / qmax rad: below quat16's worst case (2 / qmax) at the same rms;
* translations as in quat16 (below): `bits` over their per-axis range, optionally of the moved
  bone centers;
* prediction, all in exact integers: temporal (order 1, the previous frame, or order 2, the linear
  extrapolation of the two previous ones) and then, optionally, spatial: the temporal residual of
  bone j minus that of a reference bone ref_j (the one whose motion bone j follows most closely;
  rotations and translations have their own references, chosen by a minimum spanning tree over the
  residual costs, so the references form a forest; searched up to `REFERENCE_BONES` bones);
* the residuals zigzag-mapped (small magnitudes of either sign -> small unsigned numbers) and split
  into 4 byte planes (`skingim.codec.packing.byte_planes`), after the references
  (2 * b little-endian uint16: ref_j + 1, 0 = none); lzma or zlib, the smaller of the
  (order, spatial on/off, compression) candidates.

Coding "quat16" (older files; still decoded and written on request): unit quaternions (w, x, y, z)
with continuous signs, each component quantized to round(qmax q) (the decoder renormalizes); the
integers differenced in time (order 1 or 2) modulo 2^16 as high and low byte planes.

Translations: quantized over their own per-axis range [lo, hi] (stored in the header) with
2^bits - 1 steps: error <= (hi - lo) / (2 (2^bits - 1)) per axis; with `centers` c_j the moved
center R c + T is coded (it changes less when bones rotate about points far from the origin), and
the decoder recovers T = coded - R_dec c.

`bits` (8..16, default 16 here; the encoder uses 10-16) sets both quantizers.

Bones whose linear part is not a rotation (scaled glTF joints) use "affine32": the 3x4 matrices as
float32 with temporal differencing of their bit patterns (mod 2^16 planes, as quat16), then lzma/zlib.

`encode_poses` returns the payload and a small JSON-able header kept in the manifest;
`decode_poses` gives back exactly what the decoder will use (the encoder skins with it: closed loop);
`pose_error_bound` bounds the quantization error at a distance from the bone center.
"""

from __future__ import annotations

import zlib

import numpy as np

from skingim.codec.packing import (
    bounded_decompress,
    byte_planes,
    from_byte_planes,
    pack,
    portable,
    unzigzag,
    zigzag,
)
from skingim.errors import FormatError, SkingimError
from skingim.skinning.quaternion import quat_from_matrix, quat_to_matrix

__all__ = ["BITS", "MODES", "encode_poses", "decode_poses", "pose_error_bound", "pose_stream_size", "bounds"]

MODES = ("rotvec", "quat16", "affine32")
BITS = (8, 16)  # bits per quantized rotation and translation component, rotvec and quat16
REFERENCE_BONES = 1024  # rotvec: reference bones are searched (cost b^2 k) up to this many bones


def _compress(planes: bytes) -> tuple[str, bytes]:
    z = zlib.compress(planes, 9)
    x = pack(planes)
    return ("lzma", x) if len(x) < len(z) else ("zlib", z)


def _decompress(method: str, data: bytes, size: int) -> bytes:
    """The delta planes of `size` bytes (longer output is refused)."""
    if method not in ("lzma", "zlib"):
        raise FormatError(f"unknown pose compression {method!r}")
    return bounded_decompress(data, size, "pose stream", method)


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


def _continuous_quaternions(R: np.ndarray) -> np.ndarray:
    """(k,b,3,3) rotations -> (k,b,4) unit quaternions with q_k . q_{k-1} >= 0 (frame 0: w >= 0)."""
    q = quat_from_matrix(R)
    for f in range(1, len(q)):
        flip = np.sum(q[f] * q[f - 1], axis=-1) < 0
        q[f, flip] *= -1
    return q


def _rotation_vectors(q: np.ndarray) -> np.ndarray:
    """(...,4) unit quaternions -> (...,3) rotation vectors theta * axis, theta = 2 atan2(|xyz|, w)
    in [0, 2 pi] (continuous wherever q is)."""
    u = q[..., 1:]
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(n, q[..., :1])
    return np.where(n > 0, u * (theta / np.where(n > 0, n, 1.0)), 0.0)


def _quaternions_of(v: np.ndarray) -> np.ndarray:
    """Inverse of `_rotation_vectors`: (...,3) -> (...,4) unit quaternions (cos(t/2), sin(t/2) axis)."""
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * np.sinc(theta / (2 * np.pi))  # sin(theta / 2) / theta, 1/2 at 0
    return np.concatenate([np.cos(theta / 2), v * half], axis=-1)


def _translation_ints(R, T, centers, bits: int, header: dict) -> np.ndarray:
    """(k,b,3) translations (of the moved centers when given) on the `bits` grid over their range;
    the header gains t_lo, t_span [, centers]."""
    k, b = R.shape[:2]
    tmax = (1 << bits) - 1
    if centers is not None:
        # 7 significant digits: short in the JSON header, and the decoder uses the same values
        c = np.array([[float(f"{x:.7g}") for x in row] for row in np.reshape(centers, (b, 3))])
        T = T + np.einsum("kjab,jb->kja", R, c)
        header["centers"] = c.tolist()
    lo = T.min(axis=(0, 1))
    hi = T.max(axis=(0, 1))
    # the range as float32 decimals: the same header on every machine (`packing.portable`)
    lo = np.asarray(portable(lo))
    span = np.asarray(portable(np.where(hi - lo > 0, hi - lo, 1.0)))
    header.update(t_lo=lo.tolist(), t_span=span.tolist())
    return np.clip(np.rint((T - lo) / span * tmax), 0, tmax).astype(np.int64)


def _translations_of(ti: np.ndarray, R: np.ndarray, header: dict) -> np.ndarray:
    """Inverse of `_translation_ints` given the decoded rotations."""
    tmax = (1 << int(header.get("bits", 16))) - 1
    try:
        T = ti.astype(np.float64) / tmax * np.asarray(header["t_span"], dtype=np.float64) \
            + np.asarray(header["t_lo"], dtype=np.float64)
        if header.get("centers") is not None:
            c = np.asarray(header["centers"], dtype=np.float64).reshape(ti.shape[1], 3)
            T = T - np.einsum("kjab,jb->kja", R, c)
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"pose header translation range is malformed: {exc}") from None
    return T


def _references(D: np.ndarray) -> np.ndarray:
    """(b,) reference bone of each bone (-1: none) for temporal residuals D (k,b,c).

    Prim's minimum spanning tree over the bones plus a virtual root: the edge j - root costs the
    residuals of j alone, the edge j - p those of D_j - D_p, each as sum log2(1 + |r|) (about the
    bits of an entropy coder). Bone j's reference is its tree parent, so the references form a
    forest and every bone is reached from a bone coded alone.
    """
    b = D.shape[1]
    alone = np.log2(1.0 + np.abs(D)).sum(axis=(0, 2))
    pair = np.stack([np.log2(1.0 + np.abs(D - D[:, j:j + 1])).sum(axis=(0, 2)) for j in range(b)])
    ref = np.full(b, -1, dtype=np.int64)
    cost = alone.copy()
    done = np.zeros(b, dtype=bool)
    for _ in range(b):
        j = int(np.argmin(np.where(done, np.inf, cost)))
        done[j] = True
        better = ~done & (pair[:, j] < cost)
        cost[better] = pair[better, j]
        ref[better] = j
    return ref


def _reference_order(ref: np.ndarray) -> np.ndarray:
    """Bones ordered so that every reference comes before the bones that use it; raises
    FormatError when the references are out of range or not a forest."""
    b = len(ref)
    if np.any((ref < -1) | (ref >= b)):
        raise FormatError(f"pose stream references a bone outside 0..{b - 1}")
    depth = np.where(ref < 0, 0, -1)
    for level in range(1, b + 1):
        if np.all(depth >= 0):
            break
        nxt = (depth < 0) & (ref >= 0) & (depth[np.maximum(ref, 0)] == level - 1)
        depth[nxt] = level
    if np.any(depth < 0):
        raise FormatError("pose stream bone references form a cycle")
    return np.argsort(depth, kind="stable")


def _residuals(X: np.ndarray, order: int, ref: np.ndarray) -> np.ndarray:
    """(k,b,c) integers -> temporal residuals of `order`, minus those of each bone's reference."""
    D = X
    for _ in range(order):
        D = np.diff(D, axis=0, prepend=0)
    E = D.copy()
    has = ref >= 0
    E[:, has] -= D[:, ref[has]]
    return E


def _unresiduals(E: np.ndarray, order: int, ref: np.ndarray) -> np.ndarray:
    """Inverse of `_residuals`."""
    D = E.copy()
    for j in _reference_order(ref):
        if ref[j] >= 0:
            D[:, j] += D[:, ref[j]]
    for _ in range(order):
        D = np.cumsum(D, axis=0)
    return D


def _rotvec_stream(ri: np.ndarray, ti: np.ndarray, order: int, spatial: bool) -> bytes:
    """The uncompressed rotvec payload: references, then the residual planes."""
    k, b = ri.shape[:2]
    refs, res = [], []
    for X in (ri, ti):
        ref = _references(_residuals(X, order, np.full(b, -1))) if spatial else np.full(b, -1)
        refs.append(ref)
        res.append(_residuals(X, order, ref).reshape(k, 3 * b))
    head = (np.concatenate(refs) + 1).astype("<u2").tobytes()
    return head + byte_planes(zigzag(np.concatenate(res, axis=1)))


def _rotvec_decode(raw: bytes, k: int, b: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `_rotvec_stream`: rotation and translation integers, (k,b,3) each."""
    if len(raw) != 4 * b + 24 * k * b:
        raise FormatError(f"pose stream has {len(raw)} bytes, expected {4 * b + 24 * k * b}")
    ref = np.frombuffer(raw[: 4 * b], dtype="<u2").astype(np.int64) - 1
    E = unzigzag(from_byte_planes(raw[4 * b:], k, 6 * b, "pose residuals")).reshape(k, 2, b, 3)
    ri = _unresiduals(E[:, 0], order, ref[:b])
    ti = _unresiduals(E[:, 1], order, ref[b:])
    return ri, ti


def encode_poses(R: np.ndarray, T: np.ndarray, mode: str | None = None, bits: int = 16,
                 centers: np.ndarray | None = None) -> tuple[bytes, dict]:
    """Quantize and compress poses.

    Parameters
    ----------
    R : (k,b,3,3) float rotations (or general linear parts for mode "affine32")
    T : (k,b,3) float translations
    mode : "rotvec", "quat16", "affine32" or None (rotvec when every R is a rotation, else affine32)
    bits : rotvec and quat16: bits of the rotation and translation quantizers, 8..16 (default 16)
    centers : (b,3) optional bone centers c_j (rotvec, quat16): the translation coded is then the
        moved center R_kj c_j + T_kj, which changes less from frame to frame than T_kj when bones
        rotate about points far from the origin; the decoder recovers T = coded - R_dec c

    Returns
    -------
    payload : bytes
    header : dict (JSON-able) with mode, frames, bones, bits, order, compression and the
        translation range
    """
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3) or T.shape != R.shape[:2] + (3,):
        raise SkingimError(f"poses must be R (k,b,3,3) and T (k,b,3), got {R.shape} and {T.shape}")
    k, b = R.shape[:2]
    if mode is None:
        mode = "rotvec" if is_rigid(R) else "affine32"
    if mode not in MODES:
        raise SkingimError(f"unknown pose mode {mode!r}; expected one of {', '.join(MODES)}")
    header = {"mode": mode, "frames": int(k), "bones": int(b)}
    if not BITS[0] <= int(bits) <= BITS[1]:
        raise SkingimError(f"pose bits must be {BITS[0]} to {BITS[1]}, got {bits}")
    qmax = (1 << (int(bits) - 1)) - 1
    if mode == "rotvec":
        header["bits"] = int(bits)
        v = _rotation_vectors(_continuous_quaternions(R))
        ri = np.rint(v * (qmax / 2.0)).astype(np.int64)
        ti = _translation_ints(R, T, centers, int(bits), header)
        spatials = (False, True) if b <= REFERENCE_BONES else (False,)
        streams = [((order, spatial), _rotvec_stream(ri, ti, order, spatial))
                   for order in (1, 2) for spatial in spatials]
    elif mode == "quat16":
        header["bits"] = int(bits)
        q = _continuous_quaternions(R)
        qi = np.clip(np.rint(q * qmax), -qmax, qmax).astype(np.int64)
        ti = _translation_ints(R, T, centers, int(bits), header)
        U = np.concatenate([(qi % 65536).reshape(k, b * 4), ti.reshape(k, b * 3)], axis=1)
        streams = [((order,), _delta_planes(U.astype(np.uint16), order)) for order in (1, 2)]
    else:
        A = np.concatenate([R, T[..., None]], axis=-1).astype("<f4")  # (k,b,3,4)
        w = A.view("<u4").reshape(k, b * 12).astype(np.uint64)
        U = np.concatenate([(w >> 16).astype(np.uint16), (w & 0xFFFF).astype(np.uint16)], axis=1)
        streams = [((order,), _delta_planes(U, order)) for order in (1, 2)]
    best = None  # the first smallest candidate: deterministic
    for choice, raw in streams:
        method, payload = _compress(raw)
        if best is None or len(payload) < len(best[2]):
            best = (choice[0], method, payload)
    header["order"], header["compression"], payload = best
    return payload, header


def pose_stream_size(mode: str, k: int, b: int) -> int:
    """Bytes of the uncompressed pose stream of k frames of b bones (what the member expands to)."""
    return 4 * b + 24 * k * b if mode == "rotvec" else 2 * k * b * (7 if mode == "quat16" else 24)


def decode_poses(payload: bytes, header: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Inverse of `encode_poses`.

    Returns
    -------
    R : (k,b,3,3) float64, T : (k,b,3) float64, q : (k,b,4) unit quaternions or None (affine32)
    """
    try:
        mode, k, b = header["mode"], int(header["frames"]), int(header["bones"])
        method = header["compression"]
        order = int(header.get("order", 1))
        bits = int(header.get("bits", 16))
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"pose header is malformed: {exc}") from None
    if mode not in MODES:
        raise FormatError(f"unknown pose mode {mode!r}")
    if not BITS[0] <= bits <= BITS[1]:  # the encoder's range (and a grid of at least one step)
        raise FormatError(f"pose header bits is {bits}, expected {BITS[0]} to {BITS[1]}")
    if order not in (1, 2):
        raise FormatError(f"pose header order is {order}, expected 1 or 2")
    raw = _decompress(method, payload, pose_stream_size(mode, k, b))
    if mode == "rotvec":
        ri, ti = _rotvec_decode(raw, k, b, order)
        qmax = (1 << (bits - 1)) - 1
        q = _quaternions_of(ri.astype(np.float64) * (2.0 / qmax))
        R = quat_to_matrix(q)
        return R, _translations_of(ti, R, header), q
    if mode == "quat16":
        U = _undelta_planes(raw, k, b * 7, order).astype(np.int64)
        qi = U[:, : b * 4].reshape(k, b, 4)
        qi = np.where(qi >= 32768, qi - 65536, qi).astype(np.float64)
        norm = np.linalg.norm(qi, axis=-1, keepdims=True)
        if np.any(norm == 0):
            raise FormatError("pose stream holds a zero quaternion")
        q = qi / norm
        R = quat_to_matrix(q)
        return R, _translations_of(U[:, b * 4:].reshape(k, b, 3), R, header), q
    U = _undelta_planes(raw, k, b * 24, order).astype(np.uint32)
    w = (U[:, : b * 12] << 16) | U[:, b * 12:]
    A = w.astype("<u4").view("<f4").reshape(k, b, 3, 4).astype(np.float64)
    return np.ascontiguousarray(A[..., :3]), np.ascontiguousarray(A[..., 3]), None


def pose_error_bound(header: dict, radius: float) -> float:
    """Upper bound of the position error the pose quantization causes at distance `radius` from
    a bone's center (its origin without centers).

    rotvec: rotation angle <= |v error| <= sqrt(3) / 2 * step, step 2 / qmax (exp does not lengthen
    distances), and a point moves by at most angle * radius; plus the translation's half step per
    axis. quat16: each component is off by <= 0.5 / qmax (quaternion distance <= 1 / qmax, rotation
    angle <= 2 / qmax), counted twice over here. affine32: float32 rounding.
    """
    mode = header.get("mode")
    if mode in ("rotvec", "quat16"):
        bits = int(header.get("bits", 16))
        qmax = (1 << (bits - 1)) - 1
        rot = (np.sqrt(3.0) if mode == "rotvec" else 4.0) / qmax * radius
        tr = float(np.linalg.norm(np.asarray(header["t_span"]) / (2 * ((1 << bits) - 1))))
        return rot + tr
    return 2.0 ** -23 * 4 * radius


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`) and the manifest's pose header `m`."""
    ph = m.get("stream", {}).get("poses", {})
    mode = ph.get("mode") if isinstance(ph, dict) else None
    method = ph.get("compression") if isinstance(ph, dict) else None
    known = mode in MODES
    size = pose_stream_size(mode if known else "affine32", s["frames"], s["bones"])
    return {"poses": ("zlib" if method == "zlib" else "lzma", size, known)}
