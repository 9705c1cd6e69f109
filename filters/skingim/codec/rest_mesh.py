"""Member ``mesh`` (rest domain "vertices"): the rest positions and the faces of the input mesh in
one Draco mesh, with the input's vertex numbering.

Draco's Edgebreaker codes the connectivity and predicts the positions over it (parallelogram
prediction), but it renumbers the vertices. Each vertex therefore carries its input index as a
generic uint32 attribute (unique id 0); the decoder reads it back and renumbers. The positions are
quantized to ``position_bits`` over the manifest's quantization box: origin ``lo`` and range
``max(size)`` are passed to Draco explicitly, so a decoder (this one or the player's) never depends
on a box Draco would compute itself. The quantization error of a coordinate is at most
range / (2 (2^q - 1)), so a position moves by at most sqrt(3) / 2 of that step.

The Draco vertex order is the "traversal order" of the ``weights`` and ``centers`` members:
neighbours in it are mostly neighbours on the surface.

Decoding: P, Fd, idx = Draco decode; idx must be a permutation of 0..n-1 and Fd hold m faces;
rest[idx] = P and faces = idx[Fd] (winding kept; returned in canonical order).
A mesh Draco does not keep as it is (vertices it splits or drops, degenerate faces) cannot be
coded this way: `encode_rest_mesh` raises a ValueError and the encoder keeps the geometry image.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.faces import canonical_faces
from skingim.errors import FormatError

__all__ = ["encode_rest_mesh", "decode_rest_mesh", "MESH_COMPRESSION_LEVEL"]

MESH_COMPRESSION_LEVEL = 10
INDEX_ATTRIBUTE = 0  # the generic attribute's unique id


def encode_rest_mesh(V: np.ndarray, F: np.ndarray, bits: int, lo,
                     size) -> tuple[bytes, np.ndarray, np.ndarray]:
    """Code the rest mesh.

    Parameters
    ----------
    V : (n,3) float rest positions; F : (m,3) int faces
    bits : position quantization bits q (1..30)
    lo : (3,) quantization origin; size : (3,) box size (the range is its largest side)

    Returns
    -------
    (bytes, order (n,) int64, rest (n,3) float64): position j of the Draco vertex order holds input
    vertex order[j]; rest is the decoded (quantized) rest pose, as `decode_rest_mesh` gives it.

    Raises ValueError when Draco does not keep the mesh's vertices and faces as they are.
    """
    import DracoPy

    V = np.asarray(V, dtype=np.float32)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    n = len(V)
    data = bytes(DracoPy.encode(
        V, F.astype(np.uint32), quantization_bits=int(bits), compression_level=MESH_COMPRESSION_LEVEL,
        quantization_origin=[float(x) for x in np.asarray(lo, dtype=np.float64)],
        quantization_range=float(np.max(size)),
        generic_attributes={INDEX_ATTRIBUTE: np.arange(n, dtype=np.uint32).reshape(-1, 1)}))
    try:
        X, Fd, order = decode_rest_mesh(data, n, len(F))
    except FormatError as exc:
        raise ValueError(f"Draco does not keep this mesh: {exc}") from None
    if not np.array_equal(Fd, canonical_faces(F)):
        raise ValueError("Draco does not keep this mesh's faces (degenerate or repeated faces)")
    return data, order, X


def decode_rest_mesh(data: bytes, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of `encode_rest_mesh` -> (rest (n,3) float64 in input order, faces (m,3) int64
    canonical, order (n,) int64 the traversal order)."""
    import DracoPy

    try:
        mesh = DracoPy.decode(bytes(data))
        P = np.asarray(mesh.points, dtype=np.float32).reshape(-1, 3)
        Fd = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
        att = mesh.get_attribute_by_unique_id(INDEX_ATTRIBUTE)
        idx = None if att is None else np.asarray(att["data"]).reshape(-1).astype(np.int64)
    except FormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - DracoPy raises its own types for bad input
        raise FormatError(f"mesh member is corrupt: {exc}") from None
    if idx is None or len(idx) != len(P):
        raise FormatError("mesh member lacks the input-index attribute")
    if len(P) != n or len(Fd) != m:
        raise FormatError(f"mesh member holds {len(P)} vertices and {len(Fd)} faces, the manifest "
                          f"{n} and {m}")
    if not np.array_equal(np.sort(idx), np.arange(n)):
        raise FormatError("mesh member's input indices are not a permutation of the vertices")
    if Fd.size and (Fd.min() < 0 or Fd.max() >= n):
        raise FormatError("mesh member refers to vertices outside the mesh")
    rest = np.empty((n, 3), dtype=np.float64)
    rest[idx] = P
    return rest, canonical_faces(idx[Fd]), idx
