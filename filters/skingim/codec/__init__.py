"""The `.sgim` codec, one file per stream member (its encoder and decoder side by side, its byte
layout in the docstring, its size bound ``bounds`` that `skingim.limits` asks; the Draco mesh and
the surface members are bounded by their decoders' checks of the declared counts), one settings
object and a staged encoder (docs/architecture.md).

    settings.py     EncodeSettings: every encoder option with its default, range and help
    manifest.py     the manifest as dataclasses (to_json / from_json)
    packing.py      zigzag, byte planes, lzma pack / unpack, the bounded decompressor
    mask.py, seam.py, texture.py, maps.py, faces.py, vertex_map.py, scales.py
                    the members of rest domain "gim"
    rest_mesh.py, vertex_weights.py, vertex_centers.py, basis.py, surface.py
                    the members of rest domain "vertices"
    poses.py, corrections.py
                    the members of both
    stages/         skeleton (read or fit), rest (VertexRest or GimRest), basis (the residual basis),
                    stream (poses, basis coefficients or DT video, corrections)
    encoder.py      encode_animation, encode_stream (one pipeline)
    decoder.py      Decoder (a frame source per rest domain)

The package imports nothing here, so that importing one member does not load the others.
"""
