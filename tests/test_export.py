"""`skingim export`: glTF 2.0 and UsdSkel files checked by the real tools.

* the bind-pose morph fit on closed-form data (a skin plus known bind-space morphs);
* the Khronos glTF-Validator (npm gltf-validator) on .glb, .gltf and the gltfpack-compressed .glb;
* three.js (npm three) computes the positions itself - AnimationMixer, SkinnedMesh.getVertexPosition
  (morphs, then skinning) - in headless Chromium through player/three.html, and they match the
  input within the error the export reports at every frame of the clips;
* usd-core's UsdSkel.BakeSkinning gives the same positions from .usda / .usdc / .usdz;
* the three.js `.sgim` loader (player/src/three/SgimLoader.js) matches `skingim.codec.decoder`
  within 1e-6 of the diagonal;
* bad input: one line, exit 2, nothing left behind.

Clips of 8 frames of horse_gallop and elastic_cow keep the default suite fast; the slow test runs
every frame of both. The npm packages come from player/package-lock.json (`make setup`).
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import headless_chromium

ROOT = Path(__file__).resolve().parents[1]
PLAYER = ROOT / "player"
NODE = shutil.which("node")
MODULES = PLAYER / "node_modules"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
FRAMES = 8
BOUND = 0.3
SLACK = 1e-3  # percent: float32 arithmetic in three.js / UsdSkel against the float64 evaluation

needs_npm = pytest.mark.skipif(
    NODE is None or not (MODULES / "three").is_dir() or not (MODULES / "gltfpack").is_dir()
    or not (MODULES / "gltf-validator").is_dir(),
    reason="needs node and player/node_modules (make setup: npm ci --prefix player)")
try:
    import selenium  # noqa: F401
    HAVE_SELENIUM = True
except ImportError:
    HAVE_SELENIUM = False
needs_browser = pytest.mark.skipif(not (CHROMIUM and DRIVER and HAVE_SELENIUM),
                                   reason="needs chromium, chromium-driver and selenium (make setup)")


def _skingim(*args):
    return subprocess.run([sys.executable, "-m", "skingim.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": f"{ROOT / 'filters'}:{ROOT}"})


def _validate(*paths) -> list[dict]:
    run = subprocess.run([NODE, str(PLAYER / "tools" / "gltf_validate.cjs"), *map(str, paths)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return [json.loads(line) for line in run.stdout.splitlines()]


def _clip(out: Path, datasets: Path, name: str, frames: int | None) -> Path:
    src = datasets / name / "anim.npz"
    if not src.is_file():
        pytest.skip(f"dataset {src} is missing")
    a = np.load(src)
    clip = out / f"{name}{frames or 'all'}.npz"
    np.savez(clip, vertices=a["vertices"][:frames], faces=a["faces"], fps=a["fps"])
    return clip


@pytest.fixture(scope="module")
def exports(tmp_path_factory, datasets):
    """Each clip prepared once (encoded at 0.3 %), then exported to every format."""
    from skingim.codec.settings import EncodeSettings
    from skingim.export.api import export_prepared, prepare

    out = tmp_path_factory.mktemp("export")
    files = {}
    for name in ("horse_gallop", "elastic_cow"):
        clip = _clip(out, datasets, name, FRAMES)
        prep = prepare(clip, EncodeSettings(target_error=BOUND))
        rep = {}
        for ext in ("glb", "gltf", "usda", "usdc", "usdz"):
            rep[ext] = export_prepared(prep, out / f"{name}.{ext}")
        if NODE and (MODULES / "gltfpack").is_dir():
            rep["meshopt"] = export_prepared(prep, out / f"{name}_meshopt.glb", compress="meshopt")
            rep["draco"] = export_prepared(prep, out / f"{name}_draco.glb", compress="draco")
        files[name] = (prep, rep)
    return out, files


# ------------------------------------------------------------------------------------------------
# the fit on closed-form data

def _synthetic(k=9, morphs=2, seed=3):
    """A tube of 2 bones bending, plus `morphs` bind-space displacement fields with known weights."""
    from scipy.spatial.transform import Rotation
    from skingim.export.rig import Rig

    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16, endpoint=False), np.linspace(0, 2, 12))
    X = np.stack([0.3 * np.cos(u), 0.3 * np.sin(u), v], -1).reshape(-1, 3)
    n = len(X)
    F = []
    for r in range(11):
        for c in range(16):
            a, b, d, e = r * 16 + c, r * 16 + (c + 1) % 16, (r + 1) * 16 + c, (r + 1) * 16 + (c + 1) % 16
            F += [(a, b, d), (b, e, d)]
    t = np.clip(X[:, 2] - 0.5, 0, 1)
    joints = np.zeros((n, 4), dtype=np.int64)
    joints[:, 1] = 1
    weights = np.zeros((n, 4))
    weights[:, 0], weights[:, 1] = 1 - t, t
    R = np.zeros((k, 2, 3, 3))
    T = np.zeros((k, 2, 3))
    for f in range(k):
        R[f, 0] = np.eye(3)
        R[f, 1] = Rotation.from_rotvec([0.6 * np.sin(f / 2), 0, 0]).as_matrix()
        T[f, 1] = np.array([0, 0, 1.0]) - R[f, 1] @ np.array([0, 0, 1.0])  # about the joint at z = 1
    D = 0.02 * rng.standard_normal((morphs, n, 3)) * (X[:, 2] > 1.2)[None, :, None]
    C = rng.uniform(0, 1, (k, morphs))
    rig = Rig(X=X, F=np.array(F), joints=joints, weights=weights, R=R, T=T, names=["a", "b"], fps=30.0,
              morphs=np.zeros((0, n, 3)), coefs=np.zeros((k, 0)))
    M = np.einsum("ns,fnsab->fnab", weights, R[:, joints])
    tt = np.einsum("ns,fnsa->fna", weights, T[:, joints])
    Xk = X[None] + np.einsum("fm,mna->fna", C, D)
    P = np.einsum("fnab,fnb->fna", M, Xk) + tt
    return rig, P


def test_bind_pose_morphs_recover_closed_form_displacements():
    """Frames made of a skin plus 2 bind-space morphs: the fit needs exactly 2 targets and reaches
    the 8-bit weight grid's error; fitted after skinning instead (in the posed space, as the codec's
    residual basis is) the same 2 fields leave an error many times larger."""
    from skingim.export.rig import bind_displacements, fit_morphs, frame_diagonals, frame_errors_pct

    rig, P = _synthetic()
    fitted, err = fit_morphs(rig, P, 0.05)
    assert fitted.n_morphs == 2
    assert err.max() <= 0.05
    assert np.allclose(frame_errors_pct(fitted, P), err)
    # the displacements of the bare skin are exactly the morph sums (2 principal directions)
    E = bind_displacements(rig, P).reshape(len(P), -1)
    s = np.linalg.svd(E, compute_uv=False)
    assert s[2] < 1e-9 * s[0]
    # a posed-space basis of 2 added in the bind pose does not fit (what the export must not do)
    k, n = len(P), len(rig.X)
    M = np.einsum("ns,fnsab->fnab", rig.weights, rig.R[:, rig.joints])
    tt = np.einsum("ns,fnsa->fna", rig.weights, rig.T[:, rig.joints])
    resid = (P - np.einsum("fnab,nb->fna", M, rig.X) - tt).reshape(k, -1)
    U, S, Vt = np.linalg.svd(resid, full_matrices=False)
    wrong = rig.X[None] + ((U[:, :2] * S[:2]) @ Vt[:2]).reshape(k, n, 3)  # posed fields as bind offsets
    Pw = np.einsum("fnab,fnb->fna", M, wrong) + tt
    e_wrong = 100 * np.linalg.norm(Pw - P, axis=2).max(axis=1) / frame_diagonals(P)
    assert e_wrong.max() > 5 * err.max()


def test_no_morphs_when_the_skin_holds_and_count_zero():
    from skingim.export.rig import fit_morphs

    rig, P = _synthetic(morphs=1)
    fitted, err = fit_morphs(rig, P, None, count=0)
    assert fitted.n_morphs == 0 and err.max() > 0.1  # the morph field is needed
    fitted, err = fit_morphs(rig, P, 50.0)
    assert fitted.n_morphs == 0 and err.max() <= 50.0


def test_rig_of_an_input_skin_needs_no_morphs():
    """An input carrying its own skin (a glTF skin): `rig_from_skeleton` keeps its 4 influences and
    transforms, and the skin alone reproduces the frames (no morph target needed)."""
    from skingim.animation import Animation, Skeleton
    from skingim.export.rig import fit_morphs, rig_from_skeleton

    rig, P = _synthetic(morphs=0)
    W = np.zeros((len(rig.X), 2))
    np.put_along_axis(W, rig.joints[:, :2], rig.weights[:, :2], axis=1)
    anim = Animation(P=P, F=rig.F, fps=30.0, name="tube", rest=rig.X,
                     skeleton=Skeleton(R=rig.R, T=rig.T, W=W, names=["a", "b"]))
    got = rig_from_skeleton(anim)
    assert got.joints.shape == (len(rig.X), 4) and np.allclose(got.weights.sum(axis=1), 1.0)
    fitted, err = fit_morphs(got, P, BOUND)  # only the byte weights' rounding is left
    assert fitted.n_morphs == 0 and 0 < err.max() < BOUND / 3


def test_idle_joints_are_dropped():
    """A joint that moves no vertex is left out (joint indices renumbered), the skin unchanged."""
    from skingim.export.rig import drop_idle_joints, rig_positions

    rig, _ = _synthetic(morphs=0)
    k = rig.n_frames
    rig.R = np.concatenate([np.broadcast_to(np.eye(3), (k, 1, 3, 3)), rig.R], axis=1)  # joint 0: idle
    rig.T = np.concatenate([np.ones((k, 1, 3)), rig.T], axis=1)
    rig.joints = np.where(rig.weights > 0, rig.joints + 1, 0)
    rig.names = ["idle", "a", "b"]
    got = drop_idle_joints(rig)
    assert got.n_joints == 2 and got.names == ["a", "b"]
    for f in range(k):
        assert np.allclose(rig_positions(got, f), rig_positions(rig, f))


def test_weights_quantized_to_bytes_sum_to_255():
    from skingim.export.rig import quantize_weights

    rng = np.random.default_rng(0)
    w = rng.dirichlet([0.5] * 4, size=2000)
    q = quantize_weights(w)
    assert q.dtype == np.uint8 and (q.astype(int).sum(axis=1) == 255).all()
    assert np.abs(q / 255.0 - w).max() <= 1.0 / 255.0


def test_too_many_joints_for_joints_0():
    """JOINTS_0 holds unsigned shorts: more joints than that is refused in one line."""
    from skingim.errors import SkingimError
    from skingim.export.gltf import gltf_document

    rig, _ = _synthetic(k=1)
    b = 70000
    big = type(rig)(X=rig.X, F=rig.F, joints=rig.joints, weights=rig.weights,
                    R=np.broadcast_to(np.eye(3), (1, b, 3, 3)).copy(), T=np.zeros((1, b, 3)),
                    names=[f"j{j}" for j in range(b)], fps=30.0, morphs=rig.morphs, coefs=rig.coefs)
    with pytest.raises(SkingimError, match="joints"):
        gltf_document(big)


def test_scaled_joints_are_written_as_two_nodes(tmp_path):
    """A joint whose linear part is not a rotation (a scaled joint): U S V^T over two nodes, and the
    positions three.js computes in node from the file match the rig."""
    from skingim.export.gltf import write_gltf
    from skingim.export.rig import rig_positions

    if NODE is None or not (MODULES / "three").is_dir():
        pytest.skip("needs node and player/node_modules")
    rig, P = _synthetic(morphs=0)
    S = np.diag([1.0, 1.3, 0.8])
    rig.R = rig.R @ S  # scales along the bone's own axes, then rotates
    rig.T = rig.T.copy()
    st = rig.stored()
    with open(tmp_path / "s.glb", "wb") as fh:
        write_gltf(st, fh, "glb")
    from skingim.export.compress import three_positions

    Y = three_positions(str(tmp_path / "s.glb"))
    Z = np.stack([rig_positions(st, f) for f in range(st.n_frames)])
    assert np.abs(Y - Z).max() < 1e-5 * np.ptp(Z, axis=1).max()
    rep = _validate(tmp_path / "s.glb")[0]
    assert rep["errors"] == 0 and rep["warnings"] == 0, rep
    # the compact glb keeps one node a joint: it refuses such a rig, nothing written
    from skingim.errors import SkingimError
    from skingim.export.gltf import mesh_attributes
    from skingim.export.pack import write_compact_glb

    with pytest.raises(SkingimError, match="scales or shears"):
        write_compact_glb(st, str(tmp_path / "d.glb"), mesh_attributes(st.X, st.F))
    assert not (tmp_path / "d.glb").exists()


def _two_materials(rig):
    """A surface for the tube: UVs, and two materials (the first half of the faces red, the rest blue)."""
    from skingim.animation import Surface

    m = len(rig.F)
    mats = [{"name": c, "pbrMetallicRoughness": {"baseColorFactor": f, "metallicFactor": 0.0}}
            for c, f in (("red", [1.0, 0.0, 0.0, 1.0]), ("blue", [0.0, 0.0, 1.0, 1.0]))]
    uv = (rig.X[:, :2] - rig.X[:, :2].min(0)) / np.ptp(rig.X[:, :2], axis=0)
    return Surface(uv=[uv], materials=mats, face_material=(np.arange(m) >= m // 2).astype(np.int64))


def _glb_json(path) -> dict:
    import struct

    data = Path(path).read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n])


@needs_npm
def test_materials_split_primitives_sparse_morphs_and_pivots(tmp_path):
    """Two face materials give two primitives sharing the vertices, skin and morph targets; morph
    targets on few vertices are sparse accessors; joints carry their pivots (inverse binds are
    translations). The validator is clean and three.js's positions (node), plain and after gltfpack
    (which splits the primitives' vertices), are the rig's."""
    from skingim.export.compress import gltfpack, match_errors_pct, three_positions
    from skingim.export.gltf import mesh_attributes, write_gltf
    from skingim.export.rig import fit_morphs, frame_diagonals, rig_positions

    rig, P = _synthetic(morphs=2)  # the morph fields move the vertices above z = 1.2 only
    fitted, err = fit_morphs(rig, P, 0.05)  # supported on the vertices that need them
    assert fitted.n_morphs == 2
    sf = _two_materials(fitted)
    glb = tmp_path / "m.glb"
    with open(glb, "wb") as fh:
        write_gltf(fitted, fh, "glb", mesh_attributes(fitted.X, fitted.F, sf, "auto"), sf)
    g = _glb_json(glb)
    prims = g["meshes"][0]["primitives"]
    assert [p["material"] for p in prims] == [0, 1] and [m["name"] for m in g["materials"]] == ["red", "blue"]
    assert [g["accessors"][p["indices"]]["count"] for p in prims] == [3 * (len(rig.F) // 2)] * 2
    assert prims[0]["attributes"] == prims[1]["attributes"] and "NORMAL" not in prims[0]["attributes"]
    moved = int((np.abs(fitted.morphs).max(axis=(0, 2)) > 0).sum())
    assert 0 < moved < len(rig.X) / 2
    for t in prims[0]["targets"]:
        acc = g["accessors"][t["POSITION"]]
        assert "bufferView" not in acc and acc["sparse"]["count"] <= moved
    rep = _validate(glb)[0]
    assert rep["errors"] == 0 and rep["warnings"] == 0, rep
    Z = np.stack([rig_positions(fitted, f) for f in range(fitted.n_frames)])
    Y = three_positions(str(glb))
    assert Y.shape == Z.shape and np.abs(Y - Z).max() < 1e-5 * np.ptp(Z, axis=1).max()
    packed = tmp_path / "p.glb"
    gltfpack(str(glb), str(packed), "meshopt", ["-vp", "16"])
    assert len(_glb_json(packed)["meshes"][0]["primitives"]) == 2
    Y = three_positions(str(packed))
    assert Y.shape[1] >= len(rig.X)  # both primitives' vertices
    assert match_errors_pct(Z, Y, frame_diagonals(Z)).max() < 0.01
    # the compact glb: one Draco mesh per material (the vertices its faces use), each with its rows
    # of the morph targets, sparse on the moved rows
    from skingim.export.pack import PackBits, write_compact_glb

    compact = tmp_path / "d.glb"
    write_compact_glb(fitted, str(compact), mesh_attributes(fitted.X, fitted.F, sf, "auto"), sf,
                      PackBits(16, 16, 20, 14))
    gd = _glb_json(compact)
    prims = gd["meshes"][0]["primitives"]
    assert [p["material"] for p in prims] == [0, 1]
    for p in prims:  # sparse where fewer than half the primitive's rows move, else dense
        acc = [gd["accessors"][t["POSITION"]] for t in p["targets"]]
        rows = gd["accessors"][p["attributes"]["POSITION"]]["count"]
        assert all(("sparse" in a) == (2 * a.get("sparse", {}).get("count", rows) < rows) for a in acc), acc
    rep = _validate(compact)[0]
    assert rep["errors"] == 0 and rep["warnings"] == 0, rep
    Y = three_positions(str(compact))
    assert Y.shape[1] >= len(rig.X)
    assert match_errors_pct(Z, Y, frame_diagonals(Z)).max() < 0.01


# ------------------------------------------------------------------------------------------------
# real data

@needs_npm
def test_khronos_validator_and_reported_errors(exports):
    """No error or warning on the plain exports; gltfpack's files: only the two warnings its layout
    implies (see docs/export.md) and the info that the validator does not read meshopt."""
    out, files = exports
    allowed = {"NODE_SKINNED_MESH_NON_ROOT", "NODE_SKINNED_MESH_LOCAL_TRANSFORMS"}
    for name, (_, rep) in files.items():
        plain = _validate(out / f"{name}.glb", out / f"{name}.gltf")
        for r in plain:
            assert r["errors"] == 0 and r["warnings"] == 0, r
        r = _validate(out / f"{name}_meshopt.glb")[0]
        assert r["errors"] == 0, r
        assert {m["code"] for m in r["messages"] if m["severity"] == "warning"} <= allowed, r
        assert {"EXT_meshopt_compression", "KHR_mesh_quantization"} <= set(r["extensionsUsed"]), r
        # the compact glb: no error, no warning; infos: the two extensions the validator does not
        # decode, and the Draco buffer view it therefore sees unused
        r = _validate(out / f"{name}_draco.glb")[0]
        assert r["errors"] == 0 and r["warnings"] == 0, r
        assert {m["code"] for m in r["messages"]} <= {"UNSUPPORTED_EXTENSION", "UNUSED_OBJECT"}, r
        assert {"EXT_meshopt_compression", "KHR_draco_mesh_compression"} <= set(r["extensionsUsed"]), r
        for key, r in rep.items():
            assert r["bound_reached"] and r["max_error_pct"] <= BOUND, (name, key, r["max_error_pct"])
            assert len(r["frame_errors_pct"]) == FRAMES
            assert max(r["frame_errors_pct"]) == r["max_error_pct"]
        # the compressed file is smaller than the plain one, and a residual needs morph targets
        # (the plain glb stores sparse morph targets already, so the ratio is not larger)
        assert rep["meshopt"]["bytes"] < rep["glb"]["bytes"] / 2 and rep["glb"]["morph_targets"] > 0
        # Draco's mesh coding beats gltfpack's on these meshes (horse_gallop 8 frames: ~0.7x)
        assert rep["draco"]["bytes"] < 0.85 * rep["meshopt"]["bytes"], {k: r["bytes"] for k, r in rep.items()}
        sys.stderr.write(f"export {name}: " + json.dumps({k: (r["bytes"], round(r["max_error_pct"], 4),
                                                              r["morph_targets"]) for k, r in rep.items()})
                         + "\n")


def test_usd_bake_matches_input_within_reported_error(exports):
    """usd-core reads each USD flavour back; UsdSkel.BakeSkinning's points match the input."""
    from pxr import Usd, UsdSkel
    from skingim.export.rig import frame_diagonals
    from skingim.export.usd import usd_positions

    out, files = exports
    for name, (prep, rep) in files.items():
        d = frame_diagonals(prep.P)
        for ext in ("usda", "usdc", "usdz"):
            path = out / f"{name}.{ext}"
            stage = Usd.Stage.Open(str(path))
            skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Root/Skeleton"))
            assert len(skel.GetJointsAttr().Get()) == rep[ext]["joints"]
            Y = usd_positions(str(path))
            assert Y.shape == prep.P.shape
            err = 100 * np.linalg.norm(Y - prep.P, axis=2).max(axis=1) / d
            assert (err <= np.asarray(rep[ext]["frame_errors_pct"]) + SLACK).all(), (name, ext, err.max())
            # the frames move: the comparison is not passing on a static mesh
            assert 100 * np.linalg.norm(prep.P[0] - prep.P[-1], axis=1).max() / d[0] > 20 * BOUND


# ------------------------------------------------------------------------------------------------
# three.js in headless Chromium

class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".js": "text/javascript",
                      ".mjs": "text/javascript", ".wasm": "application/wasm", ".glb": "model/gltf-binary"}

    def __init__(self, *a, files=None, **kw):
        self.files = files
        super().__init__(*a, **kw)

    def translate_path(self, path):
        path = path.split("?", 1)[0]
        if path.startswith("/files/"):
            return str(Path(self.files) / Path(path[len("/files/"):]).name)
        return super().translate_path(path)

    def log_message(self, *a):
        pass


@pytest.fixture(scope="module")
def server(exports):
    out, files = exports
    handler = functools.partial(_Handler, directory=str(PLAYER), files=str(out))
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}", out, files
    srv.shutdown()
    srv.server_close()


@pytest.fixture(scope="module")
def browser():
    drv = headless_chromium(CHROMIUM, DRIVER, "800,600", 300)
    yield drv
    drv.quit()


def _page(browser, url, timeout=120.0) -> dict:
    browser.get(url)
    t0 = time.time()
    while time.time() - t0 < timeout:
        st = browser.execute_script("return window.exportPage ? window.exportPage.state : null")
        if st in ("ready", "error"):
            break
        time.sleep(0.1)
    return browser.execute_script(
        "return {state: exportPage.state, error: exportPage.error, info: exportPage.info}")


def _three_positions(browser, frames: list, n: int) -> np.ndarray:
    got = browser.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "exportPage.positions(arguments[0]).then(done, (e) => done(String(e)));", frames)
    assert not isinstance(got, str), got
    return np.asarray(got, dtype=np.float64).reshape(len(frames), -1, 3)


@needs_npm
@needs_browser
@pytest.mark.player
def test_three_gltfloader_plays_the_export_within_the_reported_error(browser, server):
    """GLTFLoader loads the plain and the meshopt-compressed glb; three's own skinning + morphs at
    every frame of the clips match the input within the error the export reported for that frame."""
    from skingim.export.compress import match_errors_pct
    from skingim.export.rig import frame_diagonals

    base, out, files = server
    for name, (prep, rep) in files.items():
        d = frame_diagonals(prep.P)
        for key, fname in (("glb", f"{name}.glb"), ("meshopt", f"{name}_meshopt.glb"),
                           ("draco", f"{name}_draco.glb")):  # three's DRACOLoader in the page
            api = _page(browser, f"{base}/three.html?src=/files/{fname}")
            assert api["state"] == "ready", api
            info = api["info"]
            assert info["skinned"] and info["frames"] == FRAMES
            assert info["morphTargets"] == rep[key]["morph_targets"] and info["joints"] == rep[key]["joints"]
            Y = _three_positions(browser, list(range(FRAMES)), info["vertices"])
            if key == "glb":  # the input's vertex order
                err = 100 * np.linalg.norm(Y - prep.P, axis=2).max(axis=1) / d
            else:  # gltfpack and Draco reorder, merge or split vertices
                err = match_errors_pct(prep.P, Y, d)
            allowed = np.asarray(rep[key]["frame_errors_pct"]) + SLACK
            assert (err <= allowed).all(), (name, key, err.max(), rep[key]["max_error_pct"])
            sys.stderr.write(f"three.js {name} {key}: max error {err.max():.4f} % "
                             f"(reported {rep[key]['max_error_pct']:.4f} %)\n")


@pytest.fixture(scope="module")
def cesiumman(exports, datasets):
    """CesiumMan (a skinned, textured glTF) exported to glb, meshopt glb and usdz beside the clips."""
    from skingim.codec.settings import EncodeSettings
    from skingim.export.api import export_prepared, prepare

    out, _ = exports
    src = datasets / "cesiumman" / "CesiumMan.glb"
    if not src.is_file():
        pytest.skip(f"dataset {src} is missing")
    prep = prepare(src, EncodeSettings(target_error=BOUND))
    rep = {"glb": export_prepared(prep, out / "cesiumman.glb"),
           "usdz": export_prepared(prep, out / "cesiumman.usdz")}
    if NODE and (MODULES / "gltfpack").is_dir():
        rep["meshopt"] = export_prepared(prep, out / "cesiumman_meshopt.glb", compress="meshopt")
        rep["draco"] = export_prepared(prep, out / "cesiumman_draco.glb", compress="draco")
    return out, prep, rep


@needs_npm
def test_cesiumman_keeps_its_material_and_texture(cesiumman):
    """The input's material (pbrMetallicRoughness with its base colour texture), sampler and JPEG go
    into the glb as they were (the image bytes identical), the validator is clean, gltfpack keeps
    them; the usdz binds a UsdPreviewSurface whose UsdUVTexture reads the packaged JPEG."""
    import zipfile

    from pxr import Usd, UsdShade

    out, prep, rep = cesiumman
    sf = prep.surface
    assert sf is not None and len(sf.materials) == 1 and sf.images[0][0] == "image/jpeg"
    for key in ("glb", "meshopt", "draco", "usdz"):
        assert rep[key]["bound_reached"] and rep[key]["max_error_pct"] <= BOUND, (key, rep[key])
    g = _glb_json(out / "cesiumman.glb")
    (prim,) = g["meshes"][0]["primitives"]
    mat = g["materials"][prim["material"]]
    assert mat["name"] == sf.materials[0]["name"]
    tex = g["textures"][mat["pbrMetallicRoughness"]["baseColorTexture"]["index"]]
    img = g["images"][tex["source"]]
    assert img["mimeType"] == "image/jpeg" and g["samplers"][tex["sampler"]] == sf.samplers[0]
    assert {"NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0"} <= set(prim["attributes"])
    data = (out / "cesiumman.glb").read_bytes()
    view = g["bufferViews"][img["bufferView"]]
    bin0 = 20 + int.from_bytes(data[12:16], "little") + 8
    assert data[bin0 + view.get("byteOffset", 0):][:view["byteLength"]] == sf.images[0][1]
    r = _validate(out / "cesiumman.glb")[0]
    assert r["errors"] == 0 and r["warnings"] == 0, r
    r = _validate(out / "cesiumman_meshopt.glb")[0]
    assert r["errors"] == 0 and r["warnings"] <= 2, r
    gm = _glb_json(out / "cesiumman_meshopt.glb")
    assert len(gm["images"]) == 1 and gm["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
    r = _validate(out / "cesiumman_draco.glb")[0]
    assert r["errors"] == 0 and r["warnings"] == 0, r
    gd = _glb_json(out / "cesiumman_draco.glb")
    (prim,) = gd["meshes"][0]["primitives"]  # UVs and normals in the Draco mesh, the image as it was
    draco = prim["extensions"]["KHR_draco_mesh_compression"]
    assert {"NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0"} <= set(draco["attributes"])
    assert gd["materials"][prim["material"]]["name"] == sf.materials[0]["name"]
    data = (out / "cesiumman_draco.glb").read_bytes()
    view = gd["bufferViews"][gd["images"][0]["bufferView"]]
    bin0 = 20 + int.from_bytes(data[12:16], "little") + 8
    assert data[bin0 + view["byteOffset"]:][:view["byteLength"]] == sf.images[0][1]
    stage = Usd.Stage.Open(str(out / "cesiumman.usdz"))
    bound, _ = UsdShade.MaterialBindingAPI(stage.GetPrimAtPath("/Root/Mesh")).ComputeBoundMaterial()
    assert bound and bound.GetPath().name == "material0"
    shader = UsdShade.Shader(stage.GetPrimAtPath(bound.GetPath().AppendChild("baseColor")))
    asset = shader.GetInput("file").Get().path
    with zipfile.ZipFile(out / "cesiumman.usdz") as z:
        name = asset.lstrip("./")
        assert z.read(name) == sf.images[0][1]


@needs_npm
@needs_browser
@pytest.mark.player
def test_three_plays_cesiumman_with_its_texture(browser, server, cesiumman):
    """GLTFLoader in Chromium loads CesiumMan's exports with their texture decoded (the page keeps
    the file's textured material) and three's skinning matches the input within the reported error."""
    from skingim.export.compress import match_errors_pct
    from skingim.export.rig import frame_diagonals

    base, _, _ = server
    _, prep, rep = cesiumman
    d = frame_diagonals(prep.P)
    for key, fname in (("glb", "cesiumman.glb"), ("meshopt", "cesiumman_meshopt.glb"),
                       ("draco", "cesiumman_draco.glb")):
        api = _page(browser, f"{base}/three.html?src=/files/{fname}")
        assert api["state"] == "ready", api
        info = api["info"]
        assert info["texture"] and info["texture"]["width"] >= 256 and info["texture"]["height"] >= 256, info
        Y = _three_positions(browser, list(range(FRAMES)), info["vertices"])
        err = match_errors_pct(prep.P[:FRAMES], Y, d[:FRAMES])
        assert (err <= np.asarray(rep[key]["frame_errors_pct"][:FRAMES]) + SLACK).all(), (key, err.max())


@pytest.fixture(scope="module")
def sgims(exports, datasets):
    """elastic_cow's clip encoded with the CLI: with a residual basis of 4 (rest domain vertices,
    corrections too) and with connectivity gim (no per-vertex weights)."""
    out, _ = exports
    clip = _clip(out, datasets, "elastic_cow", FRAMES)
    files = {"basis": out / "cow_basis.sgim", "gim": out / "cow_gim.sgim"}
    cases = (("basis", clip, ["--basis-components", "4"]),
             ("gim", _clip(out, datasets, "elastic_cow", 2), ["--connectivity", "gim", "--bones", "2",
                                                              "--width", "32"]))
    for key, src, extra in cases:
        run = _skingim("encode", src, "-o", files[key], "--no-progress", "--json", *extra)
        assert run.returncode == 0, run.stderr
    return files


@needs_npm
@needs_browser
@pytest.mark.player
def test_three_sgim_loader_matches_python_decoder(browser, server, sgims):
    """SgimLoader in three.js: its positions match `skingim decode` within 1e-6 of the diagonal, with
    the residual basis and the corrections of a real file; a geometry-image file is refused."""
    from skingim.codec.decoder import Decoder

    base, out, _ = server
    path = sgims["basis"]
    with Decoder(path) as dec:
        ref = np.stack(list(dec.frames()))
        assert dec.header.basis is not None and dec.header.corrections is not None
    api = _page(browser, f"{base}/three.html?src=/files/{path.name}")
    assert api["state"] == "ready", api
    Y = _three_positions(browser, list(range(FRAMES)), api["info"]["vertices"])
    diag = np.linalg.norm(np.ptp(ref.reshape(-1, 3), axis=0))
    assert np.abs(Y - ref).max() <= 1e-6 * diag, np.abs(Y - ref).max() / diag
    assert np.abs(ref[0] - ref[-1]).max() > 1e-2 * diag
    api = _page(browser, f"{base}/three.html?src=/files/{sgims['gim'].name}")
    assert api["state"] == "error" and "rest domain gim" in api["error"], api


def test_export_of_a_sgim(sgims, tmp_path):
    """From a .sgim the decoded frames are the reference: the CLI's JSON and the file agree; a
    .sgim with a geometry image (no per-vertex weights) is refused in one line, and a bound that no
    file reaches writes nothing unless --force, which writes it and still exits 2."""
    run = _skingim("export", sgims["basis"], "-o", tmp_path / "c.glb", "--target-error", "0.2", "--json")
    assert run.returncode == 0, run.stderr
    rep = json.loads(run.stdout)
    assert rep["reference"] == "decoded .sgim" and rep["bound_reached"] and rep["max_error_pct"] <= 0.2
    assert rep["bytes"] == (tmp_path / "c.glb").stat().st_size and rep["frames"] == FRAMES
    _one_line_exit_2(_skingim("export", sgims["gim"], "-o", tmp_path / "g.glb"), "rest domain")
    out = tmp_path / "tight.glb"
    tight = ("--target-error", "0.001", "--morph-targets", "0")
    _one_line_exit_2(_skingim("export", sgims["basis"], "-o", out, *tight), "0.001", "--force")
    assert sorted(os.listdir(tmp_path)) == ["c.glb"], os.listdir(tmp_path)
    run = _skingim("export", sgims["basis"], "-o", out, *tight, "--force", "--json")
    _one_line_exit_2(run, "not reached", "written anyway")
    rep = json.loads(run.stdout)
    assert not rep["bound_reached"] and rep["max_error_pct"] > 0.001 and out.exists()
    assert rep["target_error_pct"] == 0.001 and len(rep["frame_errors_pct"]) == FRAMES
    assert rep["morph_targets"] == 0


# ------------------------------------------------------------------------------------------------
# bad input

def _one_line_exit_2(run, *words):
    assert run.returncode == 2, (run.returncode, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_bad_inputs_one_line_nothing_left(tmp_path, datasets):
    clip = _clip(tmp_path, datasets, "elastic_cow", 6)
    before = set(os.listdir(tmp_path))
    # an unknown format
    _one_line_exit_2(_skingim("export", clip, "-o", tmp_path / "x.fbx"), "x.fbx", "format")
    # compression is for glTF
    _one_line_exit_2(_skingim("export", clip, "-o", tmp_path / "x.usdc", "--compress", "meshopt"), "glTF")
    # the compact packing is a binary glb
    _one_line_exit_2(_skingim("export", clip, "-o", tmp_path / "x.gltf", "--compress", "draco"),
                     "x.gltf", ".glb")
    # an existing output without --force
    (tmp_path / "keep.glb").write_bytes(b"mine")
    _one_line_exit_2(_skingim("export", clip, "-o", tmp_path / "keep.glb"), "exists")
    assert (tmp_path / "keep.glb").read_bytes() == b"mine"
    # an unwritable output (its folder is a file)
    _one_line_exit_2(_skingim("export", clip, "-o", tmp_path / "keep.glb" / "y.glb"), "y.glb")
    # a mesh without faces (a point cloud): no surface to skin
    a = np.load(clip)
    np.savez(tmp_path / "points.npz", vertices=a["vertices"], faces=np.zeros((0, 3), np.int64), fps=a["fps"])
    before.add("points.npz")
    before.add("keep.glb")
    _one_line_exit_2(_skingim("export", tmp_path / "points.npz", "-o", tmp_path / "p.glb"))
    assert set(os.listdir(tmp_path)) == before, set(os.listdir(tmp_path)) ^ before


# ------------------------------------------------------------------------------------------------

@pytest.mark.slow
@needs_npm
def test_every_frame_of_horse_gallop_and_elastic_cow(tmp_path, datasets):
    """All frames: the glb's positions (plain, meshopt, quantized) as three.js computes them (node),
    and UsdSkel's, are within the reported error of the input at every frame."""
    from skingim.codec.settings import EncodeSettings
    from skingim.export.api import export_prepared, prepare
    from skingim.export.compress import match_errors_pct, three_positions
    from skingim.export.rig import frame_diagonals
    from skingim.export.usd import usd_positions

    for name in ("horse_gallop", "elastic_cow"):
        clip = _clip(tmp_path, datasets, name, None)
        prep = prepare(clip, EncodeSettings(target_error=BOUND))
        d = frame_diagonals(prep.P)
        for fname, kw in ((f"{name}.glb", {}), (f"{name}_m.glb", {"compress": "meshopt"}),
                          (f"{name}_q.glb", {"compress": "quantize"}),
                          (f"{name}_d.glb", {"compress": "draco"})):
            rep = export_prepared(prep, tmp_path / fname, **kw)
            assert rep["bound_reached"]
            Y = three_positions(str(tmp_path / fname))
            if kw:
                err = match_errors_pct(prep.P, Y, d)
            else:
                err = 100 * np.linalg.norm(Y - prep.P, axis=2).max(1) / d
            assert (err <= np.asarray(rep["frame_errors_pct"]) + SLACK).all()
        rep = export_prepared(prep, tmp_path / f"{name}.usdc")
        Y = usd_positions(str(tmp_path / f"{name}.usdc"))
        err = 100 * np.linalg.norm(Y - prep.P, axis=2).max(1) / d
        assert (err <= np.asarray(rep["frame_errors_pct"]) + SLACK).all()
