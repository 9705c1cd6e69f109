"""Zippering: seam texels shared by the charts of a cut, and the seam strips that join them to the grid.

Every original vertex on a chart boundary is stored once, as a seam texel in rows below the charts
(`seam_vertices`), and both charts that share a cut use it. The thin band between a chart's grid
quads and its true boundary is triangulated in the chart's UV plane with those seam texels
(`triangulate_strips`, constrained Delaunay by Shewchuk's Triangle) and repaired (`repair_strip`),
so the rebuilt mesh has the topology of the input (no crack at any seam).
"""

from __future__ import annotations

from functools import partial

import numpy as np

from skingim.errors import SkingimError
from skingim.gim.boundary import order_boundary_vertices, point_in_polygon
from skingim.gim.charts import signed_area2
from skingim.gim.quantization import dequantize, quantize
from skingim.gim.repair import locate, repair_strip

__all__ = ["seam_vertices", "strip_region", "chart_groups", "chart_points", "constrained_strip",
           "new_seam_point", "triangulate_strips"]


def seam_vertices(vmap: np.ndarray, Bedge: np.ndarray, loose_faces: np.ndarray,
                  pin: np.ndarray) -> np.ndarray:
    """(s,) original vertices stored as seam texels, in their order in the seam rows.

    The vertices of chart boundaries ordered along the boundary, then those of loose faces, then
    the pinned vertices (atlas ids `pin`) not already there.
    """
    seam_orig = order_boundary_vertices(vmap[Bedge])
    extra = np.setdiff1d(np.unique(loose_faces), seam_orig)
    seam_orig = np.concatenate([seam_orig, extra])
    return np.concatenate([seam_orig, np.setdiff1d(np.unique(vmap[pin]), seam_orig)])


def strip_region(interior: np.ndarray, valid: np.ndarray, chart_img: np.ndarray, W: int, H0: int):
    """The strip texels and the boundary of the grid-quad region.

    Returns
    -------
    inter : (H0+1,W+1) bool grid quads, padded so that neighbour lookups never go out of bounds
    ys, xs : (s,) texels on or outside the quad region's boundary
    grid_edges : (g,2) int64 quad-region boundary edges between texel centres (linear texel ids)
    """
    Hc = interior.shape[0]  # = H0 - 1
    inter = np.zeros((H0 + 1, W + 1), dtype=bool)
    inter[:Hc, : W - 1] = interior
    corner_cnt = np.zeros((H0 + 1, W + 1), dtype=np.int64)
    for dy in (0, 1):
        for dx in (0, 1):
            corner_cnt[dy:Hc + dy, dx:W - 1 + dx] += interior
    corner_cnt = corner_cnt[:H0, :W]
    strip_texel = valid & (corner_cnt < 4)  # texels on or outside the quad region's boundary
    ys, xs = np.nonzero(strip_texel)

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
    return inter, ys, xs, grid_edges


def chart_groups(key: np.ndarray, n_charts: int):
    """Items grouped by chart: (order, bounds), chart c's items are order[bounds[c]:bounds[c + 1]]."""
    order = np.argsort(key, kind="stable")
    bounds = np.searchsorted(key[order], np.arange(n_charts + 1))
    return order, bounds


def chart_points(segs, txy, gsel, pins, UVp, vmap, seam_index, W: int):
    """The points and constraints of one chart's strip triangulation.

    Parameters
    ----------
    segs : (b,2) boundary edges (atlas vertices); txy : (s,2) strip texels (x, y)
    gsel : (g,2) quad-region boundary edges (linear texel ids); pins : (p,) pinned atlas vertices
    UVp : (na,2) packed UVs; vmap : (na,) source vertex; seam_index : (n,) seam texel of a vertex

    Returns
    -------
    pts_id : global id of every point: seam texel of the original vertex, or the chart texel;
        pinned vertices come last and take part in no segment
    pts_uv : (q,2) their UVs; S : (c,2) constraint segments over local point ids
    """
    bverts = np.unique(segs)
    tex_lin = txy[:, 1] * W + txy[:, 0]
    pts_id = np.concatenate([seam_index[vmap[bverts]], tex_lin, seam_index[vmap[pins]]])
    pts_uv = np.concatenate([UVp[bverts], txy.astype(np.float64), UVp[pins]])
    local = np.full(max(int(bverts.max()) + 1, 1), -1, dtype=np.int64)
    local[bverts] = np.arange(len(bverts))
    S = [local[segs]]
    if len(gsel):
        lut = {int(t): len(bverts) + i for i, t in enumerate(tex_lin)}
        S.append(np.array([[lut[int(a)], lut[int(b)]] for a, b in gsel], dtype=np.int64))
    return pts_id, pts_uv, np.concatenate(S)


def constrained_strip(pts_uv, S, seg_uv, inter, W: int, H0: int, c: int):
    """Strip triangles of one chart (local point ids, CCW in (x, y)), or None when Triangle gives none.

    The constrained triangulation of the points keeps the triangles inside the chart boundary
    (`seg_uv`, even-odd) whose centroid is outside every grid quad.
    """
    import triangle as tr

    res = tr.triangulate({"vertices": pts_uv, "segments": S.astype(np.int32)}, "pQ")
    if len(res.get("vertices", [])) != len(pts_uv):
        raise SkingimError(f"chart {c}: seam triangulation needed extra points; try another width")
    Tl = res.get("triangles", np.zeros((0, 3), dtype=np.int64)).astype(np.int64)
    if len(Tl) == 0:
        return None
    cen = pts_uv[Tl].mean(axis=1)
    cx = np.floor(cen[:, 0]).astype(np.int64)
    cy = np.floor(cen[:, 1]).astype(np.int64)
    in_quad = inter[np.clip(cy, 0, H0), np.clip(cx, 0, W)] & (cx >= 0) & (cy >= 0)
    Tl = Tl[point_in_polygon(cen, seg_uv) & ~in_quad]
    return np.where(signed_area2(pts_uv[Tl])[:, None] < 0, Tl[:, [0, 2, 1]], Tl)  # CCW in (x, y)


def new_seam_point(m, faces, chart_uv, extras, V, F, offset, size, extra_base):
    """A seam texel at UV point m of a chart: appended to `extras` as (source face, barycentrics).

    Returns its global texel id and its quantized position.
    """
    t, b = locate(m[None], chart_uv)
    extras.append((int(faces[t[0]]), b[0]))
    X = b[0] @ V[F[faces[t[0]]]]
    return extra_base + len(extras) - 1, dequantize(quantize(X, offset, size), offset, size)


def triangulate_strips(UVp, Fa, chart_of_face, fn, Xq, vmap, Bedge, bseg_chart, chart_img, valid,
                       interior, seam_index, n_charts, W, H0, V, F, offset, size, extra_base, pin,
                       pin_chart):
    """Constrained triangulation of every chart's seam strip (between grid quads and the chart boundary).

    The strip of a chart is triangulated in its UV plane with the chart boundary edges and the grid-quad
    region's boundary as constraints (no extra points). A strip triangle whose 3-D normal (from the
    quantized positions the decoder sees) opposes the source surface under its centroid, or whose
    3-D area is zero, is repaired by flipping a non-constrained edge when both new triangles are good.

    Returns
    -------
    (t,3) triangles over linear texel indices (chart texels and seam texels), the (source face,
    barycentrics) of the seam texels added to split chords, and counts of the repair
    (strip_bad_before, strip_bad_after, split_chords).
    """
    inter, ys, xs, grid_edges = strip_region(interior, valid, chart_img, W, H0)
    seam_lo = int(seam_index.max()) + 1 - int((seam_index >= 0).sum()) if (seam_index >= 0).any() else 0
    seg_order, seg_bounds = chart_groups(bseg_chart, n_charts)
    tex_order, tex_bounds = chart_groups(chart_img[ys, xs], n_charts)
    g_order, g_bounds = chart_groups(chart_img.ravel()[grid_edges[:, 0]], n_charts)
    f_order, f_bounds = chart_groups(chart_of_face, n_charts)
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
        pts_id, pts_uv, S = chart_points(segs, np.stack([xs[tsel], ys[tsel]], 1), gsel, pin[pin_chart == c],
                                         UVp, vmap, seam_index, W)
        Tl = constrained_strip(pts_uv, S, UVp[segs], inter, W, H0, c)
        if Tl is None:
            continue
        n_extra_before = len(extras)
        faces = f_order[f_bounds[c]:f_bounds[c + 1]]
        chart_uv = UVp[Fa[faces]]
        new_point = partial(new_seam_point, faces=faces, chart_uv=chart_uv, extras=extras, V=V, F=F,
                            offset=offset, size=size, extra_base=extra_base)
        Tl, nb, na = repair_strip(Tl, pts_uv, Xq[pts_id], S, chart_uv, fn[faces], pts_id, used, new_point,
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
