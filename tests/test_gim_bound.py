"""Connectivity "gim" at an error bound: the resampling distance, the width search and the encoder.

Closed forms (point-to-triangle distances, a plane resampled exactly) and real data (horse_gallop,
elastic_cow): with --target-error B and no width the encoder picks a width so that every decoded
frame and its input stay within B of each other, or says in one line (exit 2) that no width can.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.gim import generate_gim
from skingim.gim.bound import BOUND_SHARE, point_mesh_distance, resampling_distance, width_for_bound


def _grid(n: int, bump: float = 0.0):
    """(n*n,3) vertices and faces of the unit square as an n x n grid, z = bump * sin(pi x) sin(pi y)."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.stack([x.ravel(), y.ravel(), bump * (np.sin(np.pi * x) * np.sin(np.pi * y)).ravel()], 1)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_point_triangle_distances_closed_form():
    T = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    P = np.array([[0.2, 0.2, 1.0],   # above the face: its height
                  [2.0, 0.0, 0.0],   # beyond vertex b
                  [-1.0, -1.0, 0.0],  # beyond vertex a
                  [0.6, 0.6, 0.0],   # beyond the hypotenuse
                  [0.5, -0.5, 0.5]])  # below edge ab, off the plane
    want = [1.0, 1.0, np.sqrt(2), np.sqrt(0.02), np.sqrt(0.5)]
    np.testing.assert_allclose(point_mesh_distance(P, T, F), want, rtol=1e-12)
    np.testing.assert_allclose(point_mesh_distance(P, T, F, exact=True), want, rtol=1e-12)
    # a degenerate (zero-area) triangle is a segment
    Td = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(point_mesh_distance(np.array([[1.0, 1.0, 0.0], [3.0, 0, 0]]), Td, F), [1, 1])


def test_exact_distance_against_brute_force():
    rng = np.random.default_rng(1)
    V, F = _grid(15, bump=0.4)
    V[:, 0] **= 3  # long thin triangles near x = 1, whose centroids are far from their points
    P = V[F[rng.integers(0, len(F), 300)]].mean(axis=1) + rng.normal(0, 0.02, (300, 3))
    from skingim.gim.bound import _triangle_distance

    brute = np.min([_triangle_distance(P, np.repeat(V[F[[t]]], len(P), 0)) for t in range(len(F))], axis=0)
    fast = point_mesh_distance(P, V, F)
    assert np.all(fast >= brute - 1e-12)  # never below the truth
    np.testing.assert_allclose(point_mesh_distance(P, V, F, exact=True), brute, rtol=1e-12, atol=1e-15)


def test_a_plane_is_resampled_exactly_and_a_bump_is_not():
    V, F = _grid(21)
    gi = generate_gim(V, F, 64)
    assert resampling_distance(gi, F, [V]) < 1e-9
    Vb, Fb = _grid(41, bump=0.3)
    r = [resampling_distance(generate_gim(Vb, Fb, w, adapt=False), Fb, [Vb]) for w in (32, 128)]
    assert r[0] > 1e-4  # the coarse grid cuts the curved surface
    assert r[1] < r[0] / 4  # about 1 / W^2


def test_width_search_reaches_the_goal_and_stops_when_hopeless():
    from skingim.errors import BoundUnreachable

    V, F = _grid(41, bump=0.3)
    r64 = resampling_distance(generate_gim(V, F, 64, adapt=False), F, [V])
    seen = {}

    def build(w):
        return (generate_gim(V, F, w, adapt=False),)

    w, r, built = width_for_bound(build, F, [V], r64 / BOUND_SHARE * 0.7, 32, max_width=256, min_width=32,
                                  report=lambda w, r: seen.setdefault(w, r))
    assert r <= 0.7 * r64 and r == seen[w] and built[0].width == w
    assert w > 64  # 64 misses the goal, so the chosen width is larger
    assert all(seen[x] > 0.7 * r64 for x in seen if x < w)  # every smaller width tried misses the goal
    with pytest.raises(BoundUnreachable,
                       match="cannot reach the error bound .* within the maximum width 256"):
        width_for_bound(build, F, [V], r64 / 1000, 64, max_width=256)


def _cut(datasets, tmp_path, name: str, frames: int):
    import dataclasses

    from skingim.io import load_animation, save_animation

    anim = load_animation(datasets / name / "anim.npz")
    path = tmp_path / f"{name}{frames}.npz"
    save_animation(dataclasses.replace(anim, P=anim.P[:frames], source=""), path)
    return anim.P[:frames], anim.F, path


def test_unreachable_bound_is_one_line_and_exit_2(datasets, tmp_path, capsys):
    from skingim.cli import main

    _, _, src = _cut(datasets, tmp_path, "elastic_cow", 4)
    out = tmp_path / "o.sgim"
    rc = main(["encode", str(src), "--connectivity", "gim", "--target-error", "0.001", "--bones", "8",
               "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "cannot reach the error bound 0.001 %" in err
    assert "maximum width 1024" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [src]


@pytest.mark.slow
@pytest.mark.parametrize("name,min_width", [("horse_gallop", 256), ("chicken_crossing", 0)])
def test_gim_encode_within_target_error_every_frame(name, min_width, datasets, tmp_path, capsys):
    """Every decoded vertex within B of the input frame's surface and every input vertex within B of
    the decoded surface (exact distances), and skingim eval's Hausdorff maximum within B, each frame."""
    from skingim.cli import main
    from skingim.codec.decoder import Decoder

    B = 0.3
    P, F, src = _cut(datasets, tmp_path, name, 12)
    out = tmp_path / "o.sgim"
    assert main(["encode", str(src), "--connectivity", "gim", "--target-error", str(B), "-o", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["width"] > min_width  # horse_gallop: 128 and 256 miss 0.3 % (resampling 0.53, 0.32 %)
    with Decoder(out) as d:
        Fo = d.faces
        for k, Y in enumerate(d.frames()):
            X = P[k]
            diag = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))
            out_to_in = point_mesh_distance(np.asarray(Y, float), X, F, exact=True).max() / diag * 100
            in_to_out = point_mesh_distance(X, np.asarray(Y, float), Fo, exact=True).max() / diag * 100
            assert out_to_in <= B and in_to_out <= B, (k, out_to_in, in_to_out)
    assert main(["eval", str(src), str(out), "--json", "--no-progress"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["hausdorff_max_pct"] <= B
