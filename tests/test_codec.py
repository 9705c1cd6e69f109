"""The codec end to end: encoder, decoder, container layout, CLI (skingim encode / decode / eval)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.codec.faces import canonical_faces
from skingim.codec.poses import decode_poses, encode_poses
from skingim.errors import FormatError
from skingim.io import load_animation
from skingim.metrics import HausdorffEvaluator
from skingim.skinning.quaternion import quat_to_matrix
from skingim.topology import mesh_topology

from datasets_scripts import synthetic as S

ENCODE_KEYS = ["frames", "vertices", "width", "height", "bones", "codec", "bytes_rest", "bytes_stream",
               "bytes_per_frame_stream", "bpvf_total", "bpvf_stream", "ratio_rest_vs_ply",
               "ratio_stream_vs_ply", "stream_kBps", "seconds_static", "frames_per_second_encode"]
EVAL_KEYS = ["hausdorff_mean_pct", "hausdorff_max_pct", "hausdorff_rms_pct", "kg_error",
             "skinning_only_hausdorff_mean_pct", "skinning_only_hausdorff_max_pct", "per_frame"]


@pytest.fixture(scope="module")
def cow(datasets):
    a = load_animation(datasets / "elastic_cow" / "anim.npz")
    return Animation(P=a.P[:10].copy(), F=a.F, fps=a.fps, name="cow10")


@pytest.fixture(scope="module")
def cow_sgim(cow, tmp_path_factory):
    from skingim.decompose import DecomposeParams

    out = tmp_path_factory.mktemp("codec") / "cow.sgim"
    summary = encode_animation(cow, out, width=64, connectivity="original",
                               decompose_params=DecomposeParams(bones=8, iterations=4))
    return out, summary


@pytest.fixture(scope="module")
def twist():
    d = S.twisting_cylinder(n_vertices=800, frames=6)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64),
                     fps=30.0, rest=d["rest_vertices"], skeleton=skel)
    return anim, d


def _one_hot_vertices(dec: Decoder) -> np.ndarray:
    """Output vertices that are exactly one seam texel (seam vertices) in an "original" stream."""
    M = dec.map.tocsr()
    M.eliminate_zeros()
    one = (np.diff(M.indptr) == 1) & np.isclose(M.max(axis=1).toarray().ravel(), 1.0)
    seam_texel = np.zeros(M.shape[1], dtype=bool)
    seam_texel[dec.lin >= dec.gim.seam_row * dec.gim.width] = True
    first = M.indices[np.minimum(M.indptr[:-1], len(M.indices) - 1)]
    return np.flatnonzero(one & seam_texel[first])


def test_poses_quantization_bound():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 5, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    R = quat_to_matrix(q)
    T = rng.uniform(-3, 5, size=(20, 5, 3))
    payload, header = encode_poses(R, T)
    R2, T2, q2 = decode_poses(payload, header)
    assert header["mode"] == "rotvec"
    assert np.abs(R2 - R).max() < np.sqrt(3) / 32767  # 16-bit rotation vectors
    assert np.abs(T2 - T).max() <= 8.0 / 65535 / 2 + 1e-12  # 16 bits over the range (span < 8)
    # general linear parts fall back to float32 affine
    payload, header = encode_poses(R * 1.5, T)
    R3, T3, _ = decode_poses(payload, header)
    assert header["mode"] == "affine32"
    np.testing.assert_allclose(R3, R * 1.5, rtol=1e-6, atol=1e-6)


def test_roundtrip_cow_error_bounds(cow, cow_sgim):
    out, summary = cow_sgim
    assert summary["frames"] == 10 and summary["vertices"] == cow.n_vertices
    with Decoder(out) as d:
        assert d.n_frames == 10 and d.n_vertices == cow.n_vertices
        # connectivity original keeps the input's triangles and winding, in canonical order
        assert np.array_equal(d.faces, canonical_faces(cow.F))
        Y = np.stack(list(d.frames()))
        Ys = np.stack(list(d.frames(dt=False)))
        part = np.stack(list(d.frames(3, 5)))
    assert Y.shape == cow.P.shape
    np.testing.assert_array_equal(part, Y[3:5])
    diag = cow.bbox_diagonal()
    ev = HausdorffEvaluator()
    mean, mx, mean_s = [], [], []
    for f in (0, 4, 9):
        ev.set_reference(cow.P[f], cow.F)
        h = ev.compare(Y[f], cow.F, diag=diag)
        mean.append(h["mean_pct"])
        mx.append(h["max_pct"])
        mean_s.append(ev.compare(Ys[f], cow.F, diag=diag)["mean_pct"])
    # measured (8 bones, vertex domain, a residual basis chosen), percent of the whole diagonal:
    # mean 0.024 .. 0.053 (the basis leaves small errors on many vertices where corrections left
    # large ones on few; the bound is on the max), max below 0.3
    assert max(mean) < 0.065
    assert max(mx) < 0.3
    assert np.mean(mean) < 0.5 * np.mean(mean_s)  # the DT improves on skinning alone
    # the output-vertex corrections keep every vertex within 0.3 % of its frame's diagonal
    fd = np.linalg.norm(cow.P.max(axis=1) - cow.P.min(axis=1), axis=1)
    vert = np.linalg.norm(Y - cow.P, axis=2).max(axis=1) / fd * 100
    assert vert.max() <= 0.3 * 1.0001
    assert vert.max() > 0.1  # the bound is reached, not trivially met


def test_purely_skinned_synthetic_is_exact_up_to_quantization(twist, tmp_path):
    anim, d = twist
    out = tmp_path / "twist.sgim"
    # lossless 16-bit DT (ffv1): every decoded seam vertex equals its target to the DT step
    encode_animation(anim, out, width=48, skinning="lbs", codec="ffv1", quality=16,
                     connectivity="original", dt=True)
    with Decoder(out) as dec:
        Y = np.stack(list(dec.frames()))
        Ys = np.stack(list(dec.frames(dt=False)))
        ids = _one_hot_vertices(dec)
        step = 2 * max(dec.segment(s.index).scales.max() for s in dec.reader.segments) / 65535
    assert len(ids) > 50
    diag = anim.bbox_diagonal()
    err = np.linalg.norm(Y[:, ids] - anim.P[:, ids], axis=2).max()
    assert err <= 2 * step + 1e-6 * diag
    # skinning only, no DT: the seam vertices are the ground-truth LBS up to the 16-bit rest
    # positions, 8-bit weights (error <= 13/(24*255)) and 16-bit poses
    err_s = np.linalg.norm(Ys[:, ids] - anim.P[:, ids], axis=2).max() / diag
    assert err_s < 13 / (24 * 255) * 2.0 + 1e-4
    # a constant DT stream decodes to exactly the skinning
    out2 = tmp_path / "twist_nodt.sgim"
    encode_animation(anim, out2, width=48, skinning="lbs", dt=False, connectivity="original",
                     max_texel_error=None, rest_domain="gim")
    with Decoder(out2) as dec:
        Y2 = np.stack(list(dec.frames()))
    assert np.abs(Y2 - Ys).max() < 1e-5 * diag


def test_seams_never_crack_after_lossy_dt(twist, tmp_path):
    anim, _ = twist
    out = tmp_path / "twist_gim.sgim"
    encode_animation(anim, out, width=48, skinning="orcs", quality=55, connectivity="gim",
                     dt=True)  # very lossy DT
    with Decoder(out) as dec:
        Vr, Fr = dec.rest_vertices, dec.faces
        topo_rest = mesh_topology(Vr, Fr)
        for Y in dec.frames():
            topo = mesh_topology(Y, dec.faces)
            assert topo == topo_rest
    ref = mesh_topology(anim.rest, anim.F)
    assert topo_rest["boundary_edges"] == ref["boundary_edges"] == 0
    assert topo_rest["components"] == ref["components"]


def test_malformed_containers_give_one_clear_error(cow_sgim, tmp_path, capsys):
    out, _ = cow_sgim
    data = out.read_bytes()
    cases = {"truncated": data[: len(data) // 2], "flipped": bytearray(data), "empty": b""}
    cases["flipped"][len(data) // 3] ^= 0x40
    for name, blob in cases.items():
        p = tmp_path / f"{name}.sgim"
        p.write_bytes(bytes(blob))
        with pytest.raises(FormatError):
            with Decoder(p) as d:
                for _ in d.frames():
                    pass
        assert main(["decode", str(p), "-o", str(tmp_path / f"{name}.npz")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error" in err[0]
        assert not (tmp_path / f"{name}.npz").exists()
    # a valid container of another kind
    from skingim.container import ContainerWriter

    other = tmp_path / "other.sgim"
    with ContainerWriter(other, {"format": "something-else"}):
        pass
    with pytest.raises(FormatError, match="not a skingim animation"):
        Decoder(other)


def test_cli_encode_decode_eval_json(cow, tmp_path, capsys):
    src = tmp_path / "cow.npz"
    from skingim.io import save_animation

    short = Animation(P=cow.P[:4], F=cow.F, fps=cow.fps)
    save_animation(short, src)
    out = tmp_path / "c.sgim"
    assert main(["encode", str(src), "-o", str(out), "--width", "48", "--bones", "6", "--json",
                 "--no-progress", "--connectivity", "original"]) == 0
    enc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ENCODE_KEYS:
        assert key in enc, key
    assert enc["frames"] == 4 and enc["vertices"] == cow.n_vertices and enc["bones"] == 6
    assert isinstance(enc["dt"], bool) and enc["connectivity"] == "original"
    total = out.stat().st_size
    assert enc["bytes_rest"] + enc["bytes_stream"] == total
    np.testing.assert_allclose(enc["bpvf_total"], 8 * total / (4 * cow.n_vertices))
    assert main(["decode", str(out), "-o", str(tmp_path / "dec.npz"), "--frames", "1:3", "--json"]) == 0
    dec = json.loads(capsys.readouterr().out.strip())
    assert dec["frames"] == 2
    with np.load(tmp_path / "dec.npz") as z:
        assert z["vertices"].shape == (2, cow.n_vertices, 3)
        np.testing.assert_array_equal(z["faces"], canonical_faces(cow.F))
    assert main(["eval", str(src), str(out), "--json", "--no-progress"]) == 0
    ev = json.loads(capsys.readouterr().out.strip())
    for key in EVAL_KEYS + ENCODE_KEYS[:2]:
        assert key in ev, key
    assert len(ev["per_frame"]) == 4
    assert ev["kg_error"] is not None and ev["kg_error"] < ev["skinning_only_kg_error"] * 1.5
    assert ev["hausdorff_mean_pct"] < 0.2
    # bad input: one line, exit 2
    assert main(["decode", str(out), "-o", str(tmp_path / "x.npz"), "--frames", "7:9"]) == 2
    assert "outside" in capsys.readouterr().err


def test_target_error_bounds_every_texel(twist, tmp_path):
    anim, _ = twist
    out = tmp_path / "twist_target.sgim"
    target = 0.05  # percent of the diagonal, far below what svtav1 gives on its own
    s = encode_animation(anim, out, width=48, skinning="orcs", target_error=target,
                         connectivity="original", rest_domain="gim")
    # five qualities and the stream without DT video; the cheapest wins
    search = s["quality_search"]
    assert len(search) == 6 and "no_dt" in search
    key = str(s["quality"]) if s["dt"] else "no_dt"
    assert search[key] == min(search.values())
    fd = np.linalg.norm(anim.P.max(axis=1) - anim.P.min(axis=1), axis=1).min()
    with Decoder(out) as dec:
        Y = np.stack(list(dec.frames()))
    err = np.linalg.norm(Y - anim.P, axis=2).max() / fd * 100  # every output vertex
    assert err <= target * 1.0001


def test_poses_center_translation_and_second_order(twist):
    _, d = twist
    R, T = d["rotations"], d["translations"]
    c = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 3.0]])
    payload, header = encode_poses(R, T, bits=12, centers=c)
    R2, T2, _ = decode_poses(payload, header)
    assert header["order"] in (1, 2) and header["bits"] == 12
    # error of a point at the bone center: translation quantization only
    moved = np.einsum("kjab,jb->kja", R, c) + T
    moved2 = np.einsum("kjab,jb->kja", R2, c) + T2
    span = np.asarray(header["t_span"])
    assert np.all(np.abs(moved2 - moved) <= span / (2 * 4095) + 1e-9)


def test_auto_skinning_follows_the_skeleton_source(twist, tmp_path):
    # the input's own skin (the synthetic ground truth, linear blend skinning) and the
    # decomposition are skinned with LBS, a skeleton file with ORCS
    anim, _ = twist
    assert anim.skeleton is not None
    s = encode_animation(anim, tmp_path / "a.sgim", width=48, dt=False)
    assert s["skinning"] == "lbs"
    s = encode_animation(type(anim)(P=anim.P, F=anim.F, fps=anim.fps), tmp_path / "f.sgim", width=48,
                         dt=False, skeleton=anim.skeleton)
    assert s["skinning"] == "orcs"
    bare = type(anim)(P=anim.P[:4], F=anim.F, fps=anim.fps)
    s = encode_animation(bare, tmp_path / "b.sgim", width=48, bones=2, dt=False)
    assert s["skinning"] == "lbs"
