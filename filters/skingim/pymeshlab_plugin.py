"""Load the skingim MeshLab plugin into pymeshlab.

`load()` loads ``libfilter_skingim_double.so`` (built by ``make plugin``, i.e. plugins/build.sh; the
double-scalar flavour, as pymeshlab is built with double) with
``pymeshlab.load_plugin`` and binds its filters as ``pymeshlab.MeshSet`` methods, so that::

    import pymeshlab, skingim
    ms = pymeshlab.MeshSet()
    ms.generate_skingim_geometry_image(width=128)

`autoload()` (run by ``import skingim``) does the same without ever raising or warning, and defers
the work until pymeshlab is imported, so that ``import skingim`` stays fast for code that never
touches pymeshlab. When the plugin is not built (or pymeshlab cannot load it), looking a skingim
filter up on a MeshSet (``ms.apply_skingim_encode``) raises an AttributeError whose one line says
so and what to run (`missing_filter_message`), instead of pymeshlab's bare "has no attribute".

The plugin is looked up at ``$SKINGIM_PLUGIN`` if set, else at plugins/build/libfilter_skingim_double.so
of the source tree this package lives in. (``libfilter_skingim_float.so`` is for the stock, float
MeshLab 2025.07; pymeshlab refuses it.)
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys
from pathlib import Path

__all__ = ["BUILD_HINT", "autoload", "is_loaded", "last_error", "load", "missing_filter_message",
           "plugin_path"]

PLUGIN_NAME = "libfilter_skingim_double.so"
BUILD_HINT = (
    "the skingim MeshLab plugin is not built: run `make plugin` in the skingim source tree "
    "(plugins/build.sh; needs cmake, ninja-build, g++, qtbase5-dev libqt5opengl5-dev libeigen3-dev "
    "libglew-dev libgl-dev libglu1-mesa-dev), or point SKINGIM_PLUGIN at a built libfilter_skingim_double.so"
)

_loaded: list[str] | None = None
last_error: str | None = None  # why the last autoload did not load the plugin (None: it did or was not tried)


def plugin_path() -> Path:
    """Where the built plugin is expected (it may not exist)."""
    env = os.environ.get("SKINGIM_PLUGIN")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "plugins" / "build" / PLUGIN_NAME


def is_loaded() -> bool:
    """Whether `load` has put the skingim filters into pymeshlab in this process."""
    return _loaded is not None


def load(path: str | os.PathLike | None = None) -> list[str]:
    """Load the plugin into pymeshlab (once) and bind its filters as MeshSet methods.

    Parameters
    ----------
    path : the plugin file; default `plugin_path()`

    Returns
    -------
    list of the skingim filter names now available in pymeshlab (sorted).

    Raises
    ------
    ImportError with the build instructions when the plugin file does not exist or pymeshlab cannot
    load it.
    """
    global _loaded
    if _loaded is not None:
        return list(_loaded)
    p = Path(path) if path is not None else plugin_path()
    if not p.is_file():
        raise ImportError(f"{BUILD_HINT} (looked for {p})")
    import pymeshlab

    from skingim.filters import FILTERS

    wanted = {spec.name for spec in FILTERS}
    if not wanted <= set(pymeshlab.filter_list()):  # loading the same plugin twice raises in pymeshlab
        try:
            pymeshlab.load_plugin(str(p))
        except Exception as exc:  # pymeshlab raises its own exception type
            raise ImportError(f"pymeshlab could not load {p}: {exc}; rebuild it with `make plugin`") from exc
    missing = wanted - set(pymeshlab.filter_list())
    if missing:
        raise ImportError(
            f"{p} loaded but does not provide {', '.join(sorted(missing))} (the plugin reads the filter "
            "list from skingim.filters at load time; is this the same skingim?)")
    for name in sorted(wanted):
        setattr(pymeshlab.MeshSet, name, pymeshlab.bind_function(name))
    _loaded = sorted(wanted)
    return list(_loaded)


def missing_filter_message(name: str) -> str:
    """The one line of the AttributeError for a skingim filter `name` looked up on a MeshSet while
    the plugin is not loaded."""
    p = plugin_path()
    if not p.is_file():
        return (f"MeshSet has no {name}: skingim: the MeshLab plugin is not built: run `make plugin` in "
                f"the skingim source tree (looked for {p}; or set SKINGIM_PLUGIN to a built {PLUGIN_NAME})")
    return f"MeshSet has no {name}: skingim: the MeshLab plugin did not load: {last_error}"


def _hint_missing_filters(pymeshlab) -> None:
    """Make a skingim filter looked up on MeshSet raise an AttributeError with the build hint."""
    cls = pymeshlab.MeshSet
    if getattr(cls, "_skingim_hint", False):
        return
    previous = cls.__dict__.get("__getattr__")

    def __getattr__(self, name):
        if "skingim" in name and not is_loaded():
            raise AttributeError(missing_filter_message(name))
        if previous is not None:
            return previous(self, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    cls.__getattr__ = __getattr__
    cls._skingim_hint = True


def _autoload_now() -> None:
    global last_error
    try:
        load()
        last_error = None
    except ImportError as exc:
        last_error = str(exc)
        try:
            _hint_missing_filters(sys.modules["pymeshlab"])
        except Exception:  # noqa: BLE001 - the hint must never break pymeshlab itself
            pass


class _LoadAfter(importlib.abc.Loader):
    """Runs pymeshlab's own loader, then loads the plugin into the fresh module."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        self.loader.exec_module(module)
        _autoload_now()


class _PymeshlabHook(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname != "pymeshlab":
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec("pymeshlab")
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _LoadAfter(spec.loader)
        return spec


def autoload() -> bool:
    """Load the plugin if it is built, silently; defer until pymeshlab is imported. Without the
    plugin, the skingim filters' names on MeshSet raise an AttributeError with the build hint.

    Returns True when the plugin is built (loaded now, or when pymeshlab gets imported), False when
    it is not (`load` then raises ImportError with the build hint).
    """
    global last_error
    built = plugin_path().is_file()
    if not built:
        last_error = f"{BUILD_HINT} (looked for {plugin_path()})"
    if "pymeshlab" in sys.modules:
        _autoload_now()
    elif not any(isinstance(f, _PymeshlabHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _PymeshlabHook())
    return built
