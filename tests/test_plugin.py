"""The MeshLab plugin (plugins/filter_skingim) loaded into pymeshlab.

Needs the plugin built (`make plugin`). Without it these tests skip, except under CI (env CI set),
where a missing plugin fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from skingim import filters as sf
from skingim import metrics, pymeshlab_plugin
from skingim.topology import mesh_topology

pytestmark = pytest.mark.plugin


@pytest.fixture(scope="module")
def pml():
    try:
        pymeshlab_plugin.load()
    except ImportError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"CI: the plugin must be built before the tests: {exc}")
        pytest.skip(str(exc))
    import pymeshlab

    return pymeshlab


@pytest.fixture(scope="module")
def horse(datasets):
    d = np.load(datasets / "horse_gallop" / "anim.npz")
    return d["vertices"].astype(np.float64), d["faces"].astype(np.int64)


def test_without_the_plugin_import_is_silent_and_load_gives_the_hint(tmp_path):
    code = (
        "import warnings, sys\n"
        "warnings.simplefilter('error')\n"
        "import skingim, skingim.pymeshlab_plugin as pp\n"
        "assert pp.autoload() is False\n"
        "try:\n"
        "    pp.load()\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    env = dict(os.environ, SKINGIM_PLUGIN=str(tmp_path / "missing.so"))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    assert "make plugin" in r.stdout and "missing.so" in r.stdout


def test_autoload_waits_for_pymeshlab_then_binds_methods(pml):
    # In a fresh process: autoload before pymeshlab is imported, then use the filters.
    code = (
        "import sys, skingim.pymeshlab_plugin as pp\n"
        "assert pp.autoload() is True and 'pymeshlab' not in sys.modules\n"
        "import pymeshlab\n"
        "assert pp.is_loaded(), pp.last_error\n"
        "print(sorted(n for n in pymeshlab.filter_list() if 'skingim' in n))\n"
        "print(hasattr(pymeshlab.MeshSet, 'generate_skingim_geometry_image'))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    names = sorted(s.name for s in sf.FILTERS)
    assert r.stdout.split("\n")[:2] == [str(names), "True"]


def test_every_filter_listed_with_parameters_and_defaults(pml):
    listed = set(pml.filter_list())
    ms = pml.MeshSet()
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int32)
    ms.add_mesh(pml.Mesh(V, F), "tet")
    diag = float(np.sqrt(3.0))
    for spec in sf.FILTERS:
        assert spec.name in listed
        assert callable(getattr(pml.MeshSet, spec.name))
        got = ms.filter_parameter_values(spec.name)
        assert list(got) == [p.name for p in spec.params], spec.name
        ctx = sf._context_of([sf.Layer(0, "tet", V, F, True, True)])
        for p in spec.params:
            want = p.resolved_default(ctx)
            v = got[p.name]
            if p.type == "enum":  # pymeshlab reports enums by index
                choices = p.resolved_choices()
                assert v == (choices.index(want) if isinstance(want, str) else want)
            elif p.type == "percentage":
                np.testing.assert_allclose(float(v), want * diag / 100, atol=1e-12)  # absolute
            elif p.type == "mesh":
                assert int(v) == want if not hasattr(v, "id") else v.id() == want
            elif p.type == "float":
                np.testing.assert_allclose(v, want, rtol=1e-12)
            else:
                assert v == want, (spec.name, p.name, v, want)


def test_gim_filter_on_horse_gallop_frame0(pml, horse):
    P, F = horse
    ms = pml.MeshSet()
    ms.add_mesh(pml.Mesh(P[0], F.astype(np.int32)), "horse0")
    out = ms.generate_skingim_geometry_image(width=128)
    assert ms.mesh_number() == 2 and ms.current_mesh_id() == 1
    m = ms.current_mesh()
    V2, F2 = m.vertex_matrix(), m.face_matrix()
    assert (out["vertices"], out["faces"]) == (len(V2), len(F2))
    assert out["width"] == 128 and out["height"] >= 64 and out["charts"] >= 1
    assert 1.0 <= out["l2_stretch"] < 1.5
    # the rebuilt mesh keeps the topology (the geometry-image issue's zippering requirement)
    t_in, t_out = mesh_topology(P[0], F), mesh_topology(V2, F2)
    assert t_out["components"] == t_in["components"]
    assert t_out["boundary_loops"] == t_in["boundary_loops"]
    assert t_out["nonmanifold_edges"] == 0
    # error at W = 128 sits between the W = 64 (mean <= 0.15 %) and W = 256 (max <= 0.5 %) targets
    assert 0 < out["hausdorff_mean_pct"] <= 0.1
    assert 0 < out["hausdorff_max_pct"] <= 1.0
    assert 10_000 < out["bytes"] < 400_000
    # same numbers as the Python path (the plugin only forwards)
    ref = sf.apply_filter("generate_skingim_geometry_image", [sf.Layer(0, "h", P[0], F, True, True)],
                          width=128).values
    for key in ("width", "height", "charts", "vertices", "faces", "bytes"):
        assert out[key] == ref[key], key
    # Hausdorff samples are random: agree to the sampling noise
    # random sampling: about 0.5 % between runs
    np.testing.assert_allclose(out["hausdorff_mean_pct"], ref["hausdorff_mean_pct"], rtol=2e-2)


def test_wrong_parameters_raise_with_the_message(pml, horse):
    P, F = horse
    ms = pml.MeshSet()
    ms.add_mesh(pml.Mesh(P[0], F.astype(np.int32)), "horse0")
    with pytest.raises(pml.PyMeshLabException, match=r"width: 8 is out of range \[32, 1024\]"):
        ms.generate_skingim_geometry_image(width=8)
    with pytest.raises(pml.PyMeshLabException):
        ms.generate_skingim_geometry_image(no_such_parameter=1)
    with pytest.raises(pml.InvalidEnumException, match="'nope' not found"):  # checked by pymeshlab
        ms.apply_skingim_encode(skinning="nope")
    with pytest.raises(pml.PyMeshLabException, match=r"bones: 600 is out of range \[0, 512\]"):
        ms.apply_skingim_encode(bones=600)  # (0 is automatic: `skingim.codec.stages.bones`)
    with pytest.raises(pml.PyMeshLabException, match="input_path: no such file"):
        ms.apply_skingim_decode(input_path="/nonexistent/x.sgim")
    assert ms.mesh_number() == 1  # failures add no layer


def test_mismatched_layers_raise_naming_the_layer(pml, horse, tmp_path):
    P, F = horse
    ms = pml.MeshSet()
    ms.add_mesh(pml.Mesh(P[0], F.astype(np.int32)), "f0")
    ms.add_mesh(pml.Mesh(P[1], F.astype(np.int32)), "f1")
    keep = F.max(axis=1) < len(P[0]) - 1
    ms.add_mesh(pml.Mesh(P[2][:-1], F[keep].astype(np.int32)), "broken")
    n = len(P[0])
    msg = f"layer 2 'broken' has {n - 1} vertices but layer 0 'f0' has {n}"
    with pytest.raises(pml.PyMeshLabException, match=msg):
        ms.apply_skingim_encode(output_path=str(tmp_path / "x.sgim"))
    assert not (tmp_path / "x.sgim").exists()


def test_reconstruction_error_filter_closed_form(pml, horse):
    # identical sequences: zero error; a sequence shifted by d along x: max = d exactly
    P, F = horse
    d = 0.01
    ms = pml.MeshSet()
    for k in range(2):
        ms.add_mesh(pml.Mesh(P[k], F.astype(np.int32)), f"ref{k}")
    for k in range(2):
        ms.add_mesh(pml.Mesh(P[k] + [d, 0, 0], F.astype(np.int32)), f"test{k}")
    out = ms.get_skingim_reconstruction_error(reference_mesh=0, test_mesh=2)
    assert out["frames"] == 2
    diag = np.linalg.norm(P[:2].max(axis=1) - P[:2].min(axis=1), axis=1)
    np.testing.assert_allclose(out["max_pct"], 100 * d / diag, rtol=0.02)
    assert np.all(np.asarray(out["mean_pct"]) <= np.asarray(out["max_pct"]))
    same = ms.get_skingim_reconstruction_error(reference_mesh=0, test_mesh=0, frames=2)
    np.testing.assert_allclose(same["max_pct"], 0.0, atol=1e-5)  # float noise of the sampling


def test_encode_then_decode_through_the_filters(pml, horse, tmp_path):
    P, F = horse
    k = 4
    ms = pml.MeshSet()
    for f in range(k):
        ms.add_mesh(pml.Mesh(P[f], F.astype(np.int32)), f"frame{f}")
    path = tmp_path / "horse.sgim"
    summary = ms.apply_skingim_encode(output_path=str(path), width=64, bones=8)
    assert path.is_file() and path.stat().st_size > 0
    assert summary["frames"] == k
    ms.apply_skingim_decode(input_path=str(path))
    assert ms.mesh_number() == 2 * k
    err = ms.get_skingim_reconstruction_error(reference_mesh=0, test_mesh=k)
    assert err["frames"] == k
    bound = summary.get("error_bound_pct", summary.get("hausdorff_max_pct", 2.0))
    assert err["avg_mean_pct"] < 1.0 and err["max_max_pct"] <= 1.5 * bound


def test_decoded_layers_carry_uvs_and_the_texture(pml, datasets, tmp_path):
    """A textured glTF decodes into layers with its UVs (vertex and wedge) and its texture image."""
    from skingim.codec.encoder import encode_animation
    from skingim.io import load_animation

    anim = load_animation(datasets / "cesiumman" / "CesiumMan.glb")
    path = tmp_path / "cesiumman.sgim"
    encode_animation(anim, path)
    ms = pml.MeshSet()
    ms.apply_skingim_decode(input_path=str(path), frame_start=3, frame_stop=5)
    assert ms.mesh_number() == 2
    m = ms.current_mesh()
    assert m.has_vertex_tex_coord() and m.has_wedge_tex_coord()
    uv = m.vertex_tex_coord_matrix()
    np.testing.assert_allclose(np.column_stack([uv[:, 0], 1 - uv[:, 1]]), anim.surface.uv[0], atol=2.0 / 4095)
    tex = m.textures()
    assert list(tex) == ["texture_0.jpg"]
    assert (tex["texture_0.jpg"].width(), tex["texture_0.jpg"].height()) == (1024, 1024)


# --------------------------------------------------------------------------------------------------
# Hausdorff errors inside MeshLab: the plugin's vcglib sampler instead of pymeshlab
FLOAT_PLUGIN = pymeshlab_plugin.plugin_path().with_name("libfilter_skingim_float.so")
FLOAT_COMMON = (Path(os.environ.get("SKINGIM_CACHE", Path.home() / ".cache" / "skingim"))
                / "meshlab-gui-float" / "src" / "distrib" / "libmeshlab-common.so")


def _quantized(P, step=1 / 256):
    return np.round(P / step) * step


@pytest.fixture
def vcg_double(pml):
    metrics.use_vcg_sampler(pymeshlab_plugin.plugin_path())  # already loaded by pymeshlab: same handle
    yield
    metrics.use_vcg_sampler(None)


def test_the_double_plugins_sampler_matches_pymeshlab(vcg_double, horse):
    # Same vcglib code, same precision, but each library has its own face/edge sample generator and
    # other tests in this process have drawn from pymeshlab's: equal to the sampling noise (measured
    # spread of repeated pymeshlab calls: 1.2 % of the mean on frame 0 against 1, 0.4 % on a quantized
    # frame; the max, set by the vertex samples, does not move). Bit-identical in a fresh process:
    # test_error_filter_with_the_float_plugin_in_a_system_qt_process compares at equal generator states.
    P, F = horse
    pairs = [(P[0], P[1]), (P[3], _quantized(P[3]))]
    for ref, test in pairs:
        got = {}
        for backend in ("pymeshlab", "vcg"):
            ev = metrics.HausdorffEvaluator(backend=backend)
            ev.set_reference(ref, F)
            got[backend] = ev.compare(test, F)
        a, b = got["pymeshlab"], got["vcg"]
        assert a["n_samples"] == b["n_samples"] > 2 * 30000
        np.testing.assert_allclose(b["max_pct"], a["max_pct"], rtol=1e-6)
        np.testing.assert_allclose(b["mean_pct"], a["mean_pct"], rtol=3e-2)
        np.testing.assert_allclose(b["rms_pct"], a["rms_pct"], rtol=3e-2)
    assert metrics.HausdorffEvaluator().backend == "vcg"  # what the filters then get


def test_the_vcg_sampler_closed_form(vcg_double, horse):
    # a copy shifted by d along x: every sample lies within d of the other surface, the vertices of
    # the x-extreme parts at d
    P, F = horse
    d = 0.01
    ev = metrics.HausdorffEvaluator(samples=10000)
    ev.set_reference(P[0], F)
    r = ev.compare(P[0] + [d, 0, 0], F)
    np.testing.assert_allclose(r["max"], d, rtol=0.02)
    assert r["mean"] <= r["max"] <= d * (1 + 1e-6)
    same = ev.compare(P[0], F)["max"]
    assert same < 1e-7, same  # rounding of the closest-point search


SYSTEM_QT_PROBE = r"""
import ctypes, json, sys
ctypes.CDLL("libQt5Core.so.5", ctypes.RTLD_GLOBAL)  # the system's Qt, as in a MeshLab process
import skingim, skingim.filters as sf
specs = json.loads(sf._meshlab_specs()[0])["filters"]
ctx = json.dumps({"layers": [{"id": 0, "name": "a", "visible": True, "current": True,
                              "n_vertices": 3, "n_faces": 1, "bbox_diag": 1.0}]})
params = [json.loads(sf._meshlab_parameters(s["name"], ctx)[0]) for s in specs]
out = {"filters": len(specs), "errors": [p["error"] for p in params if "error" in p]}
if len(sys.argv) > 1:  # measure with a plugin's sampler, as the filters do inside MeshLab
    import numpy as np
    from skingim import metrics
    ctypes.CDLL(sys.argv[2], ctypes.RTLD_GLOBAL)  # the plugin's libmeshlab-common
    metrics.use_vcg_sampler(sys.argv[1])
    d = np.load(sys.argv[3])
    P, F = d["vertices"].astype(np.float64)[:2], d["faces"]
    Q = np.round(P * 256) / 256
    layers = [sf.Layer(i, f"l{i}", V, F, True, i == 0) for i, V in enumerate([*P, *Q])]
    r = sf.apply_filter("get_skingim_reconstruction_error", layers, reference_mesh=0, test_mesh=2)
    out["error"] = r.values
out["qt"] = sorted({line.split()[-1] for line in open("/proc/self/maps") if "libQt5Core" in line})
out["pymeshlab"] = sorted(m for m in sys.modules if m.startswith("pymeshlab"))
print(json.dumps(out))
"""


# the same error filter in a fresh process on pymeshlab (its sample generator at the same state)
PYMESHLAB_PROBE = r"""
import json, sys
import numpy as np
import pymeshlab  # noqa: F401
import skingim.filters as sf
d = np.load(sys.argv[1])
P, F = d["vertices"].astype(np.float64)[:2], d["faces"]
Q = np.round(P * 256) / 256
layers = [sf.Layer(i, f"l{i}", V, F, True, i == 0) for i, V in enumerate([*P, *Q])]
r = sf.apply_filter("get_skingim_reconstruction_error", layers, reference_mesh=0, test_mesh=2)
print(json.dumps({"error": r.values}))
"""


def _probe(*args, code=SYSTEM_QT_PROBE):
    r = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_filters_module_with_the_system_qt_loaded_does_not_import_pymeshlab():
    out = _probe()
    assert out["filters"] == len(sf.FILTERS) and out["errors"] == []
    assert out["qt"] and all(not p.startswith(sys.prefix) and "pymeshlab" not in p for p in out["qt"])
    assert out["pymeshlab"] == []


@pytest.mark.skipif(not (FLOAT_PLUGIN.is_file() and FLOAT_COMMON.is_file()),
                    reason="the float plugin is not built (make plugin)")
def test_error_filter_with_the_float_plugin_in_a_system_qt_process(datasets):
    # what the error filter does in the stock (float) MeshLab: no pymeshlab, the plugin's float vcglib;
    # against pymeshlab's double sampling, both in fresh processes (same random samples): only the
    # float rounding differs (measured on these frames: 1e-4 to 5e-4 of the mean, 1e-7 of the max)
    anim = datasets / "horse_gallop" / "anim.npz"
    out = _probe(FLOAT_PLUGIN, FLOAT_COMMON, anim)
    assert out["pymeshlab"] == []
    ref = _probe(anim, code=PYMESHLAB_PROBE)["error"]
    got = out["error"]
    assert got["frames"] == ref["frames"] == 2
    np.testing.assert_allclose(got["max_pct"], ref["max_pct"], rtol=1e-3)
    np.testing.assert_allclose(got["mean_pct"], ref["mean_pct"], rtol=2e-3)
    np.testing.assert_allclose(got["rms_pct"], ref["rms_pct"], rtol=2e-3)
