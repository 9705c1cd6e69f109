"""Per-frame Draco baseline: every frame encoded as an independent Draco mesh (no temporal coding).

Draco (Google, https://github.com/google/draco) through DracoPy. Each frame is encoded with
``quantization_bits`` bits per coordinate on a cube whose side is the frame's largest bbox extent,
at ``compression_level`` (0..10, default 10 = smallest). So the decoded error per axis is at most half
a quantization step, ``max_extent / (2**bits - 1) / 2`` (checked in tests/test_metrics.py).

Draco's edgebreaker reorders vertices and faces. To compare corresponding vertices, every frame is
encoded a second time with the original vertex index as a generic uint32 attribute; quantization
depends only on the positions and the grid, so that stream decodes to the same positions and gives
the permutation. Only the size of the plain stream (positions + connectivity) is counted.
"""

from __future__ import annotations

import numpy as np

__all__ = ["draco_animation", "draco_decode_frame", "draco_encode_frame", "quantization_step"]


def quantization_step(V: np.ndarray, bits: int) -> float:
    """Draco's position quantization step for one frame ``V`` (n,3): ``max_extent / (2**bits - 1)``."""
    V = np.asarray(V, dtype=np.float64)
    return float((V.max(axis=0) - V.min(axis=0)).max() / (2**bits - 1))


def draco_encode_frame(V: np.ndarray, F: np.ndarray, bits: int, level: int = 10, *, with_index: bool = False):
    """Encode one frame ``V`` (n,3), ``F`` (m,3) to Draco bytes (optionally carrying vertex indices)."""
    import DracoPy

    if not 1 <= int(bits) <= 30 or not 0 <= int(level) <= 10:
        raise ValueError(f"draco: bits must be in 1..30 and level in 0..10, got {bits}, {level}")
    V = np.ascontiguousarray(V, dtype=np.float32)
    F = np.ascontiguousarray(F, dtype=np.uint32)
    extra = {"index": np.arange(len(V), dtype=np.uint32)[:, None]} if with_index else None
    return DracoPy.encode(
        V, F, quantization_bits=int(bits), compression_level=int(level), generic_attributes=extra
    )


def draco_decode_frame(buf: bytes, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Decode Draco bytes to ``V`` (n,3) float64 and ``F`` (m,3) int64.

    If the stream carries the ``index`` attribute of ``draco_encode_frame(..., with_index=True)``,
    vertices are put back in the original order (``n`` = original count, checked; the copies Draco
    makes of a vertex where two fans meet go back onto it) and faces are expressed in original
    indices.
    """
    import DracoPy

    m = DracoPy.decode(buf)
    V = np.asarray(m.points, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(m.faces, dtype=np.int64).reshape(-1, 3)
    att = m.get_attribute_by_name("index")
    if att is None:
        return V, F
    ix = np.asarray(att["data"]).reshape(-1).astype(np.int64)
    n = len(V) if n is None else int(n)
    # Edgebreaker cuts a vertex where two fans meet into copies, each with the vertex's index
    if len(ix) != len(V) or len(np.unique(ix)) != n or len(V) < n:
        raise ValueError(
            f"draco: decoded {len(V)} vertices with {len(np.unique(ix))} distinct indices, expected {n}"
        )
    out = np.empty((n, 3))
    out[ix] = V
    return out, ix[F]


def _triangle_key(F: np.ndarray) -> np.ndarray:
    """Triangles as a sorted list of sorted index triples (order- and rotation-free comparison)."""
    G = np.sort(np.asarray(F, dtype=np.int64), axis=1)
    return G[np.lexsort(G.T[::-1])]


def draco_animation(P: np.ndarray, F: np.ndarray, bits: int = 8, level: int = 10, progress=None) -> dict:
    """Encode every frame of ``P`` (k,n,3) with faces ``F`` (m,3) and decode it in the original order.

    Returns
    -------
    dict with ``bytes_per_frame`` (k,) int, ``total_bytes``, ``bpvf`` (8 total / (n k)),
    ``decoded`` (k,n,3) float64 in the original vertex order, ``faces`` (m,3) (the original ``F``;
    Draco keeps the triangles, checked), ``bits``, ``level``.
    """
    P = np.asarray(P)
    k, n, _ = P.shape
    sizes = np.zeros(k, dtype=np.int64)
    decoded = np.empty((k, n, 3))
    key = _triangle_key(F)
    for f in range(k):
        sizes[f] = len(draco_encode_frame(P[f], F, bits, level))
        V, Fd = draco_decode_frame(draco_encode_frame(P[f], F, bits, level, with_index=True), n)
        if f == 0 and not np.array_equal(_triangle_key(Fd), key):
            raise ValueError("draco: decoded triangles differ from the input triangles")
        decoded[f] = V
        if progress is not None:
            progress(f + 1, k, f"draco q{bits}")
    total = int(sizes.sum())
    return {
        "bytes_per_frame": sizes,
        "total_bytes": total,
        "bpvf": 8.0 * total / (n * k),
        "decoded": decoded,
        "faces": np.asarray(F, dtype=np.int64),
        "bits": int(bits),
        "level": int(level),
    }
