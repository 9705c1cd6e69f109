"""Stanford PLY: a numpy reader (ascii and binary, vertex xyz and face lists) and a binary writer."""

from __future__ import annotations

import numpy as np

from skingim.errors import FormatError, SkingimError

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def parse_ply(data: bytes, name: str = "<ply>") -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a PLY file's bytes (polygons fan-triangulated).

    Returns
    -------
    V : (n,3) float64
    F : (m,3) int64
    """
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise FormatError(f"{name}: not a PLY file (no 'ply' magic or 'end_header')")
    nl = data.find(b"\n", end)
    header = data[:end].decode("ascii", "replace").replace("\r", "").split("\n")
    body = data[nl + 1 :] if nl >= 0 else b""
    fmt = None
    elements: list[list] = []  # [name, count, [(prop, dtype) | (prop, count_dtype, item_dtype)]]
    for line in header:
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "element":
            if len(tok) != 3 or not tok[2].isdigit():
                raise FormatError(f"{name}: PLY element line {line.strip()!r} needs a non-negative "
                                  "integer count")
            count = int(tok[2])
            if count > len(body):  # every element takes at least one byte of the body
                raise FormatError(f"{name}: PLY element {tok[1]} declares {count} items, more than the "
                                  f"{len(body)} bytes of data hold")
            elements.append([tok[1], count, []])
        elif tok[0] == "property":
            if not elements:
                raise FormatError(f"{name}: property before any element")
            try:
                if tok[1] == "list":
                    elements[-1][2].append((tok[4], _TYPES[tok[2]], _TYPES[tok[3]]))
                else:
                    elements[-1][2].append((tok[2], _TYPES[tok[1]]))
            except (KeyError, IndexError):
                raise FormatError(f"{name}: unsupported property line {line!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise FormatError(f"{name}: unknown PLY format {fmt!r}")
    try:
        if fmt == "ascii":
            return _read_ascii(body, elements, name)
        return _read_binary(body, elements, "<" if fmt == "binary_little_endian" else ">", name)
    except SkingimError:
        raise
    except (ValueError, IndexError) as exc:
        raise FormatError(f"{name}: truncated or corrupt PLY data ({exc})") from None


def _collect(vertex: dict, faces: list, name: str) -> tuple[np.ndarray, np.ndarray]:
    if not all(k in vertex for k in "xyz"):
        raise FormatError(f"{name}: PLY vertices have no x, y, z properties")
    V = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float64)
    if not faces:
        return V, np.zeros((0, 3), dtype=np.int64)
    counts, flat = faces
    from skingim.io.obj import _fan

    return V, _fan(np.asarray(counts, dtype=np.int64), np.asarray(flat, dtype=np.int64), name)


def _read_ascii(body: bytes, elements: list, name: str):
    tokens = body.split()
    pos = 0
    vertex: dict = {}
    faces: list = []
    for ename, count, props in elements:
        if all(len(p) == 2 for p in props):
            nprop = len(props)
            block = np.array(tokens[pos : pos + count * nprop], dtype=np.float64)
            if block.size != count * nprop:
                raise FormatError(f"{name}: PLY element {ename} is truncated")
            block = block.reshape(count, nprop)
            pos += count * nprop
            if ename == "vertex":
                vertex = {p[0]: block[:, c] for c, p in enumerate(props)}
            continue
        counts, flat = [], []
        for _ in range(count):
            for p in props:
                if len(p) == 2:
                    pos += 1
                    continue
                c = int(tokens[pos])
                items = tokens[pos + 1 : pos + 1 + c]
                if len(items) != c:
                    raise FormatError(f"{name}: PLY element {ename} is truncated")
                pos += 1 + c
                if ename == "face" and p[0] in ("vertex_indices", "vertex_index"):
                    counts.append(c)
                    flat.extend(items)
        if ename == "face":
            faces = [counts, np.array(flat, dtype=np.int64)]
    return _collect(vertex, faces, name)


def _read_binary(body: bytes, elements: list, order: str, name: str):
    pos = 0
    vertex: dict = {}
    faces: list = []
    for ename, count, props in elements:
        if all(len(p) == 2 for p in props):
            dt = np.dtype([(p[0], order + p[1]) for p in props])
            if len(body) < pos + count * dt.itemsize:
                raise FormatError(f"{name}: PLY element {ename} is truncated")
            arr = np.frombuffer(body, dtype=dt, count=count, offset=pos)
            pos += count * dt.itemsize
            if ename == "vertex":
                vertex = {p[0]: arr[p[0]] for p in props}
            continue
        # Element with lists: fast path when every list has the same length as the first one.
        lst = [p for p in props if len(p) == 3]
        if len(lst) == 1 and props[-1] is lst[0] and count > 0:
            _, cdt, idt = lst[0]
            fixed = np.dtype([(p[0], order + p[1]) for p in props[:-1]])
            c0 = int(np.frombuffer(body, dtype=order + cdt, count=1, offset=pos + fixed.itemsize)[0])
            dt = np.dtype(fixed.descr + [("n", order + cdt), ("idx", order + idt, (c0,))])
            if len(body) >= pos + count * dt.itemsize:
                arr = np.frombuffer(body, dtype=dt, count=count, offset=pos)
                if np.all(arr["n"] == c0):
                    pos += count * dt.itemsize
                    if ename == "face":
                        faces = [np.full(count, c0), arr["idx"].reshape(-1)]
                    continue
        counts, flat = [], []
        for _ in range(count):
            for p in props:
                if len(p) == 2:
                    pos += np.dtype(p[1]).itemsize
                    continue
                cdt, idt = np.dtype(order + p[1]), np.dtype(order + p[2])
                c = int(np.frombuffer(body, dtype=cdt, count=1, offset=pos)[0])
                pos += cdt.itemsize
                items = np.frombuffer(body, dtype=idt, count=c, offset=pos)
                pos += c * idt.itemsize
                if ename == "face" and p[0] in ("vertex_indices", "vertex_index"):
                    counts.append(c)
                    flat.append(items)
        if ename == "face":
            faces = [counts, np.concatenate(flat) if flat else np.zeros(0, dtype=np.int64)]
    return _collect(vertex, faces, name)


def read_ply(path, name: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read a PLY file: V (n,3) float64, F (m,3) int64."""
    with open(path, "rb") as fh:
        data = fh.read()
    return parse_ply(data, name or str(path))


def format_ply(V: np.ndarray, F: np.ndarray, dtype: str = "f4", *, uv=None, normals=None,
               texture: str | None = None) -> bytes:
    """Binary little-endian PLY bytes: float (or double) xyz, uchar-counted int32 triangle lists;
    with per-vertex `normals` (n,3) nx ny nz and `uv` (n,2) texture_u texture_v (v up, as MeshLab
    reads them: 1 - the glTF v), and a `comment TextureFile` naming `texture`."""
    V = np.asarray(V)
    F = np.asarray(F, dtype=np.int64)
    tname = {"f4": "float", "f8": "double"}[dtype]
    cols = [np.asarray(V, dtype=np.float64)]
    props = f"property {tname} x\nproperty {tname} y\nproperty {tname} z\n"
    if normals is not None:
        cols.append(np.asarray(normals, dtype=np.float64))
        props += "".join(f"property {tname} n{c}\n" for c in "xyz")
    if uv is not None:
        cols.append(np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]))
        props += f"property {tname} texture_u\nproperty {tname} texture_v\n"
    V = np.concatenate(cols, axis=1) if len(cols) > 1 else V
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment skingim\n"
        + (f"comment TextureFile {texture}\n" if texture else "")
        + f"element vertex {len(V)}\n{props}"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    fdt = np.dtype([("n", "u1"), ("idx", "<i4", (3,))])
    faces = np.empty(len(F), dtype=fdt)
    faces["n"] = 3
    faces["idx"] = F
    return header + np.ascontiguousarray(V, dtype="<" + dtype).tobytes() + faces.tobytes()
