"""Member ``faces`` (connectivity "original"): the input's triangles and its vertex numbering.

"draco-index": Draco's Edgebreaker codes the connectivity compactly but renumbers the vertices. To
get the input's numbering back, each vertex's position attribute is its own index (x = i,
y = z = 0, quantized to ceil(log2 n) bits, origin 0, range 2^q - 1, so that the quantization is
exact); the decoder reads the index of every Draco vertex and renumbers the faces. The triangles
and their winding are kept; the decoder returns them in canonical order (`canonical_faces`). The
Draco traversal order is also the order of the ``vertex_map`` member (neighbours in it are mostly
neighbours on the surface).

"canon-lzma", the fallback for a mesh Draco does not keep as it is (non-manifold vertices it
splits, degenerate faces it drops): canonical faces as three uint32 zigzag planes (first-index
deltas, second and third offsets from the first), lzma; the traversal order is then the identity.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.packing import pack, unpack, unzigzag, zigzag
from skingim.errors import FormatError

__all__ = ["canonical_faces", "encode_faces", "decode_faces", "bounds"]


def canonical_faces(F: np.ndarray) -> np.ndarray:
    """Faces rotated to start at their smallest index (winding kept), sorted."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if not len(F):
        return F
    return _rotated(F)[canonical_order(F)]


def _rotated(F: np.ndarray) -> np.ndarray:
    r = np.argmin(F, axis=1)
    rows = np.arange(len(F))
    return np.stack([F[rows, (r + i) % 3] for i in range(3)], axis=1)


def canonical_order(F: np.ndarray) -> np.ndarray:
    """(m,) the input face of every face of `canonical_faces(F)` (a stable sort: repeated faces keep
    their input order)."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if not len(F):
        return np.zeros(0, dtype=np.int64)
    S = _rotated(F)
    return np.lexsort((S[:, 2], S[:, 1], S[:, 0]))


def _draco_encode(F: np.ndarray, n: int) -> bytes:
    import DracoPy

    q = max(1, int(np.ceil(np.log2(max(n, 2)))))
    pts = np.zeros((n, 3), dtype=np.float32)
    pts[:, 0] = np.arange(n)
    return bytes(DracoPy.encode(pts, F.astype(np.uint32), quantization_bits=q, compression_level=10,
                                quantization_range=float((1 << q) - 1),
                                quantization_origin=[0.0, 0.0, 0.0]))


def draco_decode_whole(data: bytes, what: str):
    """DracoPy.decode of `data` that refuses bytes after the Draco mesh. Draco's decoder stops at
    the end of its mesh and ignores what follows; a mesh whose last byte can be cut off and still
    decodes had bytes after it (every byte of a Draco mesh is read: the tests cut the last byte of
    the meshes of every shared dataset and the synthetic ones, and each was refused)."""
    import DracoPy

    data = bytes(data)
    mesh = DracoPy.decode(data)
    try:
        DracoPy.decode(data[:-1])
    except Exception:  # noqa: BLE001 - the expected case: the mesh needs its last byte
        return mesh
    raise FormatError(f"{what} is corrupt: bytes after the Draco mesh")


def _draco_decode(data: bytes, n: int, m: int):
    """-> (faces in input numbering, order (n,): Draco vertex j is input vertex order[j])."""
    try:
        mesh = draco_decode_whole(data, "faces member")
    except FormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - DracoPy raises its own types for bad input
        raise FormatError(f"faces member is corrupt: {exc}") from None
    P = np.asarray(mesh.points, dtype=np.float64).reshape(-1, 3)
    Fd = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    order = np.rint(P[:, 0]).astype(np.int64)
    if len(order) != n or len(Fd) != m or not np.array_equal(np.sort(order), np.arange(n)):
        raise FormatError("faces member does not hold the stored vertex and face counts")
    if Fd.size and (Fd.min() < 0 or Fd.max() >= n):
        raise FormatError("faces member refers to vertices outside the mesh")
    return order[Fd], order


def encode_faces(F: np.ndarray, n: int) -> tuple[bytes, str, np.ndarray]:
    """Code the faces of an n-vertex mesh.

    Returns (bytes, encoding "draco-index" or "canon-lzma", order (n,): the traversal order of the
    vertex map, position j holding input vertex order[j]).
    """
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    try:
        data = _draco_encode(F, n)
        Fd, order = _draco_decode(data, n, len(F))
        if np.array_equal(canonical_faces(Fd), canonical_faces(F)):
            return data, "draco-index", order
    except (FormatError, ValueError, RuntimeError, TypeError):
        pass
    S = canonical_faces(F)
    planes = np.stack([np.diff(S[:, 0], prepend=0), S[:, 1] - S[:, 0], S[:, 2] - S[:, 0]])
    return pack(zigzag(planes).astype("<u4").tobytes()), "canon-lzma", np.arange(n)


def decode_faces(data: bytes, encoding: str, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `encode_faces`: (faces (m,3) int64 canonical, order (n,))."""
    if encoding == "draco-index":
        F, order = _draco_decode(data, n, m)
        return canonical_faces(F), order
    if encoding != "canon-lzma":
        raise FormatError(f"unknown face encoding {encoding!r}")
    raw = np.frombuffer(unpack(data, "faces member", max_size=12 * m), dtype="<u4")
    if raw.size != 3 * m:
        raise FormatError(f"faces member holds {raw.size} values, expected {3 * m}")
    a = unzigzag(raw.reshape(3, m))
    first = np.cumsum(a[0])
    F = np.stack([first, first + a[1], first + a[2]], axis=1)
    if F.size and (F.min() < 0 or F.max() >= n):
        raise FormatError("faces member refers to vertices outside the mesh")
    return F, np.arange(n)


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`) and the manifest's face encoding."""
    if s["connectivity"] != "original" or m.get("original", {}).get("face_encoding") != "canon-lzma":
        return {}  # "draco-index": bounded by the Draco decoder's checks of the declared counts
    return {"faces": ("lzma", 12 * s["faces"], True)}
