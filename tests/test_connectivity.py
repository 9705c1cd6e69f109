"""Connectivity "original": face coding (Draco with the vertex order, canonical fallback) and the
vertex map (texel ids and 1/16 coefficients)."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.codec.faces import canonical_faces, decode_faces, encode_faces
from skingim.codec.vertex_map import decode_vertex_map, encode_vertex_map
from skingim.errors import FormatError
from skingim.io import load_animation


@pytest.fixture(scope="module")
def horse(datasets):
    return load_animation(datasets / "horse_gallop" / "anim.npz")


def test_faces_draco_keep_triangles_winding_and_vertex_order(horse):
    F, n = np.asarray(horse.F), horse.n_vertices
    data, enc, order = encode_faces(F, n)
    assert enc == "draco-index"
    assert np.array_equal(np.sort(order), np.arange(n))
    # measured 12,712 bytes: 6 bits per face with the vertex order, against 25,544 canon-lzma
    assert len(data) < 14000
    G, order2 = decode_faces(data, enc, n, len(F))
    np.testing.assert_array_equal(G, canonical_faces(F))
    np.testing.assert_array_equal(order2, order)
    # the traversal order walks the surface: consecutive vertices are mostly mesh neighbours
    E = {tuple(sorted(e)) for f in F for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    steps = sum(tuple(sorted((int(a), int(b)))) in E for a, b in zip(order[:-1], order[1:], strict=True))
    assert steps > 0.5 * n


def test_faces_fallback_on_non_manifold_input(datasets):
    a = load_animation(datasets / "sydney_md2" / "sydney.md2")  # 10 non-manifold edges
    data, enc, order = encode_faces(a.F, a.n_vertices)
    assert enc == "canon-lzma"
    np.testing.assert_array_equal(order, np.arange(a.n_vertices))
    G, _ = decode_faces(data, enc, a.n_vertices, len(a.F))
    np.testing.assert_array_equal(G, canonical_faces(a.F))
    bowtie = np.array([[0, 1, 2], [0, 3, 4]])
    data, enc, _ = encode_faces(bowtie, 5)
    np.testing.assert_array_equal(decode_faces(data, enc, 5, 2)[0], canonical_faces(bowtie))


def test_faces_corrupt_or_inconsistent_is_a_format_error(horse):
    F, n = np.asarray(horse.F), horse.n_vertices
    data, enc, _ = encode_faces(F, n)
    for bad in (data[: len(data) // 2], b"\x00" * 40):
        with pytest.raises(FormatError):
            decode_faces(bad, enc, n, len(F))
    with pytest.raises(FormatError, match="counts"):
        decode_faces(data, enc, n + 1, len(F))
    with pytest.raises(FormatError, match="encoding"):
        decode_faces(data, "png", n, len(F))


def test_vertex_map_round_trip_within_coefficient_step():
    rng = np.random.default_rng(3)
    W, H = 16, 10
    valid = rng.random(H * W) < 0.7
    lin = np.flatnonzero(valid)
    nv, n = len(lin), 300
    ids = rng.integers(0, nv, size=(n, 3))
    bary = rng.dirichlet(np.ones(3), size=n)
    bary[:40] = [1.0, 0.0, 0.0]  # single-texel vertices
    order = rng.permutation(n)
    data = encode_vertex_map(ids, bary, order, lin)
    M = decode_vertex_map(data, n, lin, order)
    X = rng.normal(size=(nv, 3))
    exact = np.einsum("nc,nca->na", bary, X[ids])
    # two coefficients to 1/16 (the third is one minus them): |error| <= 2 * (1/32) * max|X - X'|
    spread = np.abs(X[:, None] - X[None]).max()
    assert np.abs(M @ X - exact).max() <= 2 / 32 * spread + 1e-12
    np.testing.assert_allclose((M @ X)[:40], X[ids[:40, 0]], atol=1e-12)  # one-hot stays exact
    np.testing.assert_allclose(M.sum(axis=1), 1.0, atol=1e-12)
    with pytest.raises(FormatError):
        decode_vertex_map(data[:-3], n, lin, order)
    with pytest.raises(FormatError, match="not valid"):
        decode_vertex_map(data, n, lin[lin != lin[ids[0, 0]]], order)  # a used texel is not valid
