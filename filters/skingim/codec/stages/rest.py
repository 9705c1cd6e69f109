"""Stage 2: the rest package, exactly as the decoder will read it (closed loop: the encoder skins
with the decoded values).

Rest domain "vertices" (connectivity "original", the default): the input's rest mesh as one Draco
mesh (`skingim.codec.rest_mesh`, positions quantized to `vertex_position_bits`), the vertex
weights pruned to 4 and quantized (`skingim.codec.vertex_weights`), and with ORCS the vertices'
centers of rotation (`skingim.codec.vertex_centers`, or recomputed by the decoder); the skinner
then runs on the input's vertices.

Rest domain "gim" - geometry image, skinning maps, centers, vertex map:

1. multi-chart geometry image of the rest pose (`skingim.gim.generate_gim`) in the quantization
   box of all frames; inside the container the positions are re-quantized to ``position_bits``
   (the DT absorbs the extra error) and the seam strip is canonical;
2. connectivity "original": every input vertex as a fixed combination of three texels
   (`vertex_fit`); vertices whose best combination misses them by more than ``pin_above`` times
   the correction threshold are pinned as exact seam texels and the image is built once more;
3. texel weights: the vertex weights interpolated through each texel's exact correspondence
   (triangle, barycentrics), the 4 largest kept and renormalized, coded as ISM / WSM maps and
   decoded again;
4. ORCS: centers of rotation per vertex sampled to the texels and stored like positions (16 bits),
   or (``centers="recompute"``) recomputed by the decoder from the decoded rest mesh and weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from skingim.animation import Animation
from skingim.codec.faces import canonical_faces, canonical_order, encode_faces
from skingim.codec.maps import decode_ism, decode_wsm, encode_map, encode_skinning_maps
from skingim.codec.mask import encode_mask
from skingim.codec.rest_mesh import encode_rest_mesh
from skingim.codec.seam import encode_seam
from skingim.codec.settings import EncodeSettings, auto_width
from skingim.codec.stages.skeleton import SkeletonStage
from skingim.codec.stages.vertex_fit import original_vertex_map
from skingim.codec.texture import encode_texture, requantize16, split_texels
from skingim.codec.vertex_centers import decode_vertex_centers, encode_vertex_centers
from skingim.codec.vertex_map import decode_vertex_map, encode_vertex_map
from skingim.codec.vertex_weights import (
    MAX_INFLUENCES,
    PREVIOUS_VERTEX,
    decode_vertex_weights,
    encode_vertex_weights,
    quantize_vertex_weights,
)
from skingim.errors import SkingimError
from skingim.gim import MAX_WIDTH, QMAX, dequantize, generate_gim, quantize
from skingim.io.frames import frame_bounds
from skingim.skinning.sparse import prune_weights
from skingim.skinning.texel import TexelSkinner

__all__ = ["Box", "RestStage", "VertexRest", "GimRest", "quantization_box", "rest_stage",
           "vertex_position_bits"]

# rest domain "vertices": the rest positions' largest quantization error, share of the correction
# threshold (`vertex_position_bits`; the smallest total on horse_gallop and elastic_cow at 0.3, 0.1
# and 0.03 %, see `skingim.codec.settings.vertex_bits`), and the bits without corrections
POSITION_SHARE = 0.5
UNBOUNDED_POSITION_BITS = 14
ERROR_FRAMES = 8  # frames (with the rest) over which the geometry image pins badly resampled vertices
FIT_FRAMES = 16  # frames the vertex map is fitted over


@dataclass
class Box:
    """The quantization box of all frames (and the rest pose) and the error references."""

    lo: np.ndarray
    size: np.ndarray
    diag: float  # bbox diagonal of all frames
    tau: float | None  # correction threshold, absolute (None: no corrections)


class RestStage(Protocol):
    """What the stream stage, the basis and the encoder ask of a rest package, in either rest
    domain (`VertexRest`, `GimRest`)."""

    domain: ClassVar[str]  # the manifest's ``rest_domain``
    skinner: TexelSkinner  # skins the reconstruction's vertices (texels, or the input's vertices)
    members: dict  # rest member name -> bytes, in container order (absent members left out)
    original: dict | None  # the manifest's "original" section
    reason: str  # why this rest domain was taken (the encode summary's "rest_domain_reason")

    def target(self, P: np.ndarray) -> np.ndarray:
        """(nv,3) what the reconstruction's vertices should be in a frame of input positions P (n,3)."""

    def pose_bits(self, s: EncodeSettings) -> int:
        """Bits of the poses."""

    def correction_domain(self) -> str:
        """The corrections' ``domain``: "vertex" (output vertices) or "texel"."""

    def summary(self, s: EncodeSettings) -> dict:
        """The encode summary's fields of the rest package (width, height, codec, texels)."""


@dataclass
class VertexRest:
    """Rest domain "vertices": the input's rest mesh (Draco), weights and centers; the skinner runs on
    the input's vertices (no geometry image, no video)."""

    skinner: TexelSkinner
    members: dict
    original: dict
    order: np.ndarray  # (n,) the mesh member's traversal order
    reason: str = ""
    domain: ClassVar[str] = "vertices"

    def target(self, P: np.ndarray) -> np.ndarray:
        return np.asarray(P, dtype=np.float64)

    def pose_bits(self, s: EncodeSettings) -> int:
        return s.resolved_pose_bits(True)

    def correction_domain(self) -> str:
        return "vertex"

    def summary(self, s: EncodeSettings) -> dict:
        return {"width": 0, "height": 0, "codec": None, "texels": 0}


@dataclass
class GimRest:
    """Rest domain "gim": the geometry image, skinning maps, centers texture and (connectivity
    "original") the vertex map; the skinner runs on the texels."""

    gi: object  # GeometryImage as the decoder rebuilds it
    width: int
    lin: np.ndarray  # (nv,) texel index of every reconstruction vertex
    Fv: np.ndarray  # (nv,3) source vertices of each texel's triangle
    bary: np.ndarray  # (nv,3) their barycentrics
    skinner: TexelSkinner
    members: dict
    Mv: object | None  # (n, nv) decoded vertex map (connectivity "original")
    original: dict | None
    reason: str = ""
    domain: ClassVar[str] = "gim"

    def target(self, P: np.ndarray) -> np.ndarray:
        return np.einsum("nc,nca->na", self.bary, P[self.Fv])

    def pose_bits(self, s: EncodeSettings) -> int:
        return s.resolved_pose_bits(False)

    def correction_domain(self) -> str:
        return "vertex" if self.Mv is not None else "texel"

    def summary(self, s: EncodeSettings) -> dict:
        return {"width": self.gi.width, "height": self.gi.height, "codec": s.codec, "texels": len(self.lin)}


def quantization_box(anim: Animation, s: EncodeSettings) -> Box:
    """One box for positions and centers; the threshold is relative to the smallest frame diagonal,
    so that every frame keeps within it in percent of its own diagonal."""
    flo, fhi = frame_bounds(anim.P)  # (k,3) each: one pass over a lazily read input
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    lo = np.minimum(flo.min(axis=0), V.min(axis=0))
    hi = np.maximum(fhi.max(axis=0), V.max(axis=0))
    # sums of squares rather than norm: a vector's norm goes through BLAS (dot), whose last bit
    # depends on the CPU's kernel, and these numbers are written to the manifest
    d = fhi.max(axis=0) - flo.min(axis=0)
    diag = float(np.sqrt(np.sum(d * d)))
    frame_diag = float(np.sqrt(np.sum((fhi - flo) ** 2, axis=1)).min())
    pct = s.threshold_pct
    tau = None if pct is None else float(pct) / 100.0 * frame_diag
    return Box(lo, np.where(hi - lo > 0, hi - lo, 1.0), diag, tau)


def _rest_gim(V, F, width, box: Box, sample, position_bits, pin_vertices=None):
    """The geometry image of the rest pose as the decoder sees it: (gi with positions re-quantized
    to `position_bits` and a canonical strip, lin, tri, bary, X (nv,3) decoded rest positions)."""
    # One chart scale for all charts: error-driven chart scales (`adapt`) lower the rest pose's
    # error but raise the animation's.
    gi = generate_gim(V, F, width, bbox=(box.lo, box.size), adapt=False, error_frames=sample,
                      pin_vertices=pin_vertices)
    L = (1 << int(position_bits)) - 1
    Qb = np.rint(gi.Q.astype(np.float64) / QMAX * L).astype(np.int64)
    gi.Q = np.where(gi.valid[..., None], requantize16(Qb, position_bits), 0).astype(np.uint16)
    gi.strip = canonical_faces(gi.strip)
    lin = gi.vertex_texels()
    tri = gi.tri.ravel()[lin]
    if np.any(tri < 0):
        raise SkingimError("geometry image has valid texels without correspondence")
    return gi, lin, tri, gi.bary.reshape(-1, 3)[lin], gi.positions().reshape(-1, 3)[lin]


def _vertex_map(anim, s: EncodeSettings, box: Box, width, sample, rest):
    """Connectivity "original": (rest gim tuple, faces bytes, vertex map bytes, Mv, original dict)."""
    P = anim.P  # an array or a FrameSource: only the sampled frames are read
    F = np.asarray(anim.F, dtype=np.int64)
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    k, n = P.shape[:2]
    fs = np.unique(np.linspace(0, k - 1, min(k, FIT_FRAMES)).round().astype(np.int64))
    faces, face_encoding, order = encode_faces(F, n)

    def fit(gi, tri, bary, X):
        targets = np.stack([np.einsum("nc,nca->na", bary, P[f][F[tri]]) for f in fs])
        return original_vertex_map(gi, V, F, X, gi.faces(), targets, P[fs].astype(np.float64))

    ids, vb, err = fit(*rest[:1], *rest[2:])
    pinned = 0
    if box.tau is not None and s.pin_above is not None:
        # Vertices the texels cannot follow become exact seam texels: a texel costs less than a
        # correction in most frames.
        bad = np.flatnonzero(err > float(s.pin_above) * box.tau)
        if len(bad):
            rest = _rest_gim(V, F, width, box, sample, s.gim_position_bits(), bad)
            ids, vb, err = fit(*rest[:1], *rest[2:])
            pinned = len(bad)
    lin = rest[1]
    vmap = encode_vertex_map(ids, vb, order, lin)
    Mv = decode_vertex_map(vmap, n, lin, order)  # the matrix as the decoder rebuilds it
    info = {"vertices": n, "faces": int(len(F)), "face_encoding": face_encoding,
            "map_encoding": "sorted-texels-lzma", "pinned": int(pinned)}
    return rest, faces, vmap, Mv, info


def vertex_position_bits(box: Box, s: EncodeSettings) -> int:
    """Draco quantization bits of the rest positions (rest domain "vertices"): the given ones, else
    the fewest bits (8..16) whose largest position error sqrt(3) / 2 * step (step: the box's largest
    side / (2^q - 1)) stays within POSITION_SHARE of the correction threshold; without corrections
    UNBOUNDED_POSITION_BITS."""
    if s.position_bits is not None:
        return int(s.position_bits)
    if box.tau is None:
        return UNBOUNDED_POSITION_BITS
    span = float(np.max(box.size))
    for q in range(8, 17):
        if np.sqrt(3.0) / 2.0 * span / ((1 << q) - 1) <= POSITION_SHARE * box.tau:
            return q
    return 16


def _vertex_rest(anim: Animation, s: EncodeSettings, box: Box, sk: SkeletonStage, report) -> VertexRest:
    """Rest domain "vertices": the rest mesh (Draco), the vertex weights and the centers, decoded
    again; the skinner runs on the input's vertices. Raises ValueError when Draco does not keep
    the mesh as it is."""
    F = np.asarray(anim.F, dtype=np.int64)
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    n, b = anim.n_vertices, sk.skel.n_bones
    report(1, 4, "rest mesh")
    q = vertex_position_bits(box, s)
    attributes, surface = _surface_attributes(anim.surface, V, F, s)
    # X: the decoder's rest pose
    mesh, order, X, layout = encode_rest_mesh(V, F, q, box.lo, box.size, attributes=attributes)
    report(2, 4, "vertex weights")
    K = min(MAX_INFLUENCES, b)
    wb = s.resolved_weight_bits()
    Wv = np.asarray(sk.skel.W, dtype=np.float64)
    weights = encode_vertex_weights(*quantize_vertex_weights(Wv, K, wb), order, b, wb, PREVIOUS_VERTEX, F)
    idx, w = decode_vertex_weights(weights, n, K, b, wb, order, PREVIOUS_VERTEX, F)
    members = {"mesh": mesh, "weights": weights}
    if surface is not None:
        members.update(_surface_members(anim.surface, surface, order, F, s))
    C = None
    if sk.skinning == "orcs":
        from skingim.skinning.orcs import orcs_centers

        report(3, 4, "centers of rotation")
        if s.centers == "texture":
            Qc = quantize(orcs_centers(V, F, Wv), box.lo, box.size)
            members["centers"] = encode_vertex_centers(Qc, order)
            C = dequantize(decode_vertex_centers(members["centers"], n, order), box.lo, box.size)
        else:
            C = orcs_centers(X, F, (idx, w))
    skinner = TexelSkinner(X, idx, w, b, sk.skinning, C)
    original = {"vertices": n, "faces": int(len(F)), "mesh": layout, "position_bits": q,
                "weight_bits": wb, "influences": K, "weights": PREVIOUS_VERTEX, "surface": surface,
                "vertex_order": s.vertex_order}
    report(4, 4, "static done")
    return VertexRest(skinner, members, original, order)


def _surface_attributes(sf, V, F, s: EncodeSettings) -> tuple[dict, dict | None]:
    """(DracoPy arguments of the mesh member's surface attributes, the manifest's original.surface)
    of the input's surface; normals recomputed by a rule where that stays within s.normal_error
    degrees, else carried at the fewest octahedral bits that do (`skingim.codec.surface`)."""
    from skingim.codec.rest_mesh import decode_mesh_attributes, draco_attributes
    from skingim.codec.surface import NORMAL_BITS, angle_degrees, choose_normals

    if sf is None or sf.is_empty():
        return {}, None
    entry = {"uv_sets": len(sf.uv), "uv_bits": int(s.uv_bits), "normals": None,
             "colors": sf.colors is not None, "materials": bool(sf.materials)}
    uv0 = sf.uv[0] if sf.uv else None
    kw = draco_attributes(uv=uv0, uv_bits=s.uv_bits, colors=sf.colors)
    if sf.normals is not None:
        rule, err = choose_normals(sf.normals, V, F, float(s.normal_error))
        entry["normals"] = rule
        if rule == "carried":
            # the fewest bits whose decoded normals stay within the bound (Draco's own coding)
            for bits in NORMAL_BITS:
                trial = {**kw, **draco_attributes(normals=sf.normals, normal_bits=bits)}
                data = encode_rest_mesh(V, F, 12, V.min(axis=0), np.ptp(V, axis=0) + 1e-30,
                                        attributes=trial)
                got = decode_mesh_attributes(data[0], len(V), len(F), data[3])["normals"]
                err = float(angle_degrees(got, sf.normals).max(initial=0.0))
                if err <= s.normal_error or bits == NORMAL_BITS[-1]:
                    break
            kw, entry["normal_bits"] = trial, bits
        entry["normal_error_deg"] = round(err, 4)
    return kw, entry


def _surface_members(sf, entry: dict, order, F, s: EncodeSettings) -> dict:
    """Members ``uv_sets`` (UV sets after the first), ``materials`` and ``image_<i>``."""
    from skingim.codec.surface import encode_materials, encode_uv_sets

    out = {}
    if len(sf.uv) > 1:
        out["uv_sets"], entry["uv_ranges"] = encode_uv_sets(sf.uv[1:], order, int(s.uv_bits))
    out.update(encode_materials(sf, len(F), canonical_order(F)))  # runs in the decoded face order
    return out


def rest_stage(anim: Animation, s: EncodeSettings, box: Box, sk: SkeletonStage, report) -> RestStage:
    """Build the rest package and the skinner the stream stage skins with: on the input's vertices
    (rest domain "vertices"; with "auto", the geometry image when Draco cannot keep the mesh), else
    the geometry image's texels."""
    if s.vertex_domain:
        try:
            rest = _vertex_rest(anim, s, box, sk, report)
            rest.reason = "asked" if s.rest_domain == "vertices" else "default with connectivity original"
            return rest
        except ValueError as exc:
            if s.rest_domain == "vertices":
                raise SkingimError(f"rest domain 'vertices': {exc}; use --rest-domain gim") from None
            reason = f"the vertex domain cannot hold this mesh ({exc})"
    else:
        reason = "asked" if s.rest_domain == "gim" else "connectivity gim"
    rest = _gim_rest(anim, s, box, sk, report)
    rest.reason = reason
    if anim.surface is not None and not anim.surface.is_empty():
        rest.reason += "; the geometry image does not keep UVs, normals or materials"
    return rest


def _bound_width(V, F, box: Box, sample, s: EncodeSettings, report):
    """Connectivity "gim" with a target error and no width: the smallest width whose resampling
    leaves the corrections room to reach the bound (`skingim.gim.bound.width_for_bound`, measured on
    the rest pose and every other sampled frame); the correction threshold `box.tau`, which the stream stage
    reads, is lowered by what the resampling takes. (width, `_rest_gim` tuple at that width)."""
    from skingim.gim.bound import BOUND_MARGIN, width_for_bound

    unit = box.tau / float(s.target_error)  # 1 % of the smallest frame diagonal
    width, r, rest = width_for_bound(
        lambda w: _rest_gim(V, F, w, box, sample, s.gim_position_bits()), F, [V, *sample[::2]], box.tau,
        auto_width(len(V), "gim"), max_width=MAX_WIDTH, unit=unit,
        report=lambda w, r: report(1, 4, f"geometry image: width {w}, resampling {r / unit:.3g} %"))
    box.tau = box.tau - BOUND_MARGIN * r
    return width, rest


def _gim_rest(anim: Animation, s: EncodeSettings, box: Box, sk: SkeletonStage, report) -> GimRest:
    """Rest domain "gim": geometry image, skinning maps, centers texture, vertex map."""
    F = np.asarray(anim.F, dtype=np.int64)
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    n = anim.n_vertices
    report(1, 4, "geometry image")
    k = anim.n_frames
    sample = anim.P[np.unique(np.linspace(0, k - 1, min(ERROR_FRAMES, k)).astype(int))]
    if s.connectivity == "gim" and s.target_error is not None and not s.width:
        width, rest = _bound_width(V, F, box, sample, s, report)
    else:
        width = s.width or auto_width(n, s.connectivity)
        rest = _rest_gim(V, F, width, box, sample, s.gim_position_bits())
    members = {}
    Mv = original = None
    if s.connectivity == "original":
        rest, members["faces"], members["vertex_map"], Mv, original = _vertex_map(
            anim, s, box, width, sample, rest)
    gi, lin, tri, bary, X = rest
    Fv = F[tri]

    report(2, 4, "skinning maps")
    Wv = np.asarray(sk.skel.W, dtype=np.float64)
    idx, w = prune_weights(np.einsum("nc,ncb->nb", bary, Wv[Fv]), 4)
    if s.weight_threshold > 0:  # drop small influences (fewer distinct map values; the DT absorbs it)
        keep = (w >= s.weight_threshold) | (np.arange(4) == 0)
        w = np.where(keep, w, 0.0)
        w /= w.sum(axis=1, keepdims=True)
        idx = np.where(keep, idx, idx[:, :1])
    ism, wsm = encode_skinning_maps((idx, w), sk.map_bits)
    idx_d, w_d = decode_ism(ism, sk.map_bits), decode_wsm(wsm, sk.map_bits)
    C = cor = None
    if sk.skinning == "orcs":
        from skingim.skinning.orcs import orcs_centers

        report(3, 4, "centers of rotation")
        if s.centers == "texture":
            Qc = quantize(np.einsum("nc,nca->na", bary, orcs_centers(V, F, Wv)[Fv]), box.lo, box.size)
            C = dequantize(Qc, box.lo, box.size)
            cor = encode_texture(*split_texels(Qc, gi))
        else:
            C = orcs_centers(X, gi.faces(), (idx_d, w_d))
    skinner = TexelSkinner(X, idx_d, w_d, sk.skel.n_bones, sk.skinning, C)

    L = (1 << int(s.gim_position_bits())) - 1
    Qt = np.rint(gi.Q.reshape(-1, 3)[lin].astype(np.float64) / QMAX * L).astype(np.int64)
    # the strip table only serves the reconstructed mesh (and centers recomputed over it)
    keep_seam = s.connectivity == "gim" or (sk.skinning == "orcs" and s.centers == "recompute")
    ordered = {"mask": encode_mask(gi.valid[: gi.chart_rows]),
               "seam": encode_seam(gi.strip, gi.excluded_cells) if keep_seam else None,
               "mcgim": encode_texture(*split_texels(Qt, gi)), "ism": encode_map(ism), "wsm": encode_map(wsm),
               "cor": cor, **members}
    report(4, 4, "static done")
    return GimRest(gi, width, lin, Fv, bary, skinner, {k: v for k, v in ordered.items() if v is not None},
                   Mv, original)
