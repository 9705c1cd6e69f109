"""Repair of a seam strip's triangulation: edge flips, and new seam texels that split taken chords."""

from __future__ import annotations

import numpy as np

from skingim.gim.charts import signed_area2

__all__ = ["StripCheck", "repair_strip", "flip_bad_triangles", "split_taken_chords", "half_edges", "locate",
           "locate_pairs", "source_normal"]


class StripCheck:
    """The tests of `repair_strip` over one chart's strip points (which grow as chords are split).

    A triangle is bad when its 3-D normal (quantized positions `xyz`) opposes the source face under
    its centroid (`tri_uv`, `tri_n`), when its 3-D area is zero, or when it has a chord (an edge not
    in the constraints `S`) between two seam texels that the rebuilt mesh already has elsewhere
    (`used`, pairs of global ids `gid`, all >= `seam_lo`).
    """

    def __init__(self, uv, xyz, S, tri_uv, tri_n, gid, used, seam_lo: int):
        self.uv, self.xyz, self.tri_uv, self.tri_n, self.gid = uv, xyz, tri_uv, tri_n, gid
        self.used, self.seam_lo = used, seam_lo
        self.constrained = {(int(min(a, b)), int(max(a, b))) for a, b in S}

    def chord_taken(self, u, v) -> bool:
        a, b = int(self.gid[u]), int(self.gid[v])
        return (min(u, v), max(u, v)) not in self.constrained and (min(a, b), max(a, b)) in self.used

    def bad(self, T: np.ndarray) -> np.ndarray:
        """(t,) bool the bad triangles of T (t,3) over local point ids."""
        xyz = self.xyz
        n = np.cross(xyz[T[:, 1]] - xyz[T[:, 0]], xyz[T[:, 2]] - xyz[T[:, 0]])
        ref = source_normal(self.uv[T].mean(axis=1), self.tri_uv, self.tri_n)
        bad = (np.sum(n * ref, axis=1) <= 0) | (np.linalg.norm(n, axis=1) == 0)
        seam = np.asarray(self.gid)[T] >= self.seam_lo
        both = seam & np.roll(seam, -1, axis=1)  # edges (a, b), (b, c), (c, a)
        for t in np.flatnonzero(both.any(axis=1)):
            a, b, c = T[t]
            if self.chord_taken(a, b) or self.chord_taken(b, c) or self.chord_taken(c, a):
                bad[t] = True
        return bad

    def add_point(self, m: np.ndarray, X: np.ndarray, g: int) -> int:
        """Append a point (UV m, position X, global id g); returns its local id."""
        p = len(self.uv)
        self.uv = np.vstack([self.uv, m])
        self.xyz = np.vstack([self.xyz, X])
        self.gid = np.append(self.gid, g)
        return p


def repair_strip(T, uv, xyz, S, tri_uv, tri_n, gid, used, new_point=None, max_flips: int = 200,
                 seam_lo: int = 0):
    """Edge flips that repair strip triangles.

    A triangle is bad as `StripCheck` says. A bad triangle's unconstrained edge is flipped when both
    new triangles are counter-clockwise in UV and good. A taken chord that no flip frees is split by
    `new_point(uv) -> (global id, xyz)`.

    Every pair in `used` is of global ids >= `seam_lo` (seam texels), so only the edges between two
    such points are looked up.

    Returns (T, bad before, bad after); T may refer to points appended after the given ones, in the
    order new_point created them.
    """
    check = StripCheck(uv, xyz, S, tri_uv, tri_n, gid, used, seam_lo)
    bad = check.bad(T)
    n_before = int(bad.sum())
    if n_before == 0:
        return T, 0, 0
    T = flip_bad_triangles(T.copy(), bad, check, max_flips)
    # A chord the flips could not free is split at its UV midpoint by a new seam texel, so the two
    # charts no longer share that edge.
    if new_point is not None:
        T = split_taken_chords(T, check, new_point, max_flips)
    return T, n_before, int(check.bad(T).sum())


def half_edges(T: np.ndarray) -> dict:
    """{(u, v): triangle} for every directed edge of T (t,3), in triangle order."""
    edge_of = {}
    for t, (a, b, c) in enumerate(T):
        for u, v in ((a, b), (b, c), (c, a)):
            edge_of[(int(u), int(v))] = t
    return edge_of


def flip_bad_triangles(T: np.ndarray, bad: np.ndarray, check: StripCheck, max_flips: int) -> np.ndarray:
    """Flip, one at a time and in place, an unconstrained edge of a bad triangle while that helps."""
    for _ in range(max_flips):
        if not bad.any():
            break
        edge_of = half_edges(T)
        if not flip_one(T, bad, edge_of, check):
            break
        bad = check.bad(T)
    return T


def flip_one(T: np.ndarray, bad: np.ndarray, edge_of: dict, check: StripCheck) -> bool:
    """The first flip of an edge of a bad triangle whose two new triangles are CCW and good (in place)."""
    for t in np.flatnonzero(bad):
        a, b, c = (int(x) for x in T[t])
        for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
            if (min(u, v), max(u, v)) in check.constrained or (v, u) not in edge_of:
                continue
            t2 = edge_of[(v, u)]
            x = int(next(k for k in T[t2] if k != u and k != v))
            cand = np.array([[w, u, x], [w, x, v]])
            if (signed_area2(check.uv[cand]) <= 0).any() or check.bad(cand).any():
                continue
            T[t], T[t2] = cand
            return True
    return False


def split_taken_chords(T: np.ndarray, check: StripCheck, new_point, max_flips: int) -> np.ndarray:
    """Split every taken chord (shared by two triangles of T) at its UV midpoint by a new point."""
    for _ in range(max_flips):
        edge_of = half_edges(T)
        hit = next(((u, v) for (u, v) in edge_of if check.chord_taken(u, v) and (v, u) in edge_of), None)
        if hit is None:
            break
        u, v = hit
        t1, t2 = edge_of[(u, v)], edge_of[(v, u)]
        w = int(next(k for k in T[t1] if k != u and k != v))
        x = int(next(k for k in T[t2] if k != u and k != v))
        m = 0.5 * (check.uv[u] + check.uv[v])
        g, X = new_point(m)
        p = check.add_point(m, X, g)
        T[t1] = (u, p, w)
        T[t2] = (v, p, x)
        T = np.vstack([T, [[p, v, w], [p, u, x]]])
    return T


def locate(P: np.ndarray, tri_uv: np.ndarray):
    """Chart face under each UV point P (p,2) and its barycentrics (best face when none contains it).

    The best face maximizes the smallest barycentric coordinate of the point (ties: the lowest
    face index). Small inputs test every pair; larger ones first test the 8 faces with the nearest
    centroids (KD-tree): a point strictly inside one of them (smallest coordinate above 1e-9) has
    found the unique face containing it (chart faces do not overlap in UV), any other point is
    tested against every face, so the result equals the all-pairs one."""
    m = len(tri_uv)
    if len(P) * m <= 1 << 16 or m <= 8:
        return locate_pairs(P, tri_uv)
    from scipy.spatial import cKDTree

    _, cand = cKDTree(tri_uv.mean(axis=1)).query(P, k=8)
    l1, l2, worst = _barycentric(P, tri_uv[cand])  # (p,8) each
    j = np.argmax(worst, axis=1)
    r = np.arange(len(P))
    t = cand[r, j]
    b = np.clip(np.stack([1 - l1[r, j] - l2[r, j], l1[r, j], l2[r, j]], 1), 0, 1)
    b = b / b.sum(axis=1, keepdims=True)
    rest = np.flatnonzero(~(worst[r, j] > 1e-9))
    if len(rest):
        t[rest], b[rest] = locate_pairs(P[rest], tri_uv)
    return t, b


def _barycentric(P: np.ndarray, T: np.ndarray):
    """Points P (p,2) against triangles T (p or 1, c, 3, 2) -> (l1, l2, worst) (p,c): the second and
    third barycentric coordinates and the smallest of the three (-inf for a degenerate triangle)."""
    a = T[..., 0, :]
    v0 = T[..., 1, :] - a
    v1 = T[..., 2, :] - a
    d = P[:, None] - a
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (d[..., 0] * v1[..., 1] - d[..., 1] * v1[..., 0]) / den
        l2 = (v0[..., 0] * d[..., 1] - v0[..., 1] * d[..., 0]) / den
    worst = np.minimum(np.minimum(l1, l2), 1 - l1 - l2)
    return l1, l2, np.where(np.isfinite(worst), worst, -np.inf)


def locate_pairs(P: np.ndarray, tri_uv: np.ndarray):
    """`locate` by testing every point against every face."""
    l1, l2, worst = _barycentric(P, tri_uv[None])  # (p,f) each
    t = np.argmax(worst, axis=1)
    r = np.arange(len(P))
    b = np.clip(np.stack([1 - l1[r, t] - l2[r, t], l1[r, t], l2[r, t]], 1), 0, 1)
    return t, b / b.sum(axis=1, keepdims=True)


def source_normal(P: np.ndarray, tri_uv: np.ndarray, tri_n: np.ndarray) -> np.ndarray:
    """Normal of the chart face under each UV point P (p,2) (best face when none contains it)."""
    return tri_n[locate(P, tri_uv)[0]]
