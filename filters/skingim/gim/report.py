"""Quality of a geometry image against its source mesh (`skingim gim --json`)."""

from __future__ import annotations

import numpy as np

from skingim.gim.image import GeometryImage
from skingim.gim.quantization import dequantize, quantize

__all__ = ["flipped_quads", "gim_report"]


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
