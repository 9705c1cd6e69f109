"""The steps of a geometry image build, in order: charts, packing, sampling, zippering, the image.

`generate_gim` runs `build_image` up to three times over one set of xatlas charts: at one scale,
with chart scales from the measured resampling error (`adapt`), and with the worst-resampled
vertices pinned as exact seam texels.
"""

from __future__ import annotations

import time

import numpy as np

from skingim.errors import SkingimError
from skingim.gim.charts import atlas_charts, l2_stretch
from skingim.gim.image import GeometryImage
from skingim.gim.pack import ChartLayout, place_charts
from skingim.gim.quantization import dequantize, quantize
from skingim.gim.sample import (
    ChartSampling,
    folded_cells,
    normal_map,
    resampling_error,
    sample_charts,
    sample_vertex_attribute,
)
from skingim.gim.zipper import seam_vertices, triangulate_strips

__all__ = ["MIN_WIDTH", "MAX_WIDTH", "generate_gim", "build_image", "adapted_scales", "worst_resampled",
           "quantization_box", "seam_correspondence"]

MIN_WIDTH, MAX_WIDTH = 32, 1024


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
    vmap, Fa, UVa, chart0 = atlas_charts(V, F, chart_options)
    t_charts = time.perf_counter() - t0
    gi = build_image(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report, None,
                     error_frames=error_frames)
    if adapt:
        mult = adapted_scales(gi.info["chart_error"])
        if mult is not None:
            gi = build_image(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report,
                             gi.info["chart_ids"], mult, error_frames=error_frames)
    pin = worst_resampled(gi, len(V), pin_fraction)
    if pin_vertices is not None and len(pin_vertices):
        pv = np.asarray(pin_vertices, dtype=np.int64)
        if pv.min() < 0 or pv.max() >= len(V):
            raise SkingimError("pinned vertex ids outside the mesh")
        pin = np.union1d(pin, np.flatnonzero(np.isin(vmap, pv)))
    if len(pin):
        gi = build_image(V, F, vmap, Fa, UVa, chart0, width, padding, normals, bbox, report,
                         gi.info["chart_ids"], gi.info["chart_scale"] if adapt else None, pin,
                         error_frames=error_frames)
    gi.info["seconds_charts"] = t_charts
    report(5, 5, "done")
    return gi


def adapted_scales(e: np.ndarray) -> np.ndarray | None:
    """Signal-specialized chart scales from the per-chart resampling error e (n_charts,), or None.

    In the spirit of Sander et al. 2002/2003: the error of a piecewise-linear resampling at texel
    spacing h grows as h^2, so scaling chart c by sqrt(e_c / median e) (clipped to [0.5, 2]) evens out
    the per-chart maximum error at about the same texel count. None when fewer than two charts have
    a known error.
    """
    known = np.isfinite(e) & (e > 0)
    if known.sum() < 2:
        return None
    mult = np.ones(len(e))
    mult[known] = np.clip(np.sqrt(e[known] / np.median(e[known])), 0.5, 2.0)
    return mult


def worst_resampled(gi: GeometryImage, n_vertices: int, pin_fraction: float) -> np.ndarray:
    """Atlas vertices the grid resamples worst (tips, creases), to pin as exact seam texels.

    Those above half the largest error, at most `pin_fraction` of the vertex count (none when 0).
    """
    pin = np.zeros(0, dtype=np.int64)
    if pin_fraction > 0:
        atlas_v, err = gi.info["vertex_error"]
        if len(err):
            cap = max(1, int(pin_fraction * n_vertices))
            order = np.argsort(-err)[:cap]
            pin = atlas_v[order[err[order] > 0.5 * err[order[0]]]]
    return pin


def quantization_box(V: np.ndarray, bbox) -> tuple[np.ndarray, np.ndarray]:
    """(offset, size) of the quantization box: `bbox` or the bounding box of V; empty sides become 1."""
    if bbox is None:
        offset, size = V.min(axis=0), V.max(axis=0) - V.min(axis=0)
    else:
        offset, size = (np.asarray(b, dtype=np.float64) for b in bbox)
    return offset, np.where(size > 0, size, 1.0)


def build_image(V, F, vmap, Fa, UVa0, chart0, width, padding, normals, bbox, report, chart_ids, mult=None,
                pin=None, error_frames=None) -> GeometryImage:
    """Everything after the xatlas charts: packing, sampling, zippering (see `generate_gim`).

    `mult` scales chart `chart_ids[c]` (xatlas chart id) by mult[c] before packing. `pin` lists atlas
    vertices (inside charts) that become exact seam texels inserted into their chart's triangulation.
    """
    report(1, 5, "packing")
    lay = place_charts(Fa, UVa0, chart0, width, padding, chart_ids, mult)
    charted = lay.charted
    stretch_face, stretch_chart, stretch_all = l2_stretch(V, F[charted], lay.UVa[Fa[charted]],
                                                          lay.chart_of_face[charted], lay.n_charts)
    report(2, 5, "sampling")
    smp = sample_charts(lay, Fa, width, pin)
    H0 = lay.chart_rows
    report(3, 5, "zippering")
    loose_faces = F[lay.loose]
    seam_orig = seam_vertices(vmap, smp.Bedge, loose_faces, smp.pin)
    n_orig_seam = len(seam_orig)
    seam_row = H0 + 1
    seam_index = np.full(len(V), -1, dtype=np.int64)
    seam_index[seam_orig] = seam_row * width + np.arange(n_orig_seam)
    offset, size = quantization_box(V, bbox)
    # positions the decoder will see, by global texel id (chart texels, then seam texels)
    Xq = np.zeros((seam_row * width + n_orig_seam, 3))
    Xq[: H0 * width] = sample_vertex_attribute(V, F, smp.tri, smp.bary).reshape(-1, 3)
    Xq[seam_row * width:] = V[seam_orig]
    Xq = dequantize(quantize(Xq, offset, size), offset, size)

    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    # A grid quad whose triangles face against the source under their corners (a fold across a
    # sharp crease) leaves the grid: its cell joins the strip, whose triangulation is repaired.
    interior = smp.interior & ~folded_cells(smp.interior, Xq, smp.tri, fn, width)
    excluded = np.flatnonzero((smp.block & ~interior).ravel())
    ey, ex = np.divmod(excluded, width - 1)
    excluded = ey * width + ex
    strip, extras, strip_stats = triangulate_strips(
        lay.UVp, Fa, lay.chart_of_face, fn, Xq, vmap, smp.Bedge, smp.bseg_chart, smp.chart_img, smp.valid,
        interior, seam_index, lay.n_charts, width, H0, V, F, offset, size, seam_row * width + n_orig_seam,
        smp.pin, lay.chart_of_vertex[smp.pin])
    strip = np.concatenate([strip, seam_index[loose_faces]])
    strip_stats["loose_faces"] = int(lay.loose.sum())

    return assemble_image(V, F, vmap, lay, smp, interior, seam_orig, extras, offset, size, normals,
                          error_frames, strip=strip, excluded_cells=excluded.astype(np.int64),
                          stretch=(stretch_face, stretch_chart, stretch_all), strip_stats=strip_stats)


def assemble_image(V, F, vmap, lay: ChartLayout, smp: ChartSampling, interior, seam_orig, extras,
                   offset, size, normals, error_frames, *, strip, excluded_cells, stretch,
                   strip_stats) -> GeometryImage:
    """The image and its correspondence: chart rows, seam rows, quantized positions, error estimate."""
    width, H0 = smp.valid.shape[1], lay.chart_rows
    seam_row = H0 + 1
    valid_full, tri_full, bary_full, chart_full, seam_vertex = seam_correspondence(
        V, F, smp, seam_row, seam_orig, extras)
    X = sample_vertex_attribute(V, F, tri_full, bary_full)
    Q = quantize(X, offset, size)
    Q[~valid_full] = 0
    nrm = normal_map(V, F, valid_full, tri_full, bary_full) if normals else None
    err_vertex, err, chart_error = resampling_error(V, F, vmap, lay, interior, Q, offset, size, tri_full,
                                                    bary_full, error_frames)
    stretch_face, stretch_chart, stretch_all = stretch
    return GeometryImage(
        width=width, height=valid_full.shape[0], valid=valid_full, Q=Q, offset=offset, size=size, strip=strip,
        excluded_cells=excluded_cells, chart_rows=H0, seam_row=seam_row, n_seam=len(seam_vertex),
        charts=lay.n_charts, l2_stretch=float(stretch_all), chart_stretch=stretch_chart, tri=tri_full,
        bary=bary_full, chart_of_texel=chart_full, seam_vertex=seam_vertex, normals=nrm,
        info={"mirrored_charts": int(lay.mirrored.sum()), "face_stretch": stretch_face,
              "loose_charts": int(lay.dropped.sum()), "pinned_vertices": int(len(smp.pin)),
              "vertex_error": (err_vertex, err),
              "chart_error": chart_error, "chart_ids": lay.kept, "chart_scale": lay.scale, **strip_stats})


def seam_correspondence(V, F, smp: ChartSampling, seam_row: int, seam_orig: np.ndarray, extras: list):
    """The full image's correspondence: chart rows from the sampling, then one seam texel per vertex.

    Returns
    -------
    valid, tri, bary, chart_of_texel : (H,W) arrays of the whole image (H: chart rows, one empty row,
        the seam rows); seam_vertex : (n_seam,) source vertex of every seam texel (-1: a split chord)
    """
    H0, width = smp.valid.shape
    n_orig_seam = len(seam_orig)
    n_seam = n_orig_seam + len(extras)
    seam_lin = seam_row * width + np.arange(n_seam)
    H = seam_row + -(-n_seam // width)
    valid_full = np.zeros((H, width), dtype=bool)
    valid_full[:H0] = smp.valid
    valid_full.ravel()[seam_lin] = True
    tri_full = np.full((H, width), -1, dtype=np.int64)
    tri_full[:H0] = smp.tri
    bary_full = np.zeros((H, width, 3))
    bary_full[:H0] = smp.bary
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
    chart_full[:H0] = smp.chart_img
    seam_vertex = np.concatenate([seam_orig, np.full(len(extras), -1, dtype=np.int64)])
    return valid_full, tri_full, bary_full, chart_full, seam_vertex
