"""The player's decoder modules (player/src/codec, JavaScript) replayed in node on the Python golden
bytes (player/tools/replay_golden.mjs):

* every golden `.sgim` (tests/data/golden: both rest domains, both connectivities): the container
  parsed with its digests, the rest stage and every segment decoded by the JS member modules, and
  every frame computed by the JS frame loop (codec/decoder.js) matches `skingim.codec.decoder`
  within 1e-6 of the bounding-box diagonal, the faces exactly; node has no WebCodecs, so the DT
  video frames of the one file that uses them come from the Python decoder;
* every member case of members.json (the closed-form inputs of `make_golden.member_cases`): the JS
  decoder's output equals the Python decoder's (exactly where it is integer);
* every truncation of every member (each prefix length; a dense sample of the longer golden
  members, every length in the slow test) throws the player's FormatError: never a hang, a TypeError
  or a silently wrong result. The DT video member is WebCodecs' and is not replayed.

Node is Debian's (`nodejs` in the Makefile's APT_PACKAGES; node 18 on bookworm).
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from tests.test_golden import GOLDEN, make_golden

NODE = shutil.which("node")
TOOL = GOLDEN.parents[2] / "player" / "tools" / "replay_golden.mjs"
HEX = json.loads((GOLDEN / "members.json").read_text())
CASES = make_golden.member_cases()
FILES = sorted(make_golden.CASES)
SAMPLE = 100  # prefix lengths of a golden member in the default run (every one: the slow test)

pytestmark = pytest.mark.skipif(NODE is None, reason="node not found (Debian package nodejs)")

OCTA = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
CORDER = [3, 1, 0, 2]


def _pose_headers():
    """The headers of the golden pose members, re-encoded as `member_cases` does (bytes checked)."""
    from skingim.codec import poses

    ang = np.array([[0.0, 0.5], [0.1, 0.4], [0.2, 0.3]])
    c, s_ = np.cos(ang), np.sin(ang)
    R = np.zeros((3, 2, 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s_, s_, c, 1.0
    T = np.stack([ang, -ang, ang * 2], axis=-1)
    centers = np.array([[0.5, 0, 0], [0, 1, 0]])
    out = {}
    for name, mode in (("poses", "rotvec"), ("poses_quat16", "quat16")):
        data, header = poses.encode_poses(R, T, mode=mode, bits=12, centers=centers)
        assert data.hex() == HEX[name]
        out[name] = header
    return out


def _member_jobs() -> list[dict]:
    """Each members.json case with the JS decoder to call and the arguments `member_cases` uses."""
    headers = _pose_headers()
    tv = np.ones((3, 4), bool)
    tv[0, 0] = tv[2, 3] = False
    weights = {"order": [2, 0, 4, 1, 3, 5], "K": 4, "bits": 8, "bones": 6, "faces": sum(OCTA, [])}
    args = {
        "rest_mesh": ("rest_mesh", {"n": 6, "m": 8, "layout": "draco-order"}),
        "rest_mesh_index": ("rest_mesh", {"n": 6, "m": 8, "layout": "draco"}),
        "vertex_weights": ("vertex_weights", {**weights, "layout": "previous-vertex"}),
        "vertex_weights_first": ("vertex_weights", {**weights, "layout": None}),
        "vertex_centers": ("vertex_centers", {"order": CORDER}),
        "basis": ("basis", {"order": CORDER, "m": 2}),
        "coefs": ("coefs", {"frames": 3, "m": 2}),
        "mask": ("mask", {"h": 5, "w": 7}),
        "seam": ("seam", {"strip": 3, "excluded": 2, "texels": 20}),
        "texture": ("texture", {"valid": tv.ravel().astype(int).tolist(), "h": 3, "w": 4, "seam": 4,
                                "channels": 3}),
        "maps": ("maps", {"bits": 8, "rows": 6, "cols": 3}),
        "scales": ("scales", {"frames": 3}),
        "corrections": ("corrections", {"frames": 3, "bound": 6, "step": 0.5, "temporal": True}),
        "faces": ("faces", {"encoding": "draco-index", "n": 6, "m": 8}),
        "faces_canon": ("faces", {"encoding": "canon-lzma", "n": 4, "m": 3}),
        "vertex_map": ("vertex_map", {"n": 4, "lin": [0, 2, 3, 5, 8], "texels": 9, "order": [2, 0, 3, 1]}),
        "poses": ("poses", {"header": headers["poses"]}),
        "poses_quat16": ("poses", {"header": headers["poses_quat16"]}),
    }
    assert set(args) == set(HEX)
    return [{"name": n, "kind": k, "args": a, "hex": HEX[n]} for n, (k, a) in sorted(args.items())]


def _dt_frames(path, out) -> int | None:
    """The DT video frames the Python decoder decodes (frames x H x W x 3 on the codec's integer grid)
    written to `out`; their maximum value, or None when the file has no DT video to apply."""
    from skingim.codec.decoder import Decoder
    from skingim.video import CODECS, decode_video

    with Decoder(path) as d:
        if d.header.rest_domain == "vertices" or not d.manifest.get("dt", True):
            return None
        v = d.header.video
        L = 2 ** CODECS[v.codec].bits - 1
        frames = []
        for sg in d.reader.segments:
            d.reader.segment(sg.index)
            data = d.reader.read(f"s{sg.index}/{v.member}")
            frames += [np.rint(img * L).astype("<u2") for img in decode_video(data, v.codec, v.shape)]
    np.stack(frames).tofile(out)
    return L


def _replay(tmp, max_lengths: int, timeout: float) -> dict:
    """Run the node replay of every golden file and member case, `max_lengths` prefix lengths a
    golden member at most."""
    files = []
    for name in FILES:
        path = GOLDEN / f"{name}.sgim"
        dt = tmp / f"{name}.dt"
        L = _dt_frames(path, dt)
        files.append({"name": f"{name}.sgim", "path": str(path), "out": str(tmp / f"{name}.f64"),
                      "dt": str(dt) if L else None, "dtMax": L})
    job = {"files": files, "members": _member_jobs(), "truncate": {"max": max_lengths}}
    (tmp / "job.json").write_text(json.dumps(job))
    run = subprocess.run([NODE, str(TOOL), str(tmp / "job.json")], capture_output=True, text=True,
                         timeout=timeout)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout)
    return {"files": {f["name"][: -len(".sgim")]: (f, job["files"][i]) for i, f in enumerate(out["files"])},
            "members": {m["name"]: m for m in out["members"]}}


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """The node replay (one run for the module): a dense sample of 100 prefix lengths a member."""
    return _replay(tmp_path_factory.mktemp("replay"), SAMPLE, 300)


@pytest.mark.parametrize("name", FILES)
def test_js_frames_match_the_python_decoder(replay, name):
    from skingim.codec.decoder import Decoder
    from skingim.codec.faces import canonical_faces

    got, job = replay["files"][name]
    with Decoder(GOLDEN / f"{name}.sgim") as d:
        want = np.stack(list(d.frames()))
        faces = d.faces
    js = np.fromfile(job["out"]).reshape(want.shape)
    diag = np.linalg.norm(want.reshape(-1, 3).max(0) - want.reshape(-1, 3).min(0))
    err = np.abs(js - want).max(axis=(1, 2)) / diag
    assert err.max() < 1e-6, (name, err)
    F = np.asarray(got["faces"]).reshape(-1, 3)
    assert np.array_equal(canonical_faces(F), canonical_faces(faces))
    if job["dt"]:  # the DT frames moved the positions: the JS loop applied them
        with Decoder(GOLDEN / f"{name}.sgim") as d:
            skin = np.stack(list(d.frames(dt=False)))
        assert np.abs(skin - want).max() / diag > 1e-4


def _compare_member(name: str, got, want):
    from skingim.codec.faces import canonical_faces

    if name.startswith("rest_mesh"):
        X, F, order = got
        assert np.array_equal(np.reshape(X, (-1, 3)), want[0])
        assert canonical_faces(np.reshape(F, (-1, 3))).tolist() == want[1]
        assert sorted(order) == want[2]
    elif name.startswith("vertex_weights"):
        assert np.reshape(got[0], (-1, 4)).tolist() == want[0]
        assert np.allclose(np.reshape(got[1], (-1, 4)), want[1], atol=1e-6, rtol=0)
    elif name == "vertex_centers":
        assert np.reshape(got, (-1, 3)).tolist() == want
    elif name == "basis":
        assert np.reshape(got, (2, 4, 3)).tolist() == want
    elif name == "coefs":
        assert np.reshape(got, (3, 2)).tolist() == want
    elif name == "mask":
        assert np.reshape(got, (5, 7)).astype(bool).tolist() == want
    elif name == "seam":
        assert [np.reshape(got[0], (-1, 3)).tolist(), got[1]] == want
    elif name == "texture":
        assert [np.reshape(got[0], (3, 4, 3)).tolist(), np.reshape(got[1], (-1, 3)).tolist()] == want
    elif name == "maps":
        assert np.transpose(got).tolist() == want
    elif name == "scales":
        assert np.array_equal(np.reshape(np.float32(got), (3, 3)), np.float32(want))
    elif name == "corrections":
        assert len(got) == len(want)
        for (gi, gv), (wi, wv) in zip(got, want, strict=True):
            assert gi == wi
            assert np.allclose(np.reshape(gv, (-1, 3)), np.reshape(wv, (-1, 3)), atol=1e-7)
    elif name.startswith("faces"):
        assert canonical_faces(np.reshape(got, (-1, 3))).tolist() == want
    elif name == "vertex_map":
        texels, bary = np.reshape(got[0], (-1, 3)), np.reshape(got[1], (-1, 3))
        lin = [0, 2, 3, 5, 8]
        M = np.zeros((4, 5))
        for r in range(4):
            for t in range(3):
                M[r, lin.index(texels[r, t])] += bary[r, t]
        assert M.round(4).tolist() == want
    elif name.startswith("poses"):
        from skingim.codec import poses

        R, T, q = poses.decode_poses(bytes.fromhex(HEX[name]), _pose_headers()[name])
        D = np.reshape(got, (3, 2, 4, 4))
        assert np.allclose(D[:, :, :3, :3], R, atol=1e-6)
        assert np.allclose(D[:, :, :3, 3], T, atol=1e-6)
        if q is not None:
            assert np.allclose(D[:, :, 3], q, atol=1e-6)
    else:
        raise AssertionError(f"no comparison for {name}")


@pytest.mark.parametrize("name", sorted(HEX))
def test_js_member_decoders_read_the_golden_members(replay, name):
    got = replay["members"][name]
    assert "error" not in got, got["error"]
    _compare_member(name, got["value"], CASES[name][2])


def _assert_all_refused(what: str, t: dict):
    assert t["tried"] >= min(t["size"], SAMPLE), (what, t)
    assert t["otherCount"] == 0 and t["formatErrors"] == t["tried"], (what, t)


@pytest.mark.parametrize("name", sorted(HEX))
def test_every_truncation_of_a_member_case_is_a_format_error(replay, name):
    t = replay["members"][name]["truncations"]
    assert t["tried"] == t["size"]  # every prefix length of these small members
    _assert_all_refused(name, t)


@pytest.mark.parametrize("name", FILES)
def test_every_truncation_of_a_golden_member_is_a_format_error(replay, name):
    got, _ = replay["files"][name]
    tried = {m: t for m, t in got["truncations"].items() if "skipped" not in t}
    skipped = {m: t["skipped"] for m, t in got["truncations"].items() if "skipped" in t}
    assert all(m.endswith("/dt_video") for m in skipped), skipped  # every other member has its decoder
    assert len(tried) >= 4
    for member, t in tried.items():
        _assert_all_refused(f"{name}: {member}", t)


@pytest.mark.slow
def test_every_prefix_of_every_golden_member_is_a_format_error(tmp_path):
    """Every prefix length of every member of every golden file (some 400 k decodes: 18 min measured
    on the shared 2-core machine)."""
    out = _replay(tmp_path, 10**9, 3600)
    for name in FILES:
        got, _ = out["files"][name]
        for member, t in got["truncations"].items():
            if "skipped" not in t:
                assert t["tried"] == t["size"], (name, member, t)
                _assert_all_refused(f"{name}: {member}", t)
