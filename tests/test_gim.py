"""Multi-chart geometry images: topology, error, quantization, files, CLI (real and closed-form data)."""

import json

import numpy as np
import pytest
from skingim.errors import FormatError, SkingimError
from skingim.gim import QMAX, GeometryImage, dequantize, generate_gim, gim_report, quantize


def _frame0(datasets, name):
    d = np.load(datasets / name / "anim.npz")
    return d["vertices"][0].astype(np.float64), d["faces"].astype(np.int64)


def _assert_topology_kept(r):
    assert r["components_out"] == r["components_in"]
    assert r["boundary_loops_out"] == r["boundary_loops_in"]
    assert r["nonmanifold_edges_out"] == r["nonmanifold_edges_in"] == 0
    assert r["flipped_faces_out"] == 0
    assert r["degenerate_faces_out"] <= r["degenerate_faces_in_16bit"]


@pytest.fixture(scope="module")
def horse(datasets):
    return _frame0(datasets, "horse_gallop")


@pytest.fixture(scope="module")
def horse_reports(horse):
    V, F = horse
    return {w: gim_report(generate_gim(V, F, width=w), V, F) for w in (64, 128, 256)}


def test_horse_topology_kept_at_every_width(horse_reports):
    for w, r in horse_reports.items():
        assert r["width"] == w
        _assert_topology_kept(r)


def test_horse_error_decreases_with_width(horse_reports):
    mean = [horse_reports[w]["hausdorff_mean_pct"] for w in (64, 128, 256)]
    mx = [horse_reports[w]["hausdorff_max_pct"] for w in (64, 128, 256)]
    assert mean[0] > mean[1] > mean[2]
    assert mx[0] > mx[2]
    # the targets (paper at 256 on its snake: mean 0.041, max 0.40)
    assert horse_reports[256]["hausdorff_mean_pct"] <= 0.05
    assert horse_reports[256]["hausdorff_max_pct"] <= 0.5
    assert horse_reports[64]["hausdorff_mean_pct"] <= 0.15


def test_elastic_cow_closed_in_closed_out(datasets):
    V, F = _frame0(datasets, "elastic_cow")
    r = gim_report(generate_gim(V, F, width=128), V, F, hausdorff=False)
    assert r["boundary_loops_in"] == 0 and r["boundary_loops_out"] == 0
    _assert_topology_kept(r)


def test_chicken_41_components_kept(datasets):
    V, F = _frame0(datasets, "chicken_crossing")
    r = gim_report(generate_gim(V, F, width=128), V, F, hausdorff=False)
    assert r["components_in"] == 41
    _assert_topology_kept(r)


def test_small_width_never_crashes_and_reports(datasets):
    V, F = _frame0(datasets, "chicken_crossing")
    r = gim_report(generate_gim(V, F, width=32), V, F, hausdorff=False)
    assert r["vanished_components"] == r["components_in"] - r["components_out"]


def test_quantization_round_trip_bound():
    rng = np.random.default_rng(0)
    X = rng.uniform(-3, 5, size=(10000, 3))
    o, s = X.min(0), X.max(0) - X.min(0)
    err = np.abs(dequantize(quantize(X, o, s), o, s) - X)
    bound = s / (2 * QMAX)
    assert np.all(err <= bound * (1 + 1e-9))
    assert np.all(err.max(axis=0) > 0.9 * bound)  # the bound is tight


def _cube():
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


def test_cube_closed_form():
    V, F = _cube()
    gi = generate_gim(V, F, width=64)
    Vr, Fr = gi.reconstruct()
    # every reconstructed vertex lies on the cube's surface, up to the 16-bit quantization bound
    d_face = np.min(np.minimum(np.abs(Vr), np.abs(Vr - 1)), axis=1)
    assert d_face.max() <= 1 / (2 * QMAX) + 1e-12
    assert np.all((Vr >= -1e-12) & (Vr <= 1 + 1e-12))
    r = gim_report(gi, V, F)
    _assert_topology_kept(r)
    assert r["boundary_loops_out"] == 0
    # a flat-faced solid is resampled exactly: Hausdorff only sees quantization
    assert r["hausdorff_max_pct"] < 1e-3
    # volume of the closed reconstruction equals the cube's
    vol = np.sum(np.einsum("ij,ij->i", Vr[Fr[:, 0]], np.cross(Vr[Fr[:, 1]], Vr[Fr[:, 2]]))) / 6
    np.testing.assert_allclose(vol, 1.0, atol=1e-4)


def test_save_load_round_trip(tmp_path, horse):
    V, F = horse
    gi = generate_gim(V, F, width=64, normals=True)
    sizes = gi.save(tmp_path)
    assert set(sizes) == {"gim.png", "normals.png", "gim.json"}
    assert all((tmp_path / f).stat().st_size == n for f, n in sizes.items())
    back = GeometryImage.load(tmp_path)
    V1, F1 = gi.reconstruct()
    V2, F2 = back.reconstruct()
    np.testing.assert_array_equal(F1, F2)
    np.testing.assert_array_equal(V1, V2)
    assert back.normals.shape == (gi.height, gi.width, 3)


def test_bad_files_and_parameters(tmp_path, horse):
    V, F = horse
    with pytest.raises(SkingimError, match="width"):
        generate_gim(V, F, width=16)
    gi = generate_gim(V, F, width=32)
    gi.save(tmp_path)
    main = json.loads((tmp_path / "gim.json").read_text())
    main["version"] = 99
    (tmp_path / "gim.json").write_text(json.dumps(main))
    with pytest.raises(FormatError, match="version"):
        GeometryImage.load(tmp_path)
    (tmp_path / "gim.json").write_text("{not json")
    with pytest.raises(FormatError, match="gim.json"):
        GeometryImage.load(tmp_path)
    gi.save(tmp_path)
    data = (tmp_path / "gim.png").read_bytes()
    (tmp_path / "gim.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError):
        GeometryImage.load(tmp_path)
    (tmp_path / "gim.png").unlink()
    with pytest.raises(FormatError, match="missing"):
        GeometryImage.load(tmp_path)


def test_cli_gim_json(tmp_path, datasets, capsys):
    from skingim.cli import main

    rc = main(["gim", str(datasets / "elastic_cow" / "anim.npz"), "--width", "64", "-o", str(tmp_path),
               "--json"])
    assert rc == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("width", "height", "charts", "l2_stretch", "texels_used", "bytes", "boundary_loops_in",
                "boundary_loops_out", "components_in", "components_out", "nonmanifold_edges_out",
                "hausdorff_mean_pct", "hausdorff_max_pct", "seconds"):
        assert key in r
    assert (tmp_path / "reconstructed.ply").exists()
    assert r["bytes"] == sum(f.stat().st_size for f in tmp_path.iterdir() if f.name != "reconstructed.ply")
    assert 1.0 <= r["l2_stretch"] < 1.2


def test_cli_gim_bad_frame(tmp_path, datasets, capsys):
    from skingim.cli import main

    rc = main(["gim", str(datasets / "elastic_cow" / "anim.npz"), "--frame", "9999", "--width", "64",
               "-o", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "frame 9999" in err and "anim.npz" in err


def test_gltf_uv_seam_splits_keep_topology(datasets):
    # CesiumMan's vertices are split along UV seams: colocated vertices that xatlas welds inside a
    # chart. Those charts are kept as source faces; the rebuilt mesh keeps all 158 boundary loops.
    import skingim

    anim = skingim.load_animation(datasets / "cesiumman" / "CesiumMan.glb")
    V, F = anim.rest_pose, anim.F
    gi = generate_gim(V, F, width=128)
    r = gim_report(gi, V, F, hausdorff=False)
    assert gi.info["loose_charts"] > 0
    assert r["boundary_loops_in"] == 158
    _assert_topology_kept(r)


def test_adaptive_chart_scales_lower_the_max_error(horse, horse_reports):
    V, F = horse
    uniform = gim_report(generate_gim(V, F, width=256, adapt=False), V, F)
    adapted = horse_reports[256]  # the default build (adaptive chart scales) at width 256
    # measured: max 0.315 -> 0.245 with fewer texels (20,715 -> 18,802)
    assert adapted["hausdorff_max_pct"] < 0.9 * uniform["hausdorff_max_pct"]
    assert adapted["texels_used"] <= uniform["texels_used"]
