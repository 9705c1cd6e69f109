"""Encoder: mesh animation -> `.sgim` (skinning + differential texture video).

Static conversion (once):

1. quantization box: the bounding box of all frames (one box serves positions and centers);
2. skeleton: the animation's own (glTF skins), a skeleton JSON (`skingim decompose -o`), or the
   SSDR decomposition with B bones (`skingim.decompose`, 10 iterations), its rest pose being the
   animation's;
3. multi-chart geometry image of the rest pose (`skingim.gim.generate_gim`); inside the container
   the positions are re-quantized to `position_bits` (12 by default: the DT absorbs the extra
   error, at most 1.2e-4 of the box per axis) and coded losslessly by `encode_texture` (raster
   prediction left + up - up-left, seam texels by the previous seam texel, lzma): 16.6 kB instead
   of a 40 kB 16-bit PNG for horse_gallop at W=128. The seam strip table goes in a binary member
   (canonical triangle order, planes of deltas, lzma) instead of base64 JSON;
4. texel weights: the vertex weights interpolated through each texel's exact correspondence
   (triangle, barycentrics), the 4 largest kept and renormalized, coded as 8-bit ISM / WSM maps
   (texel order, channel planes, lzma) and decoded again - the encoder skins with exactly what the
   decoder reads (closed loop);
5. ORCS (``skinning="orcs"``): centers of rotation per vertex, sampled to the texels and stored
   like positions (16 bits), or (``centers="recompute"``, a documented deviation) recomputed by the
   decoder from the decoded rest reconstruction and weights, which saves the CoR texture;
6. poses (`skingim.poses`): quaternions and bone-center translations, 12 bits by default, temporal
   prediction, lzma.

Per frame k:

* target texel positions t_k = sum_c bary_c P_k[F[tri, c]] (exact correspondence, not a
  nearest-point search);
* skinned texels s_k from the *decoded* rest positions, weights, centers and poses
  (`skingim.decoder.TexelSkinner`, shared with the decoder);
* DT_k = t_k - s_k; per-axis scale s_DT = max |DT_k| over the valid texels (or a quantile with
  clipping, ``scale_quantile``, or a fixed ``dt_scale``); image D = 0.5 + DT / (2 s_DT) in [0, 1]
  (the decoder inverts it as (D - 0.5) * 2 s_DT, the paper's (DT - 0.5) * s_DT with s = 2 s_DT);
  invalid texels are filled by push-pull (`skingim.video.fill_invalid`), the frames video coded;
* closed-loop corrections: the encoder decodes its own video and, for texels (output vertices with
  connectivity "original") whose error still exceeds ``max_texel_error`` (0.3 % of the smallest
  frame's bbox diagonal by default, so that every frame stays within 0.3 % of its own diagonal),
  sends a correction quantized with a step of 1.1 times that threshold, which leaves at most 0.95
  of it, coded against the previous frame's correction of the same texel or vertex (member
  ``dt_fix``): the codec's worst texels (chart borders, seam rows) no longer set the maximum error,
  so the video can run at a much coarser quality (svtav1 crf 55).

Defaults (measured with evaluation/bench_codec.py on the shared data): connectivity "original"
(the input's mesh: no resampling error, so corrections bound the error of every output vertex;
on horse_gallop 1.86 bpvf at max HD 0.29 % against 1.48 bpvf at max 0.69 % for the geometry
image's own mesh), 48 bones of the decomposition, LBS (its DT costs fewer bytes than ORCS's once
corrected, and it needs no centers), width half the connectivity "gim" one (`auto_width`),
svtav1 crf 55, corrections above 0.3 %, and the DT video only where it costs less than the
corrections it saves (``dt="auto"``).

``target_error`` sets the correction threshold and picks the video quality: five qualities across
the codec's range are encoded with their corrections and the one with the fewest bytes wins. With
connectivity "gim" every texel of every frame then decodes within it of its exact target (the
Hausdorff distance adds the geometry image's own sampling error); with connectivity "original"
every output vertex does, so the error bound is the user's.

Connectivity "original" (`skingim.connectivity`): every input vertex is a fixed combination of
three reconstructed vertices: a seam vertex is its seam texel (weight 1); any other vertex
considers the 16 nearest reconstructed rest triangles and takes the one whose least-squares
coefficients, fitted over up to 16 sampled frames of texel targets, give the smallest worst-frame
error. Vertices whose best combination still misses them by more than ``pin_above`` (0.5) times
the correction threshold are pinned as exact seam texels and the geometry image is built once more.
The faces travel through Draco (Edgebreaker, with the vertex numbering as an attribute); the map
as texel indices and 1/16 coefficients; the strip table is left out (the output mesh is the
input's). The corrections then act on the output vertices, after the map.

Long animations: the decomposition fits its weights on at most ``decompose_frames`` evenly spaced
frames (1.2 million vertex-frames, at least 100 frames) and then the transforms of every frame for
those weights, in chunks.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.connectivity import canonical_faces
from skingim.container import ContainerWriter
from skingim.decoder import FORMAT, FORMAT_VERSION, TexelSkinner, requantize16
from skingim.errors import SkingimError
from skingim.gim import QMAX, dequantize, generate_gim, quantize
from skingim.poses import decode_poses, encode_poses
from skingim.skinning.maps import decode_ism, decode_wsm, encode_skinning_maps, max_bones
from skingim.skinning.sparse import prune_weights

__all__ = ["encode_animation", "DEFAULTS"]

# Defaults chosen by measurement on horse_gallop (evaluation/bench_codec.py, docs in the README):
# LBS needs no centers texture and its DT costs fewer bytes than ORCS's at equal error; 12-bit rest
# positions and poses cost nothing measurable in error (the corrections absorb them); connectivity
# original, 48 bones, corrections above 0.3 % of each frame's diagonal and the DT video only where
# it pays: horse_gallop at mean HD 0.029 %, max 0.29 % for 1.86 bpvf (see the module notes).
DEFAULTS = {"width": None, "bones": 48, "skinning": "auto", "codec": "svtav1", "quality": None,
            "connectivity": "original", "centers": "texture", "position_bits": 12, "pose_bits": 12,
            "max_texel_error": 0.3, "dt": "auto"}
DEFAULT_QUALITY = {"svtav1": 55}
FIX_STEP = 1.1  # correction step / threshold: sqrt(3) / 2 * 1.1 = 0.95 of the threshold remains at most
# frames x vertices the decomposition works on at once (its memory is about 100 bytes per
# vertex-frame): longer animations get their weights from evenly spaced frames
DECOMPOSE_VERTEX_FRAMES = 1_200_000


def _null(*a):
    pass


def _load_skeleton(skeleton, anim: Animation) -> Skeleton:
    if isinstance(skeleton, Skeleton):
        return skeleton
    from skingim.decompose import read_skeleton_json

    return read_skeleton_json(skeleton)


def _check_skeleton(skel: Skeleton, anim: Animation) -> None:
    k, n = anim.n_frames, anim.n_vertices
    if skel.W.shape[0] != n:
        raise SkingimError(f"skeleton weights are for {skel.W.shape[0]} vertices, the animation has {n}")
    if skel.R.shape[0] != k:
        raise SkingimError(f"skeleton has {skel.R.shape[0]} frames of poses, the animation has {k}")


def texel_correspondence(gi):
    """(lin (nv,), Fv (nv,3) source vertex ids, bary (nv,3)) of the reconstruction's vertices."""
    lin = gi.vertex_texels()
    tri = gi.tri.ravel()[lin]
    if np.any(tri < 0):
        raise SkingimError("geometry image has valid texels without correspondence")
    return lin, tri, gi.bary.reshape(-1, 3)[lin]


def original_vertex_map(gi, V: np.ndarray, F: np.ndarray, Vr: np.ndarray, Fr: np.ndarray,
                        targets: np.ndarray | None = None, Ps: np.ndarray | None = None):
    """Express each source vertex as a fixed combination of 3 reconstructed vertices.

    Seam vertices are their seam texel (weight 1). Any other vertex considers the 16 reconstructed
    rest triangles nearest to it; with `targets` (s,nv,3), the texel targets of s sampled frames,
    and `Ps` (s,n,3) the source vertices of those frames, each candidate's coefficients are the
    least-squares fit over those frames (clipped to [-0.25, 1.25]) and the candidate with the
    smallest worst-frame error wins; without them the closest rest point is used.

    Parameters
    ----------
    gi : GeometryImage (with seam_vertex); V (n,3), F (m,3) source rest mesh; Vr (nv,3), Fr (mr,3)
    the decoded rest reconstruction; targets, Ps as above

    Returns
    -------
    ids (n,3) int64 reconstructed vertex ids, bary (n,3) float64 (rows sum to one), err (n,) the
    worst sampled-frame distance of each vertex from its combination (rest distance without targets;
    0 for seam vertices)
    """
    from scipy.spatial import cKDTree

    n = len(V)
    lin = gi.vertex_texels()
    vid = np.full(gi.width * gi.height, -1, dtype=np.int64)
    vid[lin] = np.arange(len(lin))
    ids = np.zeros((n, 3), dtype=np.int64)
    bary = np.zeros((n, 3))
    bary[:, 0] = 1.0
    err = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    sv = gi.seam_vertex
    if sv is not None:
        seam_lin = gi.seam_row * gi.width + np.arange(gi.n_seam)
        ok = sv >= 0
        ids[sv[ok], :] = vid[seam_lin[ok]][:, None]
        done[sv[ok]] = True
    todo = np.flatnonzero(~done)
    if len(todo):
        A, B, Cc = Vr[Fr[:, 0]], Vr[Fr[:, 1]], Vr[Fr[:, 2]]
        cent = (A + B + Cc) / 3.0
        tree = cKDTree(cent)
        kq = min(16, len(Fr))
        _, cand = tree.query(V[todo], k=kq)
        cand = cand.reshape(len(todo), kq)
        P = V[todo][:, None, :]
        u, v, dist = _closest_on_triangles(P, A[cand], B[cand], Cc[cand])
        if targets is not None:
            Ta = targets[:, Fr[cand, 0]]  # (s,p,c,3)
            e1 = targets[:, Fr[cand, 1]] - Ta
            e2 = targets[:, Fr[cand, 2]] - Ta
            dd = Ps[:, todo][:, :, None, :] - Ta
            a11 = np.einsum("spca,spca->pc", e1, e1)
            a12 = np.einsum("spca,spca->pc", e1, e2)
            a22 = np.einsum("spca,spca->pc", e2, e2)
            b1 = np.einsum("spca,spca->pc", e1, dd)
            b2 = np.einsum("spca,spca->pc", e2, dd)
            det = a11 * a22 - a12 ** 2
            ok = det > 1e-12 * np.maximum(a11 * a22, 1e-300)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.where(ok, (a22 * b1 - a12 * b2) / det, u)
                v = np.where(ok, (a11 * b2 - a12 * b1) / det, v)
            u = np.clip(u, -0.25, 1.25)
            v = np.clip(v, -0.25, 1.25)
            res = dd - u[None, ..., None] * e1 - v[None, ..., None] * e2
            dist = np.sqrt((res ** 2).sum(-1)).max(axis=0)
        best = np.argmin(dist, axis=1)
        r = np.arange(len(todo))
        fb = cand[r, best]
        ub, vb = u[r, best], v[r, best]
        ids[todo] = Fr[fb]
        bary[todo] = np.stack([1.0 - ub - vb, ub, vb], axis=1)
        err[todo] = np.sqrt(dist[r, best]) if targets is None else dist[r, best]
    return ids, bary, err


def _closest_on_triangles(P, A, B, C):
    """Closest points of P (p,1,3) on triangles A,B,C (p,c,3): barycentrics (u, v) of B and C and
    squared distances, (p,c) each (Ericson's region tests, vectorized)."""
    ab, ac, ap = B - A, C - A, P - A
    d1 = np.einsum("...i,...i", ab, ap)
    d2 = np.einsum("...i,...i", ac, ap)
    bp = P - B
    d3 = np.einsum("...i,...i", ab, bp)
    d4 = np.einsum("...i,...i", ac, bp)
    cp = P - C
    d5 = np.einsum("...i,...i", ab, cp)
    d6 = np.einsum("...i,...i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        u = np.where(den != 0, vb / den, 0.0)
        v = np.where(den != 0, vc / den, 0.0)
        # edge and vertex regions
        t_ab = np.clip(np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0), 0, 1)
        t_ac = np.clip(np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0), 0, 1)
        t_bc = np.clip(np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
    inside = (va >= 0) & (vb >= 0) & (vc >= 0)
    cands_u = [u, t_ab, np.zeros_like(u), 1 - t_bc]
    cands_v = [v, np.zeros_like(v), t_ac, t_bc]
    best_u, best_v, best_d = u, v, np.full(u.shape, np.inf)
    for cu, cv in zip(cands_u, cands_v, strict=True):
        Q = A + cu[..., None] * ab + cv[..., None] * ac
        d = np.sum((P - Q) ** 2, axis=-1)
        if cu is u:
            d = np.where(inside, d, np.inf)
        better = d < best_d
        best_u = np.where(better, cu, best_u)
        best_v = np.where(better, cv, best_v)
        best_d = np.where(better, d, best_d)
    return best_u, best_v, best_d


def _decompose_long(P, F, params, rest, max_frames: int, chunk: int = 64) -> Skeleton:
    """SSDR on at most `max_frames` evenly spaced frames, then every frame's transforms for the
    weights found (`skingim.decompose.fit_transforms`, started from the nearest fitted frame)."""
    from skingim.decompose import decompose, fit_transforms

    k = len(P)
    if k <= max_frames:
        return decompose(np.asarray(P, dtype=np.float64), F, params, progress=None, rest=rest).to_skeleton()
    sub = np.unique(np.linspace(0, k - 1, max(2, int(max_frames))).round().astype(np.int64))
    dec = decompose(np.asarray(P[sub], dtype=np.float64), F, params, progress=None,
                    rest=P[0] if rest is None else rest)
    skel = dec.to_skeleton()
    b = skel.n_bones
    R = np.empty((k, b, 3, 3))
    T = np.empty((k, b, 3))
    for a in range(0, k, chunk):
        fr = np.arange(a, min(k, a + chunk))
        near = sub[np.abs(sub[None, :] - fr[:, None]).argmin(axis=1)]
        j = np.searchsorted(sub, near)
        R[fr], T[fr] = fit_transforms(P[fr], dec.V, dec.W, dec.R[j], dec.T[j])
    skel.R, skel.T = R, T
    return skel


def _rest_gim(V, F, width, lo, size, sample, position_bits, pin_vertices=None):
    """The geometry image of the rest pose as the decoder sees it: (gi with positions re-quantized
    to `position_bits` and a canonical strip, lin, tri, bary, X (nv,3) decoded rest positions)."""
    gi = generate_gim(V, F, width, bbox=(lo, size), adapt=False, error_frames=sample,
                      pin_vertices=pin_vertices)
    L = (1 << int(position_bits)) - 1
    Qb = np.rint(gi.Q.astype(np.float64) / QMAX * L).astype(np.int64)
    gi.Q = np.where(gi.valid[..., None], requantize16(Qb, position_bits), 0).astype(np.uint16)
    gi.strip = canonical_faces(gi.strip)
    lin, tri, bary = texel_correspondence(gi)
    return gi, lin, tri, bary, gi.positions().reshape(-1, 3)[lin]


def auto_width(n_vertices: int, connectivity: str = "gim") -> int:
    """Default image width, rounded up to a multiple of 16, within 64..512: 128 for horse_gallop's
    8431 vertices with connectivity "gim" (the texels are the output mesh), half that with
    "original" (the texels only carry the signals; pinned vertices keep the detail): 64 for
    horse_gallop, elastic_cow and chicken_crossing. Measured with `make reproduce` at the same
    error bound, W = 64 / 96 / 128 / 192 cost 1.86 / 1.94 / 2.09 / 2.69 bpvf on horse_gallop and
    rise the same way on the other animations."""
    w = 128.0 * np.sqrt(max(int(n_vertices), 1) / 8431.0) * (0.5 if connectivity == "original" else 1.0)
    return int(min(512, max(64, 16 * np.ceil(w / 16.0))))


def encode_animation(anim: Animation, out_path, *, width: int | None = None, bones: int = 48, skeleton=None,
                     skinning: str = "auto", codec: str | None = None, quality: int | None = None,
                     target_error: float | None = None, connectivity: str = "original",
                     centers: str = "texture", scale_quantile: float = 1.0, dt: bool | str = "auto",
                     position_bits: int = 12, map_bits: int | None = None,
                     max_texel_error: float | None = 0.3, pose_bits: int = 12,
                     weight_threshold: float = 0.0, dt_scale: float | None = None,
                     pin_above: float | None = 0.5, decompose_frames: int | None = None,
                     decompose_params=None, progress=None) -> dict:
    """Encode an animation into a `.sgim` file.

    Parameters
    ----------
    anim : Animation, P (k,n,3), F (m,3)
    out_path : output file (written atomically)
    width : geometry image width W; None: `auto_width` (64 for horse_gallop with connectivity
        "original", 128 with "gim")
    bones : bones of the decomposition when neither `skeleton` nor anim.skeleton is given (48:
        measured on horse_gallop at W=112 with the DT video, 24 / 32 / 48 bones give 2.61 / 2.28 /
        2.16 bpvf at the same error bound)
    skeleton : Skeleton or a skeleton JSON path (overrides anim.skeleton)
    skinning : "auto" (default), "orcs", "lbs" or "dqs". auto: ORCS when the skeleton comes with the
        input or a skeleton file (rigs are authored for it), LBS when it comes from the decomposition,
        whose weights and transforms are fitted for LBS (measured on horse_gallop: ORCS over those
        weights costs 2.54 bpvf against 1.88 for LBS at the same error)
    codec : DT video codec (`skingim.video.CODECS`), default svtav1
    quality : codec quality (crf / qscale); default 55 for svtav1, the codec's default otherwise
    target_error : largest error of any output vertex (of any texel with connectivity "gim"), in
        percent of each frame's bbox diagonal (excludes `quality`): sets the correction threshold
        and picks, among 5 qualities and the stream without DT video, the one with the fewest bytes
    connectivity : "original" (default: the input's vertices and faces) or "gim" (the geometry
        image's own mesh, as in the paper; its resampling error then adds to the corrected error)
    centers : "texture" (CoR texture) or "recompute" (decoder recomputes the ORCS centers)
    scale_quantile : quantile of |DT| used as the DT scale (1.0 = max, no clipping)
    position_bits : bits of the rest positions in the container, 8..16 (default 12)
    map_bits : bits of the skinning maps, 8 or 16 (default 8 when the bones fit)
    max_texel_error : closed-loop corrections: output vertices (texels with connectivity "gim")
        whose decoded error exceeds this (percent of the smallest frame's bbox diagonal) get a
        correction in the `dt_fix` member; None disables (default 0.3)
    pose_bits : bits per quaternion component / translation (default 12)
    weight_threshold : texel influences below it are dropped (default 0: keep 4)
    dt_scale : fixed DT scale s_DT in percent of the diagonal for every frame and axis (values beyond
        are clipped; the paper's setting), or None for the automatic per-frame scale
    pin_above : connectivity "original": vertices whose best texel combination misses them by more
        than pin_above times the correction threshold in a sampled frame are pinned as exact seam
        texels (one more geometry image build); None disables (default 0.5)
    decompose_frames : the decomposition fits its weights on at most this many evenly spaced
        frames; the bone transforms of every frame are then fitted for those weights, in chunks
        (time and memory of the static conversion no longer grow with the frame count beyond that).
        None: `DECOMPOSE_VERTEX_FRAMES` // vertices, at least 100 (142 frames for horse_gallop;
        measured on elastic_cow, 100 of its 204 frames raise the skinning-only mean HD from 0.101
        to 0.138 %)
    dt : True codes the DT video, False a constant one (skinning, plus the corrections when they are
        enabled), "auto" (default, with corrections) both and keeps the smaller stream: both meet
        the same error bound, and with enough bones the corrections alone can cost less than a DT
        video (measured on horse_gallop, 48 bones: 14.8 against 24.1 kB of stream)
    decompose_params : skingim.decompose.DecomposeParams overriding `bones`
    progress : callback progress(done, total, message)

    Returns
    -------
    dict summary (the CLI's JSON keys; see `rate_summary`)
    """
    from skingim.video import CODECS, DEFAULT_CODEC, encode_video, fill_invalid

    report = progress or _null
    codec = codec or DEFAULT_CODEC
    if codec not in CODECS:
        raise SkingimError(f"unknown codec {codec!r}; expected one of {sorted(CODECS)}")
    if skinning not in ("auto", "orcs", "dqs", "lbs"):
        raise SkingimError(f"--skinning must be auto, orcs, dqs or lbs, got {skinning!r}")
    if connectivity not in ("gim", "original"):
        raise SkingimError(f"--connectivity must be gim or original, got {connectivity!r}")
    if centers not in ("texture", "recompute"):
        raise SkingimError(f"centers must be texture or recompute, got {centers!r}")
    qr = CODECS[codec].quality_range
    if quality is not None and (qr is None or not (qr[0] <= int(quality) <= qr[1])):
        raise SkingimError(f"codec {codec!r}: " + ("has no quality setting" if qr is None else
                                                   f"quality {quality} outside {qr[0]}..{qr[1]}"))
    if target_error is not None and quality is not None:
        raise SkingimError("give either a quality or a target error, not both")
    if target_error is not None and not target_error > 0:
        raise SkingimError(f"target error must be positive, got {target_error}")
    if not (0.5 <= scale_quantile <= 1.0):
        raise SkingimError(f"scale quantile must be in [0.5, 1], got {scale_quantile}")
    out_path = Path(out_path)
    if not out_path.parent.exists():
        raise SkingimError(f"{out_path.parent}: output folder does not exist")
    t0 = time.perf_counter()
    # frames stay in their own dtype (float32 from the readers): a long animation is not copied;
    # each frame is promoted to float64 when it is used
    P = np.asarray(anim.P)
    F = np.asarray(anim.F, dtype=np.int64)
    k, n = P.shape[:2]
    V = np.asarray(anim.rest_pose, dtype=np.float64)
    lo = np.minimum(P.min(axis=(0, 1)), V.min(axis=0))
    hi = np.maximum(P.max(axis=(0, 1)), V.max(axis=0))
    diag = float(np.linalg.norm(P.max(axis=(0, 1)) - P.min(axis=(0, 1))))
    size = np.where(hi - lo > 0, hi - lo, 1.0)

    # --- skeleton
    seconds_decompose = 0.0
    if skeleton is not None:
        skel = _load_skeleton(skeleton, anim)
        skel_source = "file"
    elif anim.skeleton is not None:
        skel = anim.skeleton
        skel_source = "input"
    else:
        from skingim.decompose import DecomposeParams

        params = decompose_params or DecomposeParams(bones=min(int(bones), n), iterations=10)
        report(0, 4, "decomposition")
        td = time.perf_counter()
        if decompose_frames is None:
            decompose_frames = max(100, DECOMPOSE_VERTEX_FRAMES // max(n, 1))
        skel = _decompose_long(P, F, params, anim.rest, decompose_frames)
        seconds_decompose = time.perf_counter() - td
        skel_source = "decomposition"
    if skinning == "auto":
        skinning = "lbs" if skel_source == "decomposition" else "orcs"
    _check_skeleton(skel, anim)
    b = skel.n_bones
    if map_bits is None:
        map_bits = 8 if b <= max_bones(8) else 16
    if map_bits not in (8, 16) or b > max_bones(map_bits):
        raise SkingimError(f"skinning maps of {map_bits} bits cannot hold {b} bones")
    if b > max_bones(16):
        raise SkingimError(f"{b} bones exceed the {max_bones(16)} a 16-bit index map holds")

    # --- geometry image
    report(1, 4, "geometry image")
    if width is None:
        width = auto_width(n, connectivity)
    # One chart scale for all charts: error-driven chart scales (`adapt`) lower the rest pose's max
    # error but, measured on horse_gallop at W=128, raise the animation's (max HD 0.57 -> 0.79 from
    # rest-pose errors, 0.62 with 8 frames in the estimate; mean 0.045 -> 0.048). Pinning the
    # worst-resampled vertices (over the rest and up to 8 frames) is kept: neutral to slightly better.
    sample = anim.P[np.unique(np.linspace(0, anim.n_frames - 1, min(8, anim.n_frames)).astype(int))]
    if not (8 <= int(position_bits) <= 16):
        raise SkingimError(f"position bits must be 8 to 16, got {position_bits}")
    L = (1 << int(position_bits)) - 1
    gi, lin, tri, bary, X = _rest_gim(V, F, width, lo, size, sample, position_bits)
    # relative to the smallest frame diagonal, so that every frame keeps within the threshold in
    # percent of its own diagonal (the Hausdorff figures are per frame)
    frame_diag = float(np.linalg.norm(P.max(axis=1) - P.min(axis=1), axis=1).min())
    if target_error is not None:
        max_texel_error = float(target_error)
    tau = None if max_texel_error is None else float(max_texel_error) / 100.0 * frame_diag

    vertex_map = faces_data = original_info = Mv = None
    if connectivity == "original":
        from skingim.connectivity import decode_vertex_map, encode_faces, encode_vertex_map

        fs = np.unique(np.linspace(0, k - 1, min(k, 16)).round().astype(np.int64))
        faces_data, face_encoding, order = encode_faces(F, n)

        def vertex_map_of(gi, tri, bary, X):
            targets = np.stack([np.einsum("nc,nca->na", bary, P[f][F[tri]]) for f in fs])
            return original_vertex_map(gi, V, F, X, gi.faces(), targets, P[fs].astype(np.float64))

        ids, vb, fit = vertex_map_of(gi, tri, bary, X)
        pinned = 0
        if tau is not None and pin_above is not None:
            # Vertices the texels cannot follow (their best combination of three misses them by
            # more than pin_above * tau in a sampled frame) become exact seam texels: a texel
            # costs less than a correction in most frames.
            bad = np.flatnonzero(fit > float(pin_above) * tau)
            if len(bad):
                gi, lin, tri, bary, X = _rest_gim(V, F, width, lo, size, sample, position_bits, bad)
                ids, vb, fit = vertex_map_of(gi, tri, bary, X)
                pinned = len(bad)
        vertex_map = encode_vertex_map(ids, vb, order, lin)
        # the (n, nv) matrix exactly as the decoder rebuilds it: the corrections are computed
        # through it (closed loop)
        Mv = decode_vertex_map(vertex_map, n, lin, order)
        original_info = {"vertices": n, "faces": int(len(F)), "face_encoding": face_encoding,
                         "map_encoding": "sorted-texels-lzma", "pinned": int(pinned)}
    H, W = gi.height, gi.width
    Fv = F[tri]  # (nv,3)
    nv = len(lin)

    # --- skinning maps (closed loop)
    report(2, 4, "skinning maps")
    Wv = np.asarray(skel.W, dtype=np.float64)
    Wt = np.einsum("nc,ncb->nb", bary, Wv[Fv])
    idx, w = prune_weights(Wt, 4)
    if weight_threshold > 0:  # drop small influences (fewer distinct map values; the DT absorbs it)
        keep = (w >= weight_threshold) | (np.arange(4) == 0)
        w = np.where(keep, w, 0.0)
        w /= w.sum(axis=1, keepdims=True)
        idx = np.where(keep, idx, idx[:, :1])
    ism, wsm = encode_skinning_maps((idx, w), map_bits)
    idx_d, w_d = decode_ism(ism, map_bits), decode_wsm(wsm, map_bits)
    C = None
    cor_png = None
    if skinning == "orcs":
        report(3, 4, "centers of rotation")
        if centers == "texture":
            from skingim.skinning.orcs import orcs_centers

            Cv = orcs_centers(V, F, Wv)
            Ct = np.einsum("nc,nca->na", bary, Cv[Fv])
            Qc = quantize(Ct, lo, size)
            C = dequantize(Qc, lo, size)
            cor_png = encode_texture(*_split_texels(Qc, gi))
        else:
            from skingim.skinning.orcs import orcs_centers

            C = orcs_centers(X, gi.faces(), (idx_d, w_d))
    skinner = TexelSkinner(X, idx_d, w_d, b, skinning, C)

    # --- poses
    mass = Wv.sum(axis=0)
    bone_c = (Wv.T @ V) / np.where(mass > 0, mass, 1.0)[:, None]  # weighted bone centers (rest)
    pose_bytes, pose_header = encode_poses(skel.R, skel.T, bits=pose_bits, centers=bone_c)
    Rd, Td, qd = decode_poses(pose_bytes, pose_header)

    # --- rest members
    Qt = np.rint(gi.Q.reshape(-1, 3)[lin].astype(np.float64) / QMAX * L).astype(np.int64)
    # the strip table only serves the reconstructed mesh (and centers recomputed over it)
    keep_seam = connectivity == "gim" or (skinning == "orcs" and centers == "recompute")
    rest_members = {
        "mask": encode_mask(gi.valid[: gi.chart_rows]),
        "seam": _encode_seam(gi.strip, gi.excluded_cells) if keep_seam else None,
        "mcgim": encode_texture(*_split_texels(Qt, gi)),
        "ism": _lzma(np.ascontiguousarray(ism.T).tobytes()),
        "wsm": _lzma(np.ascontiguousarray(wsm.T).tobytes()),
    }
    seconds_static = time.perf_counter() - t0
    report(4, 4, "static done")

    # --- per-frame DT
    t1 = time.perf_counter()
    valid = gi.valid

    def skinned(f: int) -> np.ndarray:
        return skinner(Rd[f], Td[f], None if qd is None else qd[f])

    def residual(f: int) -> np.ndarray:
        return np.einsum("nc,nca->na", bary, P[f][Fv].astype(np.float64)) - skinned(f)

    scales = np.zeros((k, 3), dtype="<f4")
    eps = 1e-6 * diag + 1e-30

    use_dt = dt is True or (dt == "auto")

    def dt_frames():
        for f in range(k):
            if use_dt:
                D = residual(f)
                a = np.abs(D)
                if dt_scale is not None:
                    s = np.full(3, float(dt_scale) / 100.0 * diag)
                elif scale_quantile >= 1.0:
                    s = a.max(axis=0)
                else:
                    s = np.quantile(a, scale_quantile, axis=0)
                s = np.maximum(s, eps).astype("<f4")
                scales[f] = s
                v = np.clip(0.5 + D / (2.0 * s.astype(np.float64)), 0.0, 1.0)
            else:
                scales[f] = eps
                v = np.full((nv, 3), 0.5)
            img = np.full((H * W, 3), 0.5)
            img[lin] = v
            img = fill_invalid(img.reshape(H, W, 3), valid)
            report(f + 1, k, "DT frames")
            yield img

    fps = float(anim.fps) if anim.fps and anim.fps > 0 else 30.0
    # a correction rounds each axis to `step`, leaving at most step * sqrt(3) / 2 = 0.95 tau: the
    # coarsest grid that keeps the bound (measured on elastic_cow at the defaults: 4.48 bpvf against
    # 5.43 with tau / 2)
    step = None if tau is None else tau * FIX_STEP

    def fixes(video_path: str, q) -> bytes:
        """Closed-loop patches: decode the video as the decoder will and correct the texels (the
        output vertices with connectivity "original") whose error exceeds tau, quantized with step
        `step`, so that their error stays within step * sqrt(3) / 2 < tau."""
        from skingim.video import decode_video

        out = []
        with open(video_path, "rb") as fh:
            for f, img in enumerate(decode_video(fh, codec, (H, W))):
                if f >= k:
                    break
                dec = (img.reshape(-1, 3)[lin] - 0.5) * (2.0 * scales[f].astype(np.float64))
                if Mv is not None:
                    err = P[f].astype(np.float64) - Mv @ (skinned(f) + dec)
                else:
                    err = residual(f) - dec
                ids = np.flatnonzero(np.linalg.norm(err, axis=1) > tau)
                out.append((ids, np.rint(err[ids] / step).astype(np.int64)))
        return encode_fixes(out, k, n if Mv is not None else nv)

    import os
    import tempfile

    def stream(q, tmp: str) -> tuple[int, bytes | None]:
        with open(tmp, "w+b") as fh:
            encode_video(dt_frames(), codec, q, fps, out=fh)
            nbytes = fh.seek(0, 2)
        return nbytes, (fixes(tmp, q) if tau is not None else None)

    fd, tmp_video = tempfile.mkstemp(prefix=".sgim-video-", dir=out_path.parent)
    os.close(fd)
    chosen_quality = quality if quality is not None else DEFAULT_QUALITY.get(codec)
    search = None
    try:
        qualities = [chosen_quality]
        if target_error is not None and CODECS[codec].quality_range is not None:
            lo_q, hi_q = CODECS[codec].quality_range
            qualities = sorted({int(round(lo_q + (hi_q - lo_q) * t)) for t in (0.3, 0.5, 0.7, 0.85, 1.0)})
        cands = [(True, q) for q in qualities] if dt is not False else []
        if dt is False or (dt == "auto" and tau is not None):
            cands.append((False, chosen_quality))  # equal error only when corrections are on
        if len(cands) > 1:
            search = {}
            best = None
            for d, q in cands:
                use_dt = d
                nb, fx = stream(q, tmp_video)
                tot = nb + (len(fx) if fx is not None else 0)
                search[str(q) if d else "no_dt"] = tot
                if best is None or tot < best[0]:
                    best = (tot, d, q)
            _, use_dt, chosen_quality = best
        else:
            use_dt, chosen_quality = cands[0]
        video_bytes, fix_bytes = stream(chosen_quality, tmp_video)
        seconds_frames = time.perf_counter() - t1
        manifest_video_fix = None if fix_bytes is None else {
            "member": "dt_fix", "step": step, "threshold": tau,
            "domain": "vertex" if Mv is not None else "texel", "prediction": "previous-frame"}
        manifest = _manifest(locals())
        with ContainerWriter(out_path, manifest) as cw:
            _write_members(cw, locals())
    finally:
        if os.path.exists(tmp_video):
            os.remove(tmp_video)
    from skingim.container import ContainerReader

    with ContainerReader(out_path) as r:
        sec = r.section_sizes()
    summary = rate_summary(sec, n, len(F), k, fps)
    summary.update({
        "width": W, "height": H, "bones": b, "codec": codec, "quality": chosen_quality,
        "skinning": skinning, "connectivity": connectivity, "texels": nv,
        "seconds_static": seconds_static, "seconds_decompose": seconds_decompose,
        "frames_per_second_encode": k / max(seconds_frames, 1e-9),
        "max_texel_error_pct": max_texel_error, "dt": bool(use_dt),
        "output": str(out_path),
    })
    if search is not None:
        summary["quality_search"] = search
    return summary


def _manifest(v: dict) -> dict:
    """The manifest of a stream from the encoder's local variables."""
    W, H, b, skel, lo, size, gi = (v[x] for x in ("W", "H", "b", "skel", "lo", "size", "gi"))
    position_bits, map_bits = v["position_bits"], v["map_bits"]
    skinning, centers = v["skinning"], v["centers"]
    cor_png, codec, chosen_quality = v["cor_png"], v["codec"], v["chosen_quality"]
    k, fps = v["k"], v["fps"]
    pose_header, dt, connectivity, anim, n, F = (v[x] for x in ("pose_header", "use_dt", "connectivity",
                                                                "anim", "n", "F"))
    diag, skel_source, width, scale_quantile = (v[x] for x in ("diag", "skel_source", "width",
                                                               "scale_quantile"))
    search, vertex_map, fix = v["search"], v["vertex_map"], v["manifest_video_fix"]
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "gim": {**gi.main_dict(), "seam": None, "chart_stretch": []},  # the stretch is a report
        "rest": {"position_bits": int(position_bits), "strip_triangles": int(len(gi.strip)),
                 "excluded_cells": int(len(gi.excluded_cells)), "texture_encoding": "pred-lzma",
                 "map_encoding": "planes-lzma"},
        "model": {"offset": [float(x) for x in lo], "size": [float(x) for x in size]},
        "skeleton": {"bones": b, "names": list(skel.names) if skel.names else [f"bone{j}" for j in range(b)],
                     "parents": [int(x) for x in (skel.parents if skel.parents is not None
                                                  else np.full(b, -1))],
                     "source": skel_source},
        "skinning": {"method": skinning, "map_bits": map_bits,
                     "centers": centers if skinning == "orcs" else None},
        "textures": [
            {"member": name, "kind": name, "width": W, "height": H, "bits": bits, "encoding": enc}
            for name, bits, enc in [("mcgim", int(position_bits), "pred-lzma"),
                                    ("ism", map_bits, "planes-lzma"), ("wsm", map_bits, "planes-lzma")]
            + ([("cor", 16, "pred-lzma")] if cor_png is not None else [])],
        "video": {"member": "dt_video", "codec": codec, "quality": chosen_quality, "lossless": False,
                  "shape": [H, W], "frames": k, "fps": fps},
        "stream": {"poses": {"member": "poses", **pose_header},
                   "dt_scales": {"member": "dt_scales", "dtype": "<f4", "channels": 3,
                                 "convention": "DT = (D - 0.5) * 2 s"}},
        "dt": bool(dt),
        "connectivity": connectivity,
        "source": {"name": anim.name, "vertices": n, "faces": int(len(F)), "frames": k, "fps": fps,
                   "diag": diag},
        "metadata": {"tool": "skingim", "width": width, "skeleton_source": skel_source,
                     "scale_quantile": scale_quantile, "quality_search": search},
    }
    members = ["mask"] + (["seam"] if v["rest_members"]["seam"] is not None else [])
    members += ["mcgim", "ism", "wsm"] + (["cor"] if cor_png is not None else [])
    if vertex_map is not None:
        members += ["faces", "vertex_map"]
        manifest["original"] = v["original_info"]
    members += ["poses", "dt_video", "dt_scales"]
    if fix is not None:
        members.append("dt_fix")
        manifest["stream"]["dt_fix"] = fix
    manifest["members"] = members
    return manifest


def _write_members(cw, v: dict) -> None:
    for name in ("mask", "seam", "mcgim", "ism", "wsm"):
        if v["rest_members"][name] is not None:
            cw.add(name, v["rest_members"][name])
    if v["cor_png"] is not None:
        cw.add("cor", v["cor_png"])
    if v["vertex_map"] is not None:
        cw.add("faces", v["faces_data"])
        cw.add("vertex_map", v["vertex_map"])
    cw.add("poses", v["pose_bytes"], section="stream")
    # The scales are known only once every frame went through the video encoder, so the stream
    # members are written in the order poses, dt_video, dt_scales, dt_fix.
    with cw.add_stream("dt_video") as member, open(v["tmp_video"], "rb") as fh:
        while True:
            chunk = fh.read(1 << 20)
            if not chunk:
                break
            member.write(chunk)
    cw.add("dt_scales", v["scales"].tobytes(), section="stream")
    if v["fix_bytes"] is not None:
        cw.add("dt_fix", v["fix_bytes"], section="stream")


def encode_fixes(per_frame: list, k: int, bound: int | None = None) -> bytes:
    """Per-frame corrections [(ids (p,) ascending, values (p,3) int)] -> bytes: counts (k,), then
    the id deltas within each frame and the values, zigzag, 4 byte planes, lzma. With `bound` (the
    id range) each value is coded against the same id's value in the previous frame when that id
    was corrected there too ("previous-frame" prediction: the errors left by skinning drift slowly;
    measured on elastic_cow, where 81 % of the corrected vertices of a frame were corrected in the
    frame before)."""
    from skingim.decoder import _byte_planes, _zigzag

    counts = np.array([len(i) for i, _ in per_frame] + [0] * (k - len(per_frame)), dtype=np.int64)
    ids = np.concatenate([np.diff(i, prepend=0) for i, _ in per_frame] + [np.zeros(0, np.int64)])
    res = []
    if bound is not None:
        prev = np.zeros((bound, 3), dtype=np.int64)
        has = np.zeros(bound, dtype=bool)
        last = np.zeros(0, dtype=np.int64)
    for i, v in per_frame:
        v = np.asarray(v, dtype=np.int64).reshape(-1, 3)
        if bound is not None:
            res.append(v - np.where(has[i][:, None], prev[i], 0))
            has[last] = False
            has[i] = True
            prev[i] = v
            last = i
        else:
            res.append(v)
    vals = np.concatenate(res + [np.zeros((0, 3), np.int64)])
    body = np.concatenate([counts, ids, vals.T.ravel()])
    return _lzma(_byte_planes(_zigzag(body)[None, :]))


def rate_summary(section_sizes: dict, n: int, m: int, k: int, fps: float) -> dict:
    """Rate figures of a container: bytes of the rest package (header and manifest included) and
    of the stream, bpvf over the input vertex count, ratios against one binary PLY frame."""
    from skingim.metrics import bpvf, ply_frame_bytes, stream_kBps

    stream = int(section_sizes["stream"])
    total = int(section_sizes["total"])
    rest = total - stream
    per_frame = stream / k
    ply = ply_frame_bytes(n, m)
    return {
        "frames": int(k), "vertices": int(n),
        "bytes_rest": rest, "bytes_stream": stream, "bytes_total": total,
        "bytes_per_frame_stream": per_frame,
        "bpvf_total": bpvf(total, n, k), "bpvf_stream": bpvf(stream, n, k),
        "ratio_rest_vs_ply": ply / rest, "ratio_stream_vs_ply": ply / per_frame,
        "stream_kBps": stream_kBps(per_frame, fps),
    }


def _lzma(data: bytes) -> bytes:
    import lzma

    return lzma.compress(data, preset=9 | lzma.PRESET_EXTREME)


def encode_texture(I: np.ndarray, valid_charts: np.ndarray, seam: np.ndarray) -> bytes:
    """"pred-lzma" coding of a texture (see skingim.decoder): I (h,w,c) int chart rows, valid_charts
    (h,w) bool, seam (n_seam,c) int seam texels in order."""
    from skingim.decoder import _byte_planes, _zigzag, chart_predictions

    I = np.asarray(I, dtype=np.int64)
    r = (I - chart_predictions(I, valid_charts))[valid_charts]  # (p,c) raster order
    s = np.diff(np.asarray(seam, dtype=np.int64), axis=0, prepend=0)
    return _lzma(_byte_planes(_zigzag(r).T) + _byte_planes(_zigzag(s).T))


def encode_mask(valid: np.ndarray) -> bytes:
    return _lzma(np.packbits(valid.ravel().astype(np.uint8)).tobytes())


def _split_texels(vals: np.ndarray, gi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texel-order values (nv,c) -> (chart-row image (h,w,c), chart valid mask, seam values)."""
    H, W, cr = gi.height, gi.width, gi.chart_rows
    img = np.zeros((H * W, vals.shape[1]), dtype=np.int64)
    img[gi.vertex_texels()] = vals
    seam_lin = gi.seam_row * W + np.arange(gi.n_seam)
    return img[: cr * W].reshape(cr, W, -1), gi.valid[:cr], img[seam_lin]


def _encode_seam(strip: np.ndarray, excluded: np.ndarray) -> bytes:
    """Canonical strip as planes (first-index deltas, second and third offsets), then excluded-cell
    deltas, int32, lzma."""
    a = np.stack([np.diff(strip[:, 0], prepend=0), strip[:, 1] - strip[:, 0], strip[:, 2] - strip[:, 0]])
    e = np.diff(np.asarray(excluded, dtype=np.int64), prepend=0)
    return _lzma(a.astype("<i4").tobytes() + e.astype("<i4").tobytes())
