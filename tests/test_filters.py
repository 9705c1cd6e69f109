"""The filter specs of skingim.filters (no MeshLab plugin needed): spec validity, parameter
validation, the JSON bridge the C++ plugin calls, the generated docs, closed-form filter results."""

from __future__ import annotations

import ctypes
import json
import re
from pathlib import Path

import numpy as np
import pytest
from skingim import filters as sf
from skingim.errors import SkingimError

REPO = Path(__file__).resolve().parent.parent


def cube(offset=(0.0, 0.0, 0.0)):
    """Unit cube [0,1]^3 + offset, 8 vertices, 12 outward triangles."""
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int64)
    return V + np.asarray(offset), F


def ctx_of(*layers):
    return sf._context_of(list(layers))


def test_specs_are_complete_and_valid():
    names = [s.name for s in sf.FILTERS]
    assert len(names) == len(set(names)) == 4
    assert set(names) == {"generate_skingim_geometry_image", "apply_skingim_encode",
                          "apply_skingim_decode", "get_skingim_reconstruction_error"}
    V, F = cube()
    ctx = ctx_of(sf.Layer(0, "c", V, F, True, True))
    for s in sf.FILTERS:
        assert re.fullmatch(r"(generate|apply|get|compute|meshing)_[a-z0-9_]+", s.name)
        assert s.meshlab_class in sf.MESHLAB_CLASSES and s.meshlab_class != "Generic"
        assert s.arity in sf.ARITIES
        assert "GRAPP 2021" in s.info and "Fusek" in s.info
        assert s.label.startswith("Skingim: ")
        for p in s.params:
            assert re.fullmatch(r"[a-z][a-z0-9_]*", p.name), p.name
            assert p.type in sf.PARAM_TYPES and p.label and p.tooltip
            default = p.resolved_default(ctx)
            # every default passes its own validation (in range, a valid choice)
            p.validate(default)
            if p.type == "enum":
                assert len(p.resolved_choices()) >= 1


def test_mesh_dependent_defaults():
    # width: a power of two near sqrt(2 n), clamped to [32, 1024]
    V, F = cube()
    w = sf.filter_spec("generate_skingim_geometry_image").params[0]
    big = sf.Context((sf.LayerInfo(0, "h", True, True, 8431, 16843, 2.0),))
    assert w.resolved_default(big) == 128
    assert w.resolved_default(ctx_of(sf.Layer(0, "c", V, F, True, True))) == 32
    assert w.resolved_default(sf.Context()) == 256
    out = sf.filter_spec("apply_skingim_encode").params[0]
    assert out.resolved_default(ctx_of(sf.Layer(3, "horse", V, F, True, True))) == "horse.sgim"


def test_validation_errors_name_the_parameter():
    V, F = cube()
    layers = [sf.Layer(0, "c", V, F, True, True)]
    with pytest.raises(SkingimError, match=r"width: 8 is out of range \[32, 1024\]"):
        sf.apply_filter("generate_skingim_geometry_image", layers, width=8)
    with pytest.raises(SkingimError, match=r"unknown parameter\(s\) widht"):
        sf.apply_filter("generate_skingim_geometry_image", layers, widht=64)
    with pytest.raises(SkingimError, match="unknown skingim filter 'nope'"):
        sf.apply_filter("nope", layers)
    enc = {p.name: p for p in sf.filter_spec("apply_skingim_encode").params}
    with pytest.raises(SkingimError, match="skinning: 'xyz' is not one of"):
        enc["skinning"].validate("xyz")
    with pytest.raises(SkingimError, match="skinning: index 7"):
        enc["skinning"].validate(7)
    assert enc["skinning"].validate(2) == "lbs"
    with pytest.raises(SkingimError, match=r"target_error: 101 % is out of range \[0, 100\] %"):
        enc["target_error"].validate(101)
    with pytest.raises(SkingimError, match=r"max_texel_error: -1 % is out of range \[0, 100\] %"):
        enc["max_texel_error"].validate(-1)


def test_encode_rejects_mismatched_layers_naming_the_layer(tmp_path):
    V, F = cube()
    V2, F2 = cube()
    layers = [sf.Layer(0, "f0", V, F, True, True), sf.Layer(1, "f1", V + 0.1, F, True),
              sf.Layer(2, "odd", V2[:7], F2[:6], True)]
    with pytest.raises(SkingimError, match="layer 2 'odd' has 7 vertices but layer 0 'f0' has 8"):
        sf.apply_filter("apply_skingim_encode", layers, output_path=str(tmp_path / "a.sgim"))
    layers[2] = sf.Layer(2, "flip", V, F[:, ::-1], True)
    with pytest.raises(SkingimError, match="layer 2 'flip' has faces different"):
        sf.apply_filter("apply_skingim_encode", layers, output_path=str(tmp_path / "a.sgim"))
    # hidden layers are not frames
    with pytest.raises(SkingimError, match="no visible layer"):
        sf.apply_filter("apply_skingim_encode", [sf.Layer(0, "h", V, F, False, True)],
                        output_path=str(tmp_path / "a.sgim"))


def test_reconstruction_error_closed_form():
    # Cube vs the same cube shifted by d along x: every point of the face x=0 is exactly d from the
    # shifted cube and no point is farther, so the symmetric Hausdorff max is d; diag = sqrt(3).
    d = 0.05
    Va, F = cube()
    Vb, _ = cube((d, 0.0, 0.0))
    layers = [sf.Layer(0, "ref0", Va, F, True, True), sf.Layer(1, "ref1", Va, F, True),
              sf.Layer(5, "test0", Vb, F, True), sf.Layer(6, "test1", Va, F, True)]
    res = sf.apply_filter("get_skingim_reconstruction_error", layers, reference_mesh=0, test_mesh=5)
    v = res.values
    assert v["frames"] == 2  # as many as fit before the test run starts
    np.testing.assert_allclose(v["max_pct"][0], 100 * d / np.sqrt(3), rtol=1e-4)
    assert 0 < v["mean_pct"][0] < v["max_pct"][0]
    # identical meshes: only float rounding of the samples
    np.testing.assert_allclose(v["max_pct"][1], 0.0, atol=1e-4)
    np.testing.assert_allclose(v["max_max_pct"], 100 * d / np.sqrt(3), rtol=1e-4)
    with pytest.raises(SkingimError, match="run past the last of the 4 layers"):
        sf.apply_filter("get_skingim_reconstruction_error", layers, reference_mesh=0, test_mesh=5, frames=3)
    with pytest.raises(SkingimError, match="test_mesh: no layer with id 9"):
        sf.apply_filter("get_skingim_reconstruction_error", layers, reference_mesh=0, test_mesh=9)


def test_meshlab_parameters_bridge_converts_percentages_and_enums():
    ctx = {"layers": [{"id": 4, "name": "horse", "visible": True, "current": True, "n_vertices": 8431,
                       "n_faces": 16843, "bbox_diag": 2.5}]}
    text, blob = sf._meshlab_parameters("apply_skingim_encode", json.dumps(ctx))
    assert blob == b""
    params = {p["name"]: p for p in json.loads(text)["parameters"]}
    te = params["target_error"]
    assert te["type"] == "percentage" and te["min"] == 0.0 and te["max"] == 2.5 and te["default"] == 0.0
    assert params["skinning"]["choices"][:4] == ["auto", "orcs", "lbs", "dqs"]
    assert params["skinning"]["default"] == 0
    assert params["width"]["default"] == 64 and "Range [0, 1024]" in params["width"]["tooltip"]  # auto_width
    assert params["output_path"]["default"] == "horse.sgim" and params["output_path"]["ext"] == "*.sgim"
    err = json.loads(sf._meshlab_parameters("nope", json.dumps(ctx))[0])
    assert "unknown skingim filter 'nope'" in err["error"]
    specs = json.loads(sf._meshlab_specs()[0])["filters"]
    assert [s["name"] for s in specs] == [s.name for s in sf.FILTERS]


def test_meshlab_apply_bridge_reads_buffers_and_packs_layers():
    """The protocol of python_bridge.cpp / filter_skingim.cpp, driven from ctypes buffers."""
    d = 0.05
    Va, F = cube()
    Vb, _ = cube((d, 0, 0))
    bufs = []
    layers = []
    for lid, V in ((0, Va), (1, Vb)):
        vb = (ctypes.c_double * V.size)(*V.ravel())
        fb = (ctypes.c_int32 * F.size)(*F.ravel().astype(np.int32))
        bufs += [vb, fb]
        layers.append({"id": lid, "name": f"m{lid}", "visible": True, "current": lid == 0,
                       "n_vertices": len(V), "n_faces": len(F), "bbox_diag": float(np.sqrt(3)),
                       "v_addr": str(ctypes.addressof(vb)), "f_addr": str(ctypes.addressof(fb))})
    seen = []
    CB = ctypes.CFUNCTYPE(ctypes.c_bool, ctypes.c_int, ctypes.c_char_p)
    cb = CB(lambda pct, msg: seen.append((pct, msg)) or True)
    req = {"params": {"reference_mesh": 0, "test_mesh": 1, "frames": 1, "samples": 0}, "layers": layers,
           "progress": str(ctypes.cast(cb, ctypes.c_void_p).value)}
    text, blob = sf._meshlab_apply("get_skingim_reconstruction_error", json.dumps(req))
    reply = json.loads(text)
    assert "error" not in reply, reply
    vals = {k: (kind, v) for k, kind, v in reply["values"]}
    assert vals["frames"] == ("int", 1)
    assert vals["max_pct"][0] == "vector"
    np.testing.assert_allclose(vals["max_pct"][1][0], 100 * d / np.sqrt(3), rtol=1e-4)
    assert seen == [(100, b"hausdorff")]
    assert blob == b"" and reply["layers"] == []
    # a user error comes back as its message, without a traceback
    req["params"]["test_mesh"] = 9
    assert json.loads(sf._meshlab_apply("get_skingim_reconstruction_error", json.dumps(req))[0]) == {
        "error": "test_mesh: no layer with id 9"}


def test_flat_values_kinds():
    out = sf._flat_values({"a": 1, "b": 2.5, "c": True, "d": "x", "e": [1, 2], "f": {"g": 3}, "h": None,
                           "i": np.float32(0.5), "j": np.int64(7)})
    assert out == [["a", "int", 1], ["b", "float", 2.5], ["c", "bool", True], ["d", "str", "x"],
                   ["e", "vector", [1.0, 2.0]], ["f_g", "int", 3], ["i", "float", 0.5], ["j", "int", 7]]


def test_docs_are_generated_from_the_specs():
    doc = (REPO / "docs" / "filters.md").read_text(encoding="utf-8")
    assert doc == sf.docs_markdown(), "docs/filters.md is stale: run skingim.filters.write_docs()"
    for s in sf.FILTERS:
        assert f"## {s.name}" in doc
        for p in s.params:
            assert f"| `{p.name}` |" in doc
