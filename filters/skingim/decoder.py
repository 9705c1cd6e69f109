"""The decoder's public entry points (kept for existing imports; the code is `skingim.codec`)."""

from skingim.codec.decoder import Decoder
from skingim.codec.manifest import FORMAT, FORMAT_VERSION
from skingim.skinning.texel import TexelSkinner

__all__ = ["Decoder", "TexelSkinner", "FORMAT", "FORMAT_VERSION"]
