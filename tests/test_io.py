"""Animation I/O: readers match the shared npz, errors name file and frame, writers round-trip."""

from __future__ import annotations

import base64
import json
import struct

import numpy as np
import pytest
from skingim import Animation, Skeleton, SkingimError, load_animation, save_animation
from skingim.io import natural_key
from skingim.io.gltf import sample_channel, slerp
from skingim.io.obj import format_obj, parse_obj
from skingim.io.ply import format_ply, parse_ply

# Two triangles of a unit square, and a third vertex layout for tests.
SQUARE_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


def write_obj(path, V, F):
    path.write_bytes(format_obj(V, F))
    return path


# ---------------------------------------------------------------------------------------- readers


def test_horse_targz_equals_shared_npz(datasets):
    tar = load_animation(datasets / "horse_gallop/original/frames_obj.tar.gz")
    d = np.load(datasets / "horse_gallop/anim.npz")
    ref = d["vertices"]
    np.testing.assert_array_equal(tar.F, d["faces"])
    assert tar.P.shape == ref.shape == (48, 8431, 3)
    assert tar.P.dtype == np.float64 and tar.F.dtype == np.int64
    # anim.npz is the OBJ values rounded to float32: within half a float32 ulp.
    np.testing.assert_array_equal(tar.P.astype(np.float32), ref)
    np.testing.assert_allclose(tar.P, ref, rtol=2**-24, atol=1e-30)
    # The top-level horse-gallop.obj is the rest mesh, not a frame.
    assert tar.rest is not None and tar.rest.shape == (8431, 3)
    assert np.abs(tar.rest - tar.P[0]).max() > 0.1
    assert tar.fps == 30.0 and tar.warnings == []


def test_npz_reader_matches_schema(datasets):
    a = load_animation(datasets / "horse_gallop/anim.npz")
    assert (a.n_frames, a.n_vertices, a.n_faces) == (48, 8431, 16843)
    assert a.P.dtype == np.float64 and a.F.dtype == np.int64
    assert a.name == "horse_gallop"
    folder = load_animation(datasets / "chicken_crossing")  # anim.npz + rest.obj
    assert folder.n_frames == 400 and folder.rest is not None and folder.rest.shape == (3030, 3)


def test_natural_sort_order(tmp_path):
    assert sorted(["10.obj", "2.obj", "1.obj", "frame_11.obj", "frame_9.obj"], key=natural_key) == [
        "1.obj", "2.obj", "10.obj", "frame_9.obj", "frame_11.obj"]
    for k in (10, 2, 1, 33):
        write_obj(tmp_path / f"{k}.obj", SQUARE_V + [0, 0, k], SQUARE_F)
    a = load_animation(tmp_path)
    np.testing.assert_array_equal(a.P[:, 0, 2], [1, 2, 10, 33])
    assert a.rest is None


def test_rest_mesh_named_rest_is_not_a_frame(tmp_path):
    for k in range(3):
        write_obj(tmp_path / f"pose_{k}.obj", SQUARE_V + [0, 0, k + 1], SQUARE_F)
    write_obj(tmp_path / "rest.obj", SQUARE_V, SQUARE_F)
    a = load_animation(tmp_path)
    assert a.n_frames == 3
    np.testing.assert_array_equal(a.rest, SQUARE_V)
    np.testing.assert_array_equal(a.P[:, 0, 2], [1, 2, 3])


def test_obj_parser_polygons_slashes_negative_indices():
    data = (b"# comment\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
            b"f 1/1/1 2/1/1 3/1/1 4/1/1\nv 2 2 2\nf -1 -2 -3\nf 1//1 2//1 5//1\n")
    V, F = parse_obj(data)
    assert V.shape == (5, 3)
    np.testing.assert_array_equal(F, [[0, 1, 2], [0, 2, 3], [4, 3, 2], [0, 1, 4]])


def test_ply_ascii_quads_and_binary_big_endian():
    ascii_ply = (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                 b"property float z\nproperty uchar red\nelement face 1\n"
                 b"property list uchar int vertex_indices\nend_header\n"
                 b"0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3\n")
    V, F = parse_ply(ascii_ply)
    np.testing.assert_array_equal(V, SQUARE_V)
    np.testing.assert_array_equal(F, SQUARE_F)
    header = (b"ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
              b"property double z\nelement face 2\nproperty list uchar uint vertex_indices\nend_header\n")
    body = SQUARE_V.astype(">f8").tobytes()
    body += b"".join(struct.pack(">B3I", 3, *f) for f in SQUARE_F)
    V, F = parse_ply(header + body)
    np.testing.assert_array_equal(V, SQUARE_V)
    np.testing.assert_array_equal(F, SQUARE_F)
    V, F = parse_ply(format_ply(SQUARE_V, SQUARE_F))
    np.testing.assert_array_equal(V, SQUARE_V)
    np.testing.assert_array_equal(F, SQUARE_F)


def test_single_off_via_pymeshlab(tmp_path):
    p = tmp_path / "sq.off"
    p.write_text("OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n")
    a = load_animation(p)
    assert a.n_frames == 1
    np.testing.assert_allclose(a.P[0], SQUARE_V, atol=1e-7)
    np.testing.assert_array_equal(a.F, SQUARE_F)


def test_cow_obj_single_mesh(datasets):
    a = load_animation(datasets / "cow_gt_skeleton/cow.obj")
    assert (a.n_frames, a.n_vertices, a.n_faces) == (1, 11666, 23328)


def test_md2_sydney(datasets):
    a = load_animation(datasets / "sydney_md2/sydney.md2")
    assert (a.n_frames, a.n_vertices, a.n_faces) == (198, 342, 679)
    assert np.all(np.isfinite(a.P))
    # 8-bit quantization: per frame at most 256 distinct values per axis.
    assert max(len(np.unique(a.P[k, :, c])) for k in range(0, 198, 20) for c in range(3)) <= 256


# ---------------------------------------------------------------------------------------- glTF


def test_cesiumman_skin(datasets):
    a = load_animation(datasets / "cesiumman/CesiumMan.glb")
    s = a.skeleton
    assert isinstance(s, Skeleton) and s.n_bones == 19 and len(s.names) == 19
    assert (a.n_vertices, a.n_faces) == (3273, 4672)
    # 2 s of keys from t = 1/24 s, sampled at 30 fps.
    assert a.n_frames == 59 and a.fps == 30.0
    assert s.R.shape == (59, 19, 3, 3) and s.T.shape == (59, 19, 3) and s.W.shape == (3273, 19)
    np.testing.assert_allclose(s.W.sum(axis=1), 1.0, atol=1e-12)
    assert (s.W > 0).sum(axis=1).max() <= 4
    assert s.parents[0] == -1 and np.all(s.parents[1:] >= 0)
    # Baked frames are linear blend skinning of the bind pose, to the float32 grid the reader snaps
    # frames, rest pose and transforms to (`_float32_values`: 2^-23 here, the step of [1, 2))
    step = 2.0 ** (np.floor(np.log2(np.abs(a.P).max())) - 23)
    np.testing.assert_array_equal(np.rint(a.P / step) * step, a.P)
    for k in (0, 30, 58):
        Pk = np.einsum("ij,jab,ib->ia", s.W, s.R[k], a.rest) + s.W @ s.T[k]
        np.testing.assert_allclose(a.P[k], Pk, atol=8 * step)
    # The Z_UP root makes the walking man stand along +y, about 1.45 units tall.
    height = np.ptp(a.P[0], axis=0)
    assert height.argmax() == 1 and 1.4 < height[1] < 1.5
    # Skinning keeps edges nearly rigid: mean edge length change under 5 % of the mean edge.
    e = a.F[:, [0, 1]]
    rest_len = np.linalg.norm(a.rest[e[:, 0]] - a.rest[e[:, 1]], axis=1)
    pose_len = np.linalg.norm(a.P[30][e[:, 0]] - a.P[30][e[:, 1]], axis=1)
    assert np.abs(pose_len - rest_len).mean() < 0.05 * rest_len.mean()


def test_riggedfigure(datasets):
    a = load_animation(datasets / "riggedfigure/RiggedFigure.glb", fps=24)
    assert a.skeleton.n_bones == 19 and (a.n_vertices, a.n_faces) == (370, 256)
    assert a.n_frames == 31 and a.fps == 24.0  # 1.25 s at 24 fps


def _gltf_file(path, arrays, doc, patch=None):
    """Write a .gltf with one embedded buffer; arrays is a list of (np array, glTF type)."""
    blob, views, accs = b"", [], []
    ctype = {np.dtype("float32"): 5126, np.dtype("uint16"): 5123, np.dtype("uint8"): 5121}
    for arr, typ in arrays:
        raw = np.ascontiguousarray(arr).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)})
        n = arr.shape[0] if typ != "SCALAR" or arr.ndim else 1
        acc = {"bufferView": len(views) - 1, "componentType": ctype[arr.dtype], "count": n, "type": typ}
        if typ == "VEC3" and arr.dtype == np.float32:
            acc.update(min=arr.min(0).tolist(), max=arr.max(0).tolist())
        accs.append(acc)
        blob += raw + b"\0" * (-len(raw) % 4)
    doc.update(asset={"version": "2.0"}, bufferViews=views, accessors=accs,
               buffers=[{"byteLength": len(blob),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}])
    if patch is not None:
        patch(doc)
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("mixed", [False, True])
def test_gltf_closed_form_skin_slerp_and_step(tmp_path, mixed):
    # Joint 0 at the origin, joint 1 child at x=1 rotating 0 -> 90 deg about z (LINEAR, 1 s) and
    # translated by a STEP channel. Vertex 2 is bound to joint 1 only.
    V = np.array([[0, 0, 0], [0, 1, 0], [2, 0, 0]], dtype=np.float32)
    J = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0]], dtype=np.uint8)
    Wt = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]], dtype=np.float32)
    ibm = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    ibm[1, 3, 0] = -1.0  # column-major: translation (-1,0,0) in the last column
    h = np.sqrt(0.5)
    times = np.array([0.0, 1.0], dtype=np.float32)
    rot = np.array([[0, 0, 0, 1], [0, 0, h, h]], dtype=np.float32)
    step_t = np.array([0.0, 0.5], dtype=np.float32)
    step_v = np.array([[1, 0, 0], [1, 0, 3]], dtype=np.float32)
    doc = {
        "scene": 0, "scenes": [{"nodes": [0, 2]}],
        "nodes": [{"name": "root", "children": [1]}, {"name": "tip", "translation": [1, 0, 0]},
                  {"mesh": 0, "skin": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2},
                                    "indices": 3}]}],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": 4}],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                                     {"sampler": 1, "target": {"node": 1, "path": "translation"}}],
                        "samplers": [{"input": 5, "output": 6, "interpolation": "LINEAR"},
                                     {"input": 7, "output": 8, "interpolation": "STEP"}]}],
    }
    arrays = [(V, "VEC3"), (J, "VEC4"), (Wt, "VEC4"), (np.array([0, 1, 2], dtype=np.uint16), "SCALAR"),
              (ibm.reshape(2, 16), "MAT4"), (times, "SCALAR"), (rot, "VEC4"), (step_t, "SCALAR"),
              (step_v, "VEC3")]
    if mixed:  # plus an unskinned copy of the mesh on a node moved by (0,0,10)
        doc["nodes"].append({"mesh": 1, "translation": [0, 0, 10]})
        doc["scenes"][0]["nodes"].append(3)
        doc["meshes"].append({"primitives": [{"attributes": {"POSITION": 0}, "indices": 3}]})
    a = load_animation(_gltf_file(tmp_path / "arm.gltf", arrays, doc), fps=4)
    if mixed:
        assert a.skeleton is None and a.n_vertices == 6 and "mixed" in a.warnings[0]
        np.testing.assert_allclose(a.P[:, 3:], np.repeat(V[None] + [0, 0, 10], 5, axis=0), atol=1e-7)
        np.testing.assert_array_equal(a.F, [[0, 1, 2], [3, 4, 5]])
    else:
        assert a.skeleton.n_bones == 2
        np.testing.assert_allclose(a.skeleton.parents, [-1, 0])
    assert a.n_frames == 5
    ang = np.radians(90 * np.arange(5) / 4)
    z = np.where(np.arange(5) / 4 >= 0.5, 3.0, 0.0)
    expected = np.stack([1 + np.cos(ang), np.sin(ang), z], axis=1)
    np.testing.assert_allclose(a.P[:, 2], expected, atol=1e-6)
    np.testing.assert_allclose(a.P[:, :2], np.repeat(V[None, :2], 5, axis=0), atol=1e-7)


def test_gltf_morph_target_weights(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    D = np.array([[0, 0, 1], [0, 0, 2], [0, 0, 0]], dtype=np.float32)
    times = np.array([0.0, 1.0], dtype=np.float32)
    w = np.array([0.0, 1.0], dtype=np.float32)
    doc = {
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "translation": [5, 0, 0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "targets": [{"POSITION": 1}]}],
                    "weights": [0.0]}],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                        "samplers": [{"input": 2, "output": 3}]}],
    }
    arrays = [(V, "VEC3"), (D, "VEC3"), (times, "SCALAR"), (w, "SCALAR")]
    a = load_animation(_gltf_file(tmp_path / "morph.gltf", arrays, doc), fps=4)
    assert a.n_frames == 5 and a.skeleton is None
    u = np.arange(5) / 4
    np.testing.assert_allclose(a.P[:, 1], np.stack([np.full(5, 6.0), np.zeros(5), 2 * u], axis=1), atol=1e-7)
    np.testing.assert_allclose(a.P[:, 0, 0], 5.0)


def test_gltf_sparse_morph_target_and_step_weights(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    idx = np.array([1, 0], dtype=np.uint16)  # sparse index buffer (padded to 4 bytes)
    val = np.array([[0, 0, 2]], dtype=np.float32)
    times = np.array([0.0, 0.5], dtype=np.float32)
    w = np.array([0.0, 1.0], dtype=np.float32)
    doc = {
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "targets": [{"POSITION": 1}]}]}],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                        "samplers": [{"input": 3, "output": 4, "interpolation": "STEP"}]}],
    }

    def patch(d):
        # Accessor 1 becomes a sparse VEC3 accessor without a buffer view (all zeros but vertex 1).
        d["accessors"][1] = {"componentType": 5126, "count": 3, "type": "VEC3", "sparse": {
            "count": 1, "indices": {"bufferView": 1, "componentType": 5123},
            "values": {"bufferView": 2}}}

    arrays = [(V, "VEC3"), (idx, "SCALAR"), (val, "VEC3"), (times, "SCALAR"), (w, "SCALAR")]
    a = load_animation(_gltf_file(tmp_path / "sparse.gltf", arrays, doc, patch), fps=4)
    assert a.n_frames == 3
    np.testing.assert_allclose(a.P[:, 1, 2], [0, 0, 2], atol=1e-7)
    np.testing.assert_allclose(a.P[:, [0, 2], 2], 0.0)


def test_slerp_and_cubic_closed_form():
    h = np.sqrt(0.5)
    q = slerp(np.array([[0, 0, 0, 1.0]]), np.array([[0, 0, h, h]]), np.array([0.5]))
    np.testing.assert_allclose(q, [[0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)]], atol=1e-12)
    # Cubic Hermite with zero tangents at u=0.5 is the midpoint; with unit slopes a line.
    vals = np.array([[[0.0], [0.0], [1.0]], [[1.0], [1.0], [0.0]]]).reshape(6, 1)
    np.testing.assert_allclose(sample_channel(np.array([0.0, 1.0]), vals, "CUBICSPLINE", np.array([0.25])),
                               [[0.25]], atol=1e-12)


# ---------------------------------------------------------------------------------------- validation


def _frames(tmp_path, n=3):
    return [write_obj(tmp_path / f"f{k}.obj", SQUARE_V + k, SQUARE_F) for k in range(n)]


def test_error_vertex_count_differs(tmp_path):
    _frames(tmp_path)
    write_obj(tmp_path / "f2.obj", SQUARE_V[:3], SQUARE_F[:1])
    with pytest.raises(SkingimError, match=r"f2\.obj \(frame 2\): 3 vertices.*f0\.obj \(frame 0\) has 4"):
        load_animation(tmp_path)


def test_error_faces_differ(tmp_path):
    _frames(tmp_path)
    write_obj(tmp_path / "f1.obj", SQUARE_V, SQUARE_F[:, [0, 2, 1]])
    with pytest.raises(SkingimError, match=r"f1\.obj \(frame 1\): face 0 is \[0, 2, 1\]"):
        load_animation(tmp_path)


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_error_non_finite(tmp_path, value):
    _frames(tmp_path)
    (tmp_path / "f1.obj").write_text(f"v 0 0 0\nv 1 0 0\nv 1 1 {value}\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    with pytest.raises(SkingimError, match=r"f1\.obj \(frame 1\): vertex 2 has a NaN or infinite"):
        load_animation(tmp_path)


def test_error_empty_and_unreadable(tmp_path):
    _frames(tmp_path)
    (tmp_path / "f1.obj").write_bytes(b"")
    with pytest.raises(SkingimError, match=r"f1\.obj: empty file"):
        load_animation(tmp_path)
    bad = tmp_path / "garbage.obj"
    bad.write_bytes(b"v 1 2 zz\nf 1 2 3\n")
    with pytest.raises(SkingimError, match=r"garbage\.obj: unreadable vertex"):
        load_animation(bad)
    with pytest.raises(SkingimError, match="no such file"):
        load_animation(tmp_path / "missing.obj")
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(SkingimError, match=r"broken\.npz"):
        load_animation(broken)
    glb = tmp_path / "broken.glb"
    glb.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SkingimError, match=r"broken\.glb"):
        load_animation(glb)
    targz = tmp_path / "broken.tar.gz"
    targz.write_bytes(b"\x1f\x8b\x08\x00 truncated")
    with pytest.raises(SkingimError, match=r"broken\.tar\.gz"):
        load_animation(targz)


def test_error_index_out_of_range_and_no_faces(tmp_path):
    write_obj(tmp_path / "a.obj", SQUARE_V, np.array([[0, 1, 2], [0, 2, 4]]))
    msg = r"a\.obj: face 1 has vertex index \[0, 2, 4\] out of range 0\.\.3$"
    with pytest.raises(SkingimError, match=msg):
        load_animation(tmp_path / "a.obj")
    (tmp_path / "b.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\n")
    with pytest.raises(SkingimError, match=r"b\.obj: no faces"):
        load_animation(tmp_path / "b.obj")
    zeros = np.zeros((2, 3, 3), np.float32)
    np.savez(tmp_path / "c.npz", vertices=zeros, faces=np.array([[0, 1, 3]]), fps=30.0)
    with pytest.raises(SkingimError, match=r"c\.npz \(frame 0\): face 0"):
        load_animation(tmp_path / "c.npz")
    P = np.zeros((2, 3, 3), np.float32)
    P[1, 1, 0] = np.nan
    np.savez(tmp_path / "d.npz", vertices=P, faces=np.array([[0, 1, 2]]), fps=30.0)
    with pytest.raises(SkingimError, match=r"d\.npz \(frame 1\): vertex 1 has a NaN"):
        load_animation(tmp_path / "d.npz")


def test_unreferenced_vertices_warn(tmp_path):
    V = np.vstack([SQUARE_V, [[5.0, 5, 5]]])
    a = load_animation(write_obj(tmp_path / "u.obj", V, SQUARE_F))
    assert a.n_vertices == 5 and len(a.warnings) == 1 and "1 unreferenced vertices" in a.warnings[0]


# ---------------------------------------------------------------------------------------- writers


def _anim(k=3, seed=0):
    rng = np.random.default_rng(seed)
    P = SQUARE_V[None] + rng.normal(scale=0.1, size=(k, 4, 3))
    return Animation(P=P, F=SQUARE_F.copy(), fps=25.0, rest=SQUARE_V.copy())


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_sequence_round_trip(tmp_path, fmt):
    anim = _anim(12)
    out = save_animation(anim, tmp_path / "seq", format=fmt)
    names = sorted(p.name for p in out.iterdir())
    assert names[0] == f"frame_0000.{fmt}" and len(names) == 13 and f"rest.{fmt}" in names
    back = load_animation(out)
    np.testing.assert_array_equal(back.F, anim.F)
    # OBJ keeps 9 significant digits, binary PLY float32.
    np.testing.assert_allclose(back.P, anim.P, rtol=1e-7 if fmt == "ply" else 1e-8, atol=1e-8)
    np.testing.assert_allclose(back.rest, anim.rest, atol=1e-8)
    # Writing again replaces the folder.
    save_animation(_anim(2, seed=1), out, format=fmt)
    assert load_animation(out).n_frames == 2


def test_single_file_writer(tmp_path):
    one = _anim(1)
    back = load_animation(save_animation(one, tmp_path / "m.ply"))
    np.testing.assert_allclose(back.P, one.P, rtol=1e-7, atol=1e-8)
    with pytest.raises(SkingimError, match="3-frame animation goes to a folder"):
        save_animation(_anim(3), tmp_path / "m.obj")


def test_npz_round_trip_with_skeleton(tmp_path):
    anim = _anim(4)
    R = np.repeat(np.eye(3)[None, None], 4, axis=0)
    anim.skeleton = Skeleton(R=R, T=np.zeros((4, 1, 3)), W=np.ones((4, 1)), names=["b"],
                             parents=np.array([-1]), rest=np.eye(4)[None])
    save_animation(anim, tmp_path / "a.npz")
    with np.load(tmp_path / "a.npz") as d:
        assert d["vertices"].dtype == np.float32 and d["faces"].dtype == np.int32 and float(d["fps"]) == 25.0
    back = load_animation(tmp_path / "a.npz")
    np.testing.assert_allclose(back.P, anim.P, rtol=2**-24)
    assert back.fps == 25.0 and back.skeleton.names == ["b"] and back.skeleton.n_bones == 1
    np.testing.assert_array_equal(back.rest, anim.rest)


def test_writer_leaves_no_partial_output(tmp_path, monkeypatch):
    import skingim.io as sio

    calls = {"n": 0}

    def failing(V, F, precision=9):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("disk full")
        return format_obj(V, F, precision)

    monkeypatch.setattr(sio, "format_obj", failing)
    with pytest.raises(OSError, match="disk full"):
        save_animation(_anim(5), tmp_path / "out")
    assert list(tmp_path.iterdir()) == []

    def boom(fh, **arrays):
        fh.write(b"partial")
        raise RuntimeError("interrupted")

    monkeypatch.setattr(sio.np, "savez_compressed", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        save_animation(_anim(2), tmp_path / "x.npz")
    assert list(tmp_path.iterdir()) == []
