"""Packing: the charts placed onto one image of width W (the level of detail) at one global scale.

`place_charts` orients and packs the xatlas charts, dropping the charts the packing shrinks to
(almost) a point: their faces are kept as loose faces over seam texels. `pack_charts` is the shelf
packing itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skingim.gim.charts import orient_charts, signed_area2, welded_charts

__all__ = ["ChartLayout", "place_charts", "chart_multipliers", "pack_charts"]


@dataclass
class ChartLayout:
    """The charts as packed into the image.

    Attributes
    ----------
    chart_of_vertex : (na,) int64 packed chart of every atlas vertex (-1: loose or outside charts)
    chart_of_face : (m,) int64 packed chart of every face (-1: loose)
    loose : (m,) bool faces outside every kept chart; charted : (mc,) int64 the other faces
    n_charts : number of packed charts; kept : (n_charts,) xatlas chart id of every packed chart
    UVa : (na,2) oriented atlas UVs; UVp : (na,2) packed texel coordinates
    chart_rows : packed height in texels; scale : (n_charts,) chart scale multipliers used
    mirrored : (n_charts,) bool charts flipped in u; dropped : (xatlas charts + 2,) bool loose charts
    """

    chart_of_vertex: np.ndarray
    chart_of_face: np.ndarray
    loose: np.ndarray
    charted: np.ndarray
    n_charts: int
    kept: np.ndarray
    UVa: np.ndarray
    UVp: np.ndarray
    chart_rows: int
    scale: np.ndarray
    mirrored: np.ndarray
    dropped: np.ndarray


def place_charts(Fa: np.ndarray, UVa0: np.ndarray, chart0: np.ndarray, width: int, padding: int,
                 chart_ids: np.ndarray | None, mult: np.ndarray | None) -> ChartLayout:
    """Orient and pack the xatlas charts; charts that packing shrinks to (almost) a point are dropped.

    A chart that packing shrinks to (almost) a point cannot be triangulated in its plane: its faces
    become loose (as do the faces xatlas leaves out of every chart, and welded charts), and the
    packing is redone without it (at most four rounds).

    Parameters
    ----------
    Fa : (m,3) atlas faces; UVa0 : (na,2) atlas UVs in texels; chart0 : (na,) xatlas chart (-1 none)
    width : image width W; padding : empty texels between charts
    chart_ids, mult : optional scale mult[c] of xatlas chart chart_ids[c] (sorted ids)
    """
    dropped = welded_charts(chart0, UVa0)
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
        UVa, mirrored = orient_charts(UVa0, Fa, charted, chart_of_face, chart_of_vertex, n_charts)
        m = chart_multipliers(kept, chart_ids, mult)
        UVp, chart_rows = pack_charts(UVa, chart_of_vertex, n_charts, width, padding, m)
        T2 = UVp[Fa[charted]]
        edge = np.min(np.linalg.norm(T2 - T2[:, [1, 2, 0]], axis=2), axis=1)
        tiny = (edge < 1e-4) | (np.abs(signed_area2(T2)) < 1e-8)
        if not tiny.any():
            break
        dropped[chart0[Fa[charted[tiny], 0]]] = True
    return ChartLayout(chart_of_vertex=chart_of_vertex, chart_of_face=chart_of_face, loose=loose,
                       charted=charted, n_charts=n_charts, kept=kept, UVa=UVa, UVp=UVp,
                       chart_rows=chart_rows, scale=m, mirrored=mirrored, dropped=dropped)


def chart_multipliers(kept: np.ndarray, chart_ids: np.ndarray | None, mult: np.ndarray | None) -> np.ndarray:
    """(len(kept),) scale of every kept xatlas chart: mult[c] where chart_ids[c] is kept, else 1."""
    m = np.ones(len(kept))
    if mult is not None:
        pos = np.searchsorted(chart_ids, kept)
        hit = (pos < len(chart_ids)) & (chart_ids[np.minimum(pos, len(chart_ids) - 1)] == kept)
        m[hit] = mult[pos[hit]]
    return m


def pack_charts(UV: np.ndarray, chart_of_vertex: np.ndarray, n_charts: int, width: int, padding: int,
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
