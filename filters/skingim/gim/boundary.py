"""Chart boundaries in the image: the cut edges, the grid cells they cross and the seam vertex order."""

from __future__ import annotations

import numpy as np

__all__ = ["boundary_edges", "mark_boundary", "order_boundary_vertices", "point_in_polygon"]


def boundary_edges(Fa: np.ndarray):
    """Edges with one incident face in the split-vertex atlas mesh, oriented as in their face."""
    he = np.concatenate([Fa[:, [0, 1]], Fa[:, [1, 2]], Fa[:, [2, 0]]])
    face = np.tile(np.arange(len(Fa)), 3)
    key = np.sort(he, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = cnt[inv.ravel()] == 1
    return he[b], face[b]


def mark_boundary(seg: np.ndarray, seg_chart: np.ndarray, W: int, H: int, margin: float):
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


def order_boundary_vertices(E: np.ndarray) -> np.ndarray:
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


def point_in_polygon(P: np.ndarray, seg: np.ndarray) -> np.ndarray:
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

