"""Segmentation and parameterization: the rest pose cut into charts, each flattened with low stretch.

xatlas segments the mesh and parameterizes every chart (the paper uses Smith and Schaefer 2015, which
like xatlas leaves the chart boundaries free); this module keeps its result and measures it:

* `atlas_charts`: xatlas charts of a mesh (cached for the last mesh: the codec builds one rest pose's
  image several times);
* `welded_charts`: charts that no planar triangulation can follow (colocated vertices welded by xatlas);
* `orient_charts`: mirrored charts flipped so that every chart is counter-clockwise;
* `l2_stretch`: the L2 stretch of the parameterization (Sander et al. 2001).
"""

from __future__ import annotations

import numpy as np

from skingim.errors import SkingimError

__all__ = ["atlas_charts", "welded_charts", "orient_charts", "l2_stretch", "signed_area2"]

# the charts of the last mesh: the codec builds the geometry image of one rest pose twice (the
# second time with pinned vertices), and xatlas' chart search is the costliest part of a build
_ATLAS_CACHE: dict = {}



def atlas_charts(V: np.ndarray, F: np.ndarray, chart_options: dict | None):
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


def welded_charts(chart0: np.ndarray, UVa0: np.ndarray) -> np.ndarray:
    """(charts + 2,) bool: the xatlas charts that keep colocated vertices at one UV point.

    xatlas welds colocated vertices (e.g. the UV-seam splits of glTF meshes) to one UV point of a
    chart: the chart then has a zero-width slit no planar triangulation can follow, so it is kept
    as loose faces (source faces over seam texels). The array has room for every chart id and is
    where the packing marks further dropped charts.
    """
    dropped = np.zeros(int(chart0.max()) + 2, dtype=bool)
    inc = chart0 >= 0
    key = np.concatenate([chart0[inc, None].astype(np.float64), np.round(UVa0[inc] * 1e6)], axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    dropped[np.unique(chart0[inc][cnt[inv.ravel()] > 1])] = True
    return dropped


def orient_charts(UVa0: np.ndarray, Fa: np.ndarray, charted: np.ndarray, chart_of_face: np.ndarray,
                  chart_of_vertex: np.ndarray, n_charts: int):
    """Mirrored charts flipped in u so that every chart is counter-clockwise.

    Parameters
    ----------
    UVa0 : (na,2) atlas UVs; Fa : (m,3) atlas faces; charted : (mc,) faces inside charts
    chart_of_face : (m,) and chart_of_vertex : (na,) chart ids (-1 outside charts); n_charts : int

    Returns
    -------
    UVa : (na,2) oriented UVs; mirrored : (n_charts,) bool, the charts that were flipped
    """
    UVa = UVa0.copy()
    area_uv = signed_area2(UVa[Fa[charted]])
    chart_area = np.bincount(chart_of_face[charted], weights=area_uv, minlength=n_charts)
    mirrored = chart_area < 0
    if mirrored.any():
        flip = (chart_of_vertex >= 0) & mirrored[np.maximum(chart_of_vertex, 0)]
        UVa[:, 0] = np.where(flip, -UVa[:, 0], UVa[:, 0])
    return UVa, mirrored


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
    A2 = np.abs(signed_area2(p)) / 2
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


def signed_area2(P: np.ndarray) -> np.ndarray:
    """Twice the signed area of 2-D triangles P (m,3,2)."""
    a = P[:, 1] - P[:, 0]
    b = P[:, 2] - P[:, 0]
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
