"""The vertex-domain rest package (connectivity "original", rest domain "vertices", the default):
the error bound on every vertex of every frame of two real animations, the settings that select
it, the weight quantization and the position-bits rule, and what the decoder refuses."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.codec.faces import canonical_faces
from skingim.codec.settings import EncodeSettings, vertex_bits
from skingim.codec.stages.rest import POSITION_SHARE, Box, vertex_position_bits
from skingim.codec.vertex_weights import quantize_vertex_weights
from skingim.container import ContainerReader
from skingim.errors import FormatError, SkingimError

from datasets_scripts import synthetic as S
from tests.conftest import rewrite_container
from tests.test_golden import GOLDEN, make_golden


@pytest.mark.parametrize("name", ["elastic_cow_30_default", pytest.param("horse_gallop_12_default",
                                                                           marks=pytest.mark.slow)])
def test_default_bounds_every_vertex_of_every_frame(name, datasets, tmp_path):
    """Every output vertex of every frame within the correction threshold (0.3 % of the smallest
    frame diagonal), the rest members those of the vertex domain (with the residual basis when the
    encoder chose one), and the bytes the golden file's."""
    out = tmp_path / f"{name}.sgim"
    make_golden.encode_case(datasets, name, out)
    assert out.read_bytes() == (GOLDEN / f"{name}.sgim").read_bytes()
    anim = make_golden.load_case(datasets, name)
    P = np.asarray(anim.P, dtype=np.float64)
    tau = 0.3 / 100 * np.linalg.norm(P.max(axis=1) - P.min(axis=1), axis=1).min()
    with Decoder(out) as d, ContainerReader(out) as r:
        assert d.header.rest_domain == "vertices" and d.map is None and d.gim is None
        # the 30 elastic frames take a residual basis, the 12 gallop frames do not (size choice)
        basis = name.startswith("elastic_cow")
        assert r.manifest["members"] == ["mesh", "weights"] + ["basis"] * basis
        assert r.manifest["segments"]["members"] == ["header", "poses"] + ["coefs"] * basis + ["dt_fix"]
        assert "gim" not in r.manifest and r.manifest["dt"] is False
        np.testing.assert_array_equal(d.faces, canonical_faces(anim.F))  # the input's faces, winding kept
        err = np.stack([np.linalg.norm(Y - P[f], axis=1) for f, Y in enumerate(d.frames())])
        skin = np.stack([np.linalg.norm(Y - P[f], axis=1) for f, Y in enumerate(d.frames(dt=False))])
    assert err.shape == (anim.n_frames, anim.n_vertices)
    assert err.max() <= tau * (1 + 1e-9), (err.max(), tau)
    assert skin.max() > tau  # the corrections do work: skinning alone misses the bound


@pytest.fixture(scope="module")
def twist():
    d = S.twisting_cylinder(n_vertices=800, frames=6)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    return Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)


@pytest.mark.parametrize("skinning, centers",
                         [("orcs", "texture"), ("orcs", "recompute"), ("dqs", "texture")])
def test_given_skeleton_within_bound(twist, tmp_path, skinning, centers):
    out = tmp_path / "t.sgim"
    s = encode_animation(twist, out, skinning=skinning, centers=centers, max_texel_error=0.1,
                         weight_bits=10)
    assert s["rest_domain"] == "vertices" and s["width"] == 0 and s["codec"] is None
    tau = 0.1 / 100 * np.linalg.norm(twist.P.max(axis=1) - twist.P.min(axis=1), axis=1).min()
    with Decoder(out) as d:
        assert ("centers" in d.header.members) == (skinning == "orcs" and centers == "texture")
        o = d.header.original
        assert o.weight_bits == 10 and o.influences == min(4, d.header.skeleton.bones)
        for f, Y in enumerate(d.frames()):
            assert np.linalg.norm(Y - twist.P[f], axis=1).max() <= tau * (1 + 1e-9)


def test_rest_domain_settings(tmp_path, capsys):
    assert EncodeSettings().vertex_domain
    assert not EncodeSettings(connectivity="gim").vertex_domain
    assert not EncodeSettings(dt="on").vertex_domain  # the DT video lives in the texel domain
    assert not EncodeSettings(rest_domain="gim").vertex_domain
    with pytest.raises(SkingimError, match="rest domain 'vertices' needs connectivity 'original'"):
        EncodeSettings(connectivity="gim", rest_domain="vertices").validate()
    with pytest.raises(SkingimError, match="has no DT video"):
        EncodeSettings(dt="on", rest_domain="vertices").validate()
    src = tmp_path / "in.npz"
    d = S.twisting_cylinder(n_vertices=200, frames=3)
    np.savez(src, vertices=d["vertices"], faces=d["faces"])
    out = tmp_path / "x.sgim"
    code = main(["encode", str(src), "-o", str(out), "--connectivity", "gim", "--rest-domain", "vertices"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "connectivity 'original'" in err[0]
    assert not out.exists()


def test_position_bits_rule_closed_form():
    """The fewest bits whose largest error sqrt(3)/2 * span / (2^q - 1) is within POSITION_SHARE tau."""
    box = Box(np.zeros(3), np.array([1.0, 2.0, 0.5]), 2.3, None)
    assert vertex_position_bits(box, EncodeSettings()) == 14  # no corrections: no budget
    assert vertex_position_bits(box, EncodeSettings(position_bits=9)) == 9
    for tau in (1e-2, 1e-3, 3e-4):
        q = vertex_position_bits(dataclasses.replace(box, tau=tau), EncodeSettings())
        err = np.sqrt(3) / 2 * 2.0 / ((1 << np.arange(8, 17)) - 1)
        want = 8 + int(np.flatnonzero(err <= POSITION_SHARE * tau)[0])
        assert q == want


def test_vertex_bits_follow_the_threshold():
    """Weights round(6 + log2(0.3 / t)), poses round(10 + 0.6 log2(0.3 / t)) (clamped); 8 and 12
    without corrections; the geometry image keeps 12-bit poses."""
    assert [vertex_bits(t) for t in (0.5, 0.3, 0.1, 0.03, 0.001)] == [(6, 10), (6, 10), (8, 11), (9, 12),
                                                                      (12, 15)]
    assert vertex_bits(None) == (8, 12)
    s = EncodeSettings(target_error=0.1)
    assert (s.resolved_weight_bits(), s.resolved_pose_bits(True), s.resolved_pose_bits(False)) == (8, 11, 12)
    s = EncodeSettings(target_error=0.1, weight_bits=7, pose_bits=9)
    assert (s.resolved_weight_bits(), s.resolved_pose_bits(True), s.resolved_pose_bits(False)) == (7, 9, 9)


def test_weights_quantized_to_exact_sums():
    rng = np.random.default_rng(3)
    W = rng.random((200, 9)) ** 4
    W /= W.sum(axis=1, keepdims=True)
    for bits in (6, 8, 10):
        idx, q = quantize_vertex_weights(W, 4, bits)
        L = (1 << bits) - 1
        assert (q.sum(axis=1) == L).all() and (q >= 0).all()
        assert (np.diff(idx, axis=1) >= 0).all()  # ascending, unused slots repeat the previous index
        # each kept weight within one step of the renormalized top-4 weight
        top = np.argsort(-W, axis=1)[:, :4]
        w4 = np.take_along_axis(W, top, axis=1)
        w4 /= w4.sum(axis=1, keepdims=True)
        dense = np.zeros_like(W)
        np.add.at(dense, (np.repeat(np.arange(200), 4), idx.ravel()), q.ravel() / L)
        ref = np.zeros_like(W)
        np.put_along_axis(ref, top, w4, axis=1)
        assert np.abs(dense - ref).max() <= 1.0 / L + 1e-12


def test_decoder_refuses_inconsistent_vertex_manifests(twist, tmp_path):
    out = tmp_path / "t.sgim"
    encode_animation(twist, out, skinning="lbs", max_texel_error=0.2)
    with ContainerReader(out) as r:
        m = r.manifest
    from skingim.codec.manifest import Manifest

    assert Manifest.from_json(m).to_json() == {k: v for k, v in m.items() if k != "manifest_version"}
    for change, msg in [({"rest_domain": "texels"}, "unknown rest domain"),
                        ({"connectivity": "gim"}, "needs connectivity 'original'"),
                        ({"original": {**m["original"], "mesh": "ply"}}, "unknown rest mesh encoding"),
                        ({"original": {**m["original"], "weights": "next"}}, "unknown weights layout")]:
        with pytest.raises(FormatError, match=msg):
            Manifest.from_json(json.loads(json.dumps({**m, **change})), "x.sgim")


def test_bowtie_split_by_draco_comes_back_whole():
    """A bowtie (a vertex shared by two fans): Draco cuts vertex 0 in two, the member puts it back."""
    from skingim.codec import rest_mesh

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0.5]], dtype=np.float64)
    F = np.array([[0, 1, 2], [0, 3, 4]])
    for layout in rest_mesh.MESH_LAYOUTS:
        data, order, X, _ = rest_mesh.encode_rest_mesh(V, F, 10, V.min(axis=0), np.ptp(V, axis=0), layout)
        assert len(rest_mesh._decode(data, 5, 2, layout)[2]) == 6  # 6 Draco vertices for 5
        rest, faces, order2 = rest_mesh.decode_rest_mesh(data, 5, 2, layout)
        np.testing.assert_array_equal(faces, canonical_faces(F))
        np.testing.assert_array_equal(np.sort(order2), np.arange(5))
        assert np.abs(rest - V).max() <= 0.5 * np.ptp(V, axis=0).max() / 1023 * (1 + 1e-6)


def test_meshes_draco_does_not_keep_are_refused():
    """Faces Draco drops (a degenerate face) cannot be coded in the mesh member."""
    from skingim.codec.rest_mesh import encode_rest_mesh

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float64)
    with pytest.raises(ValueError, match="Draco does not keep"):
        encode_rest_mesh(V, np.array([[0, 1, 2], [1, 3, 2], [1, 1, 2]]), 10, V.min(axis=0), np.ptp(V, axis=0))


def test_non_manifold_md2_takes_the_vertex_domain(datasets, tmp_path):
    """sydney.md2 has 10 non-manifold edges, which Draco cuts: its vertices come back all the same
    (it fell back to the geometry image before the mesh member took split vertices)."""
    from skingim.decompose import DecomposeParams
    from skingim.io import load_animation

    a = load_animation(datasets / "sydney_md2" / "sydney.md2")
    anim = Animation(P=a.P[:3].copy(), F=a.F, fps=a.fps)
    kw = dict(decompose_params=DecomposeParams(bones=4, iterations=2), width=48)
    s = encode_animation(anim, tmp_path / "a.sgim", **kw)
    assert s["rest_domain"] == "vertices" and s["connectivity"] == "original"
    with Decoder(tmp_path / "a.sgim") as d:
        Y = np.stack(list(d.frames()))
    diag = np.linalg.norm(anim.P.max(axis=1) - anim.P.min(axis=1), axis=1)
    assert (np.linalg.norm(Y - anim.P, axis=2).max(axis=1) / diag).max() <= 0.003 * (1 + 1e-9)


# ---- member layouts: "previous-vertex" weights and "draco-order" mesh against the first layouts

def _golden_rest(name):
    """(order, idx, q, bones, bits, K, manifest, faces) of a golden vertex-domain file."""
    from skingim.codec.rest_mesh import decode_rest_mesh
    from skingim.codec.vertex_weights import decode_vertex_weights

    path = GOLDEN / f"{name}.sgim"
    with ContainerReader(path) as r:
        m = r.manifest
        o = m["original"]
        _, F, order = decode_rest_mesh(r.read("mesh"), o["vertices"], o["faces"], o["mesh"])
        b, bits, K = m["skeleton"]["bones"], o["weight_bits"], o["influences"]
        idx, w = decode_vertex_weights(r.read("weights"), o["vertices"], K, b, bits, order, o.get("weights"),
                                       F)
    q = np.rint(w * ((1 << bits) - 1)).astype(np.int64)
    return order, idx, q, b, bits, K, m, F


@pytest.mark.parametrize("name", ["elastic_cow_30_default", "horse_gallop_12_default"])
def test_previous_vertex_weights_round_trip_and_are_smaller(name):
    """The real weights of the golden files: both layouts give back exactly the quantized weights
    (rows summing to L, ascending bones), and the previous-vertex layout is the smaller."""
    from skingim.codec.vertex_weights import LAYOUTS, decode_vertex_weights, encode_vertex_weights

    order, idx, q, b, bits, K, m, F = _golden_rest(name)
    assert m["original"]["weights"] == "previous-vertex"
    L = (1 << bits) - 1
    assert (q.sum(axis=1) == L).all()
    n = len(order)
    sizes = {}
    for key, layout in LAYOUTS.items():
        data = encode_vertex_weights(idx, q, order, b, bits, layout, F)
        i2, w2 = decode_vertex_weights(data, n, K, b, bits, order, key, F)
        np.testing.assert_array_equal(i2, idx)
        np.testing.assert_array_equal(w2 * L, q.astype(np.float64))
        sizes[layout] = len(data)
    assert sizes["previous-vertex"] < 0.95 * sizes["counts-indices-weights"], sizes


@pytest.mark.parametrize("name", ["elastic_cow_30_default", "horse_gallop_12_default"])
def test_draco_order_mesh_decodes_alike_and_is_smaller(name, datasets):
    """The rest mesh of a golden case in both mesh layouts: the same rest pose, faces and traversal
    order, and the input indices beside Draco (varints) take fewer bytes than Draco's attribute."""
    from skingim.codec.rest_mesh import decode_rest_mesh, encode_rest_mesh

    anim = make_golden.load_case(datasets, name)
    with ContainerReader(GOLDEN / f"{name}.sgim") as r:
        m = r.manifest
        stored = r.read("mesh")
    o = m["original"]
    lo, size = np.asarray(m["model"]["offset"]), np.asarray(m["model"]["size"])
    new = encode_rest_mesh(anim.rest_pose, anim.F, o["position_bits"], lo, size)
    old = encode_rest_mesh(anim.rest_pose, anim.F, o["position_bits"], lo, size, "draco")
    assert (new[3], old[3], o["mesh"]) == ("draco-order", "draco", "draco-order")
    assert new[0] == stored
    a = decode_rest_mesh(new[0], anim.n_vertices, len(anim.F), "draco-order")
    b = decode_rest_mesh(old[0], anim.n_vertices, len(anim.F), "draco")
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a[1], canonical_faces(anim.F))
    step = size.max() / ((1 << o["position_bits"]) - 1)
    assert np.abs(a[0] - anim.rest_pose).max() <= np.sqrt(3) / 2 * step
    assert len(new[0]) < len(old[0]), (len(new[0]), len(old[0]))


def test_files_in_the_first_layouts_still_decode(tmp_path, datasets):
    """A golden file rewritten with the members the first layouts' encoder wrote (manifest "mesh":
    "draco", no "weights"), as files written before the current layouts: the same frames."""
    from skingim.codec.rest_mesh import encode_rest_mesh
    from skingim.codec.vertex_weights import LAYOUTS, encode_vertex_weights

    name = "elastic_cow_30_default"
    src = GOLDEN / f"{name}.sgim"
    order, idx, q, b, bits, K, m, _ = _golden_rest(name)
    o = dict(m["original"])
    anim = make_golden.load_case(datasets, name)
    mesh = encode_rest_mesh(anim.rest_pose, anim.F, o["position_bits"], np.asarray(m["model"]["offset"]),
                            np.asarray(m["model"]["size"]), "draco")[0]
    o.pop("weights")
    o["mesh"] = "draco"
    old = tmp_path / "old.sgim"
    replace = {"mesh": mesh, "weights": encode_vertex_weights(idx, q, order, b, bits, LAYOUTS[None])}
    with ContainerReader(src) as r:
        manifest = {**r.manifest, "original": o}
    rewrite_container(src, old, replace, manifest)
    with Decoder(src) as d1, Decoder(old) as d0:
        assert d0.header.original.mesh == "draco" and d0.header.original.weights is None
        assert d1.header.original.mesh == "draco-order" and d1.header.original.weights == "previous-vertex"
        np.testing.assert_array_equal(d0.faces, d1.faces)
        for Y0, Y1 in zip(d0.frames(), d1.frames(), strict=True):
            np.testing.assert_array_equal(Y0, Y1)


def _smooth_weights(n, bones, rng):
    """Weights of n vertices along a path through `bones` bone centers (neighbours share bones) and
    the faces of a triangle strip along it (vertex i, i + 1, i + 2)."""
    t = np.sort(rng.random(n)) * bones
    W = np.exp(-((t[:, None] - np.arange(bones)[None] - 0.5) ** 2) / 0.8)
    W[W < 1e-3] = 0
    i = np.arange(n - 2)
    return W / W.sum(axis=1, keepdims=True), np.stack([i, i + 1 + i % 2, i + 2 - i % 2], axis=1)


def _symbols(data, n):
    from skingim.codec.packing import unpack

    return np.frombuffer(unpack(data, "x"), dtype=np.uint8)[:n]


@pytest.mark.parametrize("bones, bits", [(6, 8), (300, 10), (40, 7), (3, 12), (1, 6)])
def test_previous_vertex_weights_all_widths(bones, bits):
    """One- and two-byte indices, weights and residuals (2 L > 255 at 8 bits), sets repeated from
    the previous vertex and from mesh neighbours (a shuffled traversal): exact round trip."""
    from skingim.codec.vertex_weights import decode_vertex_weights, encode_vertex_weights

    rng = np.random.default_rng(bones + bits)
    n = 500
    W, F = _smooth_weights(n, bones, rng)
    K = min(4, bones)
    idx, q = quantize_vertex_weights(W, K, bits)
    for order in (np.arange(n), rng.permutation(n)):
        data = encode_vertex_weights(idx, q, order, bones, bits, "previous-vertex", F)
        i2, w2 = decode_vertex_weights(data, n, K, bones, bits, order, "previous-vertex", F)
        np.testing.assert_array_equal(i2, idx)
        np.testing.assert_array_equal(np.rint(w2 * ((1 << bits) - 1)), q)
    assert bones == 1 or (q > 0).sum(axis=1).max() > 1  # some vertices have several influences
    if bones > 1:
        assert (_symbols(data, n) > K).sum() > 10  # sets repeated from a mesh neighbour


def test_previous_vertex_weights_refuses_what_breaks_its_rules():
    from skingim.codec.packing import pack_symbols, unpack
    from skingim.codec.vertex_weights import decode_vertex_weights, encode_vertex_weights

    rng = np.random.default_rng(5)
    n, bones, bits = 200, 8, 6
    W, F = _smooth_weights(n, bones, rng)
    idx, q = quantize_vertex_weights(W, 4, bits)
    order = rng.permutation(n)
    raw = bytearray(unpack(encode_vertex_weights(idx, q, order, bones, bits, "previous-vertex", F), "x"))
    assert 0 in raw[:n] and raw[0] > 0

    def refused(data, match):
        with pytest.raises(FormatError, match=match):
            decode_vertex_weights(pack_symbols(bytes(data)), n, 4, bones, bits, order, "previous-vertex", F)

    refused(b"\x00" + raw[1:], "first vertex repeats a bone set")
    refused(raw[:n - 1] + b"\xfe" + raw[n:], "a mesh neighbour a vertex does not have")
    refused(raw + b"\x00", "its counts need")
    refused(raw[:-1], "its counts need")
    bad = bytearray(raw)
    bad[-1] = 63  # a raw weight of L leaves nothing for the vertex's last influence
    refused(bad, "do not sum to 63")
    with pytest.raises(FormatError, match="unknown weights layout"):
        decode_vertex_weights(pack_symbols(bytes(raw)), n, 4, bones, bits, order, "next-vertex", F)


def test_varints_closed_form():
    from skingim.codec.rest_mesh import from_varints, varints

    z = np.array([0, 1, 127, 128, 16383, 16384, 2 ** 32, 2 ** 35 - 1], dtype=np.uint64)
    data = varints(z)
    assert data[:5] == bytes([0, 1, 127, 0x80, 1]) and len(data) == 1 + 1 + 1 + 2 + 2 + 3 + 5 + 5
    np.testing.assert_array_equal(from_varints(data, len(z), "x"), z)
    with pytest.raises(FormatError, match="whole values"):
        from_varints(data[:-1], len(z), "x")
    with pytest.raises(FormatError, match="longer than 5 bytes"):
        from_varints(bytes([0x80] * 5 + [1]), 1, "x")


def test_draco_order_falls_back_when_draco_would_merge_vertices(monkeypatch):
    """A grid cut along one row (the row's vertices twice, at the same positions): the repeat rank
    keeps the copies apart ("draco-order"); with an attribute equal on both (monkeypatched) Draco
    merges them, the encoder sees it and keeps the index attribute ("draco")."""
    from skingim.codec import rest_mesh

    k = 5
    g = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 2)
    V = np.c_[g, (g ** 2).sum(axis=1) * 0.1].astype(np.float64)
    a = (np.arange(k - 1)[:, None] * k + np.arange(k - 1)[None]).ravel()
    F = np.concatenate([np.stack([a, a + k, a + 1], 1), np.stack([a + 1, a + k, a + k + 1], 1)])
    copy = np.arange(len(V))
    copy[2 * k: 3 * k] = len(V) + np.arange(k)  # the faces above row 2 use the copies
    F = np.where((F // k).min(axis=1, keepdims=True) >= 2, copy[F], F)
    V = np.concatenate([V, V[2 * k: 3 * k]])
    args = (V, F, 10, V.min(axis=0), np.ptp(V, axis=0))
    data, order, X, layout = rest_mesh.encode_rest_mesh(*args)
    assert layout == "draco-order"
    monkeypatch.setattr(rest_mesh, "_repeat_rank", lambda V: np.zeros((len(V), 1), np.uint8))
    data2, order2, X2, layout2 = rest_mesh.encode_rest_mesh(*args)
    assert layout2 == "draco"
    for d, lay in ((data, layout), (data2, layout2)):
        Xd, Fd, od = rest_mesh.decode_rest_mesh(d, len(V), len(F), lay)
        np.testing.assert_array_equal(Xd, X)
        np.testing.assert_array_equal(Fd, canonical_faces(F))


def test_draco_split_vertices_keep_the_input_mesh(datasets):
    """CesiumMan's UV seams leave vertices where two triangle fans meet: Draco cuts them into copies
    (3,572 Draco vertices for 3,273), which the member maps back onto the input's numbering."""
    from skingim.codec import rest_mesh
    from skingim.io import load_animation

    anim = load_animation(datasets / "cesiumman" / "CesiumMan.glb")
    V, F = anim.rest_pose, anim.F
    lo, size = V.min(axis=0), V.max(axis=0) - V.min(axis=0)
    for layout in rest_mesh.MESH_LAYOUTS:
        data, order, X, written = rest_mesh.encode_rest_mesh(V, F, 12, lo, size, layout)
        assert written == layout
        idx = rest_mesh._decode(data, len(V), len(F), layout)[2]
        assert len(idx) > len(V)  # copies of split vertices
        rest, faces, order2 = rest_mesh.decode_rest_mesh(data, len(V), len(F), layout)
        np.testing.assert_array_equal(np.sort(order2), np.arange(len(V)))
        np.testing.assert_array_equal(order2, order)
        np.testing.assert_array_equal(faces, canonical_faces(F))
        step = size.max() / (2 ** 12 - 1)
        assert np.abs(rest - V).max() <= 0.5 * step * (1 + 1e-6)
        np.testing.assert_array_equal(rest, X)
    # a copy moved away from its vertex is refused
    data, *_ = rest_mesh.encode_rest_mesh(V, F, 12, lo, size, rest_mesh.DRACO_INDEX)
    with pytest.raises(FormatError, match="cover the vertices"):
        rest_mesh.decode_rest_mesh(data, len(V) + 1, len(F), rest_mesh.DRACO_INDEX)


def test_gltf_skin_takes_the_vertex_domain_and_lbs(datasets, tmp_path, capsys):
    """The input's own skin: the vertex-domain rest package (no geometry-image fallback) with linear
    blend skinning, which is what the glTF skin is, within the default bound."""
    out = tmp_path / "cesiumman.sgim"
    assert main(["encode", str(datasets / "cesiumman" / "CesiumMan.glb"), "-o", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["rest_domain"], s["skinning"], s["connectivity"]) == ("vertices", "lbs", "original")
    assert s["bytes_total"] - s["bytes_images"] < 0.5 * 66319  # positions alone on the geometry image
    anim = __import__("skingim.io", fromlist=["load_animation"]).load_animation(
        datasets / "cesiumman" / "CesiumMan.glb")
    with Decoder(out) as d:
        Y = np.stack(list(d.frames()))
    err = np.linalg.norm(Y - anim.P, axis=2)
    diag = np.linalg.norm(anim.P.max(axis=1) - anim.P.min(axis=1), axis=1)
    assert (err.max(axis=1) / diag).max() * 100 <= 0.3 * (1 + 1e-9)
