"""Skinning kernels, quaternions, ORCS centers and skeleton importers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.errors import FormatError, SkingimError
from skingim.skinning import (
    closest_rotation,
    dqs,
    lbs,
    orcs,
    orcs_centers,
    prune_weights,
    quat_from_matrix,
    quat_multiply,
    quat_to_matrix,
    skin_sparse,
    sparse_to_dense,
)
from skingim.skinning.skeleton_io import (
    load_libigl_skeleton,
    read_dmat,
    read_tgf,
    skeleton_from_dict,
    skeleton_to_dict,
)


def rot_z(angle):
    """(...,3,3) rotations about +z."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def random_rotations(rng, shape):
    q = rng.normal(size=shape + (4,))
    return quat_to_matrix(q)


def capped_cylinder(radius=0.5, length=4.0, n_around=32, n_rings=41):
    """Closed, outward-oriented cylinder along z in [0, length]: V (n,3), F (m,3)."""
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(0, length, n_rings)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    V = np.concatenate(
        [np.column_stack([np.tile(ring, (n_rings, 1)), np.repeat(z, n_around)]), [[0, 0, 0], [0, 0, length]]]
    )
    r, c = np.meshgrid(np.arange(n_rings - 1), np.arange(n_around), indexing="ij")
    v00 = (r * n_around + c).ravel()
    v01 = (r * n_around + (c + 1) % n_around).ravel()
    v10, v11 = v00 + n_around, v01 + n_around
    side = np.concatenate([np.column_stack([v00, v01, v11]), np.column_stack([v00, v11, v10])])
    bottom_c, top_c = len(V) - 2, len(V) - 1
    cc = np.arange(n_around)
    bottom = np.column_stack([np.full(n_around, bottom_c), (cc + 1) % n_around, cc])
    top_ring = (n_rings - 1) * n_around
    top = np.column_stack([np.full(n_around, top_c), top_ring + cc, top_ring + (cc + 1) % n_around])
    F = np.concatenate([side, bottom, top]).astype(np.int64)
    return V, F


def signed_volume(V, F):
    X = V[F]
    return float(np.einsum("ij,ij->i", X[:, 0], np.cross(X[:, 1], X[:, 2])).sum() / 6.0)


def two_bone_weights(z, mid=2.0, blend=0.8):
    """(n,2) smoothstep blend between a bottom and a top bone around z = mid."""
    s = np.clip((z - (mid - blend)) / (2 * blend), 0.0, 1.0)
    top = s * s * (3 - 2 * s)
    return np.column_stack([1 - top, top])


# ---------------------------------------------------------------- quaternions


def test_quaternion_matrix_round_trip_including_half_turns():
    rng = np.random.default_rng(1)
    R = random_rotations(rng, (500,))
    axes = np.eye(3)[[0, 1, 2]] + 0.0
    half = np.stack(
        [2 * np.outer(u, u) - np.eye(3) for u in np.concatenate([axes, [[1, 1, 0]] / np.sqrt(2)])]
    )
    R = np.concatenate([R, half, np.eye(3)[None]])
    q = quat_from_matrix(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-13)
    assert np.all(q[:, 0] >= 0)


def test_quaternion_product_is_matrix_product():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(2, 100, 4))
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-13
    )


def test_closest_rotation_recovers_rotation_of_stretch_and_fixes_reflections():
    rng = np.random.default_rng(3)
    R = random_rotations(rng, (20,))
    S = np.stack([np.diag(d) for d in rng.uniform(0.5, 2.0, size=(20, 3))])
    np.testing.assert_allclose(closest_rotation(R @ S), R, atol=1e-12)
    Q = closest_rotation(np.diag([1.0, 1.0, -1.0]))
    assert np.linalg.det(Q) == pytest.approx(1.0, abs=1e-14)


# ---------------------------------------------------------------- kernels


@pytest.fixture(scope="module")
def cylinder():
    V, F = capped_cylinder()
    W = two_bone_weights(V[:, 2])
    return V, F, W


def test_rigid_motion_is_reproduced_by_every_method(cylinder):
    V, F, W = cylinder
    rng = np.random.default_rng(4)
    rng_w = rng.random((len(V), 5)) ** 3
    W5 = rng_w / rng_w.sum(axis=1, keepdims=True)
    k = 4
    Rk = random_rotations(rng, (k,))
    Rk[0] = rot_z(np.pi)  # a half turn, where quaternion signs are fragile
    Tk = rng.normal(size=(k, 3)) * 3
    R = np.repeat(Rk[:, None], 5, axis=1)
    T = np.repeat(Tk[:, None], 5, axis=1)
    expected = np.einsum("kab,ib->kia", Rk, V) + Tk[:, None]
    C = orcs_centers(V, F, W5)
    idx, w = prune_weights(W5, 4)
    for name, P in [
        ("lbs", lbs(V, W5, R, T)),
        ("dqs", dqs(V, W5, R, T)),
        ("orcs", orcs(V, W5, R, T, C)),
        ("lbs sparse", skin_sparse(V, idx, w, R, T, "lbs")),
        ("dqs sparse", skin_sparse(V, idx, w, R, T, "dqs")),
        ("orcs sparse", skin_sparse(V, idx, w, R, T, "orcs", C)),
    ]:
        np.testing.assert_allclose(P, expected, atol=1e-9, err_msg=name)


def test_sparse_kernels_match_dense_ones():
    rng = np.random.default_rng(5)
    n, b, k = 300, 9, 3
    V = rng.normal(size=(n, 3))
    idx, w = prune_weights(rng.random((n, b)) ** 4, 4)
    W = sparse_to_dense(idx, w, b)
    R = random_rotations(rng, (k, b))
    T = rng.normal(size=(k, b, 3))
    C = V + 0.1 * rng.normal(size=(n, 3))
    np.testing.assert_allclose(skin_sparse(V, idx, w, R, T, "lbs"), lbs(V, W, R, T), atol=1e-12)
    np.testing.assert_allclose(skin_sparse(V, idx, w, R, T, "dqs"), dqs(V, W, R, T), atol=1e-12)
    np.testing.assert_allclose(skin_sparse(V, idx, w, R, T, "orcs", C), orcs(V, W, R, T, C), atol=1e-12)


def naive_skin(V, W, R, T, method, C=None):
    """Per-vertex loop reference of LBS, DQS (Kavan 2007) and ORCS (Le & Hodgins 2016)."""
    from skingim.skinning.quaternion import dual_quaternions, quat_conjugate

    k, b = R.shape[:2]
    Q0, Qe = dual_quaternions(R, T)
    P = np.zeros((k, len(V), 3))
    for f in range(k):
        for i, v in enumerate(V):
            d = np.argmax(W[i])
            b0, be, m, t = np.zeros(4), np.zeros(4), np.zeros((3, 3)), np.zeros(3)
            for j in range(b):
                s = 1.0 if Q0[f, j] @ Q0[f, d] >= 0 else -1.0
                b0 += W[i, j] * s * Q0[f, j]
                be += W[i, j] * s * Qe[f, j]
                m += W[i, j] * R[f, j]
                t += W[i, j] * T[f, j]
            if method == "lbs":
                P[f, i] = m @ v + t
            elif method == "dqs":
                nb = np.linalg.norm(b0)
                trans = 2 * quat_multiply(be / nb, quat_conjugate(b0 / nb))[1:]
                P[f, i] = quat_to_matrix(b0) @ v + trans
            else:
                P[f, i] = quat_to_matrix(b0) @ (v - C[i]) + m @ C[i] + t
    return P


def test_kernels_match_a_per_vertex_loop_reference():
    rng = np.random.default_rng(7)
    n, b, k = 60, 5, 3
    V = rng.normal(size=(n, 3))
    W = rng.random((n, b)) ** 2
    W[W < 0.2] = 0.0
    W[np.arange(n), rng.integers(0, b, n)] += 0.1
    W /= W.sum(axis=1, keepdims=True)
    R = random_rotations(rng, (k, b))  # arbitrary rotations: many antipodal pairs
    T = rng.normal(size=(k, b, 3))
    C = V + 0.3 * rng.normal(size=(n, 3))
    np.testing.assert_allclose(lbs(V, W, R, T), naive_skin(V, W, R, T, "lbs"), atol=1e-12)
    np.testing.assert_allclose(dqs(V, W, R, T), naive_skin(V, W, R, T, "dqs"), atol=1e-12)
    np.testing.assert_allclose(orcs(V, W, R, T, C), naive_skin(V, W, R, T, "orcs", C), atol=1e-12)


def test_dqs_antipodality_takes_the_short_way():
    # Bones at +170 and -170 degrees about z: the halfway blend is the 180-degree turn, not identity.
    V = np.array([[1.0, 0.0, 0.0]])
    W = np.array([[0.5, 0.5]])
    R = rot_z(np.deg2rad([[170.0, -170.0]]))
    T = np.zeros((1, 2, 3))
    np.testing.assert_allclose(dqs(V, W, R, T)[0, 0], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(orcs(V, W, R, T, np.zeros((1, 3)))[0, 0], [-1.0, 0.0, 0.0], atol=1e-12)


def test_prune_weights_keeps_largest_and_renormalizes():
    W = np.array([[0.1, 0.4, 0.05, 0.3, 0.15], [0.0, 0.0, 1.0, 0.0, 0.0]])
    idx, w = prune_weights(W, 3)
    np.testing.assert_array_equal(idx[0], [1, 3, 4])
    np.testing.assert_allclose(w[0], np.array([0.4, 0.3, 0.15]) / 0.85, rtol=1e-15)
    assert idx[1, 0] == 2 and w[1, 0] == 1.0 and np.all(w[1, 1:] == 0)
    idx2, w2 = prune_weights(np.array([[0.25, 0.75]]), 4)  # fewer bones than slots: zero padding
    np.testing.assert_array_equal(idx2, [[1, 0, 0, 0]])
    np.testing.assert_allclose(w2, [[0.75, 0.25, 0, 0]])


def test_kernels_reject_bad_shapes():
    V = np.zeros((4, 3))
    with pytest.raises(SkingimError):
        lbs(V, np.ones((4, 2)) / 2, np.zeros((1, 3, 3, 3)), np.zeros((1, 3, 3)))
    with pytest.raises(SkingimError):
        skin_sparse(V, np.full((4, 4), 7), np.ones((4, 4)) / 4, np.zeros((1, 3, 3, 3)), np.zeros((1, 3, 3)))
    with pytest.raises(SkingimError):
        skin_sparse(
            V, np.zeros((4, 4), int), np.ones((4, 4)) / 4, np.zeros((1, 3, 3, 3)), np.zeros((1, 3, 3)), "orcs"
        )


def test_twist_keeps_volume_with_dqs_and_orcs_but_not_lbs(cylinder):
    V, F, W = cylinder
    vol0 = signed_volume(V, F)
    assert vol0 > 0
    angle = np.deg2rad(150.0)
    R = np.stack([np.eye(3), rot_z(angle)])[None]  # bone 1 twists about the cylinder axis
    T = np.zeros((1, 2, 3))
    C = orcs_centers(V, F, W)
    ratio = {
        "lbs": signed_volume(lbs(V, W, R, T)[0], F) / vol0,
        "dqs": signed_volume(dqs(V, W, R, T)[0], F) / vol0,
        "orcs": signed_volume(orcs(V, W, R, T, C)[0], F) / vol0,
    }
    assert abs(ratio["dqs"] - 1) < 0.05, ratio
    assert abs(ratio["orcs"] - 1) < 0.05, ratio
    assert 1 - ratio["lbs"] > 0.10, ratio  # the candy-wrapper collapse (measured about 18 %)


def test_orcs_centers_match_brute_force_sum():
    rng = np.random.default_rng(8)
    V, F = capped_cylinder(n_around=8, n_rings=6)
    W = rng.random((len(V), 4)) ** 2
    W[W < 0.15] = 0.0
    W[np.arange(len(V)), rng.integers(0, 4, len(V))] += 0.2
    W[:3] = [1.0, 0, 0, 0]  # single influence: fallback to the vertex
    W /= W.sum(axis=1, keepdims=True)
    sigma = 0.1
    X = V[F]
    area = 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)
    Wt = W[F].mean(axis=1)
    sim = np.zeros((len(V), len(F)))
    for j in range(4):
        for k in range(4):
            if j != k:
                d = np.outer(W[:, j], Wt[:, k]) - np.outer(W[:, k], Wt[:, j])
                sim += np.outer(W[:, j] * W[:, k], Wt[:, j] * Wt[:, k]) * np.exp(-(d**2) / sigma**2)
    den = sim @ area
    expected = np.where(den[:, None] > 0, (sim * area) @ X.mean(axis=1) / np.maximum(den, 1e-300)[:, None], V)
    C = orcs_centers(V, F, W, sigma=sigma, weight_threshold=0.0)
    np.testing.assert_allclose(C, expected, atol=1e-12)
    np.testing.assert_array_equal(C[:3], V[:3])
    idx, w = prune_weights(W, 4)
    np.testing.assert_allclose(orcs_centers(V, F, (idx, w), sigma=sigma, weight_threshold=0.0), C, atol=1e-12)


def test_orcs_centers_of_two_bone_cylinder_lie_on_axis(cylinder):
    V, F, W = cylinder
    C = orcs_centers(V, F, W)
    blended = W.min(axis=1) > 0.01
    assert blended.sum() > 300
    dist = np.linalg.norm(C[blended, :2], axis=1)
    assert dist.max() < 0.02 * 0.5, dist.max()  # under 2 % of the radius
    # Single-influence vertices fall back to themselves.
    single = W.max(axis=1) == 1.0
    np.testing.assert_array_equal(C[single], V[single])
    # Blended centers stay inside the blend region along the axis.
    assert np.all(np.abs(C[blended, 2] - 2.0) < 0.8 + 1e-9)


# ---------------------------------------------------------------- skeleton files


@pytest.fixture(scope="module")
def cow(datasets):
    from skingim.io.obj import read_obj

    d = datasets / "cow_gt_skeleton"
    V, _ = read_obj(d / "cow.obj")
    tmats = [d / "poses" / f"cow-{i}.Tmat" for i in range(1, 8)]
    poses = np.stack([read_obj(d / "poses" / f"cow-{i}.obj")[0] for i in range(1, 8)])
    return d, V, tmats, poses


def test_cow_tgf_and_dmat(cow):
    d, V, _, _ = cow
    C, BE = read_tgf(d / "cow.tgf")
    assert C.shape == (16, 3) and BE.shape == (15, 2)
    np.testing.assert_array_equal(BE[:3], [[0, 1], [1, 2], [0, 3]])
    W = read_dmat(d / "cow.DMAT")
    assert W.shape == (len(V), 15)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # Column-major: the file's third value is W[1,0].
    with open(d / "cow.DMAT") as fh:
        tok = fh.read().split()
    assert W[1, 0] == float(tok[3]) and W[0, 1] == float(tok[2 + len(V)])


@pytest.mark.parametrize("exact", [True, False])
def test_cow_lbs_reproduces_ground_truth_poses(cow, exact):
    d, V, tmats, poses = cow
    skel = load_libigl_skeleton(d / "cow.tgf", d / "cow.DMAT", tmats, exact=exact)
    assert skel.R.shape == (7, 15, 3, 3) and skel.parents[1] == 0 and skel.parents[0] == -1
    if not exact:
        np.testing.assert_allclose(
            np.swapaxes(skel.R, -1, -2) @ skel.R, np.broadcast_to(np.eye(3), skel.R.shape), atol=1e-12
        )
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    err = np.linalg.norm(lbs(V, skel.W, skel.R, skel.T) - poses, axis=2).max(axis=1) / diag
    assert err.max() < 1e-3, err  # measured 7.6e-5 (the OBJ files print 4-5 significant digits)


def test_skeleton_dict_round_trip_is_exact(cow):
    d, _, tmats, _ = cow
    skel = load_libigl_skeleton(d / "cow.tgf", d / "cow.DMAT", tmats[:2])
    back = skeleton_from_dict(json.loads(json.dumps(skeleton_to_dict(skel))))
    for name in ("R", "T", "W", "parents", "rest"):
        np.testing.assert_array_equal(getattr(back, name), getattr(skel, name), err_msg=name)
    assert back.names == skel.names


def test_skeleton_dict_rejects_malformed():
    rng = np.random.default_rng(6)
    from skingim.animation import Skeleton

    skel = Skeleton(R=random_rotations(rng, (2, 3)), T=np.zeros((2, 3, 3)), W=np.full((5, 3), 1 / 3))
    good = skeleton_to_dict(skel)
    assert skeleton_from_dict(good).parents is None
    for bad in [
        {**good, "version": 99},
        {**good, "schema": "other"},
        {**good, "R": good["R"][:-1]},
        {**good, "weights": [[[7, 1.0]]] * 5},  # bone 7 of 3
        {**good, "weights": [[[-1, 1.0]]] * 5},
        {**good, "weights": good["weights"][:-1]},
        {k: v for k, v in good.items() if k != "T"},
    ]:
        with pytest.raises(FormatError):
            skeleton_from_dict(bad)


def test_dmat_binary_and_truncated(tmp_path):
    M = np.arange(6, dtype=np.float64).reshape(3, 2)
    p = tmp_path / "m.dmat"
    p.write_bytes(b"0 0\n2 3\n" + M.T.astype("<f8").tobytes())
    np.testing.assert_array_equal(read_dmat(p), M)
    p.write_bytes(b"2 3\n0 1 2 3 4\n")
    with pytest.raises(FormatError):
        read_dmat(p)
