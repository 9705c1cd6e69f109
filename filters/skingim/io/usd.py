"""USD (`.usd`, `.usda`, `.usdc`, `.usdz`) reader through Pixar's `usd-core`.

Every UsdGeom Mesh on the stage (instance proxies included, guide purpose and invisible meshes
left out) is read at the frame times with its local-to-world transform (`UsdGeom.XformCache`) and
merged in stage order, as the glTF reader merges meshes. Frames: the authored time samples of the
meshes' points and of the transforms above them (`skingim.io.scene` gives the rule; `fps`
resamples, and USD interpolates the points and transforms between samples, linearly by default),
in seconds at the stage's timeCodesPerSecond. `orientation = "leftHanded"` meshes are rewound.

UsdSkel: a mesh bound to a skeleton is skinned by UsdSkel (`SkinningQuery.ComputeSkinnedPoints`, linear
blend) at each frame, and when every mesh is skinned by one skeleton (no blend shapes), the
skeleton is kept in `Animation.skeleton` as the glTF reader keeps skins: `rest` is the bind pose
(the points through the geom bind transform, placed in world space by the skeleton's transform of the
first frame), and R_kj, T_kj are the blocks of the column-vector form of
S0^-1 . skinning_kj . S_k (S: skeleton to world), so P_ki = sum_j W_ij (R_kj rest_i + T_kj).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.errors import FormatError, SkingimError
from skingim.io.scene import fan_triangles, frame_times, merged_animation, nice_rate

__all__ = ["load_usd"]


def _library():
    try:
        from pxr import Tf, Usd, UsdGeom, UsdSkel
    except ImportError:
        raise SkingimError("reading USD needs Pixar's USD library: pip install usd-core==26.11") from None
    return Tf, Usd, UsdGeom, UsdSkel


def _tf_message(exc) -> str:
    """The message of a Tf error ("Error in 'f' at line n in file x : 'message'"), on one line."""
    import re

    msg = re.sub(r"pxrInternal_v\w+?::", "", " ".join(str(exc).split()))
    parts = [p.strip(" -'") for p in re.split(r"Error in '[^']*' at line \d+ in file \S+ : ", msg)]
    parts = [p for p in parts if p]
    return (parts[0] if parts else msg)[:200]


def _mat(m) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def load_usd(path, fps: float | None = None) -> Animation:
    """Read the meshes of a USD stage as one animation (see the module docstring).

    Parameters
    ----------
    path : .usd / .usda / .usdc / .usdz file
    fps : None: the stage's own time samples (evenly spaced, else SkingimError asking for a rate);
        a rate: frames at t0 + k / fps (seconds) over the samples' span

    Returns
    -------
    Animation (P world space, F, fps, skeleton when skinned by UsdSkel, meta)
    """
    path = Path(path)
    where = str(path)
    Tf, Usd, UsdGeom, UsdSkel = _library()
    try:
        if path.stat().st_size == 0:
            raise FormatError(f"{where}: empty file")
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except SkingimError:
        raise
    except Exception as exc:  # Tf.ErrorException with the layer's parse error
        raise FormatError(f"{where}: unreadable USD file ({_tf_message(exc)})") from None
    if stage is None:
        raise FormatError(f"{where}: unreadable USD file")
    try:
        return _read(stage, Usd, UsdGeom, UsdSkel, where, fps)
    except SkingimError:
        raise
    except Exception as exc:
        raise FormatError(f"{where}: malformed USD stage ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:300]})") from None


def _read(stage, Usd, UsdGeom, UsdSkel, where: str, fps: float | None) -> Animation:
    tcps = float(stage.GetTimeCodesPerSecond()) or 24.0
    meshes = []
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if not prim.IsA(UsdGeom.Mesh):
            continue
        img = UsdGeom.Imageable(prim)
        if img.ComputePurpose() == UsdGeom.Tokens.guide or \
                img.ComputeVisibility() == UsdGeom.Tokens.invisible:
            continue
        meshes.append(UsdGeom.Mesh(prim))
    if not meshes:
        raise SkingimError(f"{where}: no UsdGeom Mesh on this stage")

    # skinning: the UsdSkel bindings of the meshes
    skel_cache = UsdSkel.Cache()
    skinning = {}
    for root in (p for p in stage.Traverse() if p.IsA(UsdSkel.Root)):
        skel_cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
        for binding in skel_cache.ComputeSkelBindings(UsdSkel.Root(root), Usd.PrimDefaultPredicate):
            sq = skel_cache.GetSkelQuery(binding.GetSkeleton())
            for target in binding.GetSkinningTargets():
                if target.HasJointInfluences():
                    skinning[target.GetPrim().GetPath()] = (sq, target)

    # frame times (seconds): authored samples of points, of the skeleton animations and of the
    # transforms above every mesh
    sample_sets = []
    for m in meshes:
        sample_sets.append(m.GetPointsAttr().GetTimeSamples())
        p = m.GetPrim()
        while p and not p.IsPseudoRoot():
            if p.IsA(UsdGeom.Xformable):
                for op in UsdGeom.Xformable(p).GetOrderedXformOps():
                    sample_sets.append(op.GetAttr().GetTimeSamples())
            p = p.GetParent()
        if m.GetPrim().GetPath() in skinning:
            sq = skinning[m.GetPrim().GetPath()][0]
            anim_q = sq.GetAnimQuery()
            if anim_q:
                sample_sets.append(anim_q.GetJointTransformTimeSamples())
    sample_rate = _sample_rate(sample_sets, tcps)
    sample_sets = [np.asarray(s, dtype=np.float64) / tcps for s in sample_sets]
    start = float(stage.GetStartTimeCode()) / tcps if stage.HasAuthoredTimeCodeRange() else 0.0
    if not any(len(s) for s in sample_sets):
        sample_sets.append(np.array([start]))
    times, resampled = frame_times(sample_sets, fps, where)
    codes = [Usd.TimeCode(float(t) * tcps) for t in times]

    parts, names, warnings, empty = [], [], [], []
    skel_parts = []  # per part: (sq, target, offset, n) or None
    offset = 0
    for m in meshes:
        prim = m.GetPrim()
        mwhere = f"{where} ({prim.GetPath()})"
        left = m.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
        skin = skinning.get(prim.GetPath())
        varying = m.GetFaceVertexIndicesAttr().ValueMightBeTimeVarying() or \
            m.GetFaceVertexCountsAttr().ValueMightBeTimeVarying()
        Ps, Fs = [], []
        for f, tc in enumerate(codes):
            pts = m.GetPointsAttr().Get(tc)
            V = np.array(pts, dtype=np.float64).reshape(-1, 3) if pts is not None else np.zeros((0, 3))
            if f == 0 and len(V) == 0:
                break
            if f == 0 or varying:
                counts = m.GetFaceVertexCountsAttr().Get(tc)
                idx = m.GetFaceVertexIndicesAttr().Get(tc)
                counts = np.array(counts if counts is not None else [], dtype=np.int64)
                idx = np.array(idx if idx is not None else [], dtype=np.int64)
                Fs.append(fan_triangles(counts, idx, mwhere, len(V), reverse=left))
            if skin is not None:
                V = _skinned(skin, V, tc, mwhere)
            else:
                M = _mat(UsdGeom.XformCache(tc).GetLocalToWorldTransform(prim))
                V = V @ M[:3, :3] + M[3, :3]
            Ps.append(V)
        if not Ps or len(Fs[0]) == 0:
            warnings.append(f"{mwhere}: empty mesh (no points or no faces), skipped")
            empty.append(str(prim.GetPath()))
            continue
        parts.append({"name": str(prim.GetPath()), "P": Ps, "F": Fs if varying else Fs[0]})
        names.append(str(prim.GetPath()))
        skel_parts.append(None if skin is None else (skin, offset, len(Ps[0])))
        offset += len(Ps[0])
    if not parts:
        raise SkingimError(f"{where}: no UsdGeom Mesh with points and faces ({', '.join(empty[:3])} empty)")
    anim = merged_animation(parts, fps if fps is not None else sample_rate, where)
    anim.warnings.extend(warnings)
    blend = sorted({str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdSkel.BlendShape)})
    anim.meta = {"format": "USD", "meshes": names, "time_samples": int(max((len(s) for s in sample_sets),
                                                                        default=1)),
                 "sample_rate": float(sample_rate), "time_codes_per_second": tcps,
                 "start_time": float(times[0]), "resampled": bool(resampled)}
    if blend:
        anim.meta["blend_shapes"] = blend
        warnings.append(f"{where}: UsdSkel blend shapes are not applied ({len(blend)})")
        anim.warnings.append(warnings[-1])
    if any(s is not None for s in skel_parts):
        anim.meta["skinned_meshes"] = [nm for nm, s in zip(names, skel_parts, strict=True) if s is not None]
        _keep_skeleton(anim, skel_parts, codes, where, bool(blend))
    return anim


def _sample_rate(sample_sets: list, tcps: float) -> float:
    """Samples per second of the authored time samples (time codes): tcps / mean code step."""
    animated = [np.asarray(s, dtype=np.float64) for s in sample_sets if len(s) > 1]
    if not animated:
        return tcps
    allc = np.unique(np.concatenate(animated))
    step = (allc[-1] - allc[0]) / (len(allc) - 1)
    return nice_rate(tcps / step) if step > 0 else tcps


def _skinned(skin, V: np.ndarray, tc, where: str) -> np.ndarray:
    """World-space points of a UsdSkel-skinned mesh at time code tc (UsdSkel's own skinning)."""
    from pxr import Vt

    sq, target = skin
    xf = sq.ComputeSkinningTransforms(tc)
    pts = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(V, dtype=np.float32))
    if not target.ComputeSkinnedPoints(xf, pts, tc):
        raise FormatError(f"{where}: UsdSkel could not skin the points (joint influences or skeleton "
                          "inconsistent)")
    S = _mat(sq.GetSkeleton().ComputeLocalToWorldTransform(tc))
    P = np.array(pts, dtype=np.float64).reshape(-1, 3)
    return P @ S[:3, :3] + S[3, :3]


def _keep_skeleton(anim: Animation, skel_parts: list, codes: list, where: str, blend: bool) -> None:
    """Set `anim.skeleton` when one UsdSkel skeleton skins every mesh (see the module docstring)."""
    skels = {None if s is None else str(s[0][0].GetSkeleton().GetPrim().GetPath()) for s in skel_parts}
    if None in skels or len(skels) != 1 or blend:
        anim.warnings.append(f"{where}: meshes not all skinned by one UsdSkel skeleton (or blend shapes); "
                             "skeleton not kept")
        return
    (sq, _), _, _ = skel_parts[0]
    skeleton = sq.GetSkeleton()
    topo = sq.GetTopology()
    joints = [str(j) for j in sq.GetJointOrder()]
    nj = len(joints)
    n = anim.n_vertices
    W = np.zeros((n, nj))
    rest = np.zeros((n, 3))
    S0 = _mat(skeleton.ComputeLocalToWorldTransform(codes[0]))
    S0_inv = np.linalg.inv(S0)
    for (_, target), off, nv in skel_parts:
        idx, wts = target.ComputeVaryingJointInfluences(nv, codes[0])
        per = target.GetNumInfluencesPerComponent()
        idx = np.array(idx, dtype=np.int64).reshape(nv, per)
        wts = np.array(wts, dtype=np.float64).reshape(nv, per)
        mapper = target.GetJointMapper()
        if mapper is not None and not mapper.IsIdentity():
            idx = np.array(_joint_remap(target, joints), dtype=np.int64)[idx]
        np.add.at(W, (np.repeat(np.arange(off, off + nv), per), idx.ravel()), wts.ravel())
        pts = target.GetPrim().GetAttribute("points").Get(codes[0])
        G = _mat(target.GetGeomBindTransform(codes[0]))
        X = np.array(pts, dtype=np.float64).reshape(-1, 3) @ G[:3, :3] + G[3, :3]  # skeleton space
        rest[off : off + nv] = X @ S0[:3, :3] + S0[3, :3]
    total = W.sum(axis=1)
    if (total <= 0).any():
        anim.warnings.append(f"{where}: {int((total <= 0).sum())} vertices have no joint weight")
    W[total > 0] /= total[total > 0, None]
    k = len(codes)
    R = np.zeros((k, nj, 3, 3))
    T = np.zeros((k, nj, 3))
    for f, tc in enumerate(codes):
        xf = np.array([_mat(x) for x in sq.ComputeSkinningTransforms(tc)])  # (nj,4,4) row-vector
        S = _mat(skeleton.ComputeLocalToWorldTransform(tc))
        M = S0_inv[None] @ xf @ S[None]  # row-vector: world rest -> world frame
        R[f] = np.transpose(M[:, :3, :3], (0, 2, 1))
        T[f] = M[:, 3, :3]
    parents = np.array([-1 if p < 0 else p for p in topo.GetParentIndices()], dtype=np.int64)
    bind = np.array([_mat(x) for x in skeleton.GetBindTransformsAttr().Get() or []])
    bone_rest = None
    if len(bind) == nj:  # joint bind transforms are in skeleton space, row-vector
        bone_rest = np.transpose(bind @ S0[None], (0, 2, 1))
    # the skeleton must reproduce the frames UsdSkel gave (the same LBS)
    Y = np.einsum("kjab,ib->kjia", R, rest) + T[:, :, None, :]
    Y = np.einsum("ij,kjia->kia", W, Y)
    err = np.abs(Y - anim.P).max()
    if err > 1e-4 * max(anim.bbox_diagonal(), 1e-12):
        anim.warnings.append(f"{where}: the UsdSkel skeleton does not reproduce the skinned points "
                             f"(max {err:.3g}); skeleton not kept")
        return
    anim.rest = rest
    anim.skeleton = Skeleton(R=R, T=T, W=W, names=joints, parents=parents, rest=bone_rest)
    anim.meta["skeleton"] = str(skeleton.GetPrim().GetPath())


def _joint_remap(target, joints: list[str]) -> list[int]:
    """Index in the skeleton's joint order of each joint of a mesh's own `skel:joints` order."""
    own = [str(j) for j in (target.GetJointOrder() or [])]
    pos = {j: i for i, j in enumerate(joints)}
    missing = [j for j in own if j not in pos]
    if missing:
        raise FormatError(f"mesh {target.GetPrim().GetPath()}: joint {missing[0]} is not in its skeleton")
    return [pos[j] for j in own]
