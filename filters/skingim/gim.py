"""Multi-chart geometry images (MCGIM) of a rest-pose mesh.

The rest pose is cut into charts and each chart is parameterized with low stretch (xatlas), the charts
are packed into one image of width W (the level-of-detail knob) and every texel inside a chart stores
its 3-D position, quantized to 16 bits per channel relative to the model's bounding box (offset o,
size s; the decoder computes v = q / 65535 * s + o, Algorithm 1 of Fusek et al. 2021). Sander et al.
2003 ("Multi-chart geometry images") is the model for the construction.

Zippering. The mesh rebuilt from the image is made of

* grid quads: every 2x2 block of valid texels of one chart whose square lies inside the chart gives two
  triangles, split along the shorter 3-D diagonal;
* seam strips: the thin band between the grid quads and the chart's true boundary is triangulated
  (constrained triangulation in the chart's UV plane, Shewchuk's Triangle) with the chart's boundary
  vertices. Those boundary vertices are original mesh vertices on a cut; each is stored once, as a
  *seam texel* in extra rows below the charts, and both charts that share a cut use it. Seam texels
  therefore decode to one vertex whatever a later stage adds to them (skinning maps, differential
  texture), and the rebuilt mesh has the topology of the input (no crack at any seam).
  A strip chord that would repeat an edge another chart already has is flipped or split by a new
  seam texel; faces xatlas leaves out of every chart, and charts it collapses or welds (colocated
  vertices), are kept as source faces over seam texels.

Level of detail. One global scale fits the packed charts into about a W x W square; with `adapt`,
a second pass scales each chart by the square root of its measured resampling error
(signal-specialized, Sander et al. 2002), and the few worst-resampled vertices are pinned as exact
seam texels.

Every texel keeps its exact correspondence with the source mesh (triangle id and barycentric
coordinates); later stages sample weights and differential targets through it.
"""

from __future__ import annotations

import base64
import json
import os
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skingim.errors import FormatError, SkingimError

SCHEMA = "skingim.gim"
SCHEMA_VERSION = 1
QMAX = 65535  # 16-bit quantization of positions
MIN_WIDTH, MAX_WIDTH = 32, 1024
# Texels closer than this (in texels) to a chart boundary are dropped: the seam strip covers them, and
# keeping them would create sliver triangles that 16-bit quantization could flip.
BOUNDARY_MARGIN = 0.2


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
                "strip_triangles": _pack_ints(self.strip.ravel()),
                "excluded_cells": _pack_ints(self.excluded_cells),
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
        sizes["gim.png"] = _write_png(d / "gim.png", rgba)
        if self.normals is not None:
            sizes["normals.png"] = _write_png(d / "normals.png", self.normals)
        sizes["gim.json"] = _atomic_write(d / "gim.json", json.dumps(self.main_dict()).encode())
        return sizes

    @classmethod
    def load(cls, directory: str | os.PathLike) -> GeometryImage:
        """Read a geometry image written by `save` (no source correspondence)."""
        d = Path(directory)
        main = _read_json(d / "gim.json")
        if main.get("schema") != SCHEMA:
            raise FormatError(f"{d / 'gim.json'}: not a skingim geometry image main file")
        if main.get("version") != SCHEMA_VERSION:
            raise FormatError(f"{d / 'gim.json'}: unsupported version {main.get('version')!r} "
                              f"(this build reads version {SCHEMA_VERSION})")
        rgba = _read_png(d / "gim.png")
        W, H = int(main["width"]), int(main["height"])
        if rgba.shape != (H, W, 4) or rgba.dtype != np.uint16:
            raise FormatError(f"{d / 'gim.png'}: expected a {W}x{H} 16-bit RGBA image, got shape "
                              f"{rgba.shape} {rgba.dtype}")
        normals = _read_png(d / "normals.png") if "normals" in main.get("textures", {}) else None
        return cls.from_arrays(main, rgba, normals)

    @classmethod
    def from_arrays(cls, main: dict, rgba: np.ndarray, normals: np.ndarray | None = None) -> GeometryImage:
        try:
            strip = _unpack_ints(main["seam"]["strip_triangles"]).reshape(-1, 3)
            excluded = _unpack_ints(main["seam"]["excluded_cells"])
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


# --------------------------------------------------------------------------------------------------
# generation


def generate_gim(V: np.ndarray, F: np.ndarray, width: int = 256, *, chart_options: dict | None = None,
                 padding: int = 1, normals: bool = False, bbox: tuple[np.ndarray, np.ndarray] | None = None,
                 adapt: bool = True, pin_fraction: float = 0.01, error_frames=None,
                 pin_vertices=None, progress=None) -> GeometryImage:
    """Build the multi-chart geometry image of a triangle mesh.

    Parameters
    ----------
    V : (n,3) float array, rest-pose vertex positions
    F : (m,3) int array, triangles
    width : image width W in texels, 32 to 1024 (the level of detail); the height follows from the
        packing (the packed charts fill about a W x W square, plus the seam rows).
    chart_options : xatlas ChartOptions fields (e.g. ``{"max_cost": 2.0, "max_iterations": 1}``)
    padding : empty texels between packed charts (at least 1, so charts never share texels or quads)
    normals : also compute an 8-bit normal map (interpolated vertex normals)
    bbox : (offset, size) of the quantization box; defaults to the bounding box of V. An animation
        codec passes the box of all frames so that one box serves every texture.
    adapt : scale charts by their measured resampling error (one extra pass), so that
        detailed charts get more texels; False packs all charts at one scale as xatlas does.
    pin_fraction : at most this fraction of the vertices, those the grid resamples worst, are kept
        exactly as seam texels (0 disables it).
    error_frames : optional (k',n,3) further poses of the same mesh; the resampling error that drives
        `adapt` and pinning is then the largest over the rest pose and these poses (an animation codec
        passes a few of its frames, so charts that bend are not shrunk for being flat at rest).
    pin_vertices : optional source vertex ids to pin as exact seam texels as well (the codec's
        connectivity "original" pins the vertices the texels cannot follow)
    progress : optional callback progress(done, total, message)

    Returns
    -------
    GeometryImage with the exact texel correspondence (tri, bary) filled in.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if not (MIN_WIDTH <= int(width) <= MAX_WIDTH):
        raise SkingimError(f"width {width} out of range: expected {MIN_WIDTH} to {MAX_WIDTH}")
    if padding < 1:
        raise SkingimError("padding must be at least 1 texel")
    width = int(width)
    report = progress or (lambda *a: None)
    t0 = time.perf_counter()

    report(0, 5, "charts")
    vmap, Fa, UVa, chart0 = _atlas_charts(V, F, chart_options)
    t_charts = time.perf_counter() - t0
    gi = _build(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report, None,
                error_frames=error_frames)
    if adapt:
        # Signal-specialized chart scales (in the spirit of Sander et al. 2002/2003): the error of
        # a piecewise-linear resampling at texel spacing h grows as h^2, so scaling chart c by
        # sqrt(e_c / median e) evens out the per-chart maximum error at about the same texel count.
        e = gi.info["chart_error"]
        known = np.isfinite(e) & (e > 0)
        if known.sum() >= 2:
            mult = np.ones(len(e))
            mult[known] = np.clip(np.sqrt(e[known] / np.median(e[known])), 0.5, 2.0)
            gi = _build(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report,
                        gi.info["chart_ids"], mult, error_frames=error_frames)
    pin = np.zeros(0, dtype=np.int64)
    if pin_fraction > 0:
        # Vertices the grid resamples worst (tips, creases) are pinned as exact seam texels: those
        # above half the largest error, at most `pin_fraction` of the vertex count.
        atlas_v, err = gi.info["vertex_error"]
        if len(err):
            cap = max(1, int(pin_fraction * len(V)))
            order = np.argsort(-err)[:cap]
            pin = atlas_v[order[err[order] > 0.5 * err[order[0]]]]
    if pin_vertices is not None and len(pin_vertices):
        pv = np.asarray(pin_vertices, dtype=np.int64)
        if pv.min() < 0 or pv.max() >= len(V):
            raise SkingimError("pinned vertex ids outside the mesh")
        pin = np.union1d(pin, np.flatnonzero(np.isin(vmap, pv)))
    if len(pin):
        gi = _build(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report,
                    gi.info["chart_ids"], gi.info["chart_scale"] if adapt else None, pin,
                    error_frames=error_frames)
    gi.info["seconds_charts"] = t_charts
    report(5, 5, "done")
    return gi


# the charts of the last mesh: the codec builds the geometry image of one rest pose twice (the
# second time with pinned vertices), and xatlas' chart search is the costliest part of a build
_ATLAS_CACHE: dict = {}


def _atlas_charts(V: np.ndarray, F: np.ndarray, chart_options: dict | None):
    """xatlas charts of (V, F): (vmap (na,), Fa (m,3) atlas faces, UVa (na,2) in atlas texels,
    chart0 (na,) chart of every atlas vertex, -1 outside charts). xatlas is deterministic, so the
    result of the last mesh is kept (keyed by a digest of the arrays and the options) and
    returned again, as copies, for the same input."""
    import hashlib

    import xatlas

    Vf = np.ascontiguousarray(V, dtype=np.float32)
    Fu = np.ascontiguousarray(F, dtype=np.uint32)
    opts = sorted((chart_options or {}).items())
    key = (hashlib.blake2b(Vf.tobytes() + b"|" + Fu.tobytes(), digest_size=16).hexdigest(), repr(opts))
    hit = _ATLAS_CACHE.get(key)
    if hit is not None:
        return tuple(a.copy() for a in hit)
    atlas = xatlas.Atlas()
    atlas.add_mesh(Vf, Fu)
    co = xatlas.ChartOptions()
    for k, value in opts:
        if not hasattr(co, k):
            raise SkingimError(f"unknown xatlas chart option {k!r}")
        setattr(co, k, value)
    po = xatlas.PackOptions()
    po.resolution = 1024
    po.padding = 1
    atlas.generate(co, po)
    vmap, Fa, UVa = atlas[0]
    vmap = vmap.astype(np.int64)
    Fa = Fa.astype(np.int64)
    if not np.array_equal(vmap[Fa], F):
        raise SkingimError("xatlas changed the face order; cannot keep the texel correspondence")
    UVa = UVa.astype(np.float64) * np.array([atlas.width, atlas.height], dtype=np.float64)
    chart0 = atlas.get_mesh_vertex_assignment(0)[1].astype(np.int64)
    chart0[chart0 == 0xFFFFFFFF] = -1
    _ATLAS_CACHE.clear()
    _ATLAS_CACHE[key] = (vmap, Fa, UVa, chart0)
    return vmap.copy(), Fa.copy(), UVa.copy(), chart0.copy()


def _build(V, F, vmap, Fa, UVa0, chart0, width, padding, normals, bbox, report, chart_ids, mult=None,
           pin=None, error_frames=None):
    """Everything after the xatlas charts: packing, sampling, zippering (see `generate_gim`).

    `mult` scales chart `chart_ids[c]` (xatlas chart id) by mult[c] before packing. `pin` lists atlas
    vertices (inside charts) that become exact seam texels inserted into their chart's triangulation.
    """
    # xatlas leaves (near-)degenerate faces out of every chart; they are kept as loose faces over
    # seam texels so that the rebuilt mesh keeps the source's topology. A chart that packing
    # shrinks to (almost) a point cannot be triangulated in its plane: its faces become loose too.
    dropped = np.zeros(int(chart0.max()) + 2, dtype=bool)
    # xatlas welds colocated vertices (e.g. the UV-seam splits of glTF meshes) to one UV point of a
    # chart: the chart then has a zero-width slit no planar triangulation can follow, so it is kept
    # as loose faces too.
    inc = chart0 >= 0
    key = np.concatenate([chart0[inc, None].astype(np.float64), np.round(UVa0[inc] * 1e6)], axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    dropped[np.unique(chart0[inc][cnt[inv.ravel()] > 1])] = True
    report(1, 5, "packing")
    for _ in range(4):
        c0 = np.where((chart0 >= 0) & ~dropped[chart0], chart0, -1)
        loose = (c0[Fa] < 0).any(axis=1)
        kept = np.unique(c0[c0 >= 0])
        renum = np.full(len(dropped) + 1, -1, dtype=np.int64)
        renum[kept] = np.arange(len(kept))
        chart_of_vertex = renum[c0]  # -1 indexes the last entry, which stays -1
        chart_of_face = chart_of_vertex[Fa[:, 0]]
        chart_of_face[loose] = -1
        n_charts = len(kept)
        charted = np.flatnonzero(~loose)

        # Orientation: a mirrored chart is flipped in u so that every chart is counter-clockwise.
        UVa = UVa0.copy()
        area_uv = _signed_area2(UVa[Fa[charted]])
        chart_area = np.bincount(chart_of_face[charted], weights=area_uv, minlength=n_charts)
        mirrored = chart_area < 0
        if mirrored.any():
            flip = (chart_of_vertex >= 0) & mirrored[np.maximum(chart_of_vertex, 0)]
            UVa[:, 0] = np.where(flip, -UVa[:, 0], UVa[:, 0])
        m = np.ones(n_charts)
        if mult is not None:
            pos = np.searchsorted(chart_ids, kept)
            hit = (pos < len(chart_ids)) & (chart_ids[np.minimum(pos, len(chart_ids) - 1)] == kept)
            m[hit] = mult[pos[hit]]
        UVp, chart_rows = _pack(UVa, chart_of_vertex, n_charts, width, padding, m)
        T2 = UVp[Fa[charted]]
        edge = np.min(np.linalg.norm(T2 - T2[:, [1, 2, 0]], axis=2), axis=1)
        tiny = (edge < 1e-4) | (np.abs(_signed_area2(T2)) < 1e-8)
        if not tiny.any():
            break
        dropped[chart0[Fa[charted[tiny], 0]]] = True

    stretch_face, stretch_chart, stretch_all = l2_stretch(V, F[charted], UVa[Fa[charted]],
                                                          chart_of_face[charted], n_charts)

    report(2, 5, "sampling")
    H0 = chart_rows
    tri, bary = _rasterize(UVp[Fa[charted]], width, H0)
    tri = np.where(tri >= 0, charted[np.maximum(tri, 0)], -1)
    valid = tri >= 0
    chart_img = np.where(valid, chart_of_face[np.maximum(tri, 0)], -1)

    # Chart boundary edges (one incident face in the split-vertex atlas mesh of the charted faces).
    Bedge, Bface = _boundary_edges(Fa[charted])
    Bface = charted[Bface]
    bseg_uv = UVp[Bedge]  # (nb,2,2)
    bseg_chart = chart_of_face[Bface]
    cells_marked, near = _mark_boundary(bseg_uv, bseg_chart, width, H0, BOUNDARY_MARGIN)
    # drop texels too close to a boundary segment of their own chart
    if len(near[0]):
        tex, dist, ch = near
        close = (dist < BOUNDARY_MARGIN) & (chart_img.ravel()[tex] == ch)
        drop = np.unique(tex[close])
        valid.ravel()[drop] = False
        tri.ravel()[drop] = -1
        chart_img.ravel()[drop] = -1

    # Pinned vertices: their cells leave the grid quads and nearby texels are dropped, as for a
    # boundary segment of zero length.
    pin = np.zeros(0, dtype=np.int64) if pin is None else np.asarray(pin, dtype=np.int64)
    pin = pin[chart_of_vertex[pin] >= 0]
    if len(pin):
        pseg = np.repeat(UVp[pin][:, None], 2, axis=1)
        pcells, (ptex, pdist, pch) = _mark_boundary(pseg, chart_of_vertex[pin], width, H0, BOUNDARY_MARGIN)
        cells_marked = np.union1d(cells_marked, pcells)
        close = (pdist < BOUNDARY_MARGIN) & (chart_img.ravel()[ptex] == pch)
        drop = np.unique(ptex[close])
        valid.ravel()[drop] = False
        tri.ravel()[drop] = -1
        chart_img.ravel()[drop] = -1

    # Grid quads: 2x2 blocks of valid texels of one chart, not crossed by a boundary.
    v = valid
    c = chart_img
    block = (v[:-1, :-1] & v[:-1, 1:] & v[1:, :-1] & v[1:, 1:]
             & (c[:-1, :-1] == c[:-1, 1:]) & (c[:-1, :-1] == c[1:, :-1]) & (c[:-1, :-1] == c[1:, 1:]))
    marked = np.zeros((H0, width), dtype=bool)
    marked.ravel()[cells_marked] = True
    interior = block & ~marked[:-1, :-1]

    report(3, 5, "zippering")
    # Seam texels: one per original vertex on a chart boundary, ordered along the boundary.
    seam_orig = _order_boundary_vertices(vmap[Bedge])
    loose_faces = F[loose]
    extra = np.setdiff1d(np.unique(loose_faces), seam_orig)
    seam_orig = np.concatenate([seam_orig, extra])
    seam_orig = np.concatenate([seam_orig, np.setdiff1d(np.unique(vmap[pin]), seam_orig)])
    n_orig_seam = len(seam_orig)
    seam_row = H0 + 1
    seam_index = np.full(len(V), -1, dtype=np.int64)
    seam_index[seam_orig] = seam_row * width + np.arange(n_orig_seam)

    if bbox is None:
        offset, size = V.min(axis=0), V.max(axis=0) - V.min(axis=0)
    else:
        offset, size = (np.asarray(b, dtype=np.float64) for b in bbox)
    size = np.where(size > 0, size, 1.0)
    # positions the decoder will see, by global texel id (chart texels, then seam texels)
    Xq = np.zeros((seam_row * width + n_orig_seam, 3))
    Xq[: H0 * width] = sample_vertex_attribute(V, F, tri, bary).reshape(-1, 3)
    Xq[seam_row * width:] = V[seam_orig]
    Xq = dequantize(quantize(Xq, offset, size), offset, size)

    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    # A grid quad whose triangles face against the source under their corners (a fold across a
    # sharp crease) leaves the grid: its cell joins the strip, whose triangulation is repaired.
    interior &= ~_folded_cells(interior, Xq, tri, fn, width)
    excluded = np.flatnonzero((block & ~interior).ravel())
    ey, ex = np.divmod(excluded, width - 1)
    excluded = ey * width + ex
    strip, extras, strip_stats = _triangulate_strips(
        UVp, Fa, chart_of_face, fn, Xq, vmap, Bedge, bseg_chart, chart_img, valid, interior, seam_index,
        n_charts, width, H0, V, F, offset, size, seam_row * width + n_orig_seam, pin,
        chart_of_vertex[pin])
    strip = np.concatenate([strip, seam_index[loose_faces]])
    strip_stats["loose_faces"] = int(loose.sum())

    # Assemble the image and the correspondence.
    n_seam = n_orig_seam + len(extras)
    seam_lin = seam_row * width + np.arange(n_seam)
    H = seam_row + -(-n_seam // width)
    valid_full = np.zeros((H, width), dtype=bool)
    valid_full[:H0] = valid
    valid_full.ravel()[seam_lin] = True
    tri_full = np.full((H, width), -1, dtype=np.int64)
    tri_full[:H0] = tri
    bary_full = np.zeros((H, width, 3))
    bary_full[:H0] = bary
    # a seam texel of an original vertex: any incident face, one-hot barycentric
    vf = np.full(len(V), -1, dtype=np.int64)
    for c in range(3):
        vf[F[:, c]] = np.arange(len(F))
    st = vf[seam_orig]
    tri_full.ravel()[seam_lin[:n_orig_seam]] = st
    corner = np.argmax(F[st] == seam_orig[:, None], axis=1)
    bary_full.reshape(-1, 3)[seam_lin[:n_orig_seam]] = np.eye(3)[corner]
    if extras:
        tri_full.ravel()[seam_lin[n_orig_seam:]] = [e[0] for e in extras]
        bary_full.reshape(-1, 3)[seam_lin[n_orig_seam:]] = np.array([e[1] for e in extras])
    chart_full = np.full((H, width), -1, dtype=np.int64)
    chart_full[:H0] = chart_img
    seam_vertex = np.concatenate([seam_orig, np.full(len(extras), -1, dtype=np.int64)])

    X = sample_vertex_attribute(V, F, tri_full, bary_full)
    Q = quantize(X, offset, size)
    Q[~valid_full] = 0

    nrm = None
    if normals:
        N = vertex_normals(V, F)
        Nt = sample_vertex_attribute(N, F, tri_full, bary_full)
        Nt /= np.maximum(np.linalg.norm(Nt, axis=-1, keepdims=True), 1e-12)
        nrm = np.where(valid_full[..., None], np.round((Nt * 0.5 + 0.5) * 255), 0).astype(np.uint8)

    # Per-chart resampling error: source vertices inside grid quads against the bilinear
    # interpolation of the quad's (quantized) texel positions; NaN for charts with none.
    cv = chart_of_vertex >= 0
    u = UVp[cv]
    ix = np.floor(u[:, 0]).astype(np.int64)
    iy = np.floor(u[:, 1]).astype(np.int64)
    ok = (ix >= 0) & (iy >= 0) & (ix < width - 1) & (iy < H0 - 1)
    ok[ok] = interior[iy[ok], ix[ok]]
    fx = (u[ok, 0] - ix[ok])[:, None]
    fy = (u[ok, 1] - iy[ok])[:, None]
    x0, y0 = ix[ok], iy[ok]
    # the rest pose (quantized, as the decoder sees it) and any extra poses given for the estimate,
    # whose texels follow their exact correspondence
    err = np.zeros(int(ok.sum()))
    poses = [None] if error_frames is None else [None, *error_frames]
    for Pk in poses:
        Xg = (dequantize(Q, offset, size) if Pk is None
              else sample_vertex_attribute(np.asarray(Pk, dtype=np.float64), F, tri_full, bary_full))
        Vk = V if Pk is None else np.asarray(Pk, dtype=np.float64)
        P = ((1 - fx) * (1 - fy) * Xg[y0, x0] + fx * (1 - fy) * Xg[y0, x0 + 1]
             + (1 - fx) * fy * Xg[y0 + 1, x0] + fx * fy * Xg[y0 + 1, x0 + 1])
        err = np.maximum(err, np.linalg.norm(P - Vk[vmap[cv][ok]], axis=1))
    err_vertex = np.flatnonzero(cv)[ok]  # atlas vertex of each error
    chart_error = np.full(n_charts, np.nan)
    if len(err):
        cc = chart_of_vertex[cv][ok]
        chart_error = np.full(n_charts, -np.inf)
        np.maximum.at(chart_error, cc, err)
        chart_error[~np.isfinite(chart_error)] = np.nan

    return GeometryImage(
        width=width, height=H, valid=valid_full, Q=Q, offset=offset, size=size, strip=strip,
        excluded_cells=excluded.astype(np.int64), chart_rows=H0, seam_row=seam_row, n_seam=n_seam,
        charts=n_charts, l2_stretch=float(stretch_all), chart_stretch=stretch_chart, tri=tri_full,
        bary=bary_full, chart_of_texel=chart_full, seam_vertex=seam_vertex, normals=nrm,
        info={"mirrored_charts": int(mirrored.sum()), "face_stretch": stretch_face,
              "loose_charts": int(dropped.sum()), "pinned_vertices": int(len(pin)),
              "vertex_error": (err_vertex, err),
              "chart_error": chart_error, "chart_ids": kept, "chart_scale": m, **strip_stats})


# --------------------------------------------------------------------------------------------------
# kernels


def quantize(X: np.ndarray, offset: np.ndarray, size: np.ndarray) -> np.ndarray:
    """16-bit quantization relative to a box: round((X - o) / s * 65535), clamped.

    The round-trip error per coordinate is at most s / (2 * 65535).
    """
    q = np.round((np.asarray(X, float) - offset) / size * QMAX)
    return np.clip(q, 0, QMAX).astype(np.uint16)


def dequantize(Q: np.ndarray, offset: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Inverse of `quantize`: Q / 65535 * s + o (Algorithm 1 of the paper)."""
    return Q.astype(np.float64) / QMAX * size + offset


def sample_vertex_attribute(A: np.ndarray, F: np.ndarray, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Interpolate a per-vertex attribute at texels through their correspondence.

    Parameters
    ----------
    A : (n,c) per-vertex attribute (positions, weights, normals, ...)
    F : (m,3) triangles
    tri : (...,) triangle id per texel (-1 invalid)
    bary : (...,3) barycentric coordinates per texel

    Returns
    -------
    (..., c) attribute at every texel (zero where tri = -1)
    """
    t = np.maximum(tri, 0)
    idx = F[t]  # (...,3)
    out = np.einsum("...k,...kc->...c", bary, A[idx])
    out[tri < 0] = 0
    return out


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n,3) area-weighted unit vertex normals."""
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for c in range(3):
        np.add.at(N, F[:, c], fn)
    return N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)


def l2_stretch(V: np.ndarray, F: np.ndarray, UVf: np.ndarray, chart_of_face: np.ndarray, n_charts: int):
    """L2 stretch of a parameterization (Sander et al. 2001), normalized so that 1 is ideal.

    For a triangle with 3-D corners q and texture corners p, the Jacobian columns S_s, S_t of the map
    p -> q give L2(T) = sqrt((|S_s|^2 + |S_t|^2) / 2). A chart's stretch is
    sqrt(sum L2(T)^2 A3(T) / sum A3(T)) * sqrt(sum A2(T) / sum A3(T)) (the scale-invariant form).
    The atlas value uses the same formula over all charts (one common texel scale).

    Returns
    -------
    (per face (m,), per chart (n_charts,), atlas float)
    """
    q = V[F]
    p = UVf
    A2 = np.abs(_signed_area2(p)) / 2
    A3 = np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1) / 2
    s = p[..., 0]
    t = p[..., 1]
    den = np.where(A2 > 0, 2 * A2, np.inf)
    Ss = (q[:, 0] * (t[:, 1] - t[:, 2])[:, None] + q[:, 1] * (t[:, 2] - t[:, 0])[:, None]
          + q[:, 2] * (t[:, 0] - t[:, 1])[:, None]) / den[:, None]
    St = (q[:, 0] * (s[:, 2] - s[:, 1])[:, None] + q[:, 1] * (s[:, 0] - s[:, 2])[:, None]
          + q[:, 2] * (s[:, 1] - s[:, 0])[:, None]) / den[:, None]
    L2sq = (np.sum(Ss**2, 1) + np.sum(St**2, 1)) / 2
    num = np.bincount(chart_of_face, weights=L2sq * A3, minlength=n_charts)
    a3 = np.bincount(chart_of_face, weights=A3, minlength=n_charts)
    a2 = np.bincount(chart_of_face, weights=A2, minlength=n_charts)
    with np.errstate(invalid="ignore", divide="ignore"):
        chart = np.sqrt(num / a3) * np.sqrt(a2 / a3)
        face = np.sqrt(L2sq) * np.sqrt(A2 / np.where(A3 > 0, A3, np.inf))
    total = np.sqrt(num.sum() / a3.sum()) * np.sqrt(a2.sum() / a3.sum())
    return face, np.nan_to_num(chart, nan=1.0), float(total)


def _signed_area2(P: np.ndarray) -> np.ndarray:
    """Twice the signed area of 2-D triangles P (m,3,2)."""
    a = P[:, 1] - P[:, 0]
    b = P[:, 2] - P[:, 0]
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def _pack(UV: np.ndarray, chart_of_vertex: np.ndarray, n_charts: int, width: int, padding: int,
          mult: np.ndarray | None = None):
    """Pack charts into an image of the given width (shelf packing, charts sorted by height).

    Charts keep their relative scale (times `mult`); one global scale is searched so that the packed height is
    close to the width. Texel centres are at integer coordinates; every chart starts at least
    `padding` empty texels away from any other.

    Returns
    -------
    UVp : (nv,2) packed texel coordinates, rows [0, H) used
    H : packed height in texels
    """
    lo = np.full((n_charts, 2), np.inf)
    hi = np.full((n_charts, 2), -np.inf)
    inc = chart_of_vertex >= 0  # vertices of loose faces belong to no chart
    np.minimum.at(lo, chart_of_vertex[inc], UV[inc])
    np.maximum.at(hi, chart_of_vertex[inc], UV[inc])
    chart_of_vertex = np.maximum(chart_of_vertex, 0)
    mult = np.ones(n_charts) if mult is None else np.asarray(mult, dtype=np.float64)
    ext = (hi - lo) * mult[:, None]
    # rotate tall charts by 90 degrees so that shelves are filled better
    tall = ext[:, 1] > ext[:, 0]
    ext_r = np.where(tall[:, None], ext[:, ::-1], ext)
    order = np.argsort(-ext_r[:, 1], kind="stable")

    def layout(scale: float):
        # chart footprint in texel centres: floor(extent * scale) + 1, plus the gutter
        w = np.floor(ext_r * scale).astype(np.int64) + 1 + padding
        x = y = shelf_h = 0
        pos = np.zeros((n_charts, 2), dtype=np.int64)
        for c in order:
            if w[c, 0] > width:
                return None, None
            if x + w[c, 0] > width:
                y += shelf_h
                x = shelf_h = 0
            pos[c] = (x, y)
            x += w[c, 0]
            shelf_h = max(shelf_h, w[c, 1])
        return pos, y + shelf_h

    # largest scale whose packing height stays within the width (bisection on the scale); when the
    # charts' minimal footprints alone do not fit in a square (many charts, small width), allow twice
    # their minimal height instead.
    _, h_min = layout(0.0)
    limit = width if h_min is None else max(width, 2 * h_min)
    area = float(np.sum(ext_r[:, 0] * ext_r[:, 1]))
    s_hi = np.sqrt(width * width / max(area, 1e-12)) * 1.5
    s_lo = 0.0
    for _ in range(40):
        s = 0.5 * (s_lo + s_hi)
        pos, H = layout(s)
        if pos is not None and H <= limit:
            s_lo = s
        else:
            s_hi = s
        if s_hi - s_lo < 1e-4 * s_hi:
            break
    scale = s_lo
    pos, H = layout(scale)
    local = (UV - lo[chart_of_vertex]) * mult[chart_of_vertex, None]
    t = tall[chart_of_vertex]
    # rotation by 90 degrees that keeps orientation: (u, v) -> (ext_v - v, u)
    ev = ext[chart_of_vertex, 1]
    rot = np.stack([ev - local[:, 1], local[:, 0]], axis=1)
    local = np.where(t[:, None], rot, local) * scale
    # centre the chart inside its footprint and shift by half a texel of gutter
    foot = np.floor(ext_r * scale) + 1
    slack = (foot - ext_r * scale)[chart_of_vertex] / 2
    # (u, v) maps to image (x, y) directly; orientation is measured in (x, y) throughout, so a
    # source-ordered face and the quads of `GeometryImage.faces` agree.
    UVp = local + pos[chart_of_vertex] + slack
    return UVp, int(H)


def _rasterize(T: np.ndarray, W: int, H: int):
    """Texel centres (integer x, y) inside 2-D triangles T (m,3,2): triangle id and barycentrics.

    Returns
    -------
    tri : (H,W) int64, -1 where no triangle covers the texel centre
    bary : (H,W,3) float64
    """
    m = len(T)
    lo = np.ceil(T.min(axis=1) - 1e-9).astype(np.int64)
    hi = np.floor(T.max(axis=1) + 1e-9).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi[:, 0] = np.minimum(hi[:, 0], W - 1)
    hi[:, 1] = np.minimum(hi[:, 1], H - 1)
    nx = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    ny = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    cnt = nx * ny
    t = np.repeat(np.arange(m), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    k = np.arange(cnt.sum()) - start
    px = lo[t, 0] + k % nx[t]
    py = lo[t, 1] + k // nx[t]
    a, b, c = T[t, 0], T[t, 1], T[t, 2]
    v0 = b - a
    v1 = c - a
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    dx = px - a[:, 0]
    dy = py - a[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (dx * v1[:, 1] - dy * v1[:, 0]) / den
        l2 = (v0[:, 0] * dy - v0[:, 1] * dx) / den
    l0 = 1 - l1 - l2
    eps = 1e-9
    inside = (den != 0) & (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps)
    lin = (py * W + px)[inside]
    _, first = np.unique(lin, return_index=True)
    sel = np.flatnonzero(inside)[first]
    tri = np.full(H * W, -1, dtype=np.int64)
    bary = np.zeros((H * W, 3))
    lin = py[sel] * W + px[sel]
    tri[lin] = t[sel]
    bary[lin] = np.clip(np.stack([l0[sel], l1[sel], l2[sel]], 1), 0, 1)
    bary[lin] /= bary[lin].sum(1, keepdims=True)
    return tri.reshape(H, W), bary.reshape(H, W, 3)


def _boundary_edges(Fa: np.ndarray):
    """Edges with one incident face in the split-vertex atlas mesh, oriented as in their face."""
    he = np.concatenate([Fa[:, [0, 1]], Fa[:, [1, 2]], Fa[:, [2, 0]]])
    face = np.tile(np.arange(len(Fa)), 3)
    key = np.sort(he, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = cnt[inv.ravel()] == 1
    return he[b], face[b]


def _mark_boundary(seg: np.ndarray, seg_chart: np.ndarray, W: int, H: int, margin: float):
    """Cells crossed by boundary segments, and distances from nearby texels to the segments.

    A cell (x, y) is the square [x, x+1] x [y, y+1] between four texel centres. A cell is marked when
    a segment passes within `margin` of it (separating-axis test against the grown square).

    Returns
    -------
    cells : (c,) linear index y * W + x of marked cells
    near : (texel linear index, distance, chart) for every texel corner of a marked cell and the
        segment that marked it
    """
    a = seg[:, 0]
    b = seg[:, 1]
    lo = np.floor(np.minimum(a, b) - margin).astype(np.int64) - 1
    hi = np.floor(np.maximum(a, b) + margin).astype(np.int64) + 1
    nx = hi[:, 0] - lo[:, 0] + 1
    ny = hi[:, 1] - lo[:, 1] + 1
    cnt = nx * ny
    s = np.repeat(np.arange(len(seg)), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    k = np.arange(cnt.sum()) - start
    cx = lo[s, 0] + k % nx[s]
    cy = lo[s, 1] + k // nx[s]
    x0, x1 = cx - margin, cx + 1 + margin
    y0, y1 = cy - margin, cy + 1 + margin
    A, B = a[s], b[s]
    ok = (np.maximum(A[:, 0], B[:, 0]) >= x0) & (np.minimum(A[:, 0], B[:, 0]) <= x1)
    ok &= (np.maximum(A[:, 1], B[:, 1]) >= y0) & (np.minimum(A[:, 1], B[:, 1]) <= y1)
    d = B - A
    corners_x = np.stack([x0, x1, x1, x0], 1)
    corners_y = np.stack([y0, y0, y1, y1], 1)
    side = d[:, [0]] * (corners_y - A[:, [1]]) - d[:, [1]] * (corners_x - A[:, [0]])
    ok &= (side.max(1) >= 0) & (side.min(1) <= 0)
    ok &= (cx >= 0) & (cy >= 0) & (cx < W) & (cy < H)
    s, cx, cy = s[ok], cx[ok], cy[ok]
    cells = np.unique(cy * W + cx)
    # distances from the four corner texels of each marked cell to the segment
    tx = np.concatenate([cx, cx + 1, cx, cx + 1])
    ty = np.concatenate([cy, cy, cy + 1, cy + 1])
    ss = np.tile(s, 4)
    inb = (tx < W) & (ty < H)
    tx, ty, ss = tx[inb], ty[inb], ss[inb]
    P = np.stack([tx, ty], 1).astype(np.float64)
    A, D = a[ss], b[ss] - a[ss]
    L2 = np.maximum(np.sum(D * D, 1), 1e-300)
    u = np.clip(np.sum((P - A) * D, 1) / L2, 0, 1)
    dist = np.linalg.norm(P - (A + u[:, None] * D), axis=1)
    return cells, (ty * W + tx, dist, seg_chart[ss])


def _order_boundary_vertices(E: np.ndarray) -> np.ndarray:
    """Unique original vertices of boundary edges, ordered by walking the edges (1-D coherence)."""
    verts = np.unique(E)
    if len(verts) == 0:
        return verts
    # a depth-first walk over the boundary graph keeps neighbours next to each other
    import scipy.sparse as sp
    from scipy.sparse.csgraph import depth_first_order

    idx = np.searchsorted(verts, E)
    n = len(verts)
    G = sp.coo_matrix((np.ones(len(idx)), (idx[:, 0], idx[:, 1])), shape=(n, n)).tocsr()
    G = G + G.T
    seen = np.zeros(n, dtype=bool)
    order = []
    for start in range(n):
        if seen[start]:
            continue
        o = depth_first_order(G, start, directed=False, return_predecessors=False)
        seen[o] = True
        order.append(o)
    return verts[np.concatenate(order)]


def _triangulate_strips(UVp, Fa, chart_of_face, fn, Xq, vmap, Bedge, bseg_chart, chart_img, valid,
                        interior, seam_index, n_charts, W, H0, V, F, offset, size, extra_base, pin,
                        pin_chart):
    """Constrained triangulation of every chart's seam strip (between grid quads and the chart boundary).

    The strip of a chart is triangulated in its UV plane with the chart boundary edges and the grid-quad
    region's boundary as constraints (no extra points). A strip triangle whose 3-D normal (from the
    quantized positions the decoder sees) opposes the source surface under its centroid, or whose
    3-D area is zero, is repaired by flipping a non-constrained edge when both new triangles are good.

    Returns
    -------
    (t,3) triangles over linear texel indices (chart texels and seam texels), and counts of the
    repair (strip_bad_before, strip_bad_after).
    """
    import triangle as tr

    Hc = interior.shape[0]  # = H0 - 1
    # interior cells padded so that neighbour lookups never go out of bounds
    inter = np.zeros((H0 + 1, W + 1), dtype=bool)
    inter[:Hc, : W - 1] = interior
    corner_cnt = np.zeros((H0 + 1, W + 1), dtype=np.int64)
    for dy in (0, 1):
        for dx in (0, 1):
            corner_cnt[dy:Hc + dy, dx:W - 1 + dx] += interior
    corner_cnt = corner_cnt[:H0, :W]
    strip_texel = valid & (corner_cnt < 4)  # texels on or outside the quad region's boundary
    ys, xs = np.nonzero(strip_texel)
    tex_chart = chart_img[ys, xs]

    # quad-region boundary edges between texel centres: horizontal edge (x,y)-(x+1,y) borders cells
    # (x,y-1) and (x,y); vertical edge (x,y)-(x,y+1) borders cells (x-1,y) and (x,y)
    up = np.zeros_like(inter)
    up[1:] = inter[:-1]
    left = np.zeros_like(inter)
    left[:, 1:] = inter[:, :-1]
    hy, hx = np.nonzero(inter[:H0, :W] != up[:H0, :W])
    vy, vx = np.nonzero(inter[:H0, :W] != left[:H0, :W])
    grid_edges = np.concatenate([np.stack([hy * W + hx, hy * W + hx + 1], 1),
                                 np.stack([vy * W + vx, (vy + 1) * W + vx], 1)])
    grid_chart = chart_img.ravel()[grid_edges[:, 0]]

    def groups(key):
        order = np.argsort(key, kind="stable")
        bounds = np.searchsorted(key[order], np.arange(n_charts + 1))
        return order, bounds

    seam_lo = int(seam_index.max()) + 1 - int((seam_index >= 0).sum()) if (seam_index >= 0).any() else 0
    seg_order, seg_bounds = groups(bseg_chart)
    tex_order, tex_bounds = groups(tex_chart)
    g_order, g_bounds = groups(grid_chart)
    f_order, f_bounds = groups(chart_of_face)
    out = []
    extras = []  # (source face, barycentrics) of seam texels added to split chords
    bad_before = bad_after = 0
    # Edges between two seam texels already present in the rebuilt mesh: a chord of a strip may not
    # repeat one, or the charts would meet along an edge of three or more triangles.
    seam_pairs = np.sort(seam_index[vmap[Bedge]], axis=1)
    used = {(int(a), int(b)) for a, b in seam_pairs}
    for c in range(n_charts):
        segs = Bedge[seg_order[seg_bounds[c]:seg_bounds[c + 1]]]  # atlas vertex pairs
        tsel = tex_order[tex_bounds[c]:tex_bounds[c + 1]]
        gsel = grid_edges[g_order[g_bounds[c]:g_bounds[c + 1]]]
        bverts = np.unique(segs)
        tex_lin = ys[tsel] * W + xs[tsel]
        pins = pin[pin_chart == c]
        # global id of every point: seam texel of the original vertex, or the chart texel; pinned
        # vertices come last and take part in no segment
        pts_id = np.concatenate([seam_index[vmap[bverts]], tex_lin, seam_index[vmap[pins]]])
        pts_uv = np.concatenate([UVp[bverts], np.stack([xs[tsel], ys[tsel]], 1).astype(np.float64),
                                 UVp[pins]])
        local = np.full(max(int(bverts.max()) + 1, 1), -1, dtype=np.int64)
        local[bverts] = np.arange(len(bverts))
        S = [local[segs]]
        if len(gsel):
            lut = {int(t): len(bverts) + i for i, t in enumerate(tex_lin)}
            S.append(np.array([[lut[int(a)], lut[int(b)]] for a, b in gsel], dtype=np.int64))
        S = np.concatenate(S)
        res = tr.triangulate({"vertices": pts_uv, "segments": S.astype(np.int32)}, "pQ")
        if len(res.get("vertices", [])) != len(pts_uv):
            raise SkingimError(f"chart {c}: seam triangulation needed extra points; try another width")
        Tl = res.get("triangles", np.zeros((0, 3), dtype=np.int64)).astype(np.int64)
        if len(Tl) == 0:
            continue
        cen = pts_uv[Tl].mean(axis=1)
        cx = np.floor(cen[:, 0]).astype(np.int64)
        cy = np.floor(cen[:, 1]).astype(np.int64)
        in_quad = inter[np.clip(cy, 0, H0), np.clip(cx, 0, W)] & (cx >= 0) & (cy >= 0)
        Tl = Tl[_point_in_polygon(cen, UVp[segs]) & ~in_quad]
        Tl = np.where(_signed_area2(pts_uv[Tl])[:, None] < 0, Tl[:, [0, 2, 1]], Tl)  # CCW in (x, y)
        n_extra_before = len(extras)
        faces = f_order[f_bounds[c]:f_bounds[c + 1]]
        chart_uv = UVp[Fa[faces]]

        def new_point(m, faces=faces, chart_uv=chart_uv):
            t, b = _locate(m[None], chart_uv)
            extras.append((int(faces[t[0]]), b[0]))
            X = b[0] @ V[F[faces[t[0]]]]
            return extra_base + len(extras) - 1, dequantize(quantize(X, offset, size), offset, size)

        Tl, nb, na = _repair_strip(Tl, pts_uv, Xq[pts_id], S, chart_uv, fn[faces], pts_id, used, new_point,
                                   seam_lo=seam_lo)
        pts_id = np.concatenate([pts_id, extra_base + np.arange(len(extras) - n_extra_before)
                                 + n_extra_before])
        bad_before += nb
        bad_after += na
        Tg = pts_id[Tl]
        Eg = np.sort(np.concatenate([Tg[:, [0, 1]], Tg[:, [1, 2]], Tg[:, [2, 0]]]), axis=1)
        used.update(map(tuple, Eg[Eg[:, 0] >= seam_lo].tolist()))
        out.append(Tg)
    strip = np.concatenate(out) if out else np.zeros((0, 3), dtype=np.int64)
    return strip, extras, {"strip_bad_before": bad_before, "strip_bad_after": bad_after,
                           "split_chords": len(extras)}


def _folded_cells(interior: np.ndarray, Xq: np.ndarray, tri: np.ndarray, fn: np.ndarray, W: int):
    """(H0-1, W-1) bool: interior cells whose quad triangles (split as `GeometryImage.faces` does)
    oppose the sum of the unit source normals under their three corners."""
    ys, xs = np.nonzero(interior)
    a = ys * W + xs
    b, c, d = a + 1, a + W + 1, a + W
    use_ac = np.linalg.norm(Xq[a] - Xq[c], axis=1) <= np.linalg.norm(Xq[b] - Xq[d], axis=1)
    t1 = np.where(use_ac[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    t2 = np.where(use_ac[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    un = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    tri_lin = tri.ravel()
    bad = np.zeros(len(a), dtype=bool)
    for T in (t1, t2):
        n = np.cross(Xq[T[:, 1]] - Xq[T[:, 0]], Xq[T[:, 2]] - Xq[T[:, 0]])
        ref = un[tri_lin[T]].sum(axis=1)
        bad |= np.sum(n * ref, axis=1) <= 0
    out = np.zeros_like(interior)
    out[ys[bad], xs[bad]] = True
    return out


def _locate(P: np.ndarray, tri_uv: np.ndarray):
    """Chart face under each UV point P (p,2) and its barycentrics (best face when none contains it).

    The best face maximizes the smallest barycentric coordinate of the point (ties: the lowest
    face index). Small inputs test every pair; larger ones first test the 8 faces with the nearest
    centroids (KD-tree): a point strictly inside one of them (smallest coordinate above 1e-9) has
    found the unique face containing it (chart faces do not overlap in UV), any other point is
    tested against every face, so the result equals the all-pairs one."""
    m = len(tri_uv)
    if len(P) * m <= 1 << 16 or m <= 8:
        return _locate_pairs(P, tri_uv)
    from scipy.spatial import cKDTree

    _, cand = cKDTree(tri_uv.mean(axis=1)).query(P, k=8)
    T = tri_uv[cand]  # (p,8,3,2)
    a = T[:, :, 0]
    v0 = T[:, :, 1] - a
    v1 = T[:, :, 2] - a
    d = P[:, None] - a
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d[..., 0] * v1[..., 1] - d[..., 1] * v1[..., 0]) / den
        l2 = (v0[..., 0] * d[..., 1] - v0[..., 1] * d[..., 0]) / den
    worst = np.minimum(np.minimum(l1, l2), 1 - l1 - l2)
    worst = np.where(np.isfinite(worst), worst, -np.inf)
    j = np.argmax(worst, axis=1)
    r = np.arange(len(P))
    t = cand[r, j]
    b = np.clip(np.stack([1 - l1[r, j] - l2[r, j], l1[r, j], l2[r, j]], 1), 0, 1)
    b = b / b.sum(axis=1, keepdims=True)
    rest = np.flatnonzero(~(worst[r, j] > 1e-9))
    if len(rest):
        t[rest], b[rest] = _locate_pairs(P[rest], tri_uv)
    return t, b


def _locate_pairs(P: np.ndarray, tri_uv: np.ndarray):
    """`_locate` by testing every point against every face."""
    a = tri_uv[None, :, 0]
    v0 = tri_uv[None, :, 1] - a
    v1 = tri_uv[None, :, 2] - a
    d = P[:, None] - a
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d[..., 0] * v1[..., 1] - d[..., 1] * v1[..., 0]) / den
        l2 = (v0[..., 0] * d[..., 1] - v0[..., 1] * d[..., 0]) / den
    worst = np.minimum(np.minimum(l1, l2), 1 - l1 - l2)
    worst = np.where(np.isfinite(worst), worst, -np.inf)
    t = np.argmax(worst, axis=1)
    r = np.arange(len(P))
    b = np.clip(np.stack([1 - l1[r, t] - l2[r, t], l1[r, t], l2[r, t]], 1), 0, 1)
    return t, b / b.sum(axis=1, keepdims=True)


def _source_normal(P: np.ndarray, tri_uv: np.ndarray, tri_n: np.ndarray) -> np.ndarray:
    """Normal of the chart face under each UV point P (p,2) (best face when none contains it)."""
    return tri_n[_locate(P, tri_uv)[0]]


def _repair_strip(T, uv, xyz, S, tri_uv, tri_n, gid, used, new_point=None, max_flips: int = 200,
                  seam_lo: int = 0):
    """Edge flips that repair strip triangles.

    A triangle is bad when its 3-D normal (quantized positions) opposes the source face under its
    centroid, when its 3-D area is zero, or when it has a chord (an unconstrained edge) between two
    seam texels that the rebuilt mesh already has elsewhere (`used`, pairs of global ids `gid`). A bad
    triangle's unconstrained edge is flipped when both new triangles are counter-clockwise in UV and
    good.

    A taken chord that no flip frees is split by `new_point(uv) -> (global id, xyz)`.

    Every pair in `used` is of global ids >= `seam_lo` (seam texels), so only the edges between two
    such points are looked up.

    Returns (T, bad before, bad after); T may refer to points appended after the given ones, in the
    order new_point created them.
    """
    constrained = {(int(min(a, b)), int(max(a, b))) for a, b in S}

    def chord_taken(u, v):
        a, b = int(gid[u]), int(gid[v])
        return (min(u, v), max(u, v)) not in constrained and (min(a, b), max(a, b)) in used

    def bad_of(T):
        n = np.cross(xyz[T[:, 1]] - xyz[T[:, 0]], xyz[T[:, 2]] - xyz[T[:, 0]])
        ref = _source_normal(uv[T].mean(axis=1), tri_uv, tri_n)
        bad = (np.sum(n * ref, axis=1) <= 0) | (np.linalg.norm(n, axis=1) == 0)
        seam = np.asarray(gid)[T] >= seam_lo
        both = seam & np.roll(seam, -1, axis=1)  # edges (a, b), (b, c), (c, a)
        for t in np.flatnonzero(both.any(axis=1)):
            a, b, c = T[t]
            if chord_taken(a, b) or chord_taken(b, c) or chord_taken(c, a):
                bad[t] = True
        return bad

    bad = bad_of(T)
    n_before = int(bad.sum())
    if n_before == 0:
        return T, 0, 0
    T = T.copy()
    for _ in range(max_flips):
        if not bad.any():
            break
        edge_of = {}
        for t, (a, b, c) in enumerate(T):
            for u, v in ((a, b), (b, c), (c, a)):
                edge_of[(int(u), int(v))] = t
        changed = False
        for t in np.flatnonzero(bad):
            a, b, c = (int(x) for x in T[t])
            for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
                if (min(u, v), max(u, v)) in constrained or (v, u) not in edge_of:
                    continue
                t2 = edge_of[(v, u)]
                x = int(next(k for k in T[t2] if k != u and k != v))
                cand = np.array([[w, u, x], [w, x, v]])
                if (_signed_area2(uv[cand]) <= 0).any() or bad_of(cand).any():
                    continue
                T[t], T[t2] = cand
                changed = True
                break
            if changed:
                break  # edge map is stale; rebuild it
        if not changed:
            break
        bad = bad_of(T)
    # A chord the flips could not free is split at its UV midpoint by a new seam texel, so the two
    # charts no longer share that edge.
    if new_point is not None:
        for _ in range(max_flips):
            edge_of = {}
            for t, (a, b, c) in enumerate(T):
                for u, v in ((a, b), (b, c), (c, a)):
                    edge_of[(int(u), int(v))] = t
            hit = next(((u, v) for (u, v) in edge_of if chord_taken(u, v) and (v, u) in edge_of), None)
            if hit is None:
                break
            u, v = hit
            t1, t2 = edge_of[(u, v)], edge_of[(v, u)]
            w = int(next(k for k in T[t1] if k != u and k != v))
            x = int(next(k for k in T[t2] if k != u and k != v))
            m = 0.5 * (uv[u] + uv[v])
            g, X = new_point(m)
            p = len(uv)
            uv = np.vstack([uv, m])
            xyz = np.vstack([xyz, X])
            gid = np.append(gid, g)
            T[t1] = (u, p, w)
            T[t2] = (v, p, x)
            T = np.vstack([T, [[p, v, w], [p, u, x]]])
    return T, n_before, int(bad_of(T).sum())


def _point_in_polygon(P: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Even-odd test of points P (p,2) against a set of closed-polygon segments (s,2,2)."""
    a = seg[None, :, 0]
    b = seg[None, :, 1]
    px = P[:, None, 0]
    py = P[:, None, 1]
    cond = (a[..., 1] > py) != (b[..., 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = a[..., 0] + (py - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
    cross = cond & (px < xint)
    return (cross.sum(axis=1) % 2) == 1


# --------------------------------------------------------------------------------------------------
# files


def _pack_ints(a: np.ndarray) -> str:
    """int array -> base64 of zlib-compressed little-endian int32 deltas."""
    a = np.asarray(a, dtype=np.int64).ravel()
    d = np.diff(a, prepend=0).astype("<i4")
    return base64.b64encode(zlib.compress(d.tobytes(), 9)).decode("ascii")


def _unpack_ints(s: str) -> np.ndarray:
    d = np.frombuffer(zlib.decompress(base64.b64decode(s)), dtype="<i4")
    return np.cumsum(d.astype(np.int64))


def _atomic_write(path: Path, data: bytes) -> int:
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
        _write_png_direct(p, img)
        return p.read_bytes()


def decode_png(data: bytes, what: str = "image") -> np.ndarray:
    """Inverse of `encode_png`."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.png"
        p.write_bytes(data)
        return _read_png(p, what)


def _write_png_direct(path: Path, img: np.ndarray) -> None:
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


def _write_png(path: Path, img: np.ndarray) -> int:
    return _atomic_write(path, encode_png(img))


def _read_png(path: Path, what: str | None = None) -> np.ndarray:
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


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FormatError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{path}: not a valid JSON main file ({exc})") from None


# --------------------------------------------------------------------------------------------------
# report


def flipped_quads(gi: GeometryImage, V: np.ndarray, F: np.ndarray) -> int:
    """Grid-quad triangles whose normal opposes the source surface under their corners.

    Strip triangles are checked (and repaired) during generation against the source face under their
    centroid; `gi.info['strip_bad_after']` counts those left.
    """
    Vr, Fr = gi.reconstruct()
    n_quad = len(Fr) - len(gi.strip)
    Fq = Fr[:n_quad]
    lin = gi.vertex_texels()
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    # the source surface under a quad triangle: the unit normals of the faces under its 3 corners
    ref = fn[gi.tri.ravel()[lin[Fq]]].sum(axis=1)
    rn = np.cross(Vr[Fq[:, 1]] - Vr[Fq[:, 0]], Vr[Fq[:, 2]] - Vr[Fq[:, 0]])
    fn = ref
    return int(np.sum(np.sum(fn * rn, axis=1) <= 0))


def gim_report(gi: GeometryImage, V: np.ndarray, F: np.ndarray, *, sizes: dict | None = None,
               seconds: float | None = None, hausdorff: bool = True) -> dict:
    """Summary of a geometry image against its source mesh (the `skingim gim --json` keys).

    Errors are symmetric Hausdorff distances (`skingim.metrics.hausdorff`), percent of the source's
    bounding-box diagonal.
    """
    from skingim.topology import mesh_topology

    Vr, Fr = gi.reconstruct()
    tin = mesh_topology(V, F)
    tout = mesh_topology(Vr, Fr)
    out = {
        "width": gi.width,
        "height": gi.height,
        "charts": gi.charts,
        "l2_stretch": gi.l2_stretch,
        "texels_used": gi.texels_used,
        "seam_texels": gi.n_seam,
        "bytes": int(sum(sizes.values())) if sizes else None,
        "vertices_in": tin["vertices"],
        "faces_in": tin["faces"],
        "vertices_out": tout["vertices"],
        "faces_out": tout["faces"],
        "boundary_loops_in": tin["boundary_loops"],
        "boundary_loops_out": tout["boundary_loops"],
        "components_in": tin["components"],
        "components_out": tout["components"],
        "nonmanifold_edges_in": tin["nonmanifold_edges"],
        "nonmanifold_edges_out": tout["nonmanifold_edges"],
        "degenerate_faces_out": tout["degenerate_faces"],
        "flipped_faces_out": flipped_quads(gi, V, F) + int(gi.info.get("strip_bad_after", 0)),
        "vanished_components": max(tin["components"] - tout["components"], 0),
        # source faces that 16-bit quantization alone makes degenerate (the floor for the output)
        "degenerate_faces_in_16bit": mesh_topology(dequantize(quantize(V, gi.offset, gi.size), gi.offset,
                                                              gi.size), F)["degenerate_faces"],
    }
    if hausdorff:
        from skingim.metrics import hausdorff as hd

        h = hd(V, F, Vr, Fr)
        out["hausdorff_mean_pct"] = h["mean_pct"]
        out["hausdorff_max_pct"] = h["max_pct"]
        out["hausdorff_rms_pct"] = h["rms_pct"]
    if seconds is not None:
        out["seconds"] = seconds
    return out
