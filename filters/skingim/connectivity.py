"""Connectivity "original" members (kept for existing imports): `skingim.codec.faces` and
`skingim.codec.vertex_map`."""

from skingim.codec.faces import canonical_faces, decode_faces, encode_faces
from skingim.codec.vertex_map import decode_vertex_map, encode_vertex_map, quantize_vertex_bary

__all__ = ["encode_faces", "decode_faces", "encode_vertex_map", "decode_vertex_map", "canonical_faces",
           "quantize_vertex_bary"]
