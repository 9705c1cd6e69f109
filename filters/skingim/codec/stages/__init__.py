"""The encoder's stages: `skeleton`, `rest` and `stream`, run in that order by
`skingim.codec.encoder.encode_animation`; each returns a small dataclass the next one reads."""
