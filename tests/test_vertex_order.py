"""Vertex order "traversal": the output numbered in the rest mesh's traversal order, the input's
vertex numbers not sent (skingim.codec.vertex_order), on real data."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.animation import Animation
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.codec.vertex_order import renumber, source_order, traversal_order
from skingim.commands.eval import evaluate
from skingim.container import ContainerReader
from skingim.datasets import datasets_dir
from skingim.errors import SkingimError
from skingim.io import load_animation
from skingim.io.frames import npz_frames
from skingim.metrics import max_vertex_error_pct

COW = datasets_dir() / "elastic_cow" / "anim.npz"  # 2904 vertices


@pytest.fixture(scope="module")
def cow12():
    if not COW.exists():
        pytest.skip("shared datasets not found")
    a = load_animation(COW)
    return Animation(P=np.asarray(a.P[:12]), F=a.F, fps=a.fps, name="cow12")


@pytest.fixture(scope="module")
def encoded(cow12, tmp_path_factory):
    """Both orders with one skeleton given in the input's numbering (as make reproduce passes its
    cached decomposition): its weights must follow the renumbering."""
    from skingim.decompose import DecomposeParams, decompose

    skel = decompose(cow12.P, cow12.F, DecomposeParams(bones=16, iterations=4)).to_skeleton()
    tmp = tmp_path_factory.mktemp("order")
    out = {}
    for order in ("input", "traversal"):
        path = tmp / f"{order}.sgim"
        out[order] = (path, encode_animation(cow12, path, vertex_order=order, skeleton=skel, skinning="lbs"))
    return out


def test_traversal_drops_the_vertex_numbers_and_nothing_else(encoded):
    sizes = {}
    for k, (p, _) in encoded.items():
        with ContainerReader(p) as r:
            for sg in r.segments:  # segment members are listed once their segment is read
                r.segment(sg.index)
            sizes[k] = r.sizes()
    # the input's numbers cost about 6 bits a vertex (2904 vertices: > 1.5 kB); in traversal order the
    # index stream is 0, 1, 2, ... and the mesh member loses nearly all of them
    saved = sizes["input"]["mesh"] - sizes["traversal"]["mesh"]
    assert saved > 1500
    # the same skeleton, weights and poses: only the numbering differs (weights were already coded
    # in traversal order; the stream moves by a few percent with the float rounding of the pose fits,
    # where weights in the wrong numbering made it several times larger)
    assert sizes["traversal"]["weights"] == sizes["input"]["weights"]
    stream = {k: sum(v for m, v in s.items() if m.startswith("s")) for k, s in sizes.items()}
    assert stream["input"] > 1000 and abs(stream["traversal"] - stream["input"]) <= 0.05 * stream["input"]
    assert encoded["traversal"][1]["bytes_total"] < encoded["input"][1]["bytes_total"] - 1500
    with Decoder(encoded["traversal"][0]) as d:
        assert d.manifest["original"]["vertex_order"] == "traversal"
    with Decoder(encoded["input"][0]) as d:
        assert "vertex_order" not in d.manifest["original"]  # the default writes what it always did


def test_traversal_output_is_the_input_renumbered_within_the_bound(cow12, encoded):
    path, _ = encoded["traversal"]
    with Decoder(path) as d:
        order = source_order(cow12, d.manifest)
        Y = np.stack([np.asarray(f, dtype=np.float64) for f in d.frames()])
        faces = d.faces
    assert sorted(order.tolist()) == list(range(cow12.n_vertices))
    pos = np.empty_like(order)
    pos[order] = np.arange(len(order))
    # the same triangles (as vertex sets), renumbered
    want = {tuple(sorted(t)) for t in pos[cow12.F].tolist()}
    assert {tuple(sorted(t)) for t in faces.tolist()} == want
    err = max_vertex_error_pct(cow12.P[:, order], Y, per_frame=True)
    assert 0.05 < err <= 0.3 * (1 + 1e-6)
    # in the input's numbering the frames are far off: the renumbering is real
    assert max_vertex_error_pct(cow12.P, Y, per_frame=True) > 10
    ev = evaluate(cow12, path)  # skingim eval recomputes the numbering from the input
    assert ev["within_bound"] is True
    assert ev["max_vertex_error_pct_frame_diag"] == pytest.approx(err)


def test_renumber_keeps_a_lazy_input_lazy_and_equal():
    if not COW.exists():
        pytest.skip("shared datasets not found")
    a = load_animation(COW)
    lazy = Animation(P=npz_frames(COW), F=a.F)
    order = traversal_order(a.rest_pose, a.F)
    r_lazy, r_eager = renumber(lazy, order), renumber(a, order)
    assert not isinstance(r_lazy.P, np.ndarray)
    np.testing.assert_array_equal(np.asarray(r_lazy.P[3:5]), np.asarray(r_eager.P[3:5]))
    np.testing.assert_array_equal(r_lazy.F, r_eager.F)
    lo, hi = r_lazy.P.bounds()
    np.testing.assert_allclose(lo[7], np.asarray(a.P[7]).min(axis=0))


def test_traversal_needs_the_vertex_domain(cow12, tmp_path):
    with pytest.raises(SkingimError, match="vertex order 'traversal' needs"):
        encode_animation(cow12, tmp_path / "x.sgim", vertex_order="traversal", connectivity="gim")
    assert not (tmp_path / "x.sgim").exists()


def test_export_in_traversal_order_reaches_the_same_error(cow12, tmp_path):
    """`skingim export --vertex-order traversal`: the rig comes out renumbered, and the export
    compares it with the input in that numbering (the same errors as in the input's order)."""
    from skingim.codec.settings import EncodeSettings
    from skingim.export.api import export_animation

    src = tmp_path / "cow12.npz"
    np.savez(src, vertices=np.asarray(cow12.P), faces=cow12.F)
    got = {o: export_animation(src, tmp_path / f"{o}.glb", EncodeSettings(vertex_order=o)) for o in
           ("input", "traversal")}
    assert 0.05 < got["traversal"]["max_error_pct"] <= 0.3
    assert got["traversal"]["max_error_pct"] == pytest.approx(got["input"]["max_error_pct"], rel=0.05)
    assert got["traversal"]["sgim_bytes"] < got["input"]["sgim_bytes"] - 1500
