"""Wavefront OBJ: a numpy reader (v and f records, polygons fan-triangulated) and a writer."""

from __future__ import annotations

import re
import warnings

import numpy as np

from skingim.errors import FormatError

_SLASH = re.compile(rb"/\S*")


def parse_obj(data: bytes, name: str = "<obj>") -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of an OBJ file's bytes.

    Only `v` and `f` records are read (texture coordinates, normals, groups and materials are
    ignored). Polygons are split into triangle fans (0, a, a+1); negative (relative) indices are
    resolved against the vertices defined before the face.

    Parameters
    ----------
    data : bytes of the file
    name : file name used in error messages

    Returns
    -------
    V : (n,3) float64
    F : (m,3) int64, 0-based
    """
    lines = data.replace(b"\r", b"\n").split(b"\n")
    vlines = [ln for ln in lines if ln[:2] == b"v " or ln[:2] == b"v\t"]
    flines = [ln for ln in lines if ln[:2] == b"f " or ln[:2] == b"f\t"]
    if not vlines:
        raise FormatError(f"{name}: no vertex ('v') records: empty or not an OBJ file")
    V = _parse_vertices(vlines, name)
    F = _parse_faces(flines, lines, len(V), name)
    return V, F


def _token_counts(body: bytes) -> np.ndarray:
    """Whitespace-separated tokens on every line of `body` (lines joined by b"\\n")."""
    u = np.frombuffer(body, dtype=np.uint8)
    if len(u) == 0:
        return np.zeros(1, dtype=np.int64)
    ws = (u == 32) | (u == 9) | (u == 10) | (u == 13) | (u == 11) | (u == 12)
    start = ~ws & np.concatenate([[True], ws[:-1]])
    line = np.cumsum(u == 10)
    return np.bincount(line[start], minlength=int(line[-1]) + 1)


def _numbers(body: bytes, dtype, name: str, what: str) -> np.ndarray:
    """All numbers of a whitespace-separated text (numpy's C parser); FormatError on other tokens."""
    with warnings.catch_warnings():
        # numpy warns and stops at the first unparsable token; make that an error.
        warnings.simplefilter("error")
        try:
            return np.fromstring(body, dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            raise FormatError(f"{name}: unreadable {what}") from None


def _parse_vertices(vlines: list[bytes], name: str) -> np.ndarray:
    body = b"\n".join(ln[2:] for ln in vlines)
    counts = _token_counts(body)
    if np.any(counts < 3):
        bad = int(np.nonzero(counts < 3)[0][0])
        raise FormatError(f"{name}: vertex {bad + 1} has fewer than 3 coordinates")
    if np.all(counts == 3):
        V = _numbers(body, np.float64, name, "vertex coordinates")
        if len(V) != 3 * len(vlines):
            raise FormatError(f"{name}: unreadable vertex coordinates")
        return V.reshape(-1, 3)
    # x y z w or x y z r g b: keep xyz.
    try:
        return np.array([ln.split()[1:4] for ln in vlines], dtype=np.float64)
    except ValueError:
        raise FormatError(f"{name}: unreadable vertex coordinates") from None


def _parse_faces(flines: list[bytes], lines: list[bytes], n: int, name: str) -> np.ndarray:
    if not flines:
        return np.zeros((0, 3), dtype=np.int64)
    body = b"\n".join(ln[2:] for ln in flines)
    if b"/" in body:
        body = _SLASH.sub(b"", body)
    counts = _token_counts(body)
    flat = _numbers(body, np.int64, name, "face indices")
    if len(flat) != counts.sum():
        raise FormatError(f"{name}: unreadable face indices")
    if np.any(flat < 0):
        # Relative indices count back from the last vertex defined before the face line.
        isv = np.array([ln[:2] in (b"v ", b"v\t") for ln in lines])
        isf = np.array([ln[:2] in (b"f ", b"f\t") for ln in lines])
        nbefore = np.cumsum(isv)[isf]
        base = np.repeat(nbefore, counts)
        flat = np.where(flat < 0, flat + base + 1, flat)
    if np.any(flat == 0):
        raise FormatError(f"{name}: face index 0 (OBJ indices are 1-based)")
    return _fan(counts, flat - 1, name)


def _fan(counts: np.ndarray, flat: np.ndarray, name: str) -> np.ndarray:
    """Triangles (m,3) of polygons given as vertex counts and concatenated 0-based indices."""
    if np.any(counts < 3):
        bad = int(np.nonzero(counts < 3)[0][0])
        raise FormatError(f"{name}: face {bad + 1} has fewer than 3 vertices")
    if int(counts.sum()) != len(flat):
        raise FormatError(f"{name}: face index lists are truncated")
    if np.all(counts == 3):
        return flat.reshape(-1, 3).astype(np.int64)
    # Fan triangulation of every polygon: (first, a, a+1) for a = 1 .. count-2.
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ntri = counts - 2
    poly = np.repeat(np.arange(len(counts)), ntri)
    local = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    s = starts[poly]
    return np.stack([flat[s], flat[s + local], flat[s + local + 1]], axis=1).astype(np.int64)


def read_obj(path, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read an OBJ file: V (n,3) float64, F (m,3) int64."""
    with open(path, "rb") as fh:
        data = fh.read()
    return parse_obj(data, name or str(path))


def format_obj(V: np.ndarray, F: np.ndarray, precision: int = 17, *, uv=None, normals=None,
               mtllib: str | None = None, face_material=None, material_names=()) -> bytes:
    """The bytes of an OBJ file with `v` and 1-based `f` records (precision significant digits).

    With per-vertex `uv` (n,2) (glTF convention, v down: written as 1 - v) and `normals` (n,3), the
    faces refer to `vt` / `vn` of the same index; with `mtllib`, `usemtl` switches to
    material_names[face_material[f]] where the face material changes."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64) + 1
    vfmt = f"v %.{precision}g %.{precision}g %.{precision}g\n"
    out = [f"mtllib {mtllib}\n" if mtllib else "", (vfmt * len(V)) % tuple(V.ravel().tolist())]
    if uv is not None:
        T = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])
        out.append(("vt %.7g %.7g\n" * len(T)) % tuple(T.ravel().tolist()))
    if normals is not None:
        out.append(("vn %.6g %.6g %.6g\n" * len(normals)) % tuple(np.asarray(normals).ravel().tolist()))
    ref = "%d" + ("/%d" if uv is not None else ("/" if normals is not None else "")) + (
        "/%d" if normals is not None else "")
    reps = 1 + (uv is not None) + (normals is not None)
    G = np.repeat(F, reps, axis=1)
    row = f"f {ref} {ref} {ref}\n"
    groups = [(0, len(F), None)]
    if mtllib and face_material is not None and len(F):
        fm = np.asarray(face_material)
        cut = np.concatenate([[0], np.flatnonzero(np.diff(fm)) + 1, [len(fm)]])
        groups = [(a, b, int(fm[a])) for a, b in zip(cut[:-1], cut[1:], strict=True)]
    for a, b, mat in groups:
        if mat is not None and 0 <= mat < len(material_names):
            out.append(f"usemtl {material_names[mat]}\n")
        out.append((row * (b - a)) % tuple(G[a:b].ravel().tolist()))
    return "".join(out).encode("ascii")
