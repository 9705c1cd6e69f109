"""UsdSkel writer of a `Rig` (usd-core): Skeleton, SkelAnimation, joint influences, blend shapes.

Layout (defaultPrim ``/Root``, a SkelRoot):

* ``/Root/Skeleton``: flat joints (every joint a root), bind transforms the identity, so a joint's
  skinning transform is its animated transform itself, (R_kj, T_kj) of
  `skingim.animation.Skeleton`; its ``skel:animationSource`` is
* ``/Root/Skeleton/Animation``: a SkelAnimation with one time sample per frame (time code k,
  ``timeCodesPerSecond`` = fps): translations, rotations (unit quaternions) and scales of the
  joints, and the blend shape weights;
* ``/Root/Mesh``: the bind mesh (the input's vertex order), its normals, 4 influences a vertex
  (``primvars:skel:jointIndices`` / ``jointWeights``, element size 4, the weights of the glTF export)
  and the blend shapes ``/Root/Mesh/residualM`` (offsets in the bind pose, added before skinning as
  in glTF; a target that moves few points has ``pointIndices`` and their offsets only).

UsdSkel's joint transforms are translate / rotate / scale, so a joint whose linear part is not a
rotation cannot be written here (the glTF writer splits it into two nodes; UsdSkel's half-precision
scales would cost the bound): such a rig is refused with one error line.
"""

from __future__ import annotations

import numpy as np

from skingim.errors import SkingimError
from skingim.export.rig import Rig, is_rotation, quantize_weights, quats_from_matrices

__all__ = ["write_usd", "usd_positions"]


def write_usd(rig: Rig, path: str, attributes: dict | None = None, surface=None) -> None:
    """Write the rig as a USD layer at `path` (.usda text, .usdc crate; .usdz: a crate packaged);
    `surface` (`skingim.animation.Surface` on the rig's vertices and faces): its materials as
    UsdPreviewSurface (`_materials`)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    from skingim.export.gltf import mesh_attributes

    if not is_rotation(rig.R):
        raise SkingimError("USD export: some joints scale or shear (not a rotation); UsdSkel's joint "
                           "transforms hold translate/rotate/scale only - export to glTF instead")
    attributes = attributes or mesh_attributes(rig.X, rig.F)
    k, b, m = rig.n_frames, rig.n_joints, rig.n_morphs
    stage = Usd.Stage.CreateNew(path) if not path.endswith(".usdz") else Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(float(rig.fps if rig.fps > 0 else 30.0))
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max(k - 1, 0))
    root = UsdSkel.Root.Define(stage, "/Root")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Root/Skeleton")
    joints = Vt.TokenArray(list(rig.names))
    skel.CreateJointsAttr(joints)
    eye = Vt.Matrix4dArray([Gf.Matrix4d(1.0)] * b)
    skel.CreateBindTransformsAttr(eye)
    skel.CreateRestTransformsAttr(eye)
    anim = UsdSkel.Animation.Define(stage, "/Root/Skeleton/Animation")
    anim.CreateJointsAttr(joints)
    Q = quats_from_matrices(rig.R).astype(np.float32)  # (k,b,4) x y z w
    T = rig.T.astype(np.float32)
    ta, ra = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr()
    sa = anim.CreateScalesAttr()
    ones = Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * b)
    names = [f"residual{t}" for t in range(m)]
    if m:
        anim.CreateBlendShapesAttr(Vt.TokenArray(names))
        wa = anim.CreateBlendShapeWeightsAttr()
    for f in range(k):
        ta.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(T[f])), f)
        ra.Set(Vt.QuatfArray([Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])) for q in Q[f]]), f)
        sa.Set(ones, f)
        if m:
            wa.Set(Vt.FloatArray.FromNumpy(rig.coefs[f].astype(np.float32)), f)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    mesh = UsdGeom.Mesh.Define(stage, "/Root/Mesh")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(attributes["POSITION"].astype(np.float32)))
    F = np.asarray(rig.F, dtype=np.int32)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(F), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(F.reshape(-1)))
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if "NORMAL" in attributes:
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(attributes["NORMAL"].astype(np.float32)))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    lo, hi = rig.X.min(axis=0), rig.X.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    if "TEXCOORD_0" in attributes:
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.vertex)
        uv = attributes["TEXCOORD_0"].astype(np.float32).copy()
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF's v runs down, USD's up
        st.Set(Vt.Vec2fArray.FromNumpy(uv))
    bind = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    bind.CreateSkeletonRel().SetTargets([skel.GetPath()])
    wq = quantize_weights(rig.weights)
    ji = np.where(wq > 0, rig.joints, 0).astype(np.int32)
    bind.CreateJointIndicesPrimvar(False, 4).Set(Vt.IntArray.FromNumpy(ji.reshape(-1)))
    bind.CreateJointWeightsPrimvar(False, 4).Set(
        Vt.FloatArray.FromNumpy((wq.astype(np.float32) / 255.0).reshape(-1)))
    bind.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    if m:
        bind.CreateBlendShapesAttr(Vt.TokenArray(names))
        targets = []
        for t in range(m):
            bs = UsdSkel.BlendShape.Define(stage, f"/Root/Mesh/{names[t]}")
            d = rig.morphs[t].astype(np.float32)
            used = np.flatnonzero(np.abs(d).max(axis=1) > 0)
            if len(used) < len(d):  # a sparse target: its offsets on the points it moves only
                bs.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(used.astype(np.int32)))
                d = d[used]
            bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(d)))
            targets.append(bs.GetPath())
        bind.CreateBlendShapeTargetsRel().SetTargets(targets)
    from skingim.export.gltf import surface_of

    sf = surface_of(surface)
    if path.endswith(".usdz"):
        _save_usdz(stage, path, lambda folder: _materials(stage, mesh, sf, rig.F, folder))
    else:
        _materials(stage, mesh, sf, rig.F, None)
        stage.GetRootLayer().Save()


def _materials(stage, mesh, sf, F, folder) -> None:
    """The surface's glTF materials as UsdPreviewSurface materials under /Root/Materials (base colour,
    metallic, roughness, opacity, emissive factors), bound to the mesh, or to face subsets
    (GeomSubset, family materialBind) when its faces have several. The base colour texture is an
    UsdUVTexture on primvar ``st`` where its image can travel with the file: in a .usdz (`folder`:
    where the package's files are gathered); a .usda / .usdc keeps the factors only."""
    if sf is None or not sf.materials:
        return
    from pxr import Gf, Sdf, UsdGeom, UsdShade, Vt

    from skingim.codec.surface import base_color_image, image_file_name
    from skingim.export.gltf import face_groups

    C3, FL = Sdf.ValueTypeNames.Color3f, Sdf.ValueTypeNames.Float
    mats = []
    for i, m in enumerate(sf.materials):
        mp = f"/Root/Materials/material{i}"
        mat = UsdShade.Material.Define(stage, mp)
        sh = UsdShade.Shader.Define(stage, mp + "/PreviewSurface")
        sh.CreateIdAttr("UsdPreviewSurface")
        pbr = m.get("pbrMetallicRoughness", {}) or {}
        f = [float(x) for x in pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])]
        sh.CreateInput("diffuseColor", C3).Set(Gf.Vec3f(*f[:3]))
        sh.CreateInput("metallic", FL).Set(float(pbr.get("metallicFactor", 1.0)))
        sh.CreateInput("roughness", FL).Set(float(pbr.get("roughnessFactor", 1.0)))
        emissive = [float(x) for x in m.get("emissiveFactor", [0.0, 0.0, 0.0])]
        sh.CreateInput("emissiveColor", C3).Set(Gf.Vec3f(*emissive))
        if m.get("alphaMode", "OPAQUE") != "OPAQUE":
            sh.CreateInput("opacity", FL).Set(f[3])
        img = base_color_image(sf, m)
        if folder is not None and img is not None:
            name = image_file_name(img, sf.images[img][0])
            with open(f"{folder}/{name}", "wb") as fh:
                fh.write(bytes(sf.images[img][1]))
            reader = UsdShade.Shader.Define(stage, mp + "/st")
            reader.CreateIdAttr("UsdPrimvarReader_float2")
            reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
            uvt = UsdShade.Shader.Define(stage, mp + "/baseColor")
            uvt.CreateIdAttr("UsdUVTexture")
            uvt.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./{name}")
            uvt.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
            uvt.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*f))
            uvt.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(),
                                                                             "result")
            uvt.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            sh.CreateInput("diffuseColor", C3).ConnectToSource(uvt.ConnectableAPI(), "rgb")
        mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
        mats.append(mat)
    groups = face_groups(np.asarray(F), sf)
    api = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    if len(groups) == 1 and groups[0][0] is not None:
        api.Bind(mats[groups[0][0]])
        return
    for material, faces in groups:
        if material is None:
            continue
        sub = api.CreateMaterialBindSubset(f"material{material}",
                                           Vt.IntArray.FromNumpy(faces.astype(np.int32)), UsdGeom.Tokens.face)
        UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(mats[material])


def _save_usdz(stage, path: str, gather=None) -> None:
    """A .usdz package of the in-memory stage (its crate layer and the files `gather(folder)` writes
    beside it, e.g. texture images)."""
    import os
    import tempfile

    from pxr import Sdf, UsdUtils

    folder = tempfile.mkdtemp(prefix=".skingim-usdz-", dir=os.path.dirname(os.path.abspath(path)))
    try:
        crate = os.path.join(folder, "skingim.usdc")
        if gather is not None:
            gather(folder)
        stage.GetRootLayer().Export(crate)
        if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(crate), path):
            raise SkingimError(f"{path}: usd-core could not package the .usdz")
    finally:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def usd_positions(path: str) -> np.ndarray:
    """(k,n,3) float64 mesh points of every time code as UsdSkel itself deforms them: the stage is
    opened (in memory: the file is not changed) and `UsdSkel.BakeSkinning` bakes the blend shapes
    and the skinning into the mesh's points, which are read back."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    if stage is None or not stage.GetDefaultPrim():
        raise SkingimError(f"{path}: usd-core cannot open it")
    root = UsdSkel.Root(stage.GetDefaultPrim())
    t0, t1 = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    if not UsdSkel.BakeSkinning(root, Gf.Interval(t0, t1)):
        raise SkingimError(f"{path}: UsdSkel could not bake the skinning")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(root.GetPath().AppendChild("Mesh")))
    attr = mesh.GetPointsAttr()
    return np.stack([np.array(attr.Get(float(t)), dtype=np.float64) for t in range(int(t0), int(t1) + 1)])
