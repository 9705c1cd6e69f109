"""Known animations written by the formats' own libraries, for tests/test_readers.py.

Each writer returns the positions (k,n,3) in world space and the polygons it wrote, so the reader's
result can be compared with what the library was given (float32 storage: 1e-6 relative).
"""

from __future__ import annotations

import numpy as np


def bar(nx: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A bar of nx - 1 unit boxes along x (open at both ends): V (4 nx, 3), quads (4 (nx - 1), 4)
    wound counter-clockwise seen from outside."""
    V = np.array([(x, y, z) for x in range(nx) for y in (0, 1) for z in (0, 1)], dtype=np.float64)

    def i(x, y, z):
        return x * 4 + y * 2 + z

    Q = []
    for x in range(nx - 1):
        Q += [(i(x, 0, 0), i(x + 1, 0, 0), i(x + 1, 0, 1), i(x, 0, 1)),
              (i(x, 1, 0), i(x, 1, 1), i(x + 1, 1, 1), i(x + 1, 1, 0)),
              (i(x, 0, 0), i(x, 1, 0), i(x + 1, 1, 0), i(x + 1, 0, 0)),
              (i(x, 0, 1), i(x + 1, 0, 1), i(x + 1, 1, 1), i(x, 1, 1))]
    return V, np.array(Q, dtype=np.int64)


def fan(Q: np.ndarray) -> np.ndarray:
    """Triangles (0,1,2), (0,2,3) of each quad."""
    return np.stack([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def bend(V: np.ndarray, k: int) -> np.ndarray:
    """(k,n,3) a known deformation: frame f shears y by 0.05 f x and lifts z by 0.02 f x^2."""
    P = np.repeat(V[None], k, axis=0).copy()
    f = np.arange(k)[:, None]
    P[:, :, 1] += 0.05 * f * V[None, :, 0]
    P[:, :, 2] += 0.02 * f * V[None, :, 0] ** 2
    return P


def rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


# ---------------------------------------------------------------------------------------------
# Alembic (PyAlembic: alembic3d)


def write_alembic(path, k: int = 6, times: np.ndarray | None = None) -> dict:
    """Two meshes: /move/bar (the bar, bent, under an Xform turning it about z by 10 f degrees and
    moving it by (0.1 f, 0, 0.5)) and
    /still (a quad at x = 10, one sample). Uniform 24 fps from 1/24, k samples, unless `times`
    (acyclic, one sample each).

    Returns {"P": (k,n,3) world positions of bar then quad, "F": CCW triangles, "times": (k,),
    "local": (k,16,3) the bar's own points, "R" (k,3,3), "t" (k,3) its Xform}
    """
    import alembic3d.Abc as Abc
    import alembic3d.AbcCoreAbstract as C
    import alembic3d.AbcGeom as G
    import imath

    V, Q = bar()
    k = k if times is None else len(times)
    P = bend(V, k)
    if times is None:
        times = (1 + np.arange(k)) / 24.0
        ts = C.TimeSampling(1 / 24.0, 1 / 24.0)
    else:
        tv = C.TimeVector()
        for t in times:
            tv.append(float(t))
        kind = C.TimeSamplingType
        acyclic = kind(kind.AcyclicNumSamples(), kind.AcyclicTimePerCycle())
        ts = C.TimeSampling(acyclic, tv)
    arch = Abc.OArchive(str(path))
    tsi = arch.addTimeSampling(ts)
    xf = G.OXform(arch.getTop(), "move", tsi)
    mesh = G.OPolyMesh(xf, "bar", tsi)
    cw = Q[:, [0, 3, 2, 1]]  # Alembic winds clockwise (first corner kept: the same fan diagonals)
    idx = _ints(imath, cw.ravel())
    cnt = _ints(imath, [4] * len(Q))
    Rs, ts_ = [rot_z(10.0 * f) for f in range(k)], [np.array([0.1 * f, 0.0, 0.5]) for f in range(k)]
    for f in range(k):
        xs = G.XformSample()
        M = np.eye(4)
        M[:3, :3], M[3, :3] = Rs[f].T, ts_[f]  # Imath's row-vector convention: p' = [p 1] M
        xs.setMatrix(imath.M44d(*[tuple(float(x) for x in row) for row in M]))
        xf.getSchema().set(xs)
        mesh.getSchema().set(G.OPolyMeshSchemaSample(_v3f(imath, P[f]), idx, cnt))
    Vq = np.array([[10, 0, 0], [11, 0, 0], [11, 1, 0], [10, 1, 0]], dtype=np.float64)
    still = G.OPolyMesh(arch.getTop(), "still")
    still.getSchema().set(G.OPolyMeshSchemaSample(_v3f(imath, Vq), _ints(imath, [0, 3, 2, 1]),
                                                  _ints(imath, [4])))
    del mesh, still, xf, arch  # the archive is written when the objects go
    moved = np.stack([P[f] @ Rs[f].T + ts_[f] for f in range(k)])
    Pw = np.concatenate([moved, np.repeat(Vq[None], k, axis=0)], axis=1)
    F = np.concatenate([fan(Q), np.array([[16, 17, 18], [16, 18, 19]])])
    return {"P": Pw, "F": F, "times": np.asarray(times, dtype=np.float64), "local": P,
            "R": np.stack(Rs), "t": np.stack(ts_)}


def _v3f(imath, X):
    a = imath.V3fArray(len(X))
    for i, p in enumerate(X):
        a[i] = imath.V3f(float(p[0]), float(p[1]), float(p[2]))
    return a


def _ints(imath, values):
    values = list(values)
    a = imath.IntArray(len(values))
    for i, v in enumerate(values):
        a[i] = int(v)
    return a


# ---------------------------------------------------------------------------------------------
# USD (usd-core)


def write_usd_points(path, k: int = 5) -> dict:
    """/root (an Xform turning about z by 10 f degrees, then moving by (0.1 f, 0, 0), at time code
    f + 1) / bar (time-sampled points, the bent bar), time codes 1..k at 24 per second."""
    from pxr import Gf, Usd, UsdGeom, Vt

    V, Q = bar()
    P = bend(V, k)
    st = Usd.Stage.CreateNew(str(path))
    st.SetTimeCodesPerSecond(24)
    st.SetStartTimeCode(1)
    st.SetEndTimeCode(k)
    xf = UsdGeom.Xform.Define(st, "/root")
    op = xf.AddTranslateOp()
    rz = xf.AddRotateZOp()  # xformOpOrder [translate, rotateZ]: p' = T (Rz p)
    m = UsdGeom.Mesh.Define(st, "/root/bar")
    m.GetFaceVertexCountsAttr().Set(Vt.IntArray([4] * len(Q)))
    m.GetFaceVertexIndicesAttr().Set(Vt.IntArray(Q.ravel().tolist()))
    for f in range(k):
        op.Set(Gf.Vec3d(0.1 * f, 0, 0), f + 1)
        rz.Set(10.0 * f, f + 1)
        m.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(P[f].astype(np.float32)), f + 1)
    st.GetRootLayer().Save()
    return {"P": np.stack([P[f] @ rot_z(10.0 * f).T + [0.1 * f, 0, 0] for f in range(k)]), "F": fan(Q)}


def write_usd_skel(path, k: int = 5) -> dict:
    """A UsdSkel rig: joints b0 (bind at (0, .5, .5)) and b0/b1 (bind at (1.5, .5, .5)); b1 turns
    about z by 10 degrees a frame; weights w1 = x / 3. Expected frames by linear blend skinning."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

    V, Q = bar()
    st = Usd.Stage.CreateNew(str(path))
    st.SetTimeCodesPerSecond(24)
    st.SetStartTimeCode(0)
    st.SetEndTimeCode(k - 1)
    UsdSkel.Root.Define(st, "/Rig")
    sk = UsdSkel.Skeleton.Define(st, "/Rig/Skel")
    joints = ["b0", "b0/b1"]
    sk.GetJointsAttr().Set(joints)
    c0, c1 = np.array([0, 0.5, 0.5]), np.array([1.5, 0.5, 0.5])
    bind = [Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*c0)), Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(*c1))]
    sk.GetBindTransformsAttr().Set(Vt.Matrix4dArray(bind))
    local1 = Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(1.5, 0, 0))
    sk.GetRestTransformsAttr().Set(Vt.Matrix4dArray([bind[0], local1]))
    an = UsdSkel.Animation.Define(st, "/Rig/Skel/Anim")
    an.GetJointsAttr().Set(joints)
    for f in range(k):
        an.GetTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*c0), Gf.Vec3f(1.5, 0, 0)]), f)
        q = Gf.Rotation(Gf.Vec3d(0, 0, 1), 10.0 * f).GetQuat()
        an.GetRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1), Gf.Quatf(q)]), f)
        an.GetScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2), f)
    UsdSkel.BindingAPI.Apply(sk.GetPrim()).CreateAnimationSourceRel().SetTargets([an.GetPrim().GetPath()])
    m = UsdGeom.Mesh.Define(st, "/Rig/bar")
    m.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(V.astype(np.float32)))
    m.GetFaceVertexCountsAttr().Set(Vt.IntArray([4] * len(Q)))
    m.GetFaceVertexIndicesAttr().Set(Vt.IntArray(Q.ravel().tolist()))
    b = UsdSkel.BindingAPI.Apply(m.GetPrim())
    b.CreateSkeletonRel().SetTargets([sk.GetPrim().GetPath()])
    w1 = V[:, 0] / 3.0
    b.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray([0, 1] * len(V)))
    b.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray(np.stack([1 - w1, w1], 1).ravel().tolist()))
    b.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))
    st.GetRootLayer().Save()
    # b1 turns about its bind position c1: x' = R (x - c1) + c1; b0 stays
    P = np.stack([(1 - w1)[:, None] * V + w1[:, None] * ((V - c1) @ rot_z(10.0 * f).T + c1)
                  for f in range(k)])
    W = np.stack([1 - w1, w1], axis=1)
    return {"P": P, "F": fan(Q), "W": W, "rest": V}


# ---------------------------------------------------------------------------------------------
# FBX (Blender's exporter, bpy)


def _blender(job: str, *args) -> dict:
    """Run a job of tests/blender_jobs.py in a child process (Blender's libraries clash with
    pymeshlab's in one process: `skingim.io.fbx.run_blender`)."""
    from pathlib import Path

    from skingim.io.fbx import run_blender

    here = str(Path(__file__).resolve().parent)
    return run_blender("blender_jobs", [job, *(str(a) for a in args)], f"tests/blender_jobs.py {job}", [here])


_FBX: dict = {}


def fbx_files() -> dict:
    """s.fbx, b.fbx (`write_fbx(k=5, fps=30)` without and with `blend`) and rig.fbx (an armature
    alone), written once per test session into a temporary folder by one Blender child process:
    {"dir": Path, "s": refs of s.fbx, "b": refs of b.fbx}. Copy the files before changing them."""
    import atexit
    import shutil
    import tempfile
    from pathlib import Path

    if not _FBX:
        folder = Path(tempfile.mkdtemp(prefix="skingim-fbx-"))
        atexit.register(shutil.rmtree, folder, True)
        d = _blender("write_all", folder)
        _FBX.update({"dir": folder, "s": {k[2:]: v for k, v in d.items() if k.startswith("s_")},
                     "b": {k[2:]: v for k, v in d.items() if k.startswith("b_")}})
    return _FBX


def blender_alembic_frames(path, frames) -> dict:
    """Blender's own Alembic importer: world positions (Blender's Z-up) at the given frames, and the
    scene's rate."""
    return _blender("alembic_frames", path, ",".join(str(f) for f in frames))
