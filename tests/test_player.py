"""The browser player (player/, `skingim view`) in headless Chromium with software WebGL.

Clips of 12 frames of horse_gallop and elastic_cow are encoded with the CLI, with both
connectivities and both rest domains of connectivity "original" (the default "vertices": a Draco
rest mesh and per-vertex weights, skinned from vertex attributes; and "gim": the geometry image
through the vertex map), and, beyond the defaults, DT video on with ORCS and DQS skinning, ORCS on
the vertex domain and a tighter bound there (9-bit weights), so that every shader path, every
weights layout and the WebCodecs video path run. The page decodes each file in JavaScript and runs
Algorithm 1 in the vertex shader; the positions it computed (read back with transform feedback)
must match `skingim.codec.decoder.Decoder` within 1e-4 of the bounding-box diagonal, and its rendering
must match a rendering of the Python-decoded positions with the same camera. CesiumMan.glb, encoded
whole, must play textured (UVs and base colour texture from the surface members) and look like a
drawing of the input itself. Broken files must show a message in the page.

Needs Debian's `chromium` and `chromium-driver` and the `selenium` package (`make setup` installs
them); the tests skip with the reason otherwise.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import headless_chromium, rewrite_container

pytestmark = pytest.mark.player

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
FRAMES = 12
TOL = 1e-4  # of the bounding-box diagonal

try:
    import selenium  # noqa: F401
    HAVE_SELENIUM = True
except ImportError:
    HAVE_SELENIUM = False

needs_browser = pytest.mark.skipif(
    not (CHROMIUM and DRIVER and HAVE_SELENIUM),
    reason="needs Debian's chromium and chromium-driver and the selenium package (make setup)")

# name -> (dataset, extra encode arguments, rest domain the file must have)
CASES = {
    "horse_original": ("horse_gallop", ["--connectivity", "original"], "vertices"),
    "horse_original_gim": ("horse_gallop", ["--connectivity", "original", "--rest-domain", "gim"], "gim"),
    "horse_gim": ("horse_gallop", ["--connectivity", "gim"], "gim"),
    "cow_original": ("elastic_cow", ["--connectivity", "original"], "vertices"),
    "cow_gim": ("elastic_cow", ["--connectivity", "gim"], "gim"),
    "cow_original_orcs": ("elastic_cow", ["--connectivity", "original", "--skinning", "orcs",
                                          "--bones", "16"], "vertices"),
    # a tighter bound: more weight bits (above 8: the weights member's two-byte streams)
    "cow_original_fine": ("elastic_cow", ["--connectivity", "original", "--max-texel-error", "0.03"],
                          "vertices"),
    # the residual basis (a 12-frame clip is too short for the size choice to take one: fixed count)
    "cow_original_basis": ("elastic_cow", ["--connectivity", "original", "--basis-components", "6"],
                           "vertices"),
    "horse_gim_orcs_dt": ("horse_gallop", ["--connectivity", "gim", "--skinning", "orcs", "--dt", "on",
                                           "--bones", "16"], "gim"),
    # a DT video is a texture: it needs the geometry image (rest domain gim)
    "cow_original_dqs_dt": ("elastic_cow", ["--connectivity", "original", "--rest-domain", "gim",
                                            "--skinning", "dqs", "--dt", "on", "--bones", "16"], "gim"),
    # 3 frames a segment: 4 segments, each with its own poses, video key frame and corrections
    "horse_segments": ("horse_gallop", ["--connectivity", "gim", "--skinning", "orcs", "--dt", "on",
                                        "--bones", "16", "--segment-seconds", "0.1"], "gim"),
    # a glTF skin whose UV seams Draco cuts into copies of vertices (split vertices in `mesh`)
    "cesiumman": ("cesiumman/CesiumMan.glb", [], "vertices"),
}


def _skingim(*args, check=True):
    return subprocess.run([sys.executable, "-m", "skingim.cli", *args], capture_output=True, text=True,
                          check=check, cwd=ROOT)


@pytest.fixture(scope="module")
def encoded(tmp_path_factory, datasets):
    """Encode each case once: name -> .sgim path."""
    out = tmp_path_factory.mktemp("player")
    clips = {}
    for ds in {c[0] for c in CASES.values()}:
        if ds.endswith(".glb"):  # an asset, encoded whole
            clips[ds] = datasets / ds
            continue
        src = datasets / ds / "anim.npz"
        if not src.is_file():
            pytest.skip(f"dataset {src} is missing")
        a = np.load(src)
        clip = out / f"{ds}{FRAMES}.npz"
        np.savez(clip, vertices=a["vertices"][:FRAMES], faces=a["faces"], fps=a["fps"])
        clips[ds] = clip
    files = {}
    for name, (ds, extra, _) in CASES.items():
        path = out / f"{name}.sgim"
        _skingim("encode", str(clips[ds]), "-o", str(path), "--no-progress", "--json", *extra)
        files[name] = path
    return files


@pytest.fixture(scope="module")
def browser():
    drv = headless_chromium(CHROMIUM, DRIVER, "960,720", 120)
    yield drv
    drv.quit()


def _open(browser, path, timeout=90.0, rate=None) -> dict:
    """Serve `path` with skingim.commands.view, load it, wait for ready or error."""
    from skingim.commands.view import serve

    server, url = serve(path, 0, rate=rate)
    browser._skingim_server = server
    browser.get(url + "&autoplay=0")
    t0 = time.time()
    state = None
    while time.time() - t0 < timeout:
        state = browser.execute_script("return window.skingim ? window.skingim.state : null")
        if state in ("ready", "error"):
            break
        time.sleep(0.1)
    api = browser.execute_script("return {state: window.skingim.state, error: window.skingim.error, "
                                 "stats: window.skingim.stats}")
    api["message"] = browser.execute_script(
        "const m = document.getElementById('message'); return m.hidden ? '' : m.textContent")
    return api


def _close(browser):
    server = getattr(browser, "_skingim_server", None)
    if server is not None:
        server.shutdown()
        server.server_close()
        browser._skingim_server = None


def _snapshot(browser, script="return window.skingim.snapshot()", *args) -> np.ndarray:
    import cv2

    url = browser.execute_script(script, *args)
    data = base64.b64decode(url.split(",", 1)[1])
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).astype(np.int16)


def _reference_surface(surface, faces=None) -> dict | None:
    """What window.skingim.renderReference draws beside the positions, from a `skingim.animation.Surface`
    (the input's, or the Python decoder's): UV set 0, COLOR_0, and the base colour (factor and
    texture image bytes with its sampler) of the first face's material; None without a surface (the
    plain shading). `faces` (m,3) are drawn instead of the player's decoded ones when given."""
    if surface is None or surface.is_empty():
        return None
    out = {"uv": None if not surface.uv else np.asarray(surface.uv[0]).ravel().tolist(),
           "colors": None if surface.colors is None else np.asarray(surface.colors).ravel().tolist(),
           "factor": [1.0, 1.0, 1.0, 1.0], "image": None, "mimeType": None, "sampler": None,
           "faces": None if faces is None else np.asarray(faces).ravel().tolist()}
    fm = surface.face_material
    mi = int(fm[0]) if fm is not None and len(fm) else -1
    if surface.materials and mi >= 0:
        pbr = surface.materials[mi].get("pbrMetallicRoughness", {})
        out["factor"] = [float(x) for x in pbr.get("baseColorFactor", out["factor"])]
        if "baseColorTexture" in pbr:
            tex = surface.textures[pbr["baseColorTexture"]["index"]]
            mime, data = surface.images[tex["source"]]
            out.update(image=base64.b64encode(bytes(data)).decode("ascii"), mimeType=mime,
                       sampler=surface.samplers[tex["sampler"]] if "sampler" in tex else None)
    return out


@needs_browser
@pytest.mark.parametrize("name", list(CASES))
def test_vertex_shader_matches_python_decoder(browser, encoded, name):
    from skingim.codec.decoder import Decoder

    path = encoded[name]
    api = _open(browser, path)
    try:
        assert api["state"] == "ready", api
        with Decoder(path) as d:
            ref = list(d.frames())
            n = d.n_vertices
            surface = _reference_surface(d.surface)
            assert api["stats"]["vertices"] == n
            assert api["stats"]["connectivity"] == d.connectivity
            # the file has the rest domain the case is meant to cover, and the page read it as such
            assert d.manifest.get("rest_domain", "gim") == CASES[name][2]
            assert api["stats"]["restDomain"] == CASES[name][2]
            if name == "cow_original_fine":
                assert d.manifest["original"]["weight_bits"] > 8
            if name == "cow_original_basis":
                assert d.manifest["stream"]["basis"]["components"] == 6
        worst = 0.0
        for f in (0, 5, FRAMES - 1):
            js = np.asarray(browser.execute_script(f"return window.skingim.readback({f})"), dtype=np.float64)
            assert js.shape == (3 * n,)
            P = ref[f]
            diag = float(np.linalg.norm(P.max(0) - P.min(0)))
            err = float(np.abs(js.reshape(n, 3) - P).max()) / diag
            worst = max(worst, err)
            assert err <= TOL, f"{name} frame {f}: max error {err:.3g} of the diagonal"
        sys.stderr.write(f"player {name}: max readback error {worst:.3g} of the diagonal\n")
        # the frames differ from each other, so the comparison is not passing on a static mesh
        assert np.abs(ref[0] - ref[FRAMES - 1]).max() > 100 * TOL * diag
        # screenshot of the GPU decode against a rendering of the Python decode (same camera)
        browser.execute_script("return window.skingim.setFrame(5)")
        gpu = _snapshot(browser)
        cpu = _snapshot(browser, "return window.skingim.renderReference(arguments[0], arguments[1])",
                        ref[5].ravel().tolist(), surface)
        background = np.array([245, 240, 237])  # BGR of the clear colour (0.93, 0.94, 0.96)
        covered = (np.abs(gpu - background).max(axis=2) > 12).mean()
        assert covered > 0.03, f"{name}: the mesh covers only {covered:.1%} of the canvas"
        diff = np.abs(gpu - cpu).max(axis=2)
        sys.stderr.write(f"player {name}: screenshot vs reference mean {diff.mean():.3f}, "
                         f"{(diff > 40).mean():.4%} pixels off by > 40, mesh covers {covered:.1%}\n")
        assert diff.mean() < 1.0 and (diff > 40).mean() < 0.002, \
            f"{name}: screenshot differs from the reference render (mean {diff.mean():.2f})"
    finally:
        _close(browser)


@pytest.fixture(scope="module")
def cesiumman(tmp_path_factory, datasets):
    """CesiumMan.glb encoded whole with the defaults (a textured asset): (glb, .sgim)."""
    src = datasets / "cesiumman" / "CesiumMan.glb"
    if not src.is_file():
        pytest.skip(f"dataset {src} is missing")
    path = tmp_path_factory.mktemp("textured") / "cesiumman.sgim"
    _skingim("encode", str(src), "-o", str(path), "--no-progress", "--json")
    return src, path


@needs_browser
def test_textured_cesiumman_looks_like_the_input(browser, cesiumman, tmp_path):
    """CesiumMan.glb encoded whole with the defaults plays textured: the page's UVs and carried
    normals are the Python decoder's, and a frame it skins and draws with the decoded base colour
    texture matches a drawing of the INPUT (the glb's own positions of that frame, faces, UVs and
    JPEG, loaded by skingim.io) by the page's reference path; the same drawing without the texture
    differs clearly, so a page that does not apply the texture fails."""
    import cv2
    from skingim.codec.decoder import Decoder
    from skingim.io import load_animation

    src, path = cesiumman
    anim = load_animation(src)
    k = 20
    api = _open(browser, path)
    try:
        assert api["state"] == "ready", api
        info = api["stats"]["surface"]
        assert info["textured"] and info["mimeType"] == "image/jpeg" and info["limit"] is None, info
        mime, data = anim.surface.images[0]
        assert info["imageBytes"] == len(data)
        with Decoder(path) as d:
            sf = d.surface
            Y = next(d.frames(k))
        att = browser.execute_script("return window.skingim.surfaceAttributes()")
        uv = np.asarray(att["uv"]).reshape(-1, 2)
        assert np.abs(uv - sf.uv[0]).max() < 1e-6  # the Draco TEX_COORD mapped to the input's order
        assert np.abs(uv - anim.surface.uv[0]).max() < 2.0 / 4096  # 12-bit UVs
        assert np.abs(np.asarray(att["normals"]).reshape(-1, 3) - sf.normals).max() < 1e-5
        assert browser.execute_script(f"return window.skingim.setFrame({k})") is True
        gpu = _snapshot(browser)
        P = anim.P[k].ravel().tolist()
        inp = _snapshot(browser, "return window.skingim.renderReference(arguments[0], arguments[1])", P,
                        _reference_surface(anim.surface, anim.F))
        plain = _snapshot(browser, "return window.skingim.renderReference(arguments[0])", P)
        # the input's surface on the Python decoder's positions: the surface path alone
        dec = _snapshot(browser, "return window.skingim.renderReference(arguments[0], arguments[1])",
                        Y.ravel().tolist(), _reference_surface(anim.surface, anim.F))
        for name, img in (("gpu", gpu), ("input", inp), ("plain", plain), ("decoded", dec)):
            cv2.imwrite(str(tmp_path / f"cesiumman_{name}.png"), img.astype(np.uint8))
        background = np.array([245, 240, 237])  # BGR of the clear colour (0.93, 0.94, 0.96)
        mask = (np.abs(gpu - background).max(axis=2) > 12) | (np.abs(inp - background).max(axis=2) > 12)
        assert mask.mean() > 0.03, f"the man covers only {mask.mean():.1%} of the canvas"
        d_in = np.abs(gpu - inp).max(axis=2)[mask]
        d_plain = np.abs(gpu - plain).max(axis=2)[mask]
        d_dec = np.abs(gpu - dec).max(axis=2)[mask]
        sys.stderr.write(f"player cesiumman frame {k}: textured vs input mean {d_in.mean():.2f} / 255 over "
                         f"the {mask.mean():.1%} of the canvas the man covers, {(d_in > 40).mean():.2%} of "
                         f"those pixels off by > 40; vs the input's surface on the decoded positions mean "
                         f"{d_dec.mean():.2f}, {(d_dec > 40).mean():.2%} off by > 40; vs untextured shading "
                         f"mean {d_plain.mean():.2f}, {(d_plain > 40).mean():.1%} off by > 40 "
                         f"(screenshots in {tmp_path})\n")
        # the input's positions differ from the decoded ones by the codec's error (edges move by a
        # pixel); on the decoded positions only the 12-bit UVs and the face order differ
        assert d_in.mean() < 6.0 and (d_in > 40).mean() < 0.05, d_in.mean()
        assert d_dec.mean() < 1.0 and (d_dec > 40).mean() < 0.005, d_dec.mean()
        assert d_plain.mean() > 5 * d_in.mean() and (d_plain > 40).mean() > 0.3, d_plain.mean()
    finally:
        _close(browser)


@needs_browser
@pytest.mark.parametrize("member,junk,expect", [
    ("image_0", b"not a jpeg", "image member image_0 (image/jpeg) cannot be decoded as an image"),
    ("materials", b'{"materials": [', "member 'materials' is malformed"),
])
def test_broken_surface_member_shows_a_message(browser, cesiumman, tmp_path, member, junk, expect):
    """A textured file whose image member is not an image, or whose materials member is not JSON (the
    Python decoder refuses that too; it does not decode images)."""
    from skingim.codec.decoder import Decoder
    from skingim.errors import FormatError

    bad = tmp_path / f"bad_{member}.sgim"
    rewrite_container(cesiumman[1], bad, {member: junk})
    api = _open(browser, bad)
    try:
        assert api["state"] == "error"
        assert expect in api["message"] and bad.name in api["message"], api
        if member == "materials":
            with pytest.raises(FormatError, match=expect):
                Decoder(bad)
    finally:
        _close(browser)


@needs_browser
# the gim case is slow: its shader path is also checked by test_vertex_shader_matches_python_decoder
@pytest.mark.parametrize("name", ["horse_original",
                                  pytest.param("horse_original_gim", marks=pytest.mark.slow)])
def test_frame_rate_and_cpu_time(browser, encoded, name):
    """The page's own measurements on horse_gallop, connectivity original: rest domain vertices (the
    defaults) and gim."""
    api = _open(browser, encoded[name])
    try:
        assert api["state"] == "ready", api
        # 36 draws (each of the 12 frames 3 times): the 120 of the page's default took over selenium's
        # 120 s read timeout in software WebGL on a loaded machine
        bench = browser.execute_script("return window.skingim.bench(36)")
        stats = browser.execute_script("return window.skingim.stats")
        sys.stderr.write(f"player measurements {name}: " + json.dumps({"bench": bench, "stats": stats})
                         + "\n")
        assert bench["fps"] > 1.0
        # the JS work per frame is a few uploads and draw calls; the target is < 2 ms, the bound here
        # leaves room for a loaded CI machine
        assert bench["cpuMsMedian"] < 10.0, bench
        # the wireframe toggle draws the edges instead of the shaded surface
        filled = _snapshot(browser)
        browser.find_element("id", "wire").click()
        wire = _snapshot(browser)
        dark = lambda img: (img.max(axis=2) < 60).mean()  # noqa: E731
        assert dark(wire) > 0.01 and dark(filled) < 0.001, (dark(wire), dark(filled))
        # play / pause advances the frame at the file's rate
        browser.find_element("id", "play").click()
        time.sleep(1.0)
        browser.find_element("id", "play").click()
        assert browser.execute_script("return window.skingim.frame") != 0
    finally:
        _close(browser)


@needs_browser
def test_open_a_local_file(browser, encoded):
    """The file chooser (the drop target takes the same path): a File read with its stream()."""
    from skingim.codec.decoder import Decoder

    api = _open(browser, encoded["horse_original"])
    try:
        assert api["state"] == "ready"
        path = encoded["cow_gim"]
        browser.find_element("id", "fileInput").send_keys(str(path))
        t0 = time.time()
        while time.time() - t0 < 60:
            st = browser.execute_script(
                "return [window.skingim.state, document.getElementById('title').textContent]")
            if st == ["ready", path.name] or st[0] == "error":
                break
            time.sleep(0.1)
        assert st == ["ready", path.name], st
        with Decoder(path) as d:
            P = next(d.frames(3))
        js = np.asarray(browser.execute_script("return window.skingim.readback(3)")).reshape(-1, 3)
        assert js.shape == P.shape
        assert np.abs(js - P).max() <= TOL * np.linalg.norm(P.max(0) - P.min(0))
    finally:
        _close(browser)


@needs_browser
def test_starts_after_the_first_segment_and_seeks_by_range(browser, encoded):
    """Over a slow link (8 kB/s) the page is ready once the rest package and segment 0 have arrived;
    a seek to the last segment hops over the segment headers and fetches it by range request, and
    the page still decodes exactly."""
    from skingim.codec.decoder import Decoder
    from skingim.container import ContainerReader

    path = encoded["horse_segments"]
    size = path.stat().st_size
    with ContainerReader(path) as r:
        segs = r.segments
        assert len(segs) == 4
        seg0_end = segs[0].start + segs[0].size
    t0 = time.time()
    api = _open(browser, path, timeout=120, rate=8000.0)
    try:
        assert api["state"] == "ready", api
        st = api["stats"]
        sys.stderr.write("player streaming: " + json.dumps({k: st.get(k) for k in (
            "restBytes", "restReadyAtMs", "startBytes", "readyMs", "digests")}) + f", file {size} bytes, "
            f"segment 0 ends at byte {seg0_end}\n")
        assert st["digests"] is True  # SHA-256 checked through SubtleCrypto
        assert st["restBytes"] < st["startBytes"] < size
        assert st["startBytes"] <= seg0_end + 8192  # a few chunks of slack in the pipe
        assert time.time() - t0 < 0.95 * size / 8000.0 + 10  # did not wait for the whole file
        assert browser.execute_script("return window.skingim.setFrame(11)") is True
        after = browser.execute_script("return window.skingim.stats")
        sys.stderr.write(f"player seek: {after['headerHops']} header hops, {after['rangeRequests']} range "
                         "requests\n")
        assert after["headerHops"] >= 1 and after["rangeRequests"] >= 2, after
        with Decoder(path) as d:
            ref = list(d.frames())
        for f in (1, 4, FRAMES - 1):
            js = np.asarray(browser.execute_script(f"return window.skingim.readback({f})")).reshape(-1, 3)
            P = ref[f]
            assert np.abs(js - P).max() <= TOL * np.linalg.norm(P.max(0) - P.min(0)), f
    finally:
        _close(browser)


@needs_browser
def test_cut_off_file_plays_its_whole_segments(browser, encoded, tmp_path):
    """A file cut inside segment 2 plays segments 0 and 1 (as the Python decoder does) and says the
    rest is missing; a seek past the cut says so too."""
    from skingim.codec.decoder import Decoder
    from skingim.container import ContainerReader

    src = encoded["horse_segments"]
    with ContainerReader(src) as r:
        cut = r.segments[2].start + 100
        avail = r.segments[1].stop
    bad = tmp_path / "cut.sgim"
    bad.write_bytes(src.read_bytes()[:cut])
    api = _open(browser, bad)
    try:
        assert api["state"] == "ready", api
        t0 = time.time()
        avail_js = "return window.skingim.availableFrames"
        while browser.execute_script(avail_js) is None and time.time() - t0 < 30:
            time.sleep(0.1)
        assert browser.execute_script("return window.skingim.availableFrames") == avail
        msg = browser.execute_script("return document.getElementById('message').textContent")
        assert "cut off" in msg and "missing" in msg and "segment 2" in msg and bad.name in msg, msg
        with Decoder(bad) as d:
            assert d.available_frames == avail
            P = list(d.frames(0, avail))[avail - 1]
        js = np.asarray(browser.execute_script(f"return window.skingim.readback({avail - 1})")).reshape(-1, 3)
        assert np.abs(js - P).max() <= TOL * np.linalg.norm(P.max(0) - P.min(0))
        assert browser.execute_script("return window.skingim.setFrame(10)") is False
        msg = browser.execute_script("return document.getElementById('message').textContent")
        assert "not in the file" in msg, msg
    finally:
        _close(browser)


@needs_browser
@pytest.mark.parametrize("damage,expect", [
    ("truncate", "truncated"),
    ("flip", "checksum"),
    ("text", "not a .sgim file"),
])
def test_broken_file_shows_a_message(browser, encoded, tmp_path, damage, expect):
    data = bytearray(encoded["horse_original"].read_bytes())
    if damage == "truncate":
        data = data[: len(data) * 2 // 3]
    elif damage == "flip":
        data[len(data) // 2] ^= 0x40
    else:
        data = bytearray(b"solid horse\nendsolid\n")
    bad = tmp_path / f"{damage}.sgim"
    bad.write_bytes(bytes(data))
    api = _open(browser, bad)
    try:
        assert api["state"] == "error"
        assert expect in api["message"] and bad.name in api["message"], api
        # the same file is refused by the Python reader too
        r = _skingim("info", str(bad), check=False)
        assert r.returncode == 2
    finally:
        _close(browser)


def _rewrite(src, dst, replace: dict):
    """Copy a container with some rest members replaced (valid checksums and digests: only the
    member's content is wrong)."""
    rewrite_container(src, dst, replace)


@needs_browser
@pytest.mark.parametrize("member,expect", [
    ("mesh", "mesh member is corrupt"),
    ("weights", "bytes, its counts need"),
])
def test_broken_vertex_rest_package_shows_a_message(browser, encoded, tmp_path, member, expect):
    """A vertex-domain file whose container is sound but whose mesh member is not Draco, or whose
    weights member holds the influence counts (one a vertex) and nothing after them."""
    from skingim.codec.decoder import Decoder
    from skingim.codec.packing import pack
    from skingim.container import ContainerReader
    from skingim.errors import FormatError

    src = encoded["horse_original"]
    with ContainerReader(src) as r:
        n = r.manifest["original"]["vertices"]
    bad = tmp_path / f"bad_{member}.sgim"
    junk = {"mesh": pack(b"not a draco mesh"), "weights": pack(bytes([1]) * n)}[member]
    _rewrite(src, bad, {member: junk})
    api = _open(browser, bad)
    try:
        assert api["state"] == "error"
        assert expect in api["message"] and bad.name in api["message"], api
        with pytest.raises(FormatError, match=expect):  # the Python decoder refuses it alike
            Decoder(bad)
    finally:
        _close(browser)


def test_view_serves_the_player_and_byte_ranges(encoded_small):
    """`skingim view --no-browser --port 0` prints the address; the file is served with Range."""
    proc = subprocess.Popen([sys.executable, "-m", "skingim.cli", "view", str(encoded_small), "--port", "0",
                             "--no-browser"], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line, line
        url = line.split(" at ", 1)[1].split()[0]
        base = url.split("/?", 1)[0]
        media = urllib.request.unquote(url.split("file=", 1)[1])
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "src/player.js" in page
        js = urllib.request.urlopen(base + "/src/player.js", timeout=10)
        assert js.headers["Content-Type"].startswith("text/javascript")
        whole = encoded_small.read_bytes()
        req = urllib.request.Request(base + media, headers={"Range": "bytes=8-27"})
        with urllib.request.urlopen(req, timeout=10) as r:
            assert r.status == 206
            assert r.headers["Content-Range"] == f"bytes 8-27/{len(whole)}"
            assert r.read() == whole[8:28]
        req = urllib.request.Request(base + media, headers={"Range": "bytes=-20"})
        with urllib.request.urlopen(req, timeout=10) as r:
            assert r.read() == whole[-20:]
        assert urllib.request.urlopen(base + media, timeout=10).read() == whole
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + "/../../etc/passwd", timeout=10)
        assert e.value.code == 404
    finally:
        proc.terminate()
        proc.wait(10)


def test_view_missing_file_is_one_line_error(tmp_path):
    r = _skingim("view", str(tmp_path / "nope.sgim"), "--no-browser", check=False)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "nope.sgim" in r.stderr


@pytest.fixture
def encoded_small(tmp_path):
    """A real container written by ContainerWriter (no encode needed for the server test)."""
    from skingim.container import ContainerWriter

    path = tmp_path / "small.sgim"
    with ContainerWriter(path, {"members": ["a"]}) as w:
        w.add("a", bytes(range(256)) * 4)
    return path


def _draco_inner_tail(data: bytes) -> bytes:
    """A "draco-order" mesh member whose Draco part holds 4 bytes after the Draco mesh."""
    size = int.from_bytes(data[:4], "little")
    return (size + 4).to_bytes(4, "little") + data[4:4 + size] + b"\0" * 4 + data[4 + size:]


@needs_browser
@pytest.mark.parametrize("case,member,tail,expect", [
    ("horse_original", "mesh", "inner", "bytes after the Draco mesh"),
    ("horse_original", "mesh", "append", "corrupt"),
    ("horse_original", "weights", "twice", "concatenated streams are refused"),
    ("horse_original", "s0/poses", "append", "corrupt"),
    ("horse_original_gim", "faces", "append", "corrupt"),
])
def test_member_with_a_tail_shows_a_message(browser, encoded, tmp_path, case, member, tail, expect):
    """Bytes after a member's compressed stream (valid checksums and digests): the player refuses
    the file with a message naming it, as the Python decoder does."""
    from skingim.codec.decoder import Decoder
    from skingim.errors import FormatError

    from tests.test_trailing_bytes import rewrite

    fn = {"inner": _draco_inner_tail, "append": lambda d: d + b"junk", "twice": lambda d: d + d}[tail]
    bad = tmp_path / f"tail_{member.replace('/', '_')}.sgim"
    rewrite(encoded[case], bad, member, fn)
    api = _open(browser, bad)
    try:
        assert api["state"] == "error"
        assert expect in api["message"] and bad.name in api["message"], api
        with pytest.raises(FormatError, match="corrupt"):  # the Python decoder refuses it alike
            with Decoder(bad) as d:
                for _ in d.frames():
                    pass
    finally:
        _close(browser)


_PLAY_SCRIPT = """
const [speed, loop, ms, done] = [arguments[0], arguments[1], arguments[2], arguments[arguments.length - 1]];
(async () => {
const api = window.skingim;
api.pause();
// a small canvas: software GL draws each frame in a few ms, so the timing is the player's
const c = document.getElementById('view');
Object.assign(c.style, {position: 'fixed', left: '0', top: '0', width: '240px', height: '160px'});
await new Promise((r) => setTimeout(r, 300));
await api.setFrame(0);
const sel = document.getElementById('speed');
sel.value = String(speed);
sel.dispatchEvent(new Event('change'));
const box = document.getElementById('loop');
if (box.checked !== loop) box.click();
const seen = [0];
// [ms since play at the start of the player's animation-frame callback that chose it, frame]
// each time the frame label changes (showFrame): the time the frame was chosen, not drawn
const shown = [];
let fps = null, stopped = null, tick = null;
const raf = window.requestAnimationFrame.bind(window);
window.requestAnimationFrame = (cb) => raf((ts) => { tick = performance.now() - t0; cb(ts); });
const label = document.getElementById('frameLabel');
const obs = new MutationObserver(() => shown.push([tick, parseInt(label.textContent, 10) - 1]));
obs.observe(label, {childList: true, characterData: true, subtree: true});
const t0 = performance.now();
document.getElementById('play').click();
const poll = () => {
  const t = performance.now() - t0;
  if (api.frame !== seen[seen.length - 1]) seen.push(api.frame);
  const text = document.getElementById('fps').textContent;
  if (t > 900 && api.playing()) fps = text;
  if (!api.playing() && stopped === null) stopped = t;
  if (t < ms) raf(poll);
  else {
    const playing = api.playing();
    obs.disconnect();
    window.requestAnimationFrame = raf;
    api.pause();
    const fpsPaused = document.getElementById('fps').textContent;
    done({seen, shown, fps, stopped, playing, last: api.frame, fpsPaused});
  }
};
raf(poll);
})();
"""


@needs_browser
def test_page_explains_orbit_zoom_and_drop(browser, encoded):
    """The page says how to orbit, zoom and open a file, and has the speed, loop and fps controls."""
    api = _open(browser, encoded["horse_original"])
    try:
        assert api["state"] == "ready", api
        help_text = browser.find_element("id", "help").text.lower()
        for word in ("drag", "orbit", "zoom", "drop"):
            assert word in help_text, help_text
        for el in ("speed", "loop", "fps"):
            assert browser.find_element("id", el).is_displayed()
        assert browser.find_element("id", "loop").is_selected()  # loops by default
    finally:
        _close(browser)


@needs_browser
def test_fps_readout_and_loop_on(browser, encoded):
    """While playing, the readout shows the frames shown per second (a number); paused, a dash. With
    loop on (the default) the 12-frame clip wraps to its start and keeps playing."""
    api = _open(browser, encoded["horse_original"])
    try:
        assert api["state"] == "ready", api
        r = browser.execute_async_script(_PLAY_SCRIPT, 1, True, 2500)
        m = re.fullmatch(r"(\d+(?:\.\d)?) fps", r["fps"] or "")
        assert m and 0.5 < float(m.group(1)) < 200, r
        assert r["fpsPaused"] == "- fps", r
        assert r["playing"] and r["stopped"] is None, r
        # wrapped: the frames went past the last one back to the start at least once
        assert any(b < a for a, b in zip(r["seen"], r["seen"][1:], strict=False)), r["seen"]
    finally:
        _close(browser)


@needs_browser
def test_speed_and_loop_off(browser, encoded):
    """Loop off: the playback stops at the last frame and stays there, the frames shown in order.
    Speed: each frame shown is the one of speed x fps frames a second since play (to the frame, at
    the moment it was chosen; a slow machine shows fewer of them), so speed 0.5 shows the frames
    twice as fast as speed 0.25."""
    api = _open(browser, encoded["horse_original"])
    try:
        assert api["state"] == "ready", api
        k = api["stats"]["frames"]
        fps = api["stats"]["fps_file"]
        checked = 0
        for speed in (0.5, 0.25):
            rate = speed * fps / 1000  # frames a millisecond
            r = browser.execute_async_script(_PLAY_SCRIPT, speed, False, (k / rate) + 2500)
            assert r["stopped"] is not None and not r["playing"], r
            assert r["last"] == k - 1 and r["seen"][-1] == k - 1, r
            assert r["seen"] == sorted(set(r["seen"])), r["seen"]  # forward only, no wrap
            assert r["stopped"] >= (k - 1) / rate - 20, r  # not before its time
            for t, f in r["shown"]:
                assert f <= rate * t + 1, (speed, r["shown"])  # never ahead of the clock
                if 0 < f < k - 1:
                    assert abs(f - rate * t) <= 1.0, (speed, r["shown"])
                    checked += 1
        assert checked >= 2
    finally:
        _close(browser)
