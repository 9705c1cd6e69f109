"""Member ``poses`` (`skingim.codec.poses`): the rotvec coding is lossless on its integers, its error
bound holds on real skeleton poses, its bone references are checked, and the player's decoder
(player/src/codec/poses.js, run in node) gives the same poses."""

from __future__ import annotations

import json
import lzma
import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from skingim.codec.poses import _rotvec_decode, decode_poses, encode_poses, pose_error_bound
from skingim.codec.stages.stream import bone_centers
from skingim.errors import FormatError
from skingim.skinning.quaternion import quat_from_matrix, quat_to_matrix
from skingim.skinning.skeleton_io import load_libigl_skeleton

PLAYER = Path(__file__).resolve().parents[1] / "player" / "src" / "codec" / "poses.js"
NODE_SCRIPT = """import { readFileSync } from 'fs';
import { decodePoses } from POSES_JS;
const cases = JSON.parse(readFileSync(CASES, 'utf8'));
const out = [];
for (const c of cases) {
  const d = await decodePoses(Uint8Array.from(c.hex.match(/../g).map((x) => parseInt(x, 16))), c.header);
  out.push(Array.from(d.data));
}
console.log(JSON.stringify(out));
"""


@pytest.fixture(scope="module")
def cow_poses(datasets):
    """Real poses: the 7 ground-truth poses of the libigl cow (15 bones), rest vertices, centers."""
    from skingim.io.obj import read_obj

    d = datasets / "cow_gt_skeleton"
    V, _ = read_obj(d / "cow.obj")
    tmats = [d / "poses" / f"cow-{i}.Tmat" for i in range(1, 8)]
    skel = load_libigl_skeleton(d / "cow.tgf", d / "cow.DMAT", tmats)
    return skel.R, skel.T, V, bone_centers(skel.W, V)


def expected_ints(R, T, bits, c):
    """The rotvec integers written out independently of the codec: continuous quaternion signs,
    rotation vector theta * axis on the step 2 / qmax, moved centers over their range."""
    qmax, tmax = 2 ** (bits - 1) - 1, 2 ** bits - 1
    q = quat_from_matrix(R)
    for f in range(1, len(q)):
        q[f] *= np.where(np.sum(q[f] * q[f - 1], axis=-1) < 0, -1, 1)[:, None]
    n = np.linalg.norm(q[..., 1:], axis=-1)
    theta = 2 * np.arctan2(n, q[..., 0])
    v = q[..., 1:] * (theta / np.where(n > 0, n, 1))[..., None]
    M = T + np.einsum("kjab,jb->kja", R, c)
    f32 = np.vectorize(lambda x: float(str(np.float32(x))))  # the range as float32 decimals
    lo = f32(M.min(axis=(0, 1)))
    span = f32(M.max(axis=(0, 1)) - lo)
    return (np.rint(v * qmax / 2).astype(np.int64),
            np.clip(np.rint((M - lo) / span * tmax), 0, tmax).astype(np.int64))


def raw_stream(payload, header):
    return lzma.decompress(payload) if header["compression"] == "lzma" else zlib.decompress(payload)


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_rotvec_is_lossless_on_its_integers(cow_poses, bits):
    R, T, _, c = cow_poses
    payload, h = encode_poses(R, T, bits=bits, centers=c)
    assert h["mode"] == "rotvec" and h["bits"] == bits and h["order"] in (1, 2)
    ri, ti = _rotvec_decode(raw_stream(payload, h), 7, 15, h["order"])
    want_r, want_t = expected_ints(R, T, bits, np.asarray(h["centers"]))
    np.testing.assert_array_equal(ri, want_r)
    np.testing.assert_array_equal(ti, want_t)
    # the decoded rotation is exp of the integer rotation vector
    R2, T2, q2 = decode_poses(payload, h)
    v = want_r * (2 / (2 ** (bits - 1) - 1))
    t = np.linalg.norm(v, axis=-1, keepdims=True)
    q = np.concatenate([np.cos(t / 2), v * np.sin(t / 2) / np.where(t > 0, t, 1)], axis=-1)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(R2, quat_to_matrix(q), atol=1e-12)


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_error_bound_holds_on_real_poses(cow_poses, bits):
    """Every cow vertex moved by every bone: |decoded - exact| <= pose_error_bound at its distance
    from the bone center; the rotvec error stays below quat16's at the same bits."""
    R, T, V, c = cow_poses
    worst = {}
    for mode in ("rotvec", "quat16"):
        payload, h = encode_poses(R, T, mode=mode, bits=bits, centers=c)
        R2, T2, _ = decode_poses(payload, h)
        exact = np.einsum("kjab,ib->kjia", R, V) + T[:, :, None]
        got = np.einsum("kjab,ib->kjia", R2, V) + T2[:, :, None]
        err = np.linalg.norm(got - exact, axis=-1)  # (k, b, n)
        radius = np.linalg.norm(V[None] - np.asarray(h["centers"])[:, None], axis=-1)  # (b, n)
        bound = pose_error_bound(h, radius)
        assert np.all(err <= bound[None] * (1 + 1e-9) + 1e-12), mode
        worst[mode] = err.max()
    assert worst["rotvec"] <= worst["quat16"] * 1.05


def test_rotvec_is_smaller_than_quat16_on_real_poses(cow_poses):
    R, T, _, c = cow_poses
    sizes = {m: len(encode_poses(R, T, mode=m, bits=10, centers=c)[0]) for m in ("rotvec", "quat16")}
    assert sizes["rotvec"] < sizes["quat16"]


def two_bones_moving_together(k=40):
    """Bone 1 rotates with bone 0 about the same point: its temporal residuals equal bone 0's."""
    ang = 0.02 * np.arange(k) ** 1.5
    R = np.zeros((k, 3, 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = (
        np.cos(ang)[:, None], -np.sin(ang)[:, None], np.sin(ang)[:, None], np.cos(ang)[:, None], 1.0)
    R[:, 2] = np.eye(3)  # bone 2 stands still
    T = np.zeros((k, 3, 3))
    T[:, :, 0] = np.sin(0.3 * np.arange(k))[:, None]
    T[:, 2] = 0.25
    return R, T


def test_reference_bones_are_found_and_decoded():
    R, T = two_bones_moving_together()
    payload, h = encode_poses(R, T, bits=12)
    raw = raw_stream(payload, h)
    ref = np.frombuffer(raw[:12], dtype="<u2").astype(int) - 1  # rotations, then translations
    assert (ref[0] == 1 or ref[1] == 0) and (ref[3] == 1 or ref[4] == 0)
    R2, T2, _ = decode_poses(payload, h)
    assert np.abs(R2 - R).max() <= np.sqrt(3) / 2047 and np.abs(T2 - T).max() <= pose_error_bound(h, 0.0)
    # the same stream without references is larger
    alone = bytearray(raw)
    alone[:12] = bytes(12)
    assert len(payload) < len(lzma.compress(bytes(alone), preset=9 | lzma.PRESET_EXTREME))


def recompressed(raw: bytes, header: dict) -> tuple[bytes, dict]:
    return zlib.compress(raw, 9), dict(header, compression="zlib")


def test_malformed_references_and_headers_are_refused():
    R, T = two_bones_moving_together(6)
    payload, h = encode_poses(R, T, bits=10)
    raw = bytearray(raw_stream(payload, h))
    cycle = bytearray(raw)
    cycle[0:6] = np.array([2, 3, 1], "<u2").tobytes()  # 0 -> 1 -> 2 -> 0
    with pytest.raises(FormatError, match="cycle"):
        decode_poses(*recompressed(bytes(cycle), h))
    outside = bytearray(raw)
    outside[0:2] = np.array([9], "<u2").tobytes()
    with pytest.raises(FormatError, match="outside 0..2"):
        decode_poses(*recompressed(bytes(outside), h))
    with pytest.raises(FormatError, match="expected"):
        decode_poses(*recompressed(bytes(raw[:-1]), h))
    with pytest.raises(FormatError, match="order"):
        decode_poses(payload, dict(h, order=3))
    with pytest.raises(FormatError, match="translation range"):
        decode_poses(payload, {key: v for key, v in h.items() if key != "t_span"})
    for bits in (1, 7, 17):  # 1 bit: a rotation grid of no step (a division by zero before)
        with pytest.raises(FormatError, match="bits"):
            decode_poses(payload, dict(h, bits=bits))


def test_player_decoder_matches_python(cow_poses, tmp_path):
    """player/src/codec/poses.js in node, on zlib copies of real rotvec and quat16 streams: the same
    rotations, translations and quaternions to float32 rounding."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node not found")
    R, T, _, c = cow_poses
    cases, want = [], []
    for mode in ("rotvec", "quat16"):
        payload, h = encode_poses(R, T, mode=mode, bits=10, centers=c)
        data, hz = recompressed(raw_stream(payload, h), h)
        cases.append({"header": hz, "hex": data.hex()})
        want.append(decode_poses(data, hz))
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    script = tmp_path / "run.mjs"
    script.write_text(NODE_SCRIPT.replace("POSES_JS", json.dumps(PLAYER.as_uri()))
                      .replace("CASES", json.dumps(str(tmp_path / "cases.json"))))
    run = subprocess.run([node, str(script)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    for got, (R2, T2, q2) in zip(json.loads(run.stdout), want, strict=True):
        D = np.asarray(got).reshape(7, 15, 4, 4)
        np.testing.assert_allclose(D[:, :, :3, :3], R2, atol=1e-6)
        np.testing.assert_allclose(D[:, :, :3, 3], T2, atol=1e-5 * np.abs(T2).max())
        np.testing.assert_allclose(D[:, :, 3], q2, atol=1e-6)
