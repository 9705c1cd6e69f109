"""The geometry-image width that reaches an error bound (connectivity "gim": the paper's mesh).

The mesh rebuilt from a geometry image is a resampling of the source: even with every texel exactly
on the source surface (the *ideal* mesh, texels at their correspondence in each frame) its surface
cuts the source's tips and creases. That resampling distance r falls with the width W (as
1 / W^2 on smooth surfaces, Sander et al. 2002; measured closer to 1 / W, the worst points being
tips and creases); the closed-loop corrections then keep every texel within tau of its
correspondence, so every point of the decoded surface is within tau + r of the source and every
source point within r + tau of the decoded surface. `width_for_bound` searches the smallest width
whose r stays within a share of the bound B (doubling, then bisection over multiples of 16) and gives
the corrections the rest, tau = B - margin * r.

`resampling_distance` measures r deterministically: exact point-to-triangle distances (no random
surface samples, so the width and the file do not change from run to run) from the source's vertices
and face centroids to the ideal mesh and from the ideal mesh's face centroids to the source (its
vertices lie on the source), each point against its nearest triangles by centroid (a KD-tree), which can
only overestimate the distance.
"""

from __future__ import annotations

import numpy as np

from skingim.errors import BoundUnreachable
from skingim.gim.sample import sample_vertex_attribute

__all__ = ["BOUND_SHARE", "BOUND_MARGIN", "surface_points", "point_mesh_distance", "resampling_distance",
           "width_for_bound"]

BOUND_SHARE = 0.5  # the resampling distance r may use this share of the bound B
BOUND_MARGIN = 1.25  # tau = B - BOUND_MARGIN * r (r is measured on sampled frames only)
CANDIDATES = 4  # nearest triangles (by centroid) tested for each point
WIDTH_STEP = 16


def surface_points(V: np.ndarray, F: np.ndarray, vertices: bool = True) -> np.ndarray:
    """(p,3) points on a triangle mesh: its vertices (optional) and face centroids."""
    return np.concatenate(([V] if vertices else []) + [V[F].mean(axis=1)])


def point_mesh_distance(P: np.ndarray, V: np.ndarray, F: np.ndarray, k: int = CANDIDATES,
                        extra: np.ndarray | None = None, exact: bool = False) -> np.ndarray:
    """(p,) distance from every point of P (p,3) to the triangles F (m,3) over V.

    Each point is tested (closest point on a triangle, Ericson 2005, 5.1.5) against its k triangles
    with the nearest centroids, every triangle incident to its nearest vertex and the triangles
    `extra` (p,c) names for it (e.g. the source faces a texel lies on), so the result is at least
    the true distance and equal to it when the closest triangle is among those. With `exact`, every
    triangle whose centroid lies within that distance plus the largest centroid-to-corner radius is
    tested too, which makes it the true distance (slower; for checks, not for the width search).
    """
    from scipy.spatial import cKDTree

    T = V[F]
    k = int(min(k, len(F)))
    _, cand = cKDTree(T.mean(axis=1)).query(P, k=k)
    cand = cand.reshape(len(P), k)
    best = np.full(len(P), np.inf)
    for j in range(k):
        best = np.minimum(best, _triangle_distance(P, T[cand[:, j]]))
    # the triangles around the nearest vertex (a fan of long, thin triangles whose centroids are far)
    _, near = cKDTree(V).query(P)
    corner = F.ravel()
    order = np.argsort(corner, kind="stable")
    start = np.searchsorted(corner[order], np.arange(len(V) + 1))
    count = start[1:] - start[:-1]
    for j in range(int(count.max(initial=0))):
        has = np.flatnonzero(count[near] > j)
        faces = order[start[near[has]] + j] // 3
        best[has] = np.minimum(best[has], _triangle_distance(P[has], T[faces]))
    for j in range(0 if extra is None else extra.shape[1]):
        best = np.minimum(best, _triangle_distance(P, T[extra[:, j]]))
    if exact:
        best = _refine(P, T, best)
    return best


def _refine(P: np.ndarray, T: np.ndarray, best: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """`best` lowered to the true distance: every triangle whose centroid is within best + radius."""
    from scipy.spatial import cKDTree

    C = T.mean(axis=1)
    radius = float(np.linalg.norm(T - C[:, None], axis=2).max(initial=0.0))
    tree = cKDTree(C)
    best = best.copy()
    for a in range(0, len(P), chunk):
        idx = tree.query_ball_point(P[a:a + chunk], best[a:a + chunk] + radius * (1 + 1e-9))
        rows = np.repeat(np.arange(a, a + len(idx)), [len(x) for x in idx])
        if len(rows) == 0:
            continue
        tris = np.concatenate([np.asarray(x, dtype=np.int64) for x in idx])
        np.minimum.at(best, rows, _triangle_distance(P[rows], T[tris]))
    return best


def _triangle_distance(P: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(p,) distance from P (p,3) to the triangles T (p,3,3), row by row (degenerate ones included)."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    ab, ac, ap = b - a, c - a, P - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp, cp = P - b, P - c
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = np.where(den != 0, vb / den, 0.0)
        w = np.where(den != 0, vc / den, 0.0)
        X = a + ab * v[:, None] + ac * w[:, None]  # inside the face
        # the three edges, each clamped to its segment: the closest of them when outside
        edges = [(a, ab), (a, ac), (b, c - b)]
        out = np.full(len(P), np.inf)
        for o, d in edges:
            t = np.clip(_dot(P - o, d) / np.maximum(_dot(d, d), 1e-300), 0.0, 1.0)
            out = np.minimum(out, np.linalg.norm(P - (o + d * t[:, None]), axis=1))
    inside = (va >= 0) & (vb >= 0) & (vc >= 0) & (den > 0)
    return np.where(inside, np.linalg.norm(P - X, axis=1), out)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


def resampling_distance(gi, F: np.ndarray, frames) -> float:
    """Largest distance r between the source and the ideal rebuilt mesh over the given frames.

    Parameters
    ----------
    gi : GeometryImage with its correspondence (tri, bary)
    F : (m,3) source triangles
    frames : iterable of (n,3) source poses (the rest pose, sampled frames)

    Returns
    -------
    r : float, absolute (units of the poses)
    """
    lin = gi.vertex_texels()
    tri, bary = gi.tri.ravel()[lin], gi.bary.reshape(-1, 3)[lin]
    Fo = gi.faces()
    r = 0.0
    for X in frames:
        X = np.asarray(X, dtype=np.float64)
        Y = sample_vertex_attribute(X, F, tri, bary)  # (nv,3) texels on this frame's surface
        # the ideal mesh's centroids are tested against the source faces its corners lie on, too
        r = max(r, float(point_mesh_distance(surface_points(X, F), Y, Fo).max(initial=0.0)),
                float(point_mesh_distance(surface_points(Y, Fo, vertices=False), X, F,
                                          extra=tri[Fo]).max(initial=0.0)))
    return r


def width_for_bound(build, F: np.ndarray, frames, bound: float, start: int, *, max_width: int,
                    min_width: int = 64, share: float = BOUND_SHARE, unit: float = 1.0, report=None):
    """The smallest width (a multiple of 16) whose resampling distance is within share * bound.

    Parameters
    ----------
    build : callable width -> (gi, ...), the geometry image as the encoder builds it (kept for the
        chosen width, so the caller need not build it again)
    F : (m,3) source triangles; frames : the poses r is measured on (rest pose and sampled frames)
    bound : the error bound B, absolute; start : first width tried (the automatic width)
    max_width, min_width : the search range
    share : the share of the bound the resampling distance may take
    unit : the length of 1 % in the message (1 % of the frame diagonal)
    report : optional callback report(width, r) after each trial

    Returns
    -------
    (width, r, built): the width, its measured resampling distance and build(width)

    Raises
    ------
    BoundUnreachable when even max_width leaves r above share * bound, or when r at a smaller width is
    so far above it that no width up to max_width can reach it (the message gives r at the last width).
    """
    goal = share * float(bound)
    frames = [np.asarray(X, dtype=np.float64) for X in frames]
    tried: dict[int, tuple] = {}

    def trial(w: int):
        if w not in tried:
            built = build(w)
            tried[w] = (resampling_distance(built[0], F, frames), built)
            if report is not None:
                report(w, tried[w][0])
        return tried[w][0] <= goal

    def hopeless(w: int) -> bool:
        # r falls at most as 1 / W^2 (measured closer to 1 / W; elastic_cow: 0.83, 0.66, 0.30, 0.19 % at
        # W = 80, 160, 320, 640). The widths above w are not built when even four times that fall misses
        # the goal at max_width, or when each of the last two doublings lowered r by less than a tenth
        r = [tried.get(snap(w / f), (None,))[0] for f in (1, 2, 4)]
        stalled = snap(w / 4) < snap(w / 2) < w and None not in r and r[0] > 0.9 * r[1] and r[1] > 0.9 * r[2]
        return stalled or tried[w][0] * (w / max_width) ** 2 > 4 * goal

    def snap(w: float) -> int:
        return int(min(max_width, max(min_width, WIDTH_STEP * round(w / WIDTH_STEP))))

    w = snap(start)
    if trial(w):  # halve down while it still holds
        lo, hi = None, w
        while hi > min_width:
            nxt = snap(hi / 2)
            if not trial(nxt):
                lo = nxt
                break
            hi = nxt
    else:  # double up until it holds
        lo, hi = w, None
        while lo < max_width and not hopeless(lo):
            nxt = snap(lo * 2)
            if lo * 2 > max_width and nxt == lo:
                break
            if trial(nxt):
                hi = nxt
                break
            lo = nxt
        if hi is None:
            raise BoundUnreachable(
                f"connectivity gim cannot reach the error bound {bound / unit:.3g} % within the maximum "
                f"width {max_width}: at width {lo} the geometry image's resampling alone is "
                f"{tried[lo][0] / unit:.3g} % (at most {share * 100:.0f} % of the bound may go to it)")
    while lo is not None and hi - lo > max(WIDTH_STEP, hi // 8):  # bisection to about 1/8 of the width
        mid = snap((lo + hi) / 2)
        if mid in (lo, hi):
            break
        if trial(mid):
            hi = mid
        else:
            lo = mid
    return hi, tried[hi][0], tried[hi][1]
