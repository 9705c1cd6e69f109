"""Sampling: texels of the packed charts, their exact source correspondence and what the grid keeps.

Every texel centre inside a packed chart face is a sample (`rasterize`): it keeps its source triangle
and barycentric coordinates, through which positions, normals, weights and differential targets are
interpolated (`sample_vertex_attribute`). Texels too close to a chart boundary or a pinned vertex are
dropped (the seam strip covers them); 2x2 blocks of valid texels of one chart that no boundary crosses
are the grid quads (`sample_charts`). `resampling_error` measures how well the grid follows the source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skingim.gim.boundary import boundary_edges, mark_boundary
from skingim.gim.pack import ChartLayout
from skingim.gim.quantization import dequantize

__all__ = ["BOUNDARY_MARGIN", "ChartSampling", "sample_charts", "grid_cells", "rasterize",
           "sample_vertex_attribute", "vertex_normals", "normal_map", "folded_cells", "resampling_error"]

# Texels closer than this (in texels) to a chart boundary are dropped: the seam strip covers them, and
# keeping them would create sliver triangles that 16-bit quantization could flip.
BOUNDARY_MARGIN = 0.2


@dataclass
class ChartSampling:
    """The chart rows of the image, sampled.

    Attributes
    ----------
    tri, bary : (H0,W) int64 source face (-1 none) and (H0,W,3) float64 barycentrics of every texel
    valid : (H0,W) bool texels that are vertices; chart_img : (H0,W) int64 their chart (-1 none)
    Bedge : (nb,2) int64 chart boundary edges (atlas vertices); bseg_chart : (nb,) their chart
    block : (H0-1,W-1) bool 2x2 blocks of valid texels of one chart
    interior : (H0-1,W-1) bool the blocks no boundary crosses (the grid quads)
    pin : (p,) int64 pinned atlas vertices inside charts
    """

    tri: np.ndarray
    bary: np.ndarray
    valid: np.ndarray
    chart_img: np.ndarray
    Bedge: np.ndarray
    bseg_chart: np.ndarray
    block: np.ndarray
    interior: np.ndarray
    pin: np.ndarray


def sample_charts(layout: ChartLayout, Fa: np.ndarray, width: int, pin: np.ndarray | None) -> ChartSampling:
    """Sample the packed charts: texels, boundary cells, dropped texels and grid quads.

    Parameters
    ----------
    layout : the packed charts; Fa : (m,3) atlas faces; width : image width W
    pin : optional atlas vertices that become exact seam texels: their cells leave the grid quads and
        nearby texels are dropped, as for a boundary segment of zero length
    """
    H0, charted, UVp = layout.chart_rows, layout.charted, layout.UVp
    tri, bary = rasterize(UVp[Fa[charted]], width, H0)
    tri = np.where(tri >= 0, charted[np.maximum(tri, 0)], -1)
    valid = tri >= 0
    chart_img = np.where(valid, layout.chart_of_face[np.maximum(tri, 0)], -1)

    # Chart boundary edges (one incident face in the split-vertex atlas mesh of the charted faces).
    Bedge, Bface = boundary_edges(Fa[charted])
    bseg_chart = layout.chart_of_face[charted[Bface]]
    cells_marked, near = mark_boundary(UVp[Bedge], bseg_chart, width, H0, BOUNDARY_MARGIN)
    # drop texels too close to a boundary segment of their own chart
    if len(near[0]):
        drop_near_texels(near, valid, tri, chart_img)
    pin = np.zeros(0, dtype=np.int64) if pin is None else np.asarray(pin, dtype=np.int64)
    pin = pin[layout.chart_of_vertex[pin] >= 0]
    if len(pin):
        pseg = np.repeat(UVp[pin][:, None], 2, axis=1)
        pcells, pnear = mark_boundary(pseg, layout.chart_of_vertex[pin], width, H0, BOUNDARY_MARGIN)
        cells_marked = np.union1d(cells_marked, pcells)
        drop_near_texels(pnear, valid, tri, chart_img)
    block, interior = grid_cells(valid, chart_img, cells_marked, H0, width)
    return ChartSampling(tri=tri, bary=bary, valid=valid, chart_img=chart_img, Bedge=Bedge,
                         bseg_chart=bseg_chart, block=block, interior=interior, pin=pin)


def drop_near_texels(near, valid: np.ndarray, tri: np.ndarray, chart_img: np.ndarray) -> None:
    """Invalidate, in place, the texels closer than BOUNDARY_MARGIN to a segment of their own chart.

    `near` is `mark_boundary`'s (texel linear index, distance, chart of the segment).
    """
    tex, dist, ch = near
    close = (dist < BOUNDARY_MARGIN) & (chart_img.ravel()[tex] == ch)
    drop = np.unique(tex[close])
    valid.ravel()[drop] = False
    tri.ravel()[drop] = -1
    chart_img.ravel()[drop] = -1


def grid_cells(valid: np.ndarray, chart_img: np.ndarray, cells_marked: np.ndarray, H0: int, width: int):
    """Grid quads: 2x2 blocks of valid texels of one chart, not crossed by a boundary.

    Returns
    -------
    block : (H0-1,W-1) bool blocks of four valid texels of one chart; interior : those not marked
    """
    v = valid
    c = chart_img
    block = (v[:-1, :-1] & v[:-1, 1:] & v[1:, :-1] & v[1:, 1:]
             & (c[:-1, :-1] == c[:-1, 1:]) & (c[:-1, :-1] == c[1:, :-1]) & (c[:-1, :-1] == c[1:, 1:]))
    marked = np.zeros((H0, width), dtype=bool)
    marked.ravel()[cells_marked] = True
    return block, block & ~marked[:-1, :-1]


def rasterize(T: np.ndarray, W: int, H: int):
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


def normal_map(V: np.ndarray, F: np.ndarray, valid: np.ndarray, tri: np.ndarray,
               bary: np.ndarray) -> np.ndarray:
    """(H,W,3) uint8 normal map: interpolated unit vertex normals, (n * 0.5 + 0.5) * 255, 0 where invalid."""
    N = vertex_normals(V, F)
    Nt = sample_vertex_attribute(N, F, tri, bary)
    Nt /= np.maximum(np.linalg.norm(Nt, axis=-1, keepdims=True), 1e-12)
    return np.where(valid[..., None], np.round((Nt * 0.5 + 0.5) * 255), 0).astype(np.uint8)


def folded_cells(interior: np.ndarray, Xq: np.ndarray, tri: np.ndarray, fn: np.ndarray, W: int):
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


def resampling_error(V, F, vmap, layout: ChartLayout, interior, Q, offset, size, tri, bary, error_frames):
    """Per-chart resampling error of the grid.

    Source vertices inside grid quads are compared with the bilinear interpolation of the quad's
    texel positions: the rest pose quantized (as the decoder sees it) and any extra poses given for
    the estimate, whose texels follow their exact correspondence.

    Parameters
    ----------
    V : (n,3) rest pose; F : (m,3) faces; vmap : (na,) source vertex of every atlas vertex
    layout : the packed charts; interior : (H0-1,W-1) bool grid quads
    Q : (H,W,3) uint16 quantized texels in the box (offset, size); tri, bary : (H,W) and (H,W,3)
    error_frames : None or (k',n,3) further poses

    Returns
    -------
    err_vertex : (e,) atlas vertex of each error; err : (e,) largest distance over the poses
    chart_error : (n_charts,) largest error per chart (NaN for charts with none)
    """
    width, H0, n_charts = Q.shape[1], layout.chart_rows, layout.n_charts
    chart_of_vertex, UVp = layout.chart_of_vertex, layout.UVp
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
              else sample_vertex_attribute(np.asarray(Pk, dtype=np.float64), F, tri, bary))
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
    return err_vertex, err, chart_error
