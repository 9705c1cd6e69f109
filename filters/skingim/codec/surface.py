"""What a renderer needs beside the positions (rest domain "vertices"): UVs, normals, colours,
materials and images, on the input's vertices (the face materials in the decoded face order).

In the ``mesh`` member (Draco attributes of the same mesh, so Edgebreaker predicts them over the
connectivity; `skingim.codec.rest_mesh`):

- UV set 0 as Draco's TEX_COORD at ``uv_bits`` over its range (Draco's own range, in its stream);
- the normals, when carried, as Draco's NORMAL (octahedral, ``normal_bits``);
- COLOR_0 as Draco's COLOR, 8 bits per channel RGBA.

UV sets after the first: member ``uv_sets``, each coordinate quantized to ``uv_bits`` over its range
(float32 lo and span per column in the manifest), zigzag differences along the traversal order,
byte planes, lzma (`skingim.codec.packing`).

Normals (manifest ``original.surface.normals``): "carried", or recomputed from each decoded frame's
mesh by a stated rule where that stays within ``normal_error`` degrees of every input normal at the
rest pose: "faces" (each vertex: the area-weighted sum of its faces' normals, vertices with the same
index only), "welded" (the same over all vertices at the vertex's rest position, so that UV seams are
smooth). Carried normals follow the frames by the vertex's blended rotation sum_j w_ij R_kj (what
an engine does with a skinned normal).

Member ``materials`` (UTF-8 JSON): the glTF material, texture and sampler objects as the input had
them, ``images`` [{"mimeType", "member"}] and ``face_material`` as runs [[material, count], ...] in
the order of the decoded faces (`skingim.codec.faces.canonical_faces`, the mesh member's); each
image is its own member ``image_<i>``, the bytes of the input's file, not re-encoded.
"""

from __future__ import annotations

import json

import numpy as np

from skingim.animation import Surface
from skingim.codec.packing import (
    byte_planes,
    from_byte_planes,
    pack_symbols,
    portable,
    unpack,
    unzigzag,
    zigzag,
)
from skingim.errors import FormatError

__all__ = ["NORMAL_RULES", "IMAGE_SUFFIX", "image_file_name", "base_color_image",
           "vertex_normals", "choose_normals", "skinned_normals", "encode_uv_sets",
           "decode_uv_sets", "encode_materials", "decode_materials", "angle_degrees"]

NORMAL_RULES = ("faces", "welded")
IMAGE_SUFFIX = {"image/png": "png", "image/jpeg": "jpg", "image/webp": "webp", "image/ktx2": "ktx2"}
NORMAL_BITS = tuple(range(6, 17))  # Draco's octahedral bits tried, fewest first
MAX_MATERIALS_JSON = 1 << 24


def image_file_name(i: int, mime: str) -> str:
    """The file name image i of a surface gets beside decoded frames or in a MeshLab layer."""
    return f"texture_{i}.{IMAGE_SUFFIX.get(mime, 'bin')}"


def base_color_image(sf: Surface, material: dict) -> int | None:
    """The index into `sf.images` of a glTF material's base colour texture, or None."""
    tex = material.get("pbrMetallicRoughness", {}).get("baseColorTexture", {}).get("index")
    if tex is None or not 0 <= tex < len(sf.textures):
        return None
    src = sf.textures[tex].get("source")
    return src if src is not None and 0 <= src < len(sf.images) else None


def vertex_normals(X: np.ndarray, F: np.ndarray, rule: str, rest: np.ndarray | None = None) -> np.ndarray:
    """(n,3) unit normals of mesh X (n,3), F (m,3) by `rule` ("faces" or "welded": vertices at one
    position of `rest` (default X) share the sum). Vertices without a face get (0,0,0)."""
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if rule == "welded":
        _, inv = np.unique(np.asarray(X if rest is None else rest), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
    elif rule == "faces":
        inv = np.arange(len(X))
    else:
        raise ValueError(f"unknown normal rule {rule!r}")
    fn = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])  # twice the area, outward
    acc = np.zeros((int(inv.max(initial=-1)) + 1, 3))
    for c in range(3):
        np.add.at(acc, inv[F[:, c]], fn)
    N = acc[inv]
    return N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)


def angle_degrees(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(n,) angles between the rows of A and B in degrees (rows of zero length: 180)."""
    a = A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
    b = B / np.maximum(np.linalg.norm(B, axis=1, keepdims=True), 1e-300)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def choose_normals(N: np.ndarray, X: np.ndarray, F: np.ndarray, bound: float) -> tuple[str, float]:
    """The recompute rule whose normals of the rest mesh X stay within `bound` degrees of the input's
    N, the smaller error first, or "carried": (rule, its largest angle)."""
    errs = {r: float(angle_degrees(vertex_normals(X, F, r), N).max(initial=0.0)) for r in NORMAL_RULES}
    rule = min(errs, key=errs.get)
    return (rule, errs[rule]) if errs[rule] <= bound else ("carried", 0.0)


def skinned_normals(N: np.ndarray, idx: np.ndarray, w: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(n,3) rest normals N moved by each vertex's blended rotation sum_j w_ij R_j (R (b,3,3),
    influences idx, w (n,K)), unit length."""
    M = np.einsum("ik,ikab->iab", w, R[idx])
    Y = np.einsum("iab,ib->ia", M, N)
    return Y / np.maximum(np.linalg.norm(Y, axis=1, keepdims=True), 1e-300)


def encode_uv_sets(uv: list, order: np.ndarray, bits: int) -> tuple[bytes, list]:
    """UV sets (each (n,2)) -> (member bytes, [[lo_u, lo_v, span_u, span_v], ...] float32 decimals)."""
    qmax = (1 << bits) - 1
    ranges, cols = [], []
    for U in uv:
        U = np.asarray(U, dtype=np.float64)
        lo = np.asarray(portable(U.min(axis=0)))
        span = np.asarray(portable(np.maximum(U.max(axis=0) - lo, 1e-30)))
        ranges.append([*lo.tolist(), *span.tolist()])
        q = np.clip(np.rint((U - lo) / span * qmax), 0, qmax).astype(np.int64)[order]
        cols.extend(q.T)
    D = np.diff(np.stack(cols), axis=1, prepend=0)  # (c, n) along the traversal order
    return pack_symbols(byte_planes(zigzag(D))), ranges


def decode_uv_sets(data: bytes, n: int, ranges: list, order: np.ndarray, bits: int) -> list:
    """Inverse of `encode_uv_sets`: the UV sets in input order."""
    c = 2 * len(ranges)
    raw = unpack(data, "member 'uv_sets'", max_size=4 * n * c)
    Q = np.cumsum(unzigzag(from_byte_planes(raw, c, n, "member 'uv_sets'")), axis=1).T  # (n, c)
    qmax = (1 << bits) - 1
    out = []
    for t, r in enumerate(ranges):
        r = np.asarray(r, dtype=np.float64)
        U = np.empty((n, 2))
        U[order] = Q[:, 2 * t: 2 * t + 2] / qmax * r[2:] + r[:2]
        out.append(U)
    return out


def _runs(a: np.ndarray) -> list:
    if a.size == 0:
        return []
    cut = np.flatnonzero(np.diff(a)) + 1
    starts = np.concatenate([[0], cut])
    counts = np.diff(np.append(starts, a.size))
    return [[int(a[s]), int(c)] for s, c in zip(starts, counts, strict=True)]


def encode_materials(surface: Surface, m: int, face_order=None) -> dict[str, bytes]:
    """Members ``materials`` and ``image_<i>`` of a surface with materials ({} without); the face
    materials are written in `face_order` (the input face of each decoded face, e.g.
    `skingim.codec.faces.canonical_order`), the order in which the decoder gives the faces."""
    if not surface.materials:
        return {}
    fm = surface.face_material if surface.face_material is not None else np.zeros(m, dtype=np.int64)
    if face_order is not None:
        fm = np.asarray(fm)[face_order]
    doc = {"materials": surface.materials, "textures": surface.textures, "samplers": surface.samplers,
           "images": [{"mimeType": mime, "member": f"image_{i}"}
                      for i, (mime, _) in enumerate(surface.images)],
           "face_material": _runs(np.asarray(fm, dtype=np.int64))}
    out = {"materials": json.dumps(doc, sort_keys=True, separators=(",", ":")).encode("utf-8")}
    out.update({f"image_{i}": bytes(data) for i, (_, data) in enumerate(surface.images)})
    return out


def decode_materials(reader, m: int) -> dict:
    """The ``materials`` member -> {"materials", "textures", "samplers", "images" [(mime, bytes)],
    "face_material" (m,) int64}; FormatError when inconsistent."""
    try:
        doc = json.loads(reader.read("materials", max_size=MAX_MATERIALS_JSON).decode("utf-8"))
        runs = np.asarray(doc["face_material"], dtype=np.int64).reshape(-1, 2)
        mats, images = list(doc["materials"]), list(doc["images"])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise FormatError(f"member 'materials' is malformed ({type(exc).__name__}: {exc})") from None
    mat, count = runs[:, 0], runs[:, 1]
    if count.sum() != m or (count < 1).any() or (mat < -1).any() or (mat >= len(mats)).any():
        raise FormatError(f"member 'materials' gives materials to {int(runs[:, 1].sum())} faces of {m}")
    names = set(reader.names())
    imgs = []
    for im in images:
        name = str(im.get("member", ""))
        if not name.startswith("image_") or name not in names:
            raise FormatError(f"member 'materials' names a missing image member {name!r}")
        imgs.append((str(im.get("mimeType", "")), reader.read(name)))
    return {"materials": mats, "textures": list(doc.get("textures", [])),
            "samplers": list(doc.get("samplers", [])), "images": imgs,
            "face_material": np.repeat(runs[:, 0], runs[:, 1])}
