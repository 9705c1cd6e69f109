"""The encoder's public entry points (kept for existing imports; the code is `skingim.codec`)."""

from skingim.codec.encoder import encode_animation, encode_stream, rate_summary
from skingim.codec.settings import EncodeSettings, auto_width

__all__ = ["encode_animation", "encode_stream", "rate_summary", "EncodeSettings", "auto_width", "DEFAULTS"]

# the defaults of every encoder option, by name (read-only view of EncodeSettings)
DEFAULTS = {name: getattr(EncodeSettings(), name) for name in EncodeSettings.__dataclass_fields__}
