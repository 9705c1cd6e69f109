"""Tests of skingim.decompose (SSDR skinning decomposition) and `skingim decompose`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.decompose import (
    DecomposeParams,
    decompose,
    decomposition_errors,
    lbs,
    read_skeleton_json,
    skeleton_from_json_dict,
    write_skeleton_json,
)
from skingim.errors import FormatError, SkingimError


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _cylinder(rings: int = 24, segs: int = 12, length: float = 3.0):
    """Tube along z: V (rings*segs,3), F (m,3)."""
    z = np.linspace(0.0, length, rings)
    t = np.linspace(0.0, 2 * np.pi, segs, endpoint=False)
    V = np.stack(np.broadcast_arrays(np.cos(t)[None, :], np.sin(t)[None, :], z[:, None]), axis=-1)
    V = V.reshape(-1, 3)
    F = []
    for r in range(rings - 1):
        for s in range(segs):
            a, b = r * segs + s, r * segs + (s + 1) % segs
            F += [[a, b, a + segs], [b, b + segs, a + segs]]
    return V, np.array(F, dtype=np.int64)


def _three_part_tube(frames: int = 12):
    """A tube in three rigid thirds: the middle bends at z=1, the top again at z=2, plus a drift."""
    V, F = _cylinder()
    part = np.digitize(V[:, 2], [1.0 + 1e-9, 2.0 + 1e-9])
    P = np.empty((frames, len(V), 3))
    for k in range(frames):
        a1, a2 = 0.6 * np.sin(0.5 * k), 0.8 * np.cos(0.3 * k)
        R1 = _rot(np.array([1.0, 0, 0]), a1)
        R2 = R1 @ _rot(np.array([0, 1.0, 0]), a2)
        j1, j2 = np.array([0, 0, 1.0]), np.array([0, 0, 2.0])
        X = V.copy()
        X[part >= 1] = (V[part >= 1] - j1) @ R1.T + j1
        top = part == 2
        # top third: rotate about joint 2, carried by the middle segment
        X[top] = (V[top] - j2) @ R2.T + (R1 @ (j2 - j1) + j1)
        P[k] = X + np.array([0.1 * k, 0.0, 0.05 * k])
    return P, F, part


def test_piecewise_rigid_tube_is_recovered():
    P, F, part = _three_part_tube()
    dec = decompose(P, F, DecomposeParams(bones=3, iterations=5, smoothness=0.0))
    assert dec.rmse_pct < 1e-6
    assert dec.kg_error < 1e-5
    assert dec.max_vertex_error_pct < 1e-5
    # every rigid third is driven by a single bone
    labels = np.argmax(dec.W, axis=1)
    for q in range(3):
        assert np.unique(labels[part == q]).size == 1
    np.testing.assert_allclose(dec.reconstruct(), P, atol=1e-7)


def test_weights_are_sparse_convex_and_rotations_proper():
    P, F, _ = _three_part_tube()
    dec = decompose(P, F, DecomposeParams(bones=6, iterations=4, max_influences=2))
    assert dec.W.shape == (P.shape[1], 6)
    assert dec.R.shape == (P.shape[0], 6, 3, 3) and dec.T.shape == (P.shape[0], 6, 3)
    assert dec.W.min() >= 0.0
    np.testing.assert_allclose(dec.W.sum(axis=1), 1.0, atol=1e-12)
    assert np.count_nonzero(dec.W, axis=1).max() <= 2
    RtR = np.einsum("kjba,kjbc->kjac", dec.R, dec.R)
    np.testing.assert_allclose(RtR, np.broadcast_to(np.eye(3), RtR.shape), atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(dec.R), 1.0, atol=1e-10)
    # the reported metrics are those of the returned skinning
    errs = decomposition_errors(P, lbs(dec.V, dec.W, dec.R, dec.T))
    assert errs["rmse_pct"] == pytest.approx(dec.rmse_pct, rel=1e-9, abs=1e-12)
    skel = dec.to_skeleton()
    assert skel.n_bones == 6 and skel.R is dec.R


def test_deterministic_for_a_seed(datasets):
    z = np.load(datasets / "elastic_cow" / "anim.npz")
    P, F = z["vertices"][:12], z["faces"]
    p = DecomposeParams(bones=6, iterations=3, seed=3)
    a, b = decompose(P, F, p), decompose(P, F, p)
    np.testing.assert_array_equal(a.W, b.W)
    np.testing.assert_array_equal(a.R, b.R)
    np.testing.assert_array_equal(a.T, b.T)


def test_elastic_cow_short_run(datasets):
    # elastic_cow: 20 frames, 10 bones, 5 iterations. Measured here: kg_error 1.832, rmse 0.427 %
    # (from 1.197 % after the initialization); the bounds leave ~15 % room. The error must
    # decrease monotonically (up to round-off).
    z = np.load(datasets / "elastic_cow" / "anim.npz")
    P, F = z["vertices"][:20], z["faces"]
    dec = decompose(P, F, DecomposeParams(bones=10, iterations=5))
    assert dec.kg_error < 2.15
    assert dec.rmse_pct < 0.5
    assert np.all(np.diff(dec.history[:-1]) <= 1e-9)
    assert dec.history[-2] < 0.75 * dec.history[0]


def test_rest_pose_and_bad_input():
    P, F, _ = _three_part_tube(frames=6)
    rest = P[3].copy()
    dec = decompose(P, F, DecomposeParams(bones=3, iterations=3, smoothness=0.0), rest=rest)
    np.testing.assert_array_equal(dec.V, rest)
    assert dec.rmse_pct < 1e-6
    with pytest.raises(SkingimError, match="rest pose"):
        decompose(P, F, DecomposeParams(bones=2), rest=rest[:-1])
    with pytest.raises(SkingimError, match="bones"):
        decompose(P, F, DecomposeParams(bones=0))
    with pytest.raises(SkingimError, match=r"\(k,n,3\)"):
        decompose(P[0], F)
    bad = P.copy()
    bad[1, 4, 0] = np.nan
    with pytest.raises(SkingimError, match="NaN"):
        decompose(bad, F)


def test_skeleton_json_round_trip_and_malformed(tmp_path):
    P, F, _ = _three_part_tube(frames=5)
    dec = decompose(P, F, DecomposeParams(bones=4, iterations=2))
    path = tmp_path / "skel.json"
    write_skeleton_json(path, dec.to_skeleton())
    skel = read_skeleton_json(path)
    np.testing.assert_array_equal(skel.W, dec.W)
    np.testing.assert_array_equal(skel.R, dec.R)
    np.testing.assert_array_equal(skel.T, dec.T)
    data = json.loads(path.read_text())
    assert data["schema"] == "skingim.skeleton" and data["version"] == 1
    assert all(len(row) <= 4 for row in data["weights"])
    with pytest.raises(FormatError, match="version"):
        skeleton_from_json_dict({**data, "version": 99})
    with pytest.raises(FormatError, match="schema"):
        skeleton_from_json_dict({**data, "schema": "other"})
    with pytest.raises(FormatError, match="weight rows"):
        skeleton_from_json_dict({**data, "weights": data["weights"][:-1]})
    with pytest.raises(FormatError):
        skeleton_from_json_dict({k: v for k, v in data.items() if k != "R"})
    (tmp_path / "trunc.json").write_text(path.read_text()[:100])
    with pytest.raises(FormatError, match="not JSON"):
        read_skeleton_json(tmp_path / "trunc.json")


def test_cli_json(tmp_path, capsys):
    from skingim.cli import main

    P, F, _ = _three_part_tube(frames=6)
    src = tmp_path / "anim.npz"
    np.savez(src, vertices=P.astype(np.float32), faces=F.astype(np.int32), fps=np.float64(30))
    out = tmp_path / "skel.json"
    rc = main(["decompose", str(src), "--bones", "3", "--iterations", "3", "-o", str(out), "--json",
               "--no-progress", "--smoothness", "0"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("bones", "iterations", "seconds", "rmse_pct", "kg_error", "max_vertex_error_pct", "params"):
        assert key in res
    assert res["bones"] == 3 and res["params"]["max_influences"] == 4 and res["params"]["seed"] == 0
    assert res["params"]["smoothness"] == 0.0
    assert res["rmse_pct"] < 1e-3  # float32 input
    assert read_skeleton_json(out).W.shape == (P.shape[1], 3)
    rc = main(["decompose", str(src), "--bones", "0", "-o", str(out)])
    assert rc == 2
    assert "bones" in capsys.readouterr().err


def test_more_bones_than_rigid_parts_terminates():
    # 3 rigid parts, 12 bones: splits of a rigid part are undone by the reassignment; the
    # initialization must stop (it once looped forever) and the fit stays exact.
    P, F, _ = _three_part_tube(frames=8)
    dec = decompose(P, F, DecomposeParams(bones=12, iterations=3, smoothness=0.0))
    assert dec.W.shape[1] == 12
    assert dec.rmse_pct < 1e-6


def test_transforms_of_unfitted_frames_follow_the_weights(datasets):
    """A long animation: weights from every 4th frame, then every frame's transforms for them
    (fit_transforms). The frames left out of the decomposition come out about as well as the
    fitted ones, and better than their nearest fitted frame's transforms."""
    from skingim.decompose import fit_transforms

    with np.load(datasets / "elastic_cow" / "anim.npz") as z:
        P = z["vertices"][:48].astype(np.float64)
        F = z["faces"]
    sub = np.arange(0, 48, 4)
    dec = decompose(P[sub], F, DecomposeParams(bones=12, iterations=6))
    near = sub[np.minimum(np.rint(np.arange(48) / 4).astype(int), len(sub) - 1)]
    j = np.searchsorted(sub, near)
    R, T = fit_transforms(P, dec.V, dec.W, dec.R[j], dec.T[j])
    rms = decomposition_errors(P, lbs(dec.V, dec.W, R, T))["rmse_pct"]
    rms_near = decomposition_errors(P, lbs(dec.V, dec.W, dec.R[j], dec.T[j]))["rmse_pct"]
    out = np.setdiff1d(np.arange(48), sub)
    rms_out = decomposition_errors(P[out], lbs(dec.V, dec.W, R[out], T[out]))["rmse_pct"]
    # measured (rmse, % of the diagonal): 0.345 over all 48 frames, 0.352 on the 36 left out,
    # 0.331 on the 12 fitted; the nearest fitted frame's transforms give 2.87
    assert rms_out < 1.2 * dec.rmse_pct
    assert rms < 0.5 * rms_near
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)


def test_sampled_fit_matches_full_fit_on_a_skinned_snake():
    """A mesh above max_fit_vertices is fitted on a vertex sample and then on every vertex: on a
    skinned snake (ground-truth LBS with 6 bones plus a small wobble) its error stays within 15 %
    of the full fit's, and every vertex gets convex weights."""
    from datasets_scripts.synthetic import snake

    d = snake(n_vertices=3000, frames=20, bones=6)
    P, F = d["vertices"].astype(np.float64), d["faces"]
    base = DecomposeParams(bones=6, iterations=6)
    full = decompose(P, F, base)
    samp = decompose(P, F, DecomposeParams(bones=6, iterations=6, max_fit_vertices=600))
    assert samp.W.shape == (P.shape[1], 6)
    np.testing.assert_allclose(samp.W.sum(axis=1), 1.0, atol=1e-9)
    assert samp.W.min() >= 0 and (samp.W > 0).sum(axis=1).max() <= base.max_influences
    assert samp.rmse_pct <= 1.15 * full.rmse_pct
    assert samp.iterations > base.full_iterations
    # below the limit the sampled path is not taken: identical to max_fit_vertices=0
    same = decompose(P, F, DecomposeParams(bones=6, iterations=6, max_fit_vertices=0))
    np.testing.assert_array_equal(same.W, full.W)
    np.testing.assert_array_equal(same.R, full.R)
    with pytest.raises(SkingimError):
        decompose(P, F, DecomposeParams(bones=6, max_fit_vertices=5))
