"""The geometry image: its texels, the mesh they rebuild (grid quads and seam strips) and its files."""

from __future__ import annotations

import json
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skingim.errors import FormatError
from skingim.gim.files import atomic_write, pack_ints, read_json, read_png, unpack_ints, write_png
from skingim.gim.quantization import QMAX, dequantize

__all__ = ["SCHEMA", "SCHEMA_VERSION", "GeometryImage"]

SCHEMA = "skingim.gim"
SCHEMA_VERSION = 1


@dataclass
class GeometryImage:
    """A multi-chart geometry image.

    Attributes
    ----------
    width, height : image size in texels; rows [0, chart_rows) hold charts, rows from seam_row hold the
        seam texels (one per shared boundary vertex, row-major).
    valid : (H,W) bool, texels that are vertices of the reconstruction
    Q : (H,W,3) uint16 quantized positions (zero where invalid)
    offset, size : (3,) float64 bounding box offset o and size s (v = Q / 65535 * s + o)
    strip : (t,3) int64 seam-strip triangles as linear texel indices (y * W + x)
    excluded_cells : (e,) int64 linear index of the top-left texel of 2x2 valid blocks that are not
        grid quads (a chart boundary crosses them)
    chart_rows, seam_row, n_seam : layout of the image
    charts : number of charts; l2_stretch : atlas L2 stretch (1 is ideal); chart_stretch : (charts,)
    tri, bary : (H,W) int64 and (H,W,3) float64 exact correspondence with the source mesh (only for
        images generated in this session, not stored in the files; tri = -1 where invalid)
    chart_of_texel : (H,W) int64 chart id (-1 invalid or seam texel)
    """

    width: int
    height: int
    valid: np.ndarray
    Q: np.ndarray
    offset: np.ndarray
    size: np.ndarray
    strip: np.ndarray
    excluded_cells: np.ndarray
    chart_rows: int
    seam_row: int
    n_seam: int
    charts: int
    l2_stretch: float
    chart_stretch: np.ndarray
    tri: np.ndarray | None = None
    bary: np.ndarray | None = None
    chart_of_texel: np.ndarray | None = None
    seam_vertex: np.ndarray | None = None
    normals: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    # ----------------------------------------------------------------------------------------------
    @property
    def texels_used(self) -> int:
        return int(self.valid.sum())

    def vertex_texels(self) -> np.ndarray:
        """(nv,) linear texel index of every vertex of the reconstruction, in vertex order."""
        return np.flatnonzero(self.valid.ravel())

    def positions(self) -> np.ndarray:
        """(H,W,3) float64 dequantized texel positions."""
        return dequantize(self.Q, self.offset, self.size)

    def faces(self) -> np.ndarray:
        """(m,3) int64 triangles of the reconstruction over vertex indices (see `vertex_texels`)."""
        W = self.width
        lin = self.vertex_texels()
        vid = np.full(self.width * self.height, -1, dtype=np.int64)
        vid[lin] = np.arange(len(lin))
        v = self.valid[: self.chart_rows]
        block = v[:-1, :-1] & v[:-1, 1:] & v[1:, :-1] & v[1:, 1:]
        ys, xs = np.nonzero(block)
        cells = ys * W + xs
        if len(self.excluded_cells):
            cells = cells[~np.isin(cells, self.excluded_cells)]
        a, b, c, d = cells, cells + 1, cells + W + 1, cells + W  # (x,y) (x+1,y) (x+1,y+1) (x,y+1)
        P = self.positions().reshape(-1, 3)
        ac = np.linalg.norm(P[a] - P[c], axis=1)
        bd = np.linalg.norm(P[b] - P[d], axis=1)
        use_ac = ac <= bd
        # UV is (x, y) with y growing downwards in the image; charts are packed so that triangles
        # listed counter-clockwise in (x, y) keep the source orientation.
        t1 = np.where(use_ac[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
        t2 = np.where(use_ac[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
        T = np.concatenate([t1, t2, self.strip])
        return vid[T]

    def reconstruct(self) -> tuple[np.ndarray, np.ndarray]:
        """The mesh rebuilt from the image alone: (V (nv,3) float64, F (m,3) int64)."""
        P = self.positions().reshape(-1, 3)
        return P[self.vertex_texels()], self.faces()

    # ----------------------------------------------------------------------------------------------
    def main_dict(self) -> dict:
        """The versioned main file (JSON-serializable)."""
        return {
            "schema": SCHEMA,
            "version": SCHEMA_VERSION,
            "width": self.width,
            "height": self.height,
            "offset": [float(x) for x in self.offset],
            "size": [float(x) for x in self.size],
            "quantization_bits": 16,
            "chart_rows": self.chart_rows,
            "seam_row": self.seam_row,
            "n_seam": self.n_seam,
            "charts": self.charts,
            "l2_stretch": self.l2_stretch,
            "chart_stretch": [round(float(x), 6) for x in self.chart_stretch],
            "seam": {
                "strip_triangles": pack_ints(self.strip.ravel()),
                "excluded_cells": pack_ints(self.excluded_cells),
            },
            "textures": {"positions": "gim.png", **({"normals": "normals.png"} if self.normals is not None
                                                     else {})},
        }

    def save(self, directory: str | os.PathLike) -> dict[str, int]:
        """Write `gim.json`, `gim.png` (16-bit RGBA, alpha = validity) and `normals.png` if present.

        Files are written to temporary names and renamed, so a failure leaves no partial output.
        Returns the bytes written per file.
        """
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        rgba = np.zeros((self.height, self.width, 4), dtype=np.uint16)
        rgba[..., :3] = self.Q
        rgba[..., 3] = np.where(self.valid, QMAX, 0)
        sizes = {}
        sizes["gim.png"] = write_png(d / "gim.png", rgba)
        if self.normals is not None:
            sizes["normals.png"] = write_png(d / "normals.png", self.normals)
        sizes["gim.json"] = atomic_write(d / "gim.json", json.dumps(self.main_dict()).encode())
        return sizes

    @classmethod
    def load(cls, directory: str | os.PathLike) -> GeometryImage:
        """Read a geometry image written by `save` (no source correspondence)."""
        d = Path(directory)
        main = read_json(d / "gim.json")
        if main.get("schema") != SCHEMA:
            raise FormatError(f"{d / 'gim.json'}: not a skingim geometry image main file")
        if main.get("version") != SCHEMA_VERSION:
            raise FormatError(f"{d / 'gim.json'}: unsupported version {main.get('version')!r} "
                              f"(this build reads version {SCHEMA_VERSION})")
        rgba = read_png(d / "gim.png")
        W, H = int(main["width"]), int(main["height"])
        if rgba.shape != (H, W, 4) or rgba.dtype != np.uint16:
            raise FormatError(f"{d / 'gim.png'}: expected a {W}x{H} 16-bit RGBA image, got shape "
                              f"{rgba.shape} {rgba.dtype}")
        normals = read_png(d / "normals.png") if "normals" in main.get("textures", {}) else None
        return cls.from_arrays(main, rgba, normals)

    @classmethod
    def from_arrays(cls, main: dict, rgba: np.ndarray, normals: np.ndarray | None = None) -> GeometryImage:
        try:
            strip = unpack_ints(main["seam"]["strip_triangles"]).reshape(-1, 3)
            excluded = unpack_ints(main["seam"]["excluded_cells"])
            valid = rgba[..., 3] > 0
            gi = cls(width=int(main["width"]), height=int(main["height"]), valid=valid,
                     Q=np.ascontiguousarray(rgba[..., :3]), offset=np.asarray(main["offset"], float),
                     size=np.asarray(main["size"], float), strip=strip, excluded_cells=excluded,
                     chart_rows=int(main["chart_rows"]), seam_row=int(main["seam_row"]),
                     n_seam=int(main["n_seam"]), charts=int(main["charts"]),
                     l2_stretch=float(main["l2_stretch"]),
                     chart_stretch=np.asarray(main["chart_stretch"], float), normals=normals)
        except (KeyError, TypeError, ValueError, zlib.error) as exc:
            raise FormatError(f"geometry image main file is malformed: {exc}") from None
        n = gi.width * gi.height
        if len(strip) and (strip.min() < 0 or strip.max() >= n or not valid.ravel()[strip].all()):
            raise FormatError("geometry image seam table refers to texels that are not valid")
        return gi
