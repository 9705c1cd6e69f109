"""The `.sgim` codec, one file per stream member (its encoder and decoder side by side, its byte
layout in the docstring), one settings object and a staged encoder.

    settings.py     EncodeSettings: every encoder option with its default, range and help
    manifest.py     the manifest as dataclasses (to_json / from_json)
    packing.py      zigzag, byte planes, lzma pack / unpack
    mask.py, seam.py, texture.py, maps.py, faces.py, vertex_map.py, poses.py, scales.py,
    corrections.py  the members
    stages/         skeleton (read or fit), rest (geometry image, maps, vertex map), stream (poses,
                    DT video, corrections)
    encoder.py      encode_animation
    decoder.py      Decoder

The package imports nothing here, so that importing one member does not load the others.
"""
