"""The scene and cache readers (Alembic, USD, FBX, PC2/MDD) on files the formats' own libraries write
(tests/readers_data.py: alembic3d, usd-core, Blender's bpy), on the shared Dem Bones sample, and on
malformed files (one error line, exit 2, nothing written)."""

from __future__ import annotations

import hashlib
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from skingim.cli import main
from skingim.errors import SkingimError
from skingim.io import load_animation

from tests import readers_data as R

F32 = 1e-6  # float32 storage, coordinates below ~10


def _lbs(skel, rest):
    """sum_j W_ij (R_kj rest_i + T_kj)"""
    Y = np.einsum("kjab,ib->kjia", skel.R, rest) + skel.T[:, :, None, :]
    return np.einsum("ij,kjia->kia", skel.W, Y)


def _triangles(F) -> set:
    """Triangles as a set, each rotated to start at its smallest index (winding kept)."""
    F = np.asarray(F)
    r = np.argmin(F, axis=1)
    return {tuple(np.roll(f, -i)) for f, i in zip(F.tolist(), r, strict=True)}


# ---------------------------------------------------------------------------------------------
# Alembic


def test_alembic_positions_faces_and_rate(tmp_path):
    ref = R.write_alembic(tmp_path / "a.abc")
    a = load_animation(tmp_path / "a.abc")
    assert a.P.shape == ref["P"].shape == (6, 20, 3)
    assert np.abs(a.P - ref["P"]).max() < F32  # the Xform's translation applied, two meshes merged
    assert np.array_equal(a.F, ref["F"])  # clockwise polygons rewound, same fan diagonals
    assert a.fps == 24.0
    assert a.meta["meshes"] == ["/move/bar", "/still"] and a.meta["time_samples"] == 6
    assert a.meta["start_time"] == pytest.approx(1 / 24)


def test_alembic_uneven_times_resampled_linearly(tmp_path):
    times = np.array([0.0, 0.1, 0.25, 0.3, 0.5, 0.6])
    ref = R.write_alembic(tmp_path / "u.abc", times=times)
    with pytest.raises(SkingimError, match=r"u\.abc: time samples are not evenly spaced.*--fps"):
        load_animation(tmp_path / "u.abc")
    a = load_animation(tmp_path / "u.abc", fps=10)
    assert a.n_frames == 7 and a.fps == 10.0 and a.meta["resampled"]
    # t = 0.2 lies 2/3 of the way from the sample at 0.1 to the one at 0.25: the points and the Xform
    # matrix are each interpolated there, then the matrix is applied
    u = 2 / 3
    local = (1 - u) * ref["local"][1] + u * ref["local"][2]
    lin = (1 - u) * ref["R"][1] + u * ref["R"][2]
    move = (1 - u) * ref["t"][1] + u * ref["t"][2]
    assert np.abs(a.P[2, :16] - (local @ lin.T + move)).max() < F32
    assert np.abs(a.P[2, 16:] - ref["P"][2, 16:]).max() < F32  # the static quad
    assert np.abs(a.P[3] - ref["P"][3]).max() < F32  # t = 0.3 is a sample


# ---------------------------------------------------------------------------------------------
# USD


@pytest.mark.parametrize("suffix", [".usda", ".usdc", ".usdz"])
def test_usd_time_sampled_points_and_xform(tmp_path, suffix):
    ref = R.write_usd_points(tmp_path / "p.usda")
    path = tmp_path / "p.usda"
    if suffix != ".usda":
        from pxr import Usd, UsdUtils

        path = tmp_path / f"p{suffix}"
        if suffix == ".usdc":
            Usd.Stage.Open(str(tmp_path / "p.usda")).Export(str(path))
        else:
            Usd.Stage.Open(str(tmp_path / "p.usda")).Export(str(tmp_path / "q.usdc"))
            assert UsdUtils.CreateNewUsdzPackage(str(tmp_path / "q.usdc"), str(path))
    a = load_animation(path)
    assert a.P.shape == (5, 16, 3) and a.fps == 24.0
    assert np.abs(a.P - ref["P"]).max() < F32
    assert np.array_equal(a.F, ref["F"])
    assert a.skeleton is None and a.meta["format"] == "USD"


def test_usdskel_skin_kept_as_the_skeleton(tmp_path):
    ref = R.write_usd_skel(tmp_path / "s.usda")
    a = load_animation(tmp_path / "s.usda")
    assert np.abs(a.P - ref["P"]).max() < F32  # UsdSkel's skinning = the closed-form LBS
    assert np.array_equal(a.F, ref["F"])
    s = a.skeleton
    assert s is not None and s.names == ["b0", "b0/b1"] and s.parents.tolist() == [-1, 0]
    assert np.abs(s.W - ref["W"]).max() < 1e-7
    assert np.abs(a.rest - ref["rest"]).max() < F32
    assert np.abs(_lbs(s, a.rest) - a.P).max() < F32
    assert np.allclose(s.rest[1][:3, 3], [1.5, 0.5, 0.5])  # joint b1's bind transform, world space


# ---------------------------------------------------------------------------------------------
# FBX (written and read by Blender)


def test_fbx_skin_clusters_and_animation(tmp_path):
    fx = R.fbx_files()
    ref = fx["s"]
    a = load_animation(fx["dir"] / "s.fbx")
    assert a.P.shape == (5, 16, 3) and a.fps == 30.0
    assert np.abs(a.P - ref["P"]).max() < F32
    assert np.array_equal(a.F, ref["F"])
    s = a.skeleton
    assert s is not None and s.names == ["b0", "b1"] and s.parents.tolist() == [-1, 0]
    assert np.abs(s.W - ref["W"]).max() < 1e-6
    assert np.abs(a.rest - ref["rest"]).max() < F32  # the bind pose
    assert np.abs(_lbs(s, a.rest) - a.P).max() < 1e-5


def test_info_of_an_fbx_prints_one_json_line(tmp_path, monkeypatch, capfd):
    """Blender prints from C on stdout and stderr: the reader silences it."""
    import json

    shutil.copy(R.fbx_files()["dir"] / "s.fbx", tmp_path / "s.fbx")
    monkeypatch.chdir(tmp_path)
    capfd.readouterr()
    assert main(["info", "s.fbx", "--json"]) == 0
    out, err = capfd.readouterr()
    assert out.count("\n") == 1 and err == ""
    r = json.loads(out)
    assert (r["frames"], r["vertices"], r["bones"], r["format"]) == (5, 16, 2, "FBX")
    assert r["bone_names"] == ["b0", "b1"] and r["source"]["bind_poses"] == 1


def test_fbx_blend_shapes_and_resampling(tmp_path):
    fx = R.fbx_files()
    ref = fx["b"]
    a = load_animation(fx["dir"] / "b.fbx")
    assert a.P.shape == (5, 20, 3)
    assert np.abs(a.P - ref["P"]).max() < F32  # the shape key "lift" animated 0..1
    assert a.P[4, 18, 2] == pytest.approx(1.0, abs=F32) and a.P[0, 18, 2] == pytest.approx(0.0, abs=F32)
    assert a.meta["blend_shapes"] == ["lift"] and a.meta["blend_shapes_animated"]
    assert a.skeleton is None and any("skin not kept" in w for w in a.warnings)
    b = load_animation(fx["dir"] / "b.fbx", fps=60)  # sub-frames evaluated by Blender
    assert b.n_frames == 9 and np.abs(b.P[::2] - ref["P"]).max() < F32
    assert b.P[1, 18, 2] == pytest.approx(0.125, abs=1e-5)  # halfway through the first key segment


# ---------------------------------------------------------------------------------------------
# point caches (no library: written here with struct from the format descriptions)


def _pc2(path, P, start=0.0, step=1.0):
    k, n = P.shape[:2]
    head = b"POINTCACHE2\0" + struct.pack("<iiffi", 1, n, start, step, k)
    path.write_bytes(head + np.asarray(P, "<f4").tobytes())


def _mdd(path, P, times, extra=None):
    k, n = P.shape[:2]
    body = b"" if extra is None else np.asarray(extra, ">f4").tobytes()
    path.write_bytes(struct.pack(">ii", k, n) + struct.pack(f">{k}f", *times) + body
                     + np.asarray(P, ">f4").tobytes())


def _obj(path, V, Q):
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V] + [f"f {' '.join(str(i + 1) for i in q)}" for q in Q]
    path.write_text("\n".join(lines) + "\n")


def test_point_caches_with_their_mesh(tmp_path):
    V, Q = R.bar()
    P = R.bend(V, 6)
    _pc2(tmp_path / "c.pc2", P)
    _obj(tmp_path / "c.obj", V, Q)
    a = load_animation(tmp_path / "c.pc2")  # the mesh of the same stem beside it
    assert a.P.shape == (6, 16, 3) and np.abs(a.P - P).max() < F32
    assert np.array_equal(a.F, R.fan(Q)) and np.abs(a.rest - V).max() < F32
    assert a.fps == 30.0 and any("no frame rate" in w for w in a.warnings)
    assert load_animation(tmp_path / "c.pc2", fps=25).fps == 25.0
    # MDD: seconds; Blender's leading copy of the mesh skipped; --mesh elsewhere
    (tmp_path / "m").mkdir()
    _obj(tmp_path / "m" / "rest.obj", V, Q)
    _mdd(tmp_path / "d.mdd", P, np.arange(6) / 24.0, extra=V)
    b = load_animation(tmp_path / "d.mdd", mesh=tmp_path / "m" / "rest.obj")
    assert b.fps == 24.0 and np.abs(b.P - P).max() < F32 and any("skipped" in w for w in b.warnings)
    # uneven MDD times resampled at --fps, linear in time
    _mdd(tmp_path / "u.mdd", P, [0, 0.1, 0.25, 0.3, 0.5, 0.6])
    with pytest.raises(SkingimError, match="not evenly spaced"):
        load_animation(tmp_path / "u.mdd", mesh=tmp_path / "c.obj")
    u = load_animation(tmp_path / "u.mdd", mesh=tmp_path / "c.obj", fps=10)
    assert u.n_frames == 7 and np.abs(u.P[2] - (P[1] + (2 / 3) * (P[2] - P[1]))).max() < F32


def test_info_and_encode_take_the_mesh_option(tmp_path, monkeypatch, capfd):
    import json

    V, Q = R.bar()
    _pc2(tmp_path / "c.pc2", R.bend(V, 3))
    _obj(tmp_path / "base.obj", V, Q)
    monkeypatch.chdir(tmp_path)
    capfd.readouterr()
    assert main(["info", "c.pc2", "--mesh", "base.obj", "--fps", "12", "--json"]) == 0
    r = json.loads(capfd.readouterr().out)
    assert (r["frames"], r["vertices"], r["fps"], r["format"], r["has_rest"]) == (3, 16, 12.0, "PC2", True)
    assert main(["info", "c.pc2"]) == 2  # no mesh beside it
    assert "give its mesh with --mesh" in capfd.readouterr().err


def _encode_input(fmt: str, w: Path) -> list[str]:
    """A small animation of format `fmt` in w; the encode arguments that read it."""
    if fmt == "abc":
        R.write_alembic(w / "a.abc")
        return ["a.abc"]
    if fmt == "usdc":
        from pxr import Usd

        R.write_usd_skel(w / "s.usda")
        Usd.Stage.Open(str(w / "s.usda")).Export(str(w / "s.usdc"))
        return ["s.usdc"]
    if fmt == "fbx":
        shutil.copy(R.fbx_files()["dir"] / "s.fbx", w / "s.fbx")
        return ["s.fbx"]
    V, Q = R.bar()
    _pc2(w / "c.pc2", R.bend(V, 6))
    _obj(w / "rest.obj", V, Q)
    return ["c.pc2", "--mesh", "rest.obj", "--fps", "24"]


@pytest.mark.parametrize("fmt", ["abc", "usdc", "fbx", "pc2"])
def test_encode_reads_every_format(fmt, tmp_path, monkeypatch, capfd):
    import json

    from skingim.codec.decoder import Decoder
    from skingim.metrics import max_vertex_error_pct

    monkeypatch.chdir(tmp_path)
    args = _encode_input(fmt, tmp_path)
    capfd.readouterr()
    assert main(["encode", *args, "-o", "o.sgim", "--json", "--no-progress"]) == 0
    r = json.loads(capfd.readouterr().out)
    src = load_animation(args[0], **({"mesh": "rest.obj", "fps": 24} if fmt == "pc2" else {}))
    assert (r["frames"], r["vertices"]) == (src.n_frames, src.n_vertices)
    # the input's own skeleton (UsdSkel, FBX skin) or the decomposition: linear blend skinning
    assert r["skinning"] == "lbs"
    with Decoder("o.sgim") as d:
        Y = np.stack([np.asarray(f, dtype=np.float64) for f in d.frames()])
        assert d.fps == pytest.approx(src.fps)  # the source's rate (PC2: from --fps)
    assert max_vertex_error_pct(src.P, Y, per_frame=True) < 0.3


# ---------------------------------------------------------------------------------------------
# the shared Dem Bones sample


def test_dembones_alembic_and_fbx_skin(datasets):
    d = datasets / "dembones_bone"
    a = load_animation(d / "Bone_Anim.abc")
    with np.load(d / "anim.npz") as z:
        npz = z["vertices"].astype(np.float64)
        npz_faces = z["faces"]
    assert a.P.shape == npz.shape == (400, 754, 3)
    assert a.fps == 24.0 and a.meta["time_samples"] == 400  # the archive's sampling (the npz says 30)
    shift = a.P - npz  # the npz holds the raw P; the archive's Xform moves the mesh up by 0.3851
    assert np.abs(shift - [0, 0.38511487, 0]).max() < 1e-6
    assert _triangles(a.F) == _triangles(npz_faces[:, ::-1])  # the same triangles, rewound CCW
    s = load_animation(d / "Bone_Skin.fbx")
    assert s.n_frames == 1 and s.skeleton is not None and s.skeleton.W.shape == (754, 6)
    assert s.meta["bind_poses"] == 1 and s.meta["armatures"] == ["Armature"]
    assert sorted(s.skeleton.names) == [f"joint{j}" for j in range(1, 7)]
    assert np.allclose(s.skeleton.W.sum(axis=1), 1.0) and (s.skeleton.W > 0).sum(axis=1).max() <= 6
    assert np.abs(s.rest - a.P[0]).max() < 1e-3  # the skin's bind mesh is the archive's first frame


def test_dembones_encode_with_the_fbx_skeleton(datasets, tmp_path):
    """60 frames of Bone_Anim.abc encoded with the weights of Bone_Skin.fbx (poses fitted) within the
    default 0.3 % bound (the 400-frame CLI run is in tests marked slow and in `make reproduce`)."""
    from skingim.animation import Animation
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import encode_animation
    from skingim.metrics import max_vertex_error_pct

    d = datasets / "dembones_bone"
    from skingim.skinning.skeleton_io import read_skeleton

    full = load_animation(d / "Bone_Anim.abc")
    anim = Animation(P=full.P[:60], F=full.F, fps=full.fps)
    skin = read_skeleton(d / "Bone_Skin.fbx")  # weights + bind mesh, no poses
    assert skin.R is None and skin.bind.shape == (754, 3) and skin.n_bones == 6
    out = encode_animation(anim, tmp_path / "x.sgim", skeleton=skin)
    assert np.array_equal(anim.rest, skin.bind)  # the skin's bind mesh became the rest pose
    assert out["bones"] == 6 and out["skinning"] == "orcs"
    with Decoder(tmp_path / "x.sgim") as dec:
        Y = np.stack([np.asarray(f, dtype=np.float64) for f in dec.frames()])
    err = max_vertex_error_pct(anim.P, Y, per_frame=True)
    assert err < 0.3, err


@pytest.mark.slow
def test_dembones_encode_cli_400_frames(datasets, tmp_path, monkeypatch, capfd):
    import json

    d = datasets / "dembones_bone"
    monkeypatch.chdir(tmp_path)
    assert main(["encode", str(d / "Bone_Anim.abc"), "--skeleton", str(d / "Bone_Skin.fbx"), "-o", "x.sgim",
                 "--json", "--no-progress"]) == 0
    r = json.loads(capfd.readouterr().out)
    assert r["frames"] == 400 and r["bones"] == 6 and r["bpvf_total"] < 2.0


# ---------------------------------------------------------------------------------------------
# malformed files: one line, exit 2, nothing written


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.rglob("*"))}


def _abc_changing_topology(w: Path):
    import alembic3d.Abc as Abc
    import alembic3d.AbcCoreAbstract as C
    import alembic3d.AbcGeom as G
    import imath

    arch = Abc.OArchive(str(w / "t.abc"))
    tsi = arch.addTimeSampling(C.TimeSampling(1 / 24.0, 0.0))
    mesh = G.OPolyMesh(arch.getTop(), "m", tsi)
    for n in (4, 5):
        V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]][:n], dtype=np.float64)
        faces = [0, 3, 2, 1] + ([1, 2, 4] if n == 5 else [])
        mesh.getSchema().set(G.OPolyMeshSchemaSample(R._v3f(imath, V), R._ints(imath, faces),
                                                     R._ints(imath, [4] + ([3] if n == 5 else []))))
    del mesh, arch


def _abc_no_points(w: Path):
    import alembic3d.Abc as Abc
    import alembic3d.AbcGeom as G
    import imath

    arch = Abc.OArchive(str(w / "e.abc"))
    mesh = G.OPolyMesh(arch.getTop(), "m")
    mesh.getSchema().set(G.OPolyMeshSchemaSample(imath.V3fArray(0), imath.IntArray(0), imath.IntArray(0)))
    del mesh, arch


def _usd_nan(w: Path):
    R.write_usd_points(w / "n.usda")
    text = (w / "n.usda").read_text().replace("(0, 0, 0)", "(nan, 0, 0)", 1)
    (w / "n.usda").write_text(text)


def _usd_no_points(w: Path):
    from pxr import Usd, UsdGeom, Vt

    st = Usd.Stage.CreateNew(str(w / "np.usda"))
    m = UsdGeom.Mesh.Define(st, "/m")
    m.GetFaceVertexCountsAttr().Set(Vt.IntArray([3]))
    m.GetFaceVertexIndicesAttr().Set(Vt.IntArray([0, 1, 2]))
    st.GetRootLayer().Save()


def _fbx_file(w: Path, name: str, cut: float | None = None):
    data = (R.fbx_files()["dir"] / "s.fbx").read_bytes()
    (w / name).write_bytes(data if cut is None else data[: int(len(data) * cut)])


def _fbx_armature_only(w: Path):
    shutil.copy(R.fbx_files()["dir"] / "rig.fbx", w / "rig.fbx")


def _skin_for_another_mesh(w: Path):
    _fbx_file(w, "s.fbx")  # 16 vertices
    V, Q = R.bar(5)  # 20 vertices
    _pc2(w / "c.pc2", R.bend(V, 3))
    _obj(w / "c.obj", V, Q)


def _pc2_bad(w: Path, **kw):
    V, Q = R.bar()
    P = R.bend(V, 3)
    if kw.get("nan"):
        P[2, 5, 1] = np.nan
    _pc2(w / "c.pc2", P)
    if kw.get("cut"):
        (w / "c.pc2").write_bytes((w / "c.pc2").read_bytes()[:-7])
    _obj(w / "c.obj", V[: 15 if kw.get("short") else 16], Q[:-2] if kw.get("short") else Q)


CASES = {
    # Alembic
    "abc_text": (lambda w: (w / "x.abc").write_text("hello\n"), ["info", "x.abc"], "x.abc: not an Alembic archive"),
    "abc_empty": (lambda w: (w / "x.abc").write_bytes(b""), ["info", "x.abc"], "x.abc: empty file"),
    "abc_truncated": (lambda w: (R.write_alembic(w / "a.abc"), (w / "x.abc").write_bytes((w / "a.abc").read_bytes()[:900]),
                                 (w / "a.abc").unlink()), ["info", "x.abc"], "x.abc: unreadable Alembic archive"),
    "abc_changing_topology": (_abc_changing_topology, ["info", "t.abc"], "t.abc (frame 1): 5 vertices"),
    "abc_no_points": (_abc_no_points, ["info", "e.abc"], "e.abc: no polygon mesh with faces"),
    "abc_uneven": (lambda w: R.write_alembic(w / "u.abc", times=np.array([0, 0.1, 0.3, 0.35])),
                   ["encode", "u.abc", "-o", "o.sgim", "--no-progress"], "u.abc: time samples are not evenly spaced"),
    # USD
    "usd_text": (lambda w: (w / "x.usda").write_text("hello\n"), ["info", "x.usda"], "x.usda: unreadable USD file"),
    "usdc_truncated": (lambda w: (R.write_usd_points(w / "p.usda"), __import__("pxr.Usd").Usd.Stage.Open(
        str(w / "p.usda")).Export(str(w / "p.usdc")), (w / "x.usdc").write_bytes((w / "p.usdc").read_bytes()[:500]),
        (w / "p.usda").unlink(), (w / "p.usdc").unlink()), ["info", "x.usdc"], "x.usdc: unreadable USD file"),
    "usd_nan": (_usd_nan, ["info", "n.usda"], "n.usda (frame 0): vertex 0 has a NaN"),
    "usd_no_points": (_usd_no_points, ["info", "np.usda"], "np.usda: no UsdGeom Mesh with points and faces (/m empty)"),
    "usd_no_mesh": (lambda w: (w / "s.usda").write_text('#usda 1.0\ndef Xform "a" {}\n'), ["info", "s.usda"],
                    "s.usda: no UsdGeom Mesh"),
    # FBX
    "fbx_text": (lambda w: (w / "x.fbx").write_text("; FBX 7.4.0 project file\n"), ["info", "x.fbx"],
                 "x.fbx: not a binary FBX file (ASCII FBX"),
    "fbx_truncated": (lambda w: _fbx_file(w, "t.fbx", 0.6), ["info", "t.fbx"], "t.fbx: unreadable FBX"),
    "fbx_no_mesh": (_fbx_armature_only, ["info", "rig.fbx"], "rig.fbx: no mesh in this FBX file"),
    "fbx_skin_of_another_mesh": (_skin_for_another_mesh, ["encode", "c.pc2", "--skeleton", "s.fbx", "-o", "o.sgim", "--no-progress"],
                                 "s.fbx: skeleton weights are for 16 vertices, the animation has 20"),
    "fbx_skeleton_without_skin": (lambda w: (_pc2_bad(w), (w / "g.fbx").write_bytes(b"Kaydara FBX Binary  \0" + b"\0" * 40)),
                                  ["encode", "c.pc2", "--skeleton", "g.fbx", "-o", "o.sgim", "--no-progress"], "g.fbx"),
    # point caches
    "pc2_truncated": (lambda w: _pc2_bad(w, cut=True), ["info", "c.pc2"], "c.pc2: truncated PC2"),
    "pc2_wrong_type": (lambda w: ((w / "c.pc2").write_bytes(b"POINTCACHE3\0" + b"\0" * 40), _obj(w / "c.obj", *R.bar())),
                       ["info", "c.pc2"], "c.pc2: not a PC2 point cache"),
    "pc2_nan": (lambda w: _pc2_bad(w, nan=True), ["info", "c.pc2"], "c.pc2 (frame 2): vertex 5 has a NaN"),
    "pc2_mesh_mismatch": (lambda w: _pc2_bad(w, short=True), ["info", "c.pc2"], "c.obj: 15 vertices"),
    "pc2_no_mesh": (lambda w: _pc2(w / "c.pc2", R.bend(R.bar()[0], 2)), ["info", "c.pc2"], "c.pc2: a point cache has no faces"),
    "mdd_truncated": (lambda w: (_mdd(w / "d.mdd", R.bend(R.bar()[0], 3), [0, 1, 2]), _obj(w / "d.obj", *R.bar()),
                                 (w / "d.mdd").write_bytes((w / "d.mdd").read_bytes()[:100])), ["info", "d.mdd"],
                      "d.mdd: truncated MDD"),
    "mdd_times_backwards": (lambda w: (_mdd(w / "d.mdd", R.bend(R.bar()[0], 3), [0, 2, 1]), _obj(w / "d.obj", *R.bar())),
                            ["info", "d.mdd"], "d.mdd: MDD frame times are not increasing"),
    "mesh_option_on_npz": (lambda w: _obj(w / "c.obj", *R.bar()), ["info", "c.obj", "--mesh", "c.obj"],
                           "--mesh gives the rest mesh of a point cache"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_input(case, tmp_path, monkeypatch, capfd):
    setup, argv, token = CASES[case]
    work = tmp_path / "work"
    work.mkdir()
    setup(work)
    monkeypatch.chdir(work)
    before = _snapshot(tmp_path)
    capfd.readouterr()
    code = main(list(argv))
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"skingim {argv[0]}: error: "), lines[0]
    assert token in lines[0], lines[0]
    assert out == ""
    assert _snapshot(tmp_path) == before


def test_make_setup_installs_the_bpy_the_reader_names():
    """bpy is installed by the Makefile (--no-deps: its wheel pins numpy<2), the others by pyproject."""
    from skingim.io.fbx import BPY_PIN

    root = Path(__file__).resolve().parent.parent
    make = (root / "Makefile").read_text()
    assert f"BPY := {BPY_PIN}" in make and "--no-deps $(BPY)" in make
    deps = (root / "pyproject.toml").read_text()
    assert '"usd-core==26.11"' in deps and '"alembic3d==1.8.12.1"' in deps


def test_dembones_alembic_as_blender_reads_it(datasets):
    """An independent reading of Bone_Anim.abc: Blender's Alembic importer (its own Alembic build),
    frame by frame in world space, its Z-up conversion undone (Blender (x, y, z) = Alembic (x, -z, y))."""
    path = datasets / "dembones_bone" / "Bone_Anim.abc"
    ours = load_animation(path)
    frames = (1, 2, 200, 400)
    got = R.blender_alembic_frames(path, frames)
    assert float(got["fps"]) == 24.0  # Blender takes the archive's rate too
    blender = got["P"][..., [0, 2, 1]] * [1, 1, -1]
    assert np.abs(blender - ours.P[np.array(frames) - 1]).max() < 1e-6
