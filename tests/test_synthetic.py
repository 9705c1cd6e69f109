"""Synthetic generators: closed outward meshes of the requested size, exact skinning ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.topology import mesh_topology

from datasets_scripts import synthetic as S


def assert_closed_oriented(V, F):
    topo = mesh_topology(V, F)
    assert topo["boundary_edges"] == 0 and topo["nonmanifold_edges"] == 0
    assert topo["components"] == 1 and topo["euler"] == 2
    # Consistent orientation: every directed edge occurs exactly once (its twin runs the other way).
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    assert len(np.unique(half, axis=0)) == len(half)


def test_capped_cylinder_volume_closed_form():
    a, rings, r, L = 24, 10, 0.5, 3.0
    V, F = S.capped_cylinder(r, L, a, rings)
    assert V.shape == (a * rings + 2, 3) and F.shape == (2 * a * rings, 3)
    assert_closed_oriented(V, F)
    # Prism over a regular a-gon: area (a/2) r^2 sin(2 pi / a); positive = outward normals.
    np.testing.assert_allclose(S.signed_volume(V, F), 0.5 * a * r**2 * np.sin(2 * np.pi / a) * L, rtol=1e-12)


def check_ground_truth(d):
    P, F, W, R, T = d["vertices"], d["faces"], d["weights"], d["rotations"], d["translations"]
    k, n, _ = P.shape
    assert P.dtype == np.float32 and F.dtype == np.int32 and d["fps"] == 30.0
    assert W.shape[0] == n and R.shape == (k, W.shape[1], 3, 3) and T.shape == (k, W.shape[1], 3)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    assert W.min() >= 0.0
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    lbs = S.linear_blend_skinning(d["rest_vertices"], W, R, T)
    np.testing.assert_allclose(d["skinned"], lbs, atol=1e-5)  # float32 storage
    for f in (0, k - 1):
        assert_closed_oriented(P[f].astype(np.float64), F.astype(np.int64))
        assert S.signed_volume(P[f], F) > 0


def test_snake_size_wobble_and_ground_truth():
    d = S.snake(9000, frames=8)
    k, n, _ = d["vertices"].shape
    assert k == 8 and abs(n - 9000) <= 0.01 * 9000
    check_ground_truth(d)
    rest = d["rest_vertices"]
    diag = np.linalg.norm(rest.max(0) - rest.min(0))
    wob = np.linalg.norm(d["vertices"] - d["skinned"], axis=-1).max() / diag
    assert 0.002 <= wob <= 0.005  # the non-skeletal part: 0.3 % of the diagonal by default
    # Skinning cannot express the wobble: the travelling bump changes each frame's volume slightly,
    # while rigid bone motion alone keeps frame 0 of the skinned mesh near the rest volume.
    v_rest = S.signed_volume(rest, d["faces"])
    assert abs(S.signed_volume(d["skinned"][0], d["faces"]) / v_rest - 1) < 0.02


def test_twisting_cylinder_candy_wrapper():
    d = S.twisting_cylinder(2000, frames=11, max_twist_deg=150.0)
    check_ground_truth(d)
    rest, P = d["rest_vertices"], d["vertices"].astype(np.float64)
    top = np.isclose(rest[:, 2], rest[:, 2].max())
    a = np.deg2rad(150.0)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(P[-1][top], rest[top] @ Rz.T, atol=1e-5)
    # Linear blending of a twist by a with top weight w shrinks radius r to
    # r |(1 - w) + w exp(i a)| = r sqrt((1 - w)^2 + w^2 + 2 w (1 - w) cos a) (0.26 r at w = 1/2).
    w = d["weights"][:, 1]
    ring = np.linalg.norm(rest[:, :2], axis=1) > 0.4
    expect = 0.5 * np.sqrt((1 - w) ** 2 + w**2 + 2 * w * (1 - w) * np.cos(a))
    np.testing.assert_allclose(np.linalg.norm(P[-1][ring, :2], axis=1), expect[ring], rtol=1e-5)
    assert expect[ring].min() < 0.2
    vol = [S.signed_volume(p, d["faces"]) for p in P]
    assert vol[-1] < 0.9 * vol[0]


def test_two_bone_cylinder_bend():
    d = S.two_bone_cylinder(2000, frames=11, max_bend_deg=90.0)
    check_ground_truth(d)
    rest, P = d["rest_vertices"], d["vertices"].astype(np.float64)
    top_centre = len(rest) - 1  # capped_cylinder puts the top cap centre last
    np.testing.assert_allclose(P[-1][top_centre], [0.0, -2.0, 2.0], atol=1e-5)


def test_script_writes_npz(tmp_path):
    out = tmp_path / "tw.npz"
    assert S.main(["twisting_cylinder", "-o", str(out), "--frames", "3", "--vertices", "500"]) == 0
    z = np.load(out)
    assert z["vertices"].shape[0] == 3 and z["faces"].dtype == np.int32


@pytest.mark.parametrize("gen", [S.snake, S.twisting_cylinder, S.two_bone_cylinder])
def test_requested_sizes(gen):
    d = gen(3000, frames=4)
    assert abs(d["vertices"].shape[1] - 3000) <= 40


# The dataset scripts (datasets_scripts/): offline checks only, never the internet.


def test_check_shared_passes(datasets):
    from datasets_scripts import check_shared

    problems, warnings = check_shared.check(datasets)
    assert problems == []
    assert check_shared.main(["--root", str(datasets), "--quick"]) == 0


def test_cow_ground_truth_reproduces_poses(datasets):
    from datasets_scripts import cow_gt_skeleton

    d = cow_gt_skeleton.load(datasets / "cow_gt_skeleton")
    assert d["poses"].shape == (7, 11666, 3) and d["weights"].shape == (11666, 15)
    np.testing.assert_allclose(d["weights"].sum(axis=1), 1.0, atol=1e-9)
    lbs = S.linear_blend_skinning(d["rest"], d["weights"], d["rotations"], d["translations"])
    diag = np.linalg.norm(d["rest"].max(0) - d["rest"].min(0))
    # OBJ print precision: within 0.01 % of the diagonal (measured 0.003 %).
    assert np.abs(lbs - d["poses"]).max() < 1e-4 * diag


def test_dembones_triangulation_matches_shared(datasets):
    from datasets_scripts.dembones_bone import quads_to_triangles

    with np.load(datasets / "dembones_bone" / "anim.npz") as z:
        np.testing.assert_array_equal(quads_to_triangles(z["quads"]), z["faces"])
