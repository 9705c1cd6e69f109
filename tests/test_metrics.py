"""Metrics: closed forms (cube translation, tiny KG example, PLY size) and the Draco baseline bound."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from skingim import metrics as M

REPO_ROOT = Path(__file__).resolve().parent.parent


def unit_cube() -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
    # Outward-oriented triangles of the 6 faces (vertex index = 4x + 2y + z).
    F = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = 0, x = 1
         [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = 0, y = 1
         [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],  # z = 0, z = 1
        dtype=np.int64,
    )
    return V, F


def test_cube_is_closed_and_outward():
    from datasets_scripts.synthetic import signed_volume

    V, F = unit_cube()
    assert signed_volume(V, F) == pytest.approx(1.0, abs=1e-12)


def test_hausdorff_self_is_zero():
    V, F = unit_cube()
    r = M.hausdorff(V, F, V, F, samples=20000)
    # identical meshes: zero up to the float rounding of the sample positions
    assert r["max_pct"] < 1e-4 and r["mean_pct"] < 1e-6 and r["rms_pct"] < 1e-5
    assert r["diag"] == pytest.approx(np.sqrt(3.0), rel=1e-12)


@pytest.mark.parametrize("d", [0.05, 0.2])
def test_hausdorff_translated_cube_closed_form(d):
    # Every point of the face x=0 is exactly d from the translated cube, and no point is farther, so
    # the symmetric max is d; vertex samples hit the corners, where it is attained exactly.
    V, F = unit_cube()
    W = V + np.array([d, 0.0, 0.0])
    r = M.hausdorff(V, F, W, F, samples=20000)
    np.testing.assert_allclose(r["max_pct"], 100.0 * d / np.sqrt(3.0), rtol=1e-6)
    np.testing.assert_allclose(r["max_ref_to_test_pct"], r["max_test_to_ref_pct"], rtol=1e-6)
    # Mean: the face x=0 (1/6 of the area) is at d, the rest at most d.
    assert 100.0 * d / np.sqrt(3.0) / 6.0 * 0.9 < r["mean_pct"] < r["max_pct"]
    # A given diagonal replaces the reference's.
    r1 = M.hausdorff(V, F, W, F, samples=5000, diag=1.0)
    np.testing.assert_allclose(r1["max_pct"], 100.0 * d, rtol=1e-6)


def test_hausdorff_animation_per_frame_diag():
    V, F = unit_cube()
    P = np.stack([V, 2.0 * V])
    Q = P + np.array([0.1, 0.0, 0.0])
    calls = []
    r = M.hausdorff_animation(P, F, Q, F, progress=lambda a, b, m: calls.append((a, b)), samples=5000)
    np.testing.assert_allclose(r["max_pct"], [100 * 0.1 / np.sqrt(3), 100 * 0.1 / np.sqrt(12)], rtol=1e-6)
    np.testing.assert_allclose(r["avg_max_pct"], np.mean(r["max_pct"]), rtol=1e-12)
    assert calls == [(1, 2), (2, 2)]


def test_kg_and_sma_closed_form():
    # Two frames of two vertices, centroids (1,0,0) and (1,1,0): ||A - E(A)||^2 = 2 + 2 = 4.
    P = np.array([[[0, 0, 0], [2, 0, 0]], [[1, 0, 0], [1, 2, 0]]], dtype=np.float64)
    Q = P.copy()
    Q[1, 1, 0] += 0.1
    assert M.kg_error(P, P) == 0.0
    np.testing.assert_allclose(M.kg_error(P, Q), 100 * 0.1 / 2.0, rtol=1e-12)
    np.testing.assert_allclose(M.sma_distortion(P, Q), M.kg_error(P, Q), rtol=1e-12)
    # Temporal means (0.5,0,0) and (1.5,1,0): ||A - Abar||^2 = 0.5 + 2.5 = 3.
    np.testing.assert_allclose(M.sma_distortion(P, Q, mean="temporal"), 100 * 0.1 / np.sqrt(3.0), rtol=1e-12)
    # One vertex of two off by 0.1 in frame 1: RMS 0.1/sqrt(2), n * rms^2 = 0.01.
    np.testing.assert_allclose(
        M.hausdorff_distortion(P, [0.0, 0.1 / np.sqrt(2.0)], mean="temporal"),
        100 * 0.1 / np.sqrt(3.0),
        rtol=1e-12,
    )
    with pytest.raises(ValueError):
        M.sma_distortion(P[:1], Q[:1], mean="temporal")


def test_vertex_errors_and_rates():
    P = np.zeros((2, 3, 3))
    P[:, 1, 0] = 1.0  # bbox diagonal 1 in every frame
    Q = P.copy()
    Q[1, 2, 2] = 0.03
    np.testing.assert_allclose(M.max_vertex_error_pct(P, Q), 3.0, rtol=1e-12)
    np.testing.assert_allclose(M.mean_vertex_error_pct(P, Q), 3.0 / 6, rtol=1e-12)
    np.testing.assert_allclose(M.rmse_pct(P, Q), 3.0 / np.sqrt(6), rtol=1e-12)
    assert M.bpvf(1000, 100, 10) == 8.0
    assert M.compression_ratio(340_000, 1000) == 340.0
    assert M.stream_kBps(2000, 30) == 60.0


def write_binary_ply(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    face = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = F
    with open(path, "wb") as fh:
        fh.write(M.ply_frame_header(len(V), len(F)))
        fh.write(np.asarray(V, dtype="<f4").tobytes())
        fh.write(face.tobytes())


def test_ply_frame_bytes_matches_written_file(tmp_path):
    import pymeshlab

    V, F = unit_cube()
    path = tmp_path / "cube.ply"
    write_binary_ply(path, V, F)
    header = len(M.ply_frame_header(8, 12))
    assert path.stat().st_size == M.ply_frame_bytes(8, 12) == 12 * 8 + 13 * 12 + header
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))  # a real PLY: MeshLab reads the same arrays back
    np.testing.assert_array_equal(ms.current_mesh().vertex_matrix(), V)
    np.testing.assert_array_equal(ms.current_mesh().face_matrix(), F)
    # The paper's snake frame: 9179 vertices, about 18354 triangles, "340 kB".
    assert 340_000 < M.ply_frame_bytes(9179, 18354) < 350_000


@pytest.fixture(scope="module")
def horse(datasets):
    d = np.load(datasets / "horse_gallop" / "anim.npz")
    return d["vertices"][:2].astype(np.float64), d["faces"].astype(np.int64)


def test_draco_q10_within_quantization_bound(horse):
    from evaluation.baselines.draco import draco_animation, quantization_step

    P, F = horse
    r = draco_animation(P[:1], F, bits=10)
    step = quantization_step(P[0], 10)
    err = np.abs(r["decoded"][0] - P[0]).max()
    assert err <= 0.5 * step * (1 + 1e-5)
    assert err > 0.3 * step  # the bound is tight: quantization really happens
    # Draco's per-frame size is deterministic: 12004 bytes at q10, level 10 (DracoPy 2.2.0).
    assert abs(int(r["bytes_per_frame"][0]) - 12004) <= 120


def test_hausdorff_bounded_by_vertex_error(horse):
    # Same connectivity: a point of a reference triangle is within max vertex error of the point with
    # the same barycentric coordinates on the test triangle, so HD max <= vertex max.
    from evaluation.baselines.draco import draco_animation

    P, F = horse
    D = draco_animation(P[1:2], F, bits=8)["decoded"][0]
    r = M.hausdorff(P[1], F, D, F)
    vmax = M.max_vertex_error_pct(P[1:2], D[None])
    assert 0.5 * vmax < r["max_pct"] <= vmax * (1 + 1e-6)
    assert 0.1 * vmax < r["mean_pct"] < 0.5 * vmax
