"""Bytes after a member's compressed stream are refused in every member where the format can tell
(docs/format.md: concatenated streams are refused), by the Python decoder and by the player's
decoders (node: the xz framing and the zlib poses; the Draco meshes in the browser, test_player)."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from skingim.animation import Animation, Skeleton
from skingim.cli import main
from skingim.container import ContainerReader

from datasets_scripts import synthetic as S
from tests.conftest import rewrite_container

REPO_ROOT = Path(__file__).resolve().parent.parent

# dt_video of the codecs whose muxer marks no end (raw m4v / hevc elementary streams, NUT) is the
# one member where a tail is not told apart; IVF (svtav1, vp9) and AVI (mpeg4) are checked
SEEDS = {"vertices": dict(skinning="orcs", connectivity="original", rest_domain="vertices"),
         "svtav1": dict(width=32, skinning="orcs", codec="svtav1", dt=True, connectivity="original"),
         "mpeg4": dict(width=32, skinning="orcs", codec="mpeg4", dt=True, connectivity="gim")}
TAILS = {"zeros": lambda d: d + b"\0" * 8, "twice": lambda d: d + d, "junk": lambda d: d + b"junk"}


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, Path]:
    from skingim.codec.encoder import encode_animation
    from skingim.video import available_codecs

    avail = {c for c, i in available_codecs().items() if i["available"]}
    d = S.twisting_cylinder(n_vertices=120, frames=4)
    skel = Skeleton(R=d["rotations"], T=d["translations"], W=d["weights"])
    anim = Animation(P=d["vertices"].astype(np.float64), F=d["faces"].astype(np.int64), fps=30.0,
                     rest=d["rest_vertices"], skeleton=skel)
    folder = tmp_path_factory.mktemp("trailing")
    out = {}
    for name, kw in SEEDS.items():
        if kw.get("codec", "svtav1") not in avail:
            continue
        out[name] = folder / f"{name}.sgim"
        with contextlib.redirect_stderr(io.StringIO()):
            encode_animation(anim, out[name], **kw)
    return out


def rewrite(src: Path, dst: Path, name: str, fn) -> None:
    """Copy a container with member `name` (rest or segment) replaced by fn(its bytes); the CRCs and
    digests are recomputed, so only the member's content is wrong."""
    rewrite_container(src, dst, {name: fn})


def _members(path: Path) -> list[str]:
    with ContainerReader(path) as r:
        return list(r.manifest["members"]) + [n for sg in r.segments for n in r.segment(sg.index)]


def test_every_member_refuses_a_tail(seeds, tmp_path):
    """Every member of a vertex-domain file (mesh, weights, centers, poses, corrections), of a
    texture-domain file with original faces and an IVF video, and of a gim file with an AVI video,
    with 8 zero bytes, itself again, or 4 bytes of text appended: `decode` exits 2 with one line
    naming the file (today's main decoded 19 of these cases with exit 0)."""
    accepted, tried = [], 0
    for seed, src in seeds.items():
        for name in _members(src):
            if name in ("manifest",) or name.endswith("/header"):
                continue  # JSON, parsed whole: trailing text is a JSON error
            for label, fn in TAILS.items():
                bad = tmp_path / f"{seed}.sgim"
                rewrite(src, bad, name, fn)
                err = io.StringIO()
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    code = main(["decode", str(bad), "-o", str(tmp_path / "out.npz"), "--force"])
                tried += 1
                if code != 2:
                    accepted.append((seed, name, label))
                    continue
                lines = err.getvalue().strip().splitlines()
                assert len(lines) == 1 and str(bad) in lines[0], lines
    assert tried >= 3 * 20
    assert accepted == []


NODE_SCRIPT = """import { readFileSync } from 'fs';
import { unxz } from BYTES_JS;
import { decodePoses } from POSES_JS;
const cases = JSON.parse(readFileSync(CASES, 'utf8'));
const hex = (h) => Uint8Array.from((h.match(/../g) || []).map((x) => parseInt(x, 16)));
const out = [];
for (const c of cases) {
  try {
    if (c.kind === 'xz') await unxz(hex(c.hex), 'member');
    else await decodePoses(hex(c.hex), c.header);
    out.push('accepted');
  } catch (exc) {
    out.push(`${exc.name}: ${exc.message}`);
  }
}
console.log(JSON.stringify(out));
"""


def test_player_decoders_refuse_a_tail(seeds, tmp_path):
    """player/src in node: every lzma member of the seeds with a tail is refused before the xz
    library runs (the player's xz library would expand concatenated streams), the whole members
    decode (player/src/vendor.js loads the vendored library in node too); a zlib pose stream with a
    tail is refused, without one it decodes."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node not found")
    cases, expect = [], []
    for src in seeds.values():
        with ContainerReader(src) as r:
            r.segment(0)
            lz = {n: r.read(n) for n in _members(src) if r.read(n)[:6] == b"\xfd7zXZ\x00"}
            m = r.manifest
            head = json.loads(r.read("s0/header"))
            poses = r.read("s0/poses")
        for data in lz.values():
            for fn in TAILS.values():
                cases.append({"kind": "xz", "hex": fn(data).hex()})
                expect.append("refused")
            cases.append({"kind": "xz", "hex": data.hex()})
            expect.append("whole")
    # the seed's pose stream as zlib (the encoder picks zlib when it is the smaller)
    import lzma
    import zlib

    h = {**head["poses"], **m["stream"]["poses"]}
    raw = lzma.decompress(poses) if h.get("compression", "lzma") == "lzma" else zlib.decompress(poses)
    payload, hz = zlib.compress(raw, 9), dict(h, compression="zlib")
    for fn in TAILS.values():
        cases.append({"kind": "poses", "hex": fn(payload).hex(), "header": hz})
        expect.append("refused")
    cases.append({"kind": "poses", "hex": payload.hex(), "header": hz})
    expect.append("accepted")
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    script = tmp_path / "run.mjs"
    player = REPO_ROOT / "player" / "src"
    script.write_text(NODE_SCRIPT.replace("BYTES_JS", json.dumps((player / "bytes.js").as_uri()))
                      .replace("POSES_JS", json.dumps((player / "codec" / "poses.js").as_uri()))
                      .replace("CASES", json.dumps(str(tmp_path / "cases.json"))))
    run = subprocess.run([node, str(script)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout)
    assert len(got) == len(expect) and len(expect) > 30
    for g, e in zip(got, expect, strict=True):
        if e == "refused":
            assert g.startswith("FormatError") and "corrupt" in g, g
        elif e == "whole":
            assert g == "accepted", g  # past the framing check, decoded by the vendored library
        else:
            assert g == "accepted", g
