"""The package's own structure, read from its source with `ast` (nothing is imported):

* no import cycle between skingim modules, counting imports inside functions too;
* no module imports another module's underscore names (private modules only from their package);
* the encoder and the decoder's constructor fit on one screen; no function reads ``locals()``;
* a package-wide function length budget (`MAX_FUNCTION_LINES`) with a shrinking allowance list;
* every encoder option is declared once: `skingim encode --help`, the encode filter's parameters
  and `EncodeSettings` list the same options with the same defaults.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT

PKG = REPO_ROOT / "filters" / "skingim"
MAX_LINES = 60

# Found in files other work owns at the time of writing (io/**: to be fixed there); the test fails
# on any violation not listed here, and on a listed one that has gone (so the list only shrinks).
# one cycle: the readers call back `skingim.io.validate_frames` (imported inside their functions)
KNOWN_CYCLES = {frozenset({"skingim.io", "skingim.io.gltf", "skingim.io.md2", "skingim.io.alembic",
                           "skingim.io.usd", "skingim.io.fbx", "skingim.io.pointcache", "skingim.io.scene"})}
KNOWN_PRIVATE = {("skingim.io.ply", "skingim.io.obj", "_fan")}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """(target module, imported name or None) of every skingim import in a module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "skingim":
                    yield a.name, None
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            if base.split(".")[0] != "skingim":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                yield (sub, None) if sub in MODULES else (base, a.name)


GRAPH = {name: {t for t, _ in _imports(name, path) if t in MODULES and t != name}
         for name, path in MODULES.items()}


def _cycles() -> set[frozenset]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), set()

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.add(frozenset(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_function_level_imports():
    assert "skingim.codec.encoder" in GRAPH["skingim.commands.eval"]  # imported inside a function
    assert "skingim.skinning.orcs" in GRAPH["skingim.codec.decoder"]  # imported inside a method


def test_no_import_cycle():
    assert _cycles() == KNOWN_CYCLES


def test_no_module_imports_private_names():
    found = set()
    for name, path in MODULES.items():
        for target, what in _imports(name, path):
            private_module = any(p.startswith("_") and not p.startswith("__") for p in target.split("."))
            if private_module and not name.startswith(target.rpartition(".")[0] + "."):
                found.add((name, target, None))
            if what and what.startswith("_") and not what.startswith("__"):
                found.add((name, target, what))
    assert found == KNOWN_PRIVATE


def _function(path: Path, qualname: str) -> ast.FunctionDef:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        for child in getattr(node, "body", []):
            if isinstance(child, ast.FunctionDef):
                child.qual = f"{node.name}.{child.name}" if isinstance(node, ast.ClassDef) else child.name
                if child.qual == qualname:
                    return child
    raise AssertionError(f"{qualname} not found in {path}")


@pytest.mark.parametrize("module, qualname", [("codec/encoder.py", "encode_animation"),
                                              ("codec/decoder.py", "Decoder.__init__")])
def test_encoder_and_decoder_fit_on_one_screen(module, qualname):
    f = _function(PKG / module, qualname)
    assert f.end_lineno - f.lineno + 1 <= MAX_LINES


def test_no_function_reads_locals():
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id not in ("locals", "vars") or node.args, f"{path}: {node.func.id}()"


def test_every_encoder_option_is_declared_once():
    import argparse

    from skingim import filters
    from skingim.cli import build_parser
    from skingim.codec.settings import EncodeSettings, auto_width

    defaults = {f.name: f.default for f in dataclasses.fields(EncodeSettings)}
    opts = {f.name: f.metadata["option"] for f in dataclasses.fields(EncodeSettings)}
    # the command line
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    encode = sub.choices["encode"]
    cli = {a.dest: a.default for a in encode._actions if a.option_strings and a.dest != "help"}
    assert set(cli) - set(defaults) == {"output", "force", "json", "progress", "fps", "mesh"}
    assert {k: cli[k] for k in defaults} == defaults
    text = encode.format_help()
    for name in defaults:
        assert "--" + name.replace("_", "-") in text, name
    # the MeshLab / pymeshlab filter
    spec = filters.filter_spec("apply_skingim_encode")
    params = {p.name: p for p in spec.params}
    assert set(params) - set(defaults) == {"output_path", "fps"}
    ctx = filters.Context((filters.LayerInfo(0, "m", True, True, 2904, 5804, 1.0),))
    for name, default in defaults.items():
        p, opt = params[name], opts[name]
        value = p.resolved_default(ctx)
        if p.type == "enum":
            value = p.resolved_choices()[value]
        elif default is None:
            assert value == (auto_width(2904, "original") if name == "width" else "" if opt.kind == "file"
                             else opt.off), name
            continue
        assert value == default, name
        assert EncodeSettings.from_options(**{name: value}) == EncodeSettings(), name


def test_the_datasets_path_has_one_home():
    """tests/, the package, evaluation/ and datasets_scripts/ ask `skingim.datasets` where the shared
    data is (the environment variable is read there only)."""
    needle = "shared" + '" / "datasets'
    trees = [PKG, *(REPO_ROOT / d for d in ("tests", "evaluation", "datasets_scripts"))]
    for path in (p for tree in trees for p in tree.rglob("*.py")):
        if path != PKG / "datasets.py":
            text = path.read_text(encoding="utf-8")
            assert needle not in text and "SKINGIM" + "_DATASETS\"" not in text, path


MAX_FUNCTION_LINES = 80  # def line to last line, docstring included
# Functions over the budget, by "module:qualname", each with why it is still long. The test fails on a
# new function over the budget and on an entry that is no longer over it (so the list only shrinks).
LONG_FUNCTIONS = {
    # readers and writers of external formats: one walk over the file's structure each
    "skingim.io.gltf:_meshes": "glTF: nodes, primitives, skins and morph targets of one document",
    "skingim.io.usd:_read": "USD: the stage's meshes, skeleton and time samples in one traversal",
    "skingim.io.alembic:_read": "Alembic: the archive's polymeshes and their samples in one traversal",
    "skingim.io.fbx:_read": "FBX (inside Blender): the scene's meshes, armature and frames",
    "skingim.io:load_animation": "the dispatch on the input's format, one branch per format (its messages "
                                 "change with the commands work of issue #25)",
    "skingim.export.gltf:gltf_document": "the exported glTF document written field by field",
    "skingim.export.usd:write_usd": "the exported USD stage written prim by prim",
    "skingim.commands.view:make_handler": "the player server's request handler class, a closure over the "
                                          "served file (the commands work of issue #25 changes it)",
}


def _function_lengths():
    """{"module:qualname": lines} of every function of the package (methods and nested ones too)."""
    out = {}

    def walk(node, module: str, prefix: str):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out[f"{module}:{prefix}{child.name}"] = child.end_lineno - child.lineno + 1
                walk(child, module, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                walk(child, module, f"{prefix}{child.name}.")
            else:
                walk(child, module, prefix)

    for name, path in MODULES.items():
        walk(ast.parse(path.read_text(encoding="utf-8")), name, "")
    return out


def test_the_length_budget_sees_methods_and_nested_functions():
    lengths = _function_lengths()
    assert lengths["skingim.codec.decoder:Decoder.__init__"] > 10
    assert lengths["skingim.codec.encoder:one_thread.wrapper"] == 3
    assert lengths["skingim.io.gltf:_meshes"] > MAX_FUNCTION_LINES  # a real long one is seen


def test_no_function_is_over_the_length_budget():
    long = {q: n for q, n in _function_lengths().items() if n > MAX_FUNCTION_LINES}
    new = {q: n for q, n in long.items() if q not in LONG_FUNCTIONS}
    assert not new, f"over {MAX_FUNCTION_LINES} lines (split them, or list them with a reason): {new}"
    stale = sorted(set(LONG_FUNCTIONS) - set(long))
    assert not stale, f"no longer over the budget or gone, remove from LONG_FUNCTIONS: {stale}"
