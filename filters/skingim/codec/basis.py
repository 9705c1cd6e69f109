"""Members ``basis`` (rest package) and ``coefs`` (every segment): the residual basis.

Rest domain "vertices": what skinning misses on a frame, r_f (n,3), is coherent across frames (the
flesh of a collapsing horse or a running chicken deforms the same way again and again), so a few
displacement fields - the principal components of the skinning residual - carry most of it. The
decoder adds

    v_f = skin(pose_f) + sum_j c_fj w_j B_j [+ corrections_f]

with B_j (n,3) integer fields (``basis``, sent once), w_j their float scales (the manifest's
``stream.basis.scales``) and c_fj integer coefficients (each segment's ``coefs``). The closed-loop
corrections then fix the vertices the basis leaves above the threshold, so the error bound holds
whatever the basis captures.

Layouts (both: zigzag, 4 byte planes, lzma with the symbol settings of `packing.pack_symbols`):

* ``basis``: 3m rows of n values, row 3j + a the axis a of B_j in the traversal order of the
  ``mesh`` member (Draco's vertex order: neighbours in it are mostly neighbours on the surface),
  each the differences along that order (the first value itself);
* ``coefs``: m rows of f values (the segment's frames), row j the differences of c_j from frame to
  frame within the segment (the first value itself), so a segment decodes on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skingim.codec.packing import (
    LZMA_PRESET,
    byte_planes,
    from_byte_planes,
    pack_symbols,
    unpack,
    unzigzag,
    zigzag,
)
from skingim.errors import FormatError

__all__ = ["BasisInfo", "MAX_COMPONENTS", "encode_basis", "decode_basis", "encode_coefs", "decode_coefs",
           "basis_fields", "bounds"]

MAX_COMPONENTS = 256  # the decoder refuses more (each costs 3n values and a multiply-add per frame)
_LIMIT = (1 << 31) - 1  # zigzag values must fit the 4 byte planes


@dataclass(frozen=True)
class BasisInfo:
    """The manifest's ``stream.basis``: members, component count and the scales w_j."""

    components: int
    scales: list
    member: str = "basis"
    coefs: str = "coefs"

    def to_json(self) -> dict:
        return {"member": self.member, "coefs": self.coefs, "components": self.components,
                "scales": self.scales}

    @classmethod
    def from_json(cls, b) -> BasisInfo:
        if not isinstance(b, dict):
            raise FormatError("manifest entry stream.basis is malformed")
        try:
            m = int(b["components"])
            scales = [float(x) for x in b["scales"]]
        except (KeyError, TypeError, ValueError):
            raise FormatError("manifest entry stream.basis is malformed") from None
        if not 1 <= m <= MAX_COMPONENTS or len(scales) != m or not np.isfinite(scales).all():
            raise FormatError(f"manifest entry stream.basis holds {m} components with {len(scales)} scales "
                              f"(1..{MAX_COMPONENTS} finite scales, one per component)")
        if b.get("member", "basis") != "basis" or b.get("coefs", "coefs") != "coefs":
            raise FormatError("manifest entry stream.basis names unknown members")
        return cls(m, scales)


def _check_range(a: np.ndarray, what: str) -> None:
    if a.size and int(np.abs(a).max()) > _LIMIT // 2:
        raise ValueError(f"{what}: integers beyond 30 bits")


def encode_basis(B: np.ndarray, order: np.ndarray, preset: int = LZMA_PRESET) -> bytes:
    """B (m,n,3) integer fields in input vertex order, order (n,) the traversal order -> bytes
    (`preset`: the lzma preset; cost estimates use a faster one)."""
    B = np.asarray(B, dtype=np.int64)
    m, n = B.shape[:2]
    rows = B[:, order].transpose(0, 2, 1).reshape(3 * m, n)
    d = np.diff(rows, axis=1, prepend=0)
    _check_range(d, "basis")
    return pack_symbols(byte_planes(zigzag(d)), preset)


def decode_basis(data: bytes, m: int, n: int, order: np.ndarray) -> np.ndarray:
    """Inverse of `encode_basis` -> (m,n,3) int64 in input vertex order."""
    raw = unpack(data, "basis member", max_size=12 * m * n)
    d = unzigzag(from_byte_planes(raw, 3 * m, n, "basis member"))
    rows = np.cumsum(d, axis=1).reshape(m, 3, n).transpose(0, 2, 1)
    B = np.empty((m, n, 3), dtype=np.int64)
    B[:, order] = rows
    return B


def encode_coefs(C: np.ndarray) -> bytes:
    """C (f,m) integer coefficients of a segment's frames -> bytes."""
    C = np.asarray(C, dtype=np.int64)
    d = np.diff(C.T, axis=1, prepend=0)
    _check_range(d, "basis coefficients")
    return pack_symbols(byte_planes(zigzag(d)))


def decode_coefs(data: bytes, f: int, m: int) -> np.ndarray:
    """Inverse of `encode_coefs` -> (f,m) int64."""
    raw = unpack(data, "coefs member", max_size=4 * f * m)
    d = unzigzag(from_byte_planes(raw, m, f, "coefs member"))
    return np.cumsum(d, axis=1).T.copy()


def basis_fields(B: np.ndarray, scales) -> np.ndarray:
    """(m, 3n) float64 fields w_j B_j, the rows a frame's coefficients combine (encoder and decoder
    both use this product, so the closed loop sees the decoder's offsets)."""
    B = np.asarray(B, dtype=np.int64)
    w = np.asarray(scales, dtype=np.float64)
    return (B.reshape(len(B), -1).astype(np.float64)) * w[:, None]


def bounds(s: dict, m: dict) -> dict[str, tuple[str, int, bool]]:
    """The member's bound for `skingim.limits` ({member: (compression, decompressed bytes, exact)}) from the
    declared shapes `s` (`limits.declared_shapes`) and the manifest's ``stream.basis``: 3n values per
    component, one coefficient per frame."""
    b = m.get("stream", {}).get("basis")
    if b is None:
        return {}
    c, n, k = BasisInfo.from_json(b).components, s["vertices"], s["frames"]
    return {"basis": ("lzma", 12 * c * n, True), "coefs": ("lzma", 4 * c * k, True)}
