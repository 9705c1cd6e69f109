"""skingim: mesh animation compression with skinning and multi-chart differential textures.

Fusek, Riecicky, Stuchlik, Madaras: "Mesh Animation Compression using Skinning and Multi-chart
Displacement Texture", GRAPP 2021.
"""

from skingim.animation import Animation, Skeleton
from skingim.errors import FormatError, SkingimError

__all__ = ["Animation", "Skeleton", "SkingimError", "FormatError"]
__version__ = "0.1.0"


def __getattr__(name):
    # Lazy re-exports keep `import skingim` light (the CLI starts fast) and let the topic modules
    # land independently.
    lazy = {
        "load_animation": ("skingim.io", "load_animation"),
        "save_animation": ("skingim.io", "save_animation"),
        "generate_gim": ("skingim.gim", "generate_gim"),
        "GeometryImage": ("skingim.gim", "GeometryImage"),
        "decompose": ("skingim.decompose", "decompose"),
        "DecomposeParams": ("skingim.decompose", "DecomposeParams"),
        "encode_animation": ("skingim.codec.encoder", "encode_animation"),
        "encode_stream": ("skingim.codec.encoder", "encode_stream"),
        "Decoder": ("skingim.codec.decoder", "Decoder"),
    }
    if name in lazy:
        import importlib

        mod, attr = lazy[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'skingim' has no attribute {name!r}")


# Load the built MeshLab plugin into pymeshlab (when pymeshlab gets imported), silently; see
# skingim.pymeshlab_plugin.load() for the explicit call that says how to build it.
from skingim import pymeshlab_plugin as _pymeshlab_plugin  # noqa: E402

_pymeshlab_plugin.autoload()
