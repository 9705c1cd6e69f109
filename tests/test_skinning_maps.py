"""Index and weight skinning map codecs."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.codec.maps import (
    decode_ism,
    decode_wsm,
    encode_ism,
    encode_skinning_maps,
    encode_wsm,
    max_bones,
    sort_influences,
)
from skingim.errors import SkingimError
from skingim.skinning import prune_weights


@pytest.mark.parametrize("bits", [8, 16])
def test_ism_round_trip_is_exact(bits):
    rng = np.random.default_rng(10)
    limit = max_bones(bits)
    idx = rng.integers(0, limit, size=(5000, 4))
    idx[0] = limit - 1
    idx[1] = 0
    ism = encode_ism(idx, bits)
    assert ism.shape == (5000, 3) and ism.dtype == (np.uint8 if bits == 8 else np.uint16)
    np.testing.assert_array_equal(decode_ism(ism), idx)
    # Image-shaped input keeps its leading axes.
    np.testing.assert_array_equal(decode_ism(ism[:4000].reshape(40, 100, 3)), idx[:4000].reshape(40, 100, 4))


def test_ism_golden_bytes():
    # packed = 1 | 2<<6 | 3<<12 | 63<<18 = 0xFC3081 -> channels low byte first.
    np.testing.assert_array_equal(encode_ism(np.array([[1, 2, 3, 63]]), 8), [[0x81, 0x30, 0xFC]])
    # 12-bit fields: packed = 1 | 4095<<12 | 0<<24 | 2048<<36 = 0x800_000_FFF_001 -> 16-bit channels.
    np.testing.assert_array_equal(encode_ism(np.array([[1, 4095, 0, 2048]]), 16), [[0xF001, 0x00FF, 0x8000]])
    assert max_bones(8) == 64 and max_bones(16) == 4096


def test_ism_bone_count_limits_and_malformed_input():
    with pytest.raises(SkingimError, match="64 bones"):
        encode_ism(np.array([[64, 0, 0, 0]]), 8)
    with pytest.raises(SkingimError, match="4096 bones"):
        encode_ism(np.array([[0, 4096, 0, 0]]), 16)
    with pytest.raises(SkingimError):
        encode_ism(np.array([[-1, 0, 0, 0]]), 8)
    with pytest.raises(SkingimError):
        encode_ism(np.zeros((3, 3), int), 8)
    with pytest.raises(SkingimError):
        encode_ism(np.zeros((3, 4), int), 12)
    with pytest.raises(SkingimError):
        decode_ism(np.zeros((3, 3), np.float32))
    with pytest.raises(SkingimError):
        decode_ism(np.zeros((3, 4), np.uint8))
    with pytest.raises(SkingimError):  # dense weights beyond 64 bones through the convenience
        W = np.zeros((2, 70))
        W[:, 65] = 1.0
        encode_skinning_maps(W, 8)


@pytest.mark.parametrize("bits", [8, 16])
def test_wsm_round_trip_within_documented_bound(bits):
    rng = np.random.default_rng(11)
    w = rng.random((20000, 4)) ** 3
    w[:100, 1:] = 0.0  # single influence
    w[100:200] = 0.25  # four equal weights: w_4 = 1/4 exactly, stored as the top code
    w /= w.sum(axis=1, keepdims=True)
    ws = -np.sort(-w, axis=1)
    dec = decode_wsm(encode_wsm(w, bits))
    L = 2**bits - 1
    bound = 0.5 / (L * np.array([2.0, 3.0, 4.0]))
    err = np.abs(dec - ws)
    assert np.all(err[:, 1:] <= bound * (1 + 1e-9))
    assert np.all(err[:, 0] <= bound.sum() * (1 + 1e-9))
    np.testing.assert_allclose(dec.sum(axis=1), 1.0, atol=1e-12)
    # The bound is nearly reached: the rank scaling is what makes it tight, not loose.
    assert err[:, 1].max() > 0.9 * bound[0]
    np.testing.assert_array_equal(dec[:100], np.tile([1.0, 0, 0, 0], (100, 1)))


def test_wsm_golden_and_malformed():
    # Weights (0.5, 0.25, 0.125, 0.125): codes round(2*0.25*255)=128, round(3*0.125*255)=96, 128.
    np.testing.assert_array_equal(encode_wsm(np.array([[0.125, 0.5, 0.125, 0.25]]), 8), [[128, 96, 128]])
    with pytest.raises(SkingimError):
        encode_wsm(np.zeros((2, 4)))
    with pytest.raises(SkingimError):
        encode_wsm(np.array([[0.5, -0.1, 0.3, 0.3]]))
    with pytest.raises(SkingimError):
        encode_wsm(np.ones((2, 3)))
    with pytest.raises(SkingimError):  # stored weights summing above one cannot come from encode_wsm
        decode_wsm(np.array([[255, 255, 255]], np.uint8))
    with pytest.raises(SkingimError):
        decode_wsm(np.zeros((2, 3), np.int32))


@pytest.mark.parametrize("bits", [8, 16])
def test_skinning_maps_of_dense_weights_decode_to_matching_influences(bits):
    rng = np.random.default_rng(12)
    n, b = 3000, 40
    W = rng.random((n, b)) ** 8
    W /= W.sum(axis=1, keepdims=True)
    ism, wsm = encode_skinning_maps(W, bits)
    idx, w = decode_ism(ism), decode_wsm(wsm)
    ref_idx, ref_w = sort_influences(*prune_weights(W, 4))
    np.testing.assert_array_equal(idx, ref_idx)
    assert np.abs(w - ref_w).max() <= 13 / 24 / (2**bits - 1) * (1 + 1e-9)
    # Sparse input with fewer than 4 influences is padded.
    ism2, wsm2 = encode_skinning_maps((np.array([[3, 5]]), np.array([[0.3, 0.7]])), bits)
    np.testing.assert_array_equal(decode_ism(ism2), [[5, 3, 0, 0]])
    np.testing.assert_allclose(decode_wsm(wsm2), [[0.7, 0.3, 0, 0]], atol=0.5 / (2 * (2**bits - 1)))
