"""UVs, normals, colours and materials come back with the frames (rest domain "vertices").

Real assets: the shared glTF samples (CesiumMan: one UV set, authored normals, a JPEG texture;
RiggedFigure: normals, an untextured material). Closed forms: two UV sets, normals that the mesh's
own faces give, colours.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from skingim.animation import Animation, Surface
from skingim.cli import main
from skingim.codec import surface as S
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.io import load_animation

GLTF = ["cesiumman/CesiumMan.glb", "riggedfigure/RiggedFigure.glb"]


@pytest.fixture(scope="module", params=GLTF)
def gltf_encoded(request, datasets, tmp_path_factory):
    anim = load_animation(datasets / request.param)
    out = tmp_path_factory.mktemp("surface") / "a.sgim"
    summary = encode_animation(anim, out)
    return anim, out, summary


def test_gltf_surface_round_trips(gltf_encoded):
    anim, out, summary = gltf_encoded
    src = anim.surface
    assert summary["rest_domain"] == "vertices"
    with Decoder(out) as d:
        sf = d.surface
        assert len(sf.uv) == len(src.uv)
        for a, b in zip(sf.uv, src.uv, strict=True):  # within Draco's 12-bit step over the UV range
            step = np.ptp(b, axis=0).max() / (2 ** 12 - 1)
            assert np.abs(a - b).max() <= step
        bound = d.header.original.surface["normal_error_deg"]
        assert bound <= 1.0
        err = S.angle_degrees(sf.normals, src.normals)
        assert err.max() <= bound + 1e-6
        assert sf.materials == src.materials and sf.textures == src.textures
        assert [m for m, _ in sf.images] == [m for m, _ in src.images]
        assert all(a == b for (_, a), (_, b) in zip(sf.images, src.images, strict=True))  # not re-encoded
        np.testing.assert_array_equal(sf.face_material, src.face_material)
        # the input's vertex order and triangles
        np.testing.assert_array_equal(np.sort(d.faces, axis=1)[np.lexsort(np.sort(d.faces, axis=1).T[::-1])],
                                      np.sort(anim.F, axis=1)[np.lexsort(np.sort(anim.F, axis=1).T[::-1])])
        X0 = next(d.frames(0, 1))
        diag = np.linalg.norm(np.ptp(anim.P[0], axis=0))
        assert np.linalg.norm(X0 - anim.P[0], axis=1).max() <= 0.003 * diag * (1 + 1e-9)


def test_carried_normals_follow_the_skin(gltf_encoded):
    """Every frame's normals are the carried rest normals moved by the decoded poses: against the
    input's own skin (its weights and joint matrices) within the normal bound plus the poses'."""
    anim, out, _ = gltf_encoded
    sk = anim.skeleton
    with Decoder(out) as d:
        assert d.header.original.surface["normals"] == "carried"
        worst = 0.0
        for k in range(0, anim.n_frames, 7):
            Y = next(d.frames(k, k + 1))
            N = d.frame_normals(k, Y)
            M = np.einsum("ij,jab->iab", sk.W, sk.R[k])
            ref = np.einsum("iab,ib->ia", M, anim.surface.normals)
            worst = max(worst, float(S.angle_degrees(N, ref).max()))
    assert worst <= 3.0, worst


def test_decode_writes_textured_obj_and_ply(gltf_encoded, tmp_path, capsys):
    import pymeshlab

    anim, out, _ = gltf_encoded
    obj, ply = tmp_path / "obj", tmp_path / "ply"
    assert main(["decode", str(out), "-o", str(obj), "--format", "obj", "--frames", "0:2"]) == 0
    assert main(["decode", str(out), "-o", str(ply), "--frames", "0:2"]) == 0
    names = sorted(p.name for p in obj.iterdir())
    assert "materials.mtl" in names and "frame_0000.obj" in names
    assert len([n for n in names if n.startswith("texture_")]) == len(anim.surface.images)
    for path in (obj / "frame_0001.obj", ply / "frame_0001.ply"):
        ms = pymeshlab.MeshSet()
        ms.load_new_mesh(str(path))
        m = ms.current_mesh()
        assert (m.vertex_number(), m.face_number()) == (anim.n_vertices, anim.n_faces)
        if anim.surface.uv:
            assert m.has_vertex_tex_coord()
            uv = m.vertex_tex_coord_matrix()
            np.testing.assert_allclose(np.column_stack([uv[:, 0], 1 - uv[:, 1]]), anim.surface.uv[0],
                                       atol=2.0 / 4095)
        n = m.vertex_normal_matrix()
        assert np.all(np.abs(np.linalg.norm(n, axis=1) - 1) < 1e-3)


def test_cesiumman_rate_without_its_texture(datasets, tmp_path, capsys):
    """Complete CesiumMan (positions, UVs, normals, weights, poses, material) against gltfpack -cc's
    50,752 bytes of everything but its image (shared/ANCHORS.md): at most half."""
    out = tmp_path / "c.sgim"
    assert main(["encode", str(datasets / "cesiumman" / "CesiumMan.glb"), "-o", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["bytes_images"] == 209908
    assert s["bytes_total"] - s["bytes_images"] <= 50752 / 2


def _plane(n=12):
    """A wavy n x n grid animated over 4 frames, with two UV sets and colours."""
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.column_stack([u.ravel(), v.ravel(), 0.1 * np.sin(3 * u.ravel())])
    q = np.arange(n * n).reshape(n, n)
    F = np.concatenate([np.column_stack([q[:-1, :-1].ravel(), q[:-1, 1:].ravel(), q[1:, 1:].ravel()]),
                        np.column_stack([q[:-1, :-1].ravel(), q[1:, 1:].ravel(), q[1:, :-1].ravel()])])
    P = np.stack([V + [0, 0, 0.05 * k] * np.cos(V[:, :1] * k) for k in range(4)])
    uv = [V[:, :2].copy(), np.column_stack([V[:, 1] * 3 - 1, V[:, 0] * 0.5])]
    col = np.column_stack([V[:, 0], V[:, 1], 1 - V[:, 0], np.ones(len(V))])
    return Animation(P=P, F=F.astype(np.int64), fps=30.0, name="plane",
                     surface=Surface(uv=uv, normals=S.vertex_normals(V, F, "faces"), colors=col))


def test_second_uv_set_colours_and_recomputed_normals(tmp_path):
    anim = _plane()
    out = tmp_path / "p.sgim"
    encode_animation(anim, out, bones=2)
    with Decoder(out) as d:
        entry = d.header.original.surface
        assert entry["normals"] in S.NORMAL_RULES and "normal_bits" not in entry  # the mesh gives them
        assert entry["uv_sets"] == 2 and "uv_sets" in d.reader.names()
        for a, b in zip(d.surface.uv, anim.surface.uv, strict=True):
            assert np.abs(a - b).max() <= np.ptp(b, axis=0).max() / (2 ** 12 - 1)
        np.testing.assert_allclose(d.surface.colors, anim.surface.colors, atol=0.5 / 255 + 1e-9)
        Y = next(d.frames(3, 4))
        np.testing.assert_allclose(d.frame_normals(3, Y), S.vertex_normals(Y, anim.F, entry["normals"],
                                                                           rest=d.rest_vertices))


def test_uv_sets_member_round_trip_and_refusals():
    rng = np.random.default_rng(3)
    uv = [rng.uniform(-2, 5, size=(50, 2)), rng.uniform(0, 1, size=(50, 2))]
    order = rng.permutation(50)
    data, ranges = S.encode_uv_sets(uv, order, 10)
    back = S.decode_uv_sets(data, 50, ranges, order, 10)
    for a, b in zip(back, uv, strict=True):
        assert np.abs(a - b).max() <= 0.5 * np.ptp(b, axis=0).max() / 1023 * (1 + 1e-5) + 1e-6
    from skingim.errors import FormatError

    with pytest.raises(FormatError):
        S.decode_uv_sets(data[:-3], 50, ranges, order, 10)
    with pytest.raises(FormatError):
        S.decode_uv_sets(data, 51, ranges, order, 10)
