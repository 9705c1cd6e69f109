"""Scaling kernels: the chunked vertex map equals the one-shot one; midpoint subdivision."""


import numpy as np
import pytest
from skingim.codec.stages.vertex_fit import closest_on_triangles, original_vertex_map
from skingim.gim import generate_gim

from datasets_scripts.subdivide import midpoint_subdivide


@pytest.fixture(scope="module")
def horse_map_inputs(datasets):
    d = np.load(datasets / "horse_gallop" / "anim.npz")
    P = d["vertices"][::6].astype(np.float64)  # 8 frames
    F = d["faces"].astype(np.int64)
    V = P[0]
    gi = generate_gim(V, F, 64, adapt=False)
    lin = gi.vertex_texels()
    tri = gi.tri.ravel()[lin]
    bary = gi.bary.reshape(-1, 3)[lin]
    Vr = gi.positions().reshape(-1, 3)[lin]
    targets = np.stack([np.einsum("nc,nca->na", bary, Pk[F[tri]]) for Pk in P])
    return gi, V, F, Vr, gi.faces(), targets, P


def test_chunked_map_equals_one_shot(horse_map_inputs):
    gi, V, F, Vr, Fr, targets, P = horse_map_inputs
    whole = original_vertex_map(gi, V, F, Vr, Fr, targets, P, chunk=len(V))
    parts = original_vertex_map(gi, V, F, Vr, Fr, targets, P, chunk=777)
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_array_equal(a, b)
    ids, bary, err = whole
    np.testing.assert_allclose(bary.sum(axis=1), 1.0, atol=1e-12)
    # err is the worst sampled-frame distance of each vertex from its combination
    rec = np.einsum("nc,snca->sna", bary, targets[:, ids])
    np.testing.assert_allclose(np.linalg.norm(rec - P, axis=2).max(axis=0), err, rtol=1e-9, atol=1e-12)
    diag = np.linalg.norm(V.max(axis=0) - V.min(axis=0))
    assert np.median(err) < 1e-3 * diag  # most vertices sit on the reconstruction


def test_closest_on_triangle_regions():
    A = np.array([[[0.0, 0.0, 0.0]]])
    B = np.array([[[1.0, 0.0, 0.0]]])
    C = np.array([[[0.0, 1.0, 0.0]]])
    pts = np.array([[0.25, 0.25, 2.0], [2.0, -1.0, 0.0], [-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])
    u, v, d = closest_on_triangles(pts[:, None, :], A.repeat(4, 0), B.repeat(4, 0), C.repeat(4, 0))
    np.testing.assert_allclose(u[:, 0], [0.25, 1.0, 0.0, 0.5])
    np.testing.assert_allclose(v[:, 0], [0.25, 0.0, 0.0, 0.5])
    np.testing.assert_allclose(d[:, 0], [4.0, 2.0, 2.0, 0.5])


def test_midpoint_subdivision_counts_and_shape():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])  # closed tetrahedron
    P = np.stack([V, 2.0 * V + 1.0])
    P2, F2 = midpoint_subdivide(P, F, 2)
    # V' = V + E per level: 4 -> 10 -> 34; every face splits in four
    assert P2.shape == (2, 34, 3) and F2.shape == (64, 3)
    np.testing.assert_array_equal(P2[:, :4], P)
    # the same rule in every frame: frame 1 is still the affine image of frame 0
    np.testing.assert_allclose(P2[1], 2.0 * P2[0] + 1.0)
    # closed, consistently oriented: every directed edge appears once, its reverse once
    he = np.concatenate([F2[:, [0, 1]], F2[:, [1, 2]], F2[:, [2, 0]]])
    assert len(np.unique(he, axis=0)) == len(he)
    rev = {tuple(e) for e in he[:, ::-1]}
    assert all(tuple(e) in rev for e in he)
    # the surface does not move: same area (1.5 + sqrt(3)/2 for the unit-corner tetrahedron)
    def area(V, F):
        return 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    np.testing.assert_allclose(area(P2[0], F2), 1.5 + np.sqrt(3) / 2, rtol=1e-12)
    with pytest.raises(ValueError):
        midpoint_subdivide(P, F, -1)
