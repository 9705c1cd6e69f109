"""The vertex-domain rest package (connectivity "original", rest domain "vertices", the default):
the error bound on every vertex of every frame of two real animations, the settings that select
it, the weight quantization and the position-bits rule, and what the decoder refuses."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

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

from tests.test_golden import GOLDEN, make_golden

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from datasets_scripts import synthetic as S  # noqa: E402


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
                        ({"original": {**m["original"], "mesh": "ply"}}, "unknown rest mesh encoding")]:
        with pytest.raises(FormatError, match=msg):
            Manifest.from_json(json.loads(json.dumps({**m, **change})), "x.sgim")


def test_meshes_draco_does_not_keep_are_refused():
    """A bowtie (a vertex shared by two fans) is split by Draco: the mesh member refuses it."""
    from skingim.codec.rest_mesh import encode_rest_mesh

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0.5]], dtype=np.float64)
    with pytest.raises(ValueError, match="Draco does not keep"):
        encode_rest_mesh(V, np.array([[0, 1, 2], [0, 3, 4]]), 10, V.min(axis=0), np.ptp(V, axis=0))


@pytest.mark.slow
def test_auto_falls_back_to_the_geometry_image(datasets, tmp_path):
    from skingim.decompose import DecomposeParams
    from skingim.io import load_animation

    a = load_animation(datasets / "sydney_md2" / "sydney.md2")  # 10 non-manifold edges
    anim = Animation(P=a.P[:3].copy(), F=a.F, fps=a.fps)
    kw = dict(decompose_params=DecomposeParams(bones=4, iterations=2), width=48)
    with pytest.raises(SkingimError, match="rest domain 'vertices': Draco does not keep"):
        encode_animation(anim, tmp_path / "v.sgim", rest_domain="vertices", **kw)
    assert not (tmp_path / "v.sgim").exists()
    s = encode_animation(anim, tmp_path / "a.sgim", **kw)
    assert s["rest_domain"] == "gim" and s["connectivity"] == "original"
