"""PCA baseline (evaluation/baselines/pca.py): round trip from the bytes alone, the quantization
bound on closed-form data and on a real clip, monotone error in the components, rate accounting."""

from __future__ import annotations

import numpy as np
import pytest

from evaluation.baselines.pca import connectivity, decode, encode, pca_sweep


def grid_mesh(m: int = 16):
    """A triangulated m x m grid in the plane z = 0 (vertices (m*m, 3), faces (2 (m-1)^2, 3))."""
    u, v = np.meshgrid(np.linspace(0, 1, m), np.linspace(0, 1, m), indexing="ij")
    V = np.stack([u.ravel(), v.ravel(), np.zeros(m * m)], axis=1)
    i = np.arange(m - 1)[:, None] * m + np.arange(m - 1)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + m, i.ravel() + m + 1
    return V, np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])


def low_rank_animation(c: int, k: int = 20, m: int = 16, seed: int = 0):
    """Frames mean + sum_j a_j(f) S_j + t_f: rank c after centering (plus the mean shape)."""
    rng = np.random.default_rng(seed)
    V, F = grid_mesh(m)
    X = V[:, 0:1] * 2 * np.pi
    Y = V[:, 1:2] * 2 * np.pi
    shapes = [np.concatenate([0.05 * np.sin((j + 1) * X), 0.05 * np.cos((j + 1) * Y),
                              0.1 * np.sin((j + 1) * (X + Y))], axis=1) for j in range(c)]
    A = rng.normal(size=(k, c))
    P = V[None] + np.einsum("fj,jni->fni", A, np.stack(shapes))
    P += rng.normal(size=(k, 1, 3)) * 0.5  # translations (removed by the centering)
    return P, F


def _decoded_in_input_order(r, P, F):
    Y, _ = decode(r["data"])
    _, order, _ = connectivity(P[0], F)
    out = np.empty_like(Y)
    out[:, order] = Y
    return out


@pytest.mark.parametrize("layout", ["shape", "trajectory"])
def test_exact_rank_round_trip_within_bound(layout):
    c = 4
    P, F = low_rank_animation(c)
    # rank: the mean and c shapes; a trajectory basis needs them per axis, 3 (c + 1)
    comps = c if layout == "shape" else 3 * (c + 1)
    r = encode(P, F, comps, 12, layout, "center")
    Y = _decoded_in_input_order(r, P, F)
    np.testing.assert_array_equal(Y, r["decoded"])  # the decoder needs nothing but the bytes
    err = np.abs(Y - P).max()
    side = float(np.ptp((P - P.mean(axis=1, keepdims=True)).reshape(-1, 3), axis=0).max())
    delta = side / (2**12 - 1)
    # exact rank: only quantization remains, within half a step per basis vector (module docstring)
    assert err <= r["bound"] + 1e-12
    assert r["bound"] <= 0.5 * np.sqrt(comps + 1) * delta + 1e-4 * side
    assert err > 0.01 * delta  # it is quantized


def test_rigid_alignment_is_exact_for_a_rigid_motion():
    from scipy.spatial.transform import Rotation

    V, F = grid_mesh(12)
    V = V + np.array([0.0, 0.0, 0.3]) * V[:, :1] ** 2
    k = 10
    R = Rotation.from_rotvec(np.linspace(0, 1.2, k)[:, None] * np.array([0.3, 1.0, 0.2])).as_matrix()
    P = np.einsum("fij,nj->fni", R, V) + np.linspace(0, 1, k)[:, None, None]
    r = encode(P, F, 1, 12, "shape", "rigid")
    Y = _decoded_in_input_order(r, P, F)
    np.testing.assert_array_equal(Y, r["decoded"])
    side = float(np.ptp(V - V.mean(axis=0), axis=0).max())
    # one mean shape is exact after alignment: what remains is the 12-bit grid and 16-bit rotations
    assert np.abs(Y - P).max() < 4 * side / (2**12 - 1)
    c = encode(P, F, 1, 12, "shape", "center")  # without the rotations one shape cannot follow
    assert np.abs(c["decoded"] - P).max() > 20 * np.abs(Y - P).max()


def test_rate_accounting_adds_up():
    P, F = low_rank_animation(3, k=12)
    r = encode(P, F, 3, 10, "shape", "rigid")
    assert r["total_bytes"] == len(r["data"]) == sum(r["parts"].values())
    from evaluation.baselines.draco import draco_encode_frame

    assert r["parts"]["faces"] == len(draco_encode_frame(P[0], F, 1, 10))  # faces coded once


@pytest.fixture(scope="module")
def chicken(datasets):
    z = np.load(datasets / "chicken_crossing" / "anim.npz")
    return z["vertices"][:24].astype(np.float64), z["faces"].astype(np.int64)


def test_real_clip_round_trip_monotone_and_bounded(chicken):
    """chicken_crossing, 24 frames (it has a vertex no face uses: coded too)."""
    P, F = chicken
    rows = list(pca_sweep(P, F, components=(2, 4, 8, 16), bits=(12,), layouts=("shape",)))
    diag = np.linalg.norm(np.ptp(P, axis=1), axis=-1)  # per frame
    errs = []
    for r in rows:
        e = np.linalg.norm(r["decoded"] - P, axis=-1).max(axis=1) / diag * 100
        errs.append(e.max())
        assert np.abs(r["decoded"] - P).max() <= r["bound"] + 1e-9
    assert all(a > b for a, b in zip(errs, errs[1:], strict=False)), errs
    assert errs[-1] < 0.25 * errs[0]
    r = encode(P, F, 8, 12, "shape", "rigid")
    np.testing.assert_array_equal(_decoded_in_input_order(r, P, F), r["decoded"])
    assert r["total_bytes"] == len(r["data"])
