"""Member ``mesh`` (rest domain "vertices"): the rest positions and the faces of the input mesh in
one Draco mesh, with the input's vertex numbering.

Draco's Edgebreaker codes the connectivity and predicts the positions over it (parallelogram
prediction), but it renumbers the vertices, so the member also carries the input index of every
Draco vertex. The positions are quantized to ``position_bits`` over the manifest's quantization
box: origin ``lo`` and range ``max(size)`` are passed to Draco explicitly, so a decoder (this one or
the player's) never depends on a box Draco would compute itself. The quantization error of a
coordinate is at most range / (2 (2^q - 1)), so a position moves by at most sqrt(3) / 2 of that step.

Two layouts (manifest ``original.mesh``):

- "draco": the Draco mesh alone, each vertex carrying its input index as a generic uint32
  attribute (unique id 0) that Draco codes itself;
- "draco-order": a 4-byte little-endian length, the Draco mesh, then the input indices in Draco's
  vertex order as LEB128 varints of the zigzag differences order[j] - order[j - 1] (order[-1] = 0),
  lzma'd (`skingim.codec.packing.pack_symbols`). The Draco mesh carries a one-byte generic attribute
  (unique id 0) that is 0 except on vertices at the exact position of an earlier one (their rank
  there): Draco's vertex order is the same with any generic attribute whose values keep all
  vertices apart, and the encoder checks that it is. The varints measured smaller than Draco's
  coding of the index attribute, than fixed two-byte planes and than predicting an index from a
  mesh neighbour's (the inputs' vertex orders are not grid-like).

The encoder writes "draco-order" and falls back to "draco" when the second Draco encode does not
keep the first one's vertex order. The Draco vertex order is the "traversal order" of the
``weights`` and ``centers`` members: neighbours in it are mostly neighbours on the surface.

Split vertices: Draco's Edgebreaker cuts a non-manifold vertex (two fans of triangles that meet at
one vertex, as on CesiumMan's UV seams) into one Draco vertex per fan. Each copy carries the input
index of the vertex it came from, so the indices of the p >= n Draco vertices cover 0..n-1, the
copies of one vertex in Draco's order after its first; the copies hold the same position (Draco
quantizes them alike, and the decoder checks it).

Decoding: P (p,3), Fd = Draco decode, idx (p,) from the attribute or the varints; idx must cover
0..n-1 (each index at least once, p at most 3m), Fd hold m faces and the copies of a vertex one
position; rest[idx] = P and faces = idx[Fd] (winding kept; returned in canonical order). The
traversal order is idx with every copy after the first dropped. A mesh Draco does not keep (vertices
it drops, degenerate faces) cannot be coded this way: `encode_rest_mesh` raises a ValueError and the
encoder keeps the geometry image.
"""

from __future__ import annotations

import numpy as np

from skingim.codec.faces import canonical_faces, draco_decode_whole
from skingim.codec.packing import pack_symbols, unpack, unzigzag, zigzag
from skingim.errors import FormatError

__all__ = ["encode_rest_mesh", "decode_rest_mesh", "decode_rest_mesh_attributes",
           "decode_mesh_attributes", "draco_attributes",
           "MESH_COMPRESSION_LEVEL", "MESH_LAYOUTS", "DRACO_ORDER",
           "varints", "from_varints"]

MESH_COMPRESSION_LEVEL = 10
INDEX_ATTRIBUTE = 0  # the generic attribute's unique id
DRACO_INDEX = "draco"
DRACO_ORDER = "draco-order"
MESH_LAYOUTS = (DRACO_INDEX, DRACO_ORDER)
VARINT_BYTES = 5  # a zigzag difference of two 32-bit indices needs at most 5 LEB128 bytes


def varints(z: np.ndarray) -> bytes:
    """Unsigned integers (< 2^35) -> LEB128 (7 bits a byte, low first, high bit: more follow)."""
    z = np.asarray(z, dtype=np.uint64)
    groups = np.stack([(z >> np.uint64(7 * k)) & np.uint64(0x7F) for k in range(VARINT_BYTES)], axis=1)
    nbytes = 1 + sum((z >> np.uint64(7 * k)) > 0 for k in range(1, VARINT_BYTES)).astype(np.int64)
    keep = np.arange(VARINT_BYTES) < nbytes[:, None]
    more = np.arange(VARINT_BYTES) < (nbytes - 1)[:, None]
    return (groups | (more.astype(np.uint64) << np.uint64(7)))[keep].astype(np.uint8).tobytes()


def from_varints(raw: bytes, n: int, what: str) -> np.ndarray:
    """Inverse of `varints`: exactly n values (uint64); FormatError naming `what` otherwise."""
    b = np.frombuffer(raw, dtype=np.uint8).astype(np.uint64)
    end = (b & np.uint64(0x80)) == 0
    if int(end.sum()) != n or (b.size and not end[-1]):
        raise FormatError(f"{what} holds {int(end.sum())} whole values, expected {n}")
    if n == 0:
        return np.zeros(0, dtype=np.uint64)
    starts = np.concatenate([[0], np.flatnonzero(end)[:-1] + 1])
    pos = np.arange(b.size) - np.repeat(starts, np.diff(np.append(starts, b.size)))
    if pos.max() >= VARINT_BYTES:
        raise FormatError(f"{what} holds a value longer than {VARINT_BYTES} bytes")
    return np.add.reduceat((b & np.uint64(0x7F)) << (np.uint64(7) * pos.astype(np.uint64)), starts)


def draco_attributes(uv=None, uv_bits: int = 12, normals=None, normal_bits: int = 8, colors=None) -> dict:
    """The surface attributes of the mesh member (`skingim.codec.surface`) as DracoPy arguments:
    uv (n,2) the first UV set, normals (n,3), colors (n,4) RGBA in [0,1] (8 bits a channel)."""
    kw = {}
    if uv is not None:
        kw.update(tex_coord=np.asarray(uv, dtype=np.float64), tex_coord_quantization_bits=int(uv_bits))
    if normals is not None:
        kw.update(normals=np.asarray(normals, dtype=np.float64), normal_quantization_bits=int(normal_bits))
    if colors is not None:
        kw.update(colors=np.clip(np.rint(np.asarray(colors) * 255), 0, 255).astype(np.uint8))
    return kw


def _draco(V, F, bits, lo, size, attribute, extra=None) -> bytes:
    """DracoPy.encode with the member's settings; ValueError when Draco refuses the mesh."""
    import DracoPy

    try:
        return bytes(DracoPy.encode(
            V, F.astype(np.uint32), quantization_bits=int(bits), compression_level=MESH_COMPRESSION_LEVEL,
            quantization_origin=[float(x) for x in np.asarray(lo, dtype=np.float64)],
            quantization_range=float(np.max(size)), generic_attributes={INDEX_ATTRIBUTE: attribute},
            **(extra or {})))
    except Exception as exc:  # noqa: BLE001 - DracoPy raises its own types (e.g. all faces degenerate)
        raise ValueError(f"Draco does not keep this mesh: {exc}") from None


def _repeat_rank(V: np.ndarray) -> np.ndarray:
    """(n,1) uint8: 0, or a vertex's rank among the vertices at exactly its position (Draco merges
    vertices whose attributes are all equal)."""
    _, inv = np.unique(V, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    s = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[s], inv[s], side="left")
    rank = np.empty(len(V), dtype=np.int64)
    rank[s] = np.arange(len(V)) - first
    return np.minimum(rank, 255).astype(np.uint8).reshape(-1, 1)


def encode_rest_mesh(V: np.ndarray, F: np.ndarray, bits: int, lo, size, layout: str = DRACO_ORDER,
                     attributes: dict | None = None) -> tuple[bytes, np.ndarray, np.ndarray, str]:
    """Code the rest mesh.

    Parameters
    ----------
    V : (n,3) float rest positions; F : (m,3) int faces
    bits : position quantization bits q (1..30)
    lo : (3,) quantization origin; size : (3,) box size (the range is its largest side)
    layout : "draco-order" (falls back to "draco" when Draco's vertex order differs) or "draco"
    attributes : DracoPy arguments of the surface attributes (`draco_attributes`), or None

    Returns
    -------
    (bytes, order (n,) int64, rest (n,3) float64, layout): position j of the Draco vertex order
    holds input vertex order[j]; rest is the decoded (quantized) rest pose, as `decode_rest_mesh`
    gives it; layout the one written (the manifest's ``original.mesh``).

    Raises ValueError when Draco does not keep the mesh's vertices and faces as they are.
    """
    if layout not in MESH_LAYOUTS:
        raise ValueError(f"unknown rest mesh layout {layout!r}")
    V = np.asarray(V, dtype=np.float32)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    n = len(V)
    data = _draco(V, F, bits, lo, size, np.arange(n, dtype=np.uint32).reshape(-1, 1), attributes)
    try:
        X, Fd, idx, _ = _decode(data, n, len(F), DRACO_INDEX)
        order = _traversal(idx)
    except FormatError as exc:
        raise ValueError(f"Draco does not keep this mesh: {exc}") from None
    if not np.array_equal(Fd, canonical_faces(F)):
        raise ValueError("Draco does not keep this mesh's faces (degenerate or repeated faces)")
    if layout == DRACO_ORDER:
        try:
            mesh = _draco(V, F, bits, lo, size, _repeat_rank(V), attributes)
            new = (len(mesh).to_bytes(4, "little") + mesh
                   + pack_symbols(varints(zigzag(np.diff(idx, prepend=0)))))
            X2, Fd2, idx2, _ = _decode(new, n, len(F), DRACO_ORDER)
            if np.array_equal(X2, X) and np.array_equal(Fd2, Fd) and np.array_equal(idx2, idx):
                return new, order, X, DRACO_ORDER
        except (ValueError, FormatError):
            pass  # Draco merged or reordered vertices without the index attribute: keep it
    return data, order, X, DRACO_INDEX


def _draco_arrays(data: bytes, what: str, index: bool = False):
    """Draco decode -> (points (p,3) float32, faces (f,3) int64, index attribute or None,
    {"uv", "normals", "colors"} per Draco vertex where the mesh has them)."""
    try:
        mesh = draco_decode_whole(data, what)
        P = np.asarray(mesh.points, dtype=np.float32).reshape(-1, 3)
        Fd = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
        idx = None
        if index:
            att = mesh.get_attribute_by_unique_id(INDEX_ATTRIBUTE)
            idx = None if att is None else np.asarray(att["data"]).reshape(-1).astype(np.int64)
        extra = {}
        for key, name, c in (("uv", "tex_coord", 2), ("normals", "normals", 3), ("colors", "colors", 4)):
            a = getattr(mesh, name, None)
            if a is not None and np.size(a):
                extra[key] = np.asarray(a).reshape(len(P), -1)[:, :c]
        if "colors" in extra:
            extra["colors"] = extra["colors"].astype(np.float64) / 255.0
    except FormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - DracoPy raises its own types for bad input
        raise FormatError(f"{what} is corrupt: {exc}") from None
    return P, Fd, idx, extra


def decode_rest_mesh(data: bytes, n: int, m: int,
                     layout: str = DRACO_INDEX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of `encode_rest_mesh` -> (rest (n,3) float64 in input order, faces (m,3) int64
    canonical, order (n,) int64 the traversal order); `layout` the manifest's ``original.mesh``."""
    return decode_rest_mesh_attributes(data, n, m, layout)[:3]


def decode_rest_mesh_attributes(data: bytes, n: int, m: int, layout: str = DRACO_INDEX):
    """`decode_rest_mesh` plus the surface attributes the mesh member carries ({"uv" (n,2),
    "normals" (n,3) unit, "colors" (n,4)}, each where present, in input order), from one decode."""
    rest, faces, idx, att = _decode(data, n, m, layout)
    return rest, faces, _traversal(idx), att


def decode_mesh_attributes(data: bytes, n: int, m: int, layout: str = DRACO_INDEX) -> dict:
    """The surface attributes alone (`decode_rest_mesh_attributes`)."""
    return _decode(data, n, m, layout)[3]


def _traversal(idx: np.ndarray) -> np.ndarray:
    """(n,) the input indices in Draco's order with every later copy of a split vertex dropped."""
    _, first = np.unique(idx, return_index=True)
    return idx[np.sort(first)]


def _decode(data: bytes, n: int, m: int, layout: str):
    """`decode_rest_mesh` with idx (p,) the input index of every Draco vertex (copies included) and
    the surface attributes in input order."""
    what = "mesh member"
    if layout == DRACO_INDEX:
        P, Fd, idx, extra = _draco_arrays(data, what, index=True)
        if idx is None or len(idx) != len(P):
            raise FormatError("mesh member lacks the input-index attribute")
    elif layout == DRACO_ORDER:
        data = bytes(data)
        size = int.from_bytes(data[:4], "little")
        if len(data) < 4 or size > len(data) - 4:
            raise FormatError(f"mesh member is corrupt: it holds {len(data)} bytes, fewer than its "
                              "Draco mesh")
        P, Fd, _, extra = _draco_arrays(data[4: 4 + size], what)
        idx = None
    else:
        raise FormatError(f"unknown rest mesh encoding {layout!r}")
    p = len(P)
    if not n <= p <= max(n, 3 * m) or len(Fd) != m:
        raise FormatError(f"mesh member holds {p} vertices and {len(Fd)} faces, the manifest "
                          f"{n} and {m}")
    if idx is None:
        raw = unpack(data[4 + size:], "mesh member's vertex order", max_size=VARINT_BYTES * p)
        idx = np.cumsum(unzigzag(from_varints(raw, p, "mesh member's vertex order")))
    idx = idx.astype(np.int64)
    if idx.min(initial=0) < 0 or idx.max(initial=-1) >= n or np.unique(idx).size != n:
        raise FormatError("mesh member's input indices do not cover the vertices once each "
                          "(copies of split vertices aside)")
    if Fd.size and (Fd.min() < 0 or Fd.max() >= p):
        raise FormatError("mesh member refers to vertices outside the mesh")
    rest = np.empty((n, 3), dtype=np.float64)
    rest[idx] = P
    if p > n and not np.array_equal(rest[idx], P.astype(np.float64)):
        raise FormatError("mesh member's copies of a split vertex hold different positions")
    att = {}
    for key, a in extra.items():
        out = np.empty((n, a.shape[1]), dtype=np.float64)
        out[idx] = a
        att[key] = out
    if "normals" in att:
        att["normals"] /= np.maximum(np.linalg.norm(att["normals"], axis=1, keepdims=True), 1e-300)
    return rest, canonical_faces(idx[Fd]), idx, att
