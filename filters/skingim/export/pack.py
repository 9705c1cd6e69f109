"""`--compress draco`: a compact glb written here, the mesh in KHR_draco_mesh_compression and the
morph targets and the animation in EXT_meshopt_compression.

gltfpack (``--compress meshopt``) codes the mesh with meshopt's vertex and index codecs; Draco's
Edgebreaker and parallelogram prediction code the same triangles, positions and skin streams in
about half the bytes (horse_gallop: indices, positions, JOINTS_0 and WEIGHTS_0 33 kB in Draco
against 65 kB), while meshopt's filters suit the per-frame streams better than anything Draco has.
The two extensions are standard and three.js's GLTFLoader reads both (DRACOLoader, MeshoptDecoder).

The encoders are the published ones: Draco by DracoPy (Google's library), the meshopt streams by the
npm ``meshoptimizer`` package's own MeshoptEncoder (player/tools/meshopt_encode.mjs in node: its
quaternion and exponential filters, then encodeGltfBuffer, bitstream version 0).

Layout of the file:

* one primitive per material (`skingim.export.gltf.face_groups`), each a Draco mesh of the vertices
  its faces use: POSITION (``position_bits``), NORMAL (8 bits, octahedral), TEXCOORD_0 (12 bits),
  COLOR_0 (8 bits), further UV sets as float32, JOINTS_0 and WEIGHTS_0 as unsigned bytes (each
  vertex's influences by weight, largest first, an unused slot joint 0 with weight 0: Draco predicts
  them best so). Draco numbers the vertices in its own traversal; the morph targets follow that
  numbering (`draco_primitive` recovers it from the decoded mesh);
* morph targets: integers (KHR_mesh_quantization; bytes for a target within +-127 steps, else
  shorts) on the Draco position grid (or 2^-f of its step, ``morph_fine`` f), as sparse accessors
  on the rows any target moves (their indices once, shared by every target) or densely when more
  than half the rows move; the mesh is stored in units of the grid step (`mesh_scale`);
* the animation: one key a frame (t = k / fps, LINEAR, the times uncompressed); rotations as
  normalized shorts through the quaternion filter at ``rotation_bits``; translations (the pivots'
  trajectories, `skingim.export.gltf.joint_pivots`) float32 through the exponential filter at
  ``translation_bits``, one exponent per component; the morph weights as normalized unsigned bytes
  (the rig's coefficients are on that grid). Every joint's stream of one kind is one buffer view
  (joint after joint), so the JSON stays a few accessors a joint;
* the inverse bind matrices (translate(-c_j)), images (byte for byte) and the materials as
  `skingim.export.gltf` writes them; the JSON with float32 values in their shortest form.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
import subprocess
import tempfile

import numpy as np

from skingim.errors import SkingimError
from skingim.export.gltf import face_groups, joint_pivots, surface_of
from skingim.export.rig import Rig, is_rotation, quantize_weights, quats_from_matrices

__all__ = ["PackBits", "PACK_LADDER", "skin_streams", "draco_primitive", "mesh_scale", "write_compact_glb"]

FLOAT, BYTE, UBYTE, SHORT, USHORT, UINT = 5126, 5120, 5121, 5122, 5123, 5125
ARRAY_BUFFER = 34962
DRACO_LEVEL = 10  # DracoPy compression level (Edgebreaker, its best prediction)
NORMAL_BITS, UV_BITS = 8, 12  # gltfpack's defaults for normals and texture coordinates
JOINTS_ID, WEIGHTS_ID, RANK_ID, EXTRA_UV_ID = 1, 2, 3, 4  # Draco unique ids of the generic attributes
DRACO_EXT, MESHOPT_EXT = "KHR_draco_mesh_compression", "EXT_meshopt_compression"
QUANTIZATION_EXT = "KHR_mesh_quantization"  # the morph targets as integers


@dataclasses.dataclass(frozen=True)
class PackBits:
    """The quantization of a compact glb: Draco position bits, the quaternion filter's bits, the
    exponential filter's mantissa bits for translations, and how many bits finer than the position
    grid the morph targets' grid is (0: the same grid, as gltfpack puts them on its position grid;
    -1: twice as coarse)."""

    position: int = 11
    rotation: int = 12
    translation: int = 16
    morph_fine: int = 0

    def label(self) -> str:
        return (f"draco -qp {self.position}, meshopt -ar {self.rotation} -at {self.translation} "
                f"-am {self.morph_fine}")


# tried cheapest first until three.js's positions of the file keep the bound (skingim.export.api)
# (the position bits first: they cost the most and take the largest share of the error)
# (12, 11, 16, -1): the morphs on a grid twice as coarse as the 12-bit positions', the joints finer;
# on chicken_crossing at 0.3 % 484,436 bytes at 0.272 % (99 targets), where (12, 10, 14, 0) needed
# 100 targets and 575,668 bytes: the targets' bytes fall faster with their grid than the error rises
PACK_LADDER = tuple(PackBits(p, r, t, f) for p, r, t, f in (
    (10, 9, 12, 0), (11, 9, 12, 0), (11, 10, 13, 0), (12, 11, 16, -1), (12, 10, 14, 0), (12, 12, 16, 0),
    (12, 12, 16, 1), (14, 12, 16, 1), (16, 14, 20, 2)))


def _f32(x) -> float:
    """A float32 value as the shortest decimal that reads back to it."""
    return float(repr(np.float32(x)).replace("np.float32(", "").rstrip(")"))


def _f32s(a) -> list:
    return [_f32(x) for x in np.asarray(a).reshape(-1)]


def skin_streams(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """(JOINTS_0 (n,4) uint8/uint16, WEIGHTS_0 (n,4) uint8): each vertex's influences by weight,
    largest first (stable), the weights as normalized bytes summing to 255, an unused slot (weight
    0) joint 0."""
    wq = quantize_weights(rig.weights)
    o = np.argsort(-wq.astype(np.int64), axis=1, kind="stable")
    w = np.take_along_axis(wq, o, axis=1)
    j = np.where(w > 0, np.take_along_axis(np.asarray(rig.joints), o, axis=1), 0)
    jt = np.uint8 if rig.n_joints <= 256 else np.uint16
    return np.ascontiguousarray(j.astype(jt)), np.ascontiguousarray(w)


def _ranks(X: np.ndarray, J: np.ndarray, W: np.ndarray, tol: float) -> np.ndarray | None:
    """(n,1) uint8 labels that tell apart vertices Draco could confuse (within `tol` of each other
    with the same skin), 0 for all others; None when there are none."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(X).query_pairs(tol, output_type="ndarray")
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        pairs = pairs[np.all(J[a] == J[b], axis=1) & np.all(W[a] == W[b], axis=1)]
    if not len(pairs):
        return None
    n = len(X)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph)
    s = np.argsort(comp, kind="stable")
    first = np.searchsorted(comp[s], comp[s], side="left")
    rank = np.empty(n, dtype=np.int64)
    rank[s] = np.arange(n) - first
    if rank.max() > 255:
        raise SkingimError(f"glTF export: {rank.max() + 1} coincident vertices with one skin at a point")
    return rank.astype(np.uint8).reshape(-1, 1)


def draco_primitive(X, F, J, W, attributes: dict, bits: int) -> tuple[bytes, np.ndarray, dict]:
    """Draco-code one primitive.

    Parameters
    ----------
    X : (n,3) positions; F : (m,3) triangles on them; J, W : (n,4) JOINTS_0 / WEIGHTS_0 streams
    attributes : the other vertex attributes by glTF name ((n,c) float: NORMAL, TEXCOORD_s, COLOR_0)
    bits : position quantization bits

    Returns
    -------
    (the Draco bytes, order (n',) with vertex order[i] of the input as Draco's vertex i, the
    extension's ``attributes`` map glTF name -> Draco unique id, the decoded positions (n',3)).
    Draco splits a vertex where the surface is not a manifold (each copy with the vertex's values)
    and drops the faces of zero area (as gltfpack does), with a vertex that only they use. The match
    is exact: a decoded vertex is the input vertex within Draco's rounding whose skin (and label,
    `_ranks`) it has.
    """
    import DracoPy
    from scipy.spatial import cKDTree

    X = np.asarray(X, dtype=np.float64)
    size = float(np.ptp(X, axis=0).max()) or 1.0
    step = size / ((1 << int(bits)) - 1)
    tol = 0.87 * step + 1e-9 * size  # Draco rounds each coordinate to half a step
    kw = {}
    if "NORMAL" in attributes:
        kw.update(normals=attributes["NORMAL"], normal_quantization_bits=NORMAL_BITS)
    if "TEXCOORD_0" in attributes:
        kw.update(tex_coord=attributes["TEXCOORD_0"], tex_coord_quantization_bits=UV_BITS)
    if "COLOR_0" in attributes:
        kw.update(colors=np.clip(np.rint(attributes["COLOR_0"] * 255), 0, 255).astype(np.uint8))
    generic = {JOINTS_ID: J, WEIGHTS_ID: W}
    extra_uv = sorted(a for a in attributes if a.startswith("TEXCOORD_") and a != "TEXCOORD_0")
    for s, name in enumerate(extra_uv):
        generic[EXTRA_UV_ID + s] = np.ascontiguousarray(attributes[name], dtype=np.float32)
    rank = _ranks(X, J, W, 2.0 * tol)
    if rank is not None:
        generic[RANK_ID] = rank
    try:
        data = bytes(DracoPy.encode(X, np.asarray(F, dtype=np.uint32), quantization_bits=int(bits),
                                    compression_level=DRACO_LEVEL, generic_attributes=generic, **kw))
    except Exception as exc:  # noqa: BLE001 - DracoPy raises its own types
        raise SkingimError(f"glTF export: Draco does not keep this mesh ({exc})") from None
    dec = DracoPy.decode(data)
    by_type = {a["attribute_type"]: a for a in dec.attributes if a["attribute_type"] != 4}
    by_id = {a["unique_id"]: a for a in dec.attributes}
    Y = np.asarray(by_type[0]["data"], dtype=np.float64)
    key_in = np.concatenate([J, W] + ([rank] if rank is not None else []), axis=1).astype(np.int64)
    key_out = np.concatenate([by_id[JOINTS_ID]["data"], by_id[WEIGHTS_ID]["data"]]
                             + ([by_id[RANK_ID]["data"]] if rank is not None else []), axis=1)
    key_out = key_out.astype(np.int64)
    c = min(16, len(X))
    dist, cand = cKDTree(X).query(Y, k=c)
    dist, cand = dist.reshape(len(Y), c), cand.reshape(len(Y), c)
    ok = (dist <= tol) & np.all(key_in[cand] == key_out[:, None, :], axis=2)
    order = cand[np.arange(len(Y)), ok.argmax(axis=1)]
    if not ok.any(axis=1).all():
        raise SkingimError(f"glTF export: {int((~ok.any(axis=1)).sum())} of Draco's vertices match none "
                           "of the input's")
    ids = {"POSITION": int(by_type[0]["unique_id"]), "JOINTS_0": JOINTS_ID, "WEIGHTS_0": WEIGHTS_ID}
    for name, t in (("NORMAL", 1), ("COLOR_0", 2), ("TEXCOORD_0", 3)):
        if name in attributes:
            ids[name] = int(by_type[t]["unique_id"])
    for s, name in enumerate(extra_uv):
        ids[name] = EXTRA_UV_ID + s
    return data, order, ids, Y


class _Doc:
    """The JSON document and its two buffers: 0 the GLB's BIN chunk (Draco meshes, meshopt streams,
    plain data), 1 the meshopt fallback (no bytes: the streams decode into it)."""

    def __init__(self):
        self.json = {"asset": {"version": "2.0", "generator": "skingim export"}, "accessors": [],
                     "bufferViews": []}
        self.bin = bytearray()
        self.streams = []  # (bufferView, job, source bytes)
        self.fallback = 0
        self.sizes: dict[str, int] = {}

    def plain(self, data: bytes, what: str, target: int | None = None) -> int:
        while len(self.bin) % 4:
            self.bin.append(0)
        view = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.bin.extend(data)
        self.json["bufferViews"].append(view)
        self.sizes[what] = self.sizes.get(what, 0) + len(data)
        return len(self.json["bufferViews"]) - 1

    def meshopt(self, source: np.ndarray, count: int, stride: int, what: str, filt: str = "NONE",
                bits: int = 0, byte_stride: int | None = None) -> int:
        """A buffer view of `count` elements of `stride` bytes coded by meshopt (filled in `finish`)."""
        length = count * stride
        self.fallback += (-self.fallback) % 4
        view = {"buffer": 1, "byteOffset": self.fallback, "byteLength": length}
        if byte_stride:
            view["byteStride"] = byte_stride
            view["target"] = ARRAY_BUFFER
        self.fallback += length
        self.json["bufferViews"].append(view)
        job = {"count": int(count), "stride": int(stride), "mode": "ATTRIBUTES", "filter": filt,
               "bits": int(bits), "expMode": "SharedComponent"}
        data = np.ascontiguousarray(source).tobytes()
        self.streams.append((len(self.json["bufferViews"]) - 1, job, data, what))
        return len(self.json["bufferViews"]) - 1

    def accessor(self, **kw) -> int:
        self.json["accessors"].append({k: v for k, v in kw.items() if v is not None})
        return len(self.json["accessors"]) - 1

    def finish(self) -> None:
        """Run the meshopt encoder on every stream and place the results in buffer 0."""
        if not self.streams:
            return
        from skingim.export.compress import PLAYER, node_executable, node_modules

        node_modules()
        with tempfile.TemporaryDirectory(prefix=".skingim-meshopt-") as tmp:
            src = bytearray()
            jobs = []
            for _, job, data, _ in self.streams:
                jobs.append({**job, "offset": len(src)})
                src.extend(data)
                src.extend(b"\0" * ((-len(src)) % 4))
            paths = [os.path.join(tmp, f) for f in ("jobs.json", "in.bin", "out.bin")]
            with open(paths[0], "w") as fh:
                json.dump(jobs, fh)
            with open(paths[1], "wb") as fh:
                fh.write(src)
            run = subprocess.run([node_executable(), str(PLAYER / "tools" / "meshopt_encode.mjs"), *paths],
                                 capture_output=True, text=True, timeout=600)
            if run.returncode != 0:
                raise SkingimError(f"meshopt encoder failed: {run.stderr.strip()[-300:]}")
            placed = json.loads(run.stdout.strip().splitlines()[-1])["streams"]
            with open(paths[2], "rb") as fh:
                out = fh.read()
        while len(self.bin) % 4:
            self.bin.append(0)
        base = len(self.bin)
        self.bin.extend(out)
        for (view, job, _, what), at in zip(self.streams, placed, strict=True):
            ext = {"buffer": 0, "byteOffset": base + at["byteOffset"], "byteLength": at["byteLength"],
                   "byteStride": job["stride"], "count": job["count"], "mode": job["mode"]}
            if job["filter"] != "NONE":
                ext["filter"] = job["filter"]
            self.json["bufferViews"][view]["extensions"] = {MESHOPT_EXT: ext}
            self.sizes[what] = self.sizes.get(what, 0) + at["byteLength"]

    def glb(self) -> bytes:
        while len(self.bin) % 4:
            self.bin.append(0)
        buffers = [{"byteLength": len(self.bin)}]
        if self.streams:
            buffers.append({"byteLength": self.fallback, "extensions": {MESHOPT_EXT: {"fallback": True}}})
        self.json["buffers"] = buffers
        js = json.dumps(self.json, separators=(",", ":")).encode("utf-8")
        js += b" " * ((-len(js)) % 4)
        self.sizes["json"] = len(js)
        total = 12 + 8 + len(js) + 8 + len(self.bin)
        return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
                + struct.pack("<I4s", len(self.bin), b"BIN\x00") + bytes(self.bin))


def mesh_scale(rig: Rig, bits: PackBits) -> tuple[float, float]:
    """(s, step): the morph targets' grid step (bind units), the Draco position step of the rig's
    box times 2^-morph_fine (coarser still where a target would exceed a short), and the unit the
    mesh is stored in, s = step (positions X / s, the inverse bind matrices scale by s): a target is
    integers, q steps. (1, 0) without morph targets."""
    top = float(np.abs(rig.morphs).max()) if rig.n_morphs else 0.0
    if top <= 0:
        return 1.0, 0.0
    size = float(np.ptp(rig.X, axis=0).max()) or 1.0
    step = max(size / ((1 << int(bits.position)) - 1) / 2.0 ** int(bits.morph_fine), top / 32767.0)
    return step, step


def _targets(doc: _Doc, morphs: np.ndarray, step: float) -> list:
    """Accessors of one primitive's morph targets (m,n,3) on the grid `step` (`mesh_scale`):
    [{"POSITION": accessor}] per target, integers (KHR_mesh_quantization): bytes for a target within
    +-127 steps, else shorts (as gltfpack stores its targets)."""
    m, n = morphs.shape[:2]
    if m == 0:
        return []
    q = np.rint(np.asarray(morphs, dtype=np.float64) / step).astype(np.int16)
    rows = np.flatnonzero(np.abs(q).max(axis=(0, 2)) > 0)
    lo, hi = q.min(axis=1).tolist(), q.max(axis=1).tolist()  # (m,3) stored integers; zeros count when sparse
    small = np.abs(q).max(axis=(1, 2)) <= 127
    out = [None] * m
    if 2 * len(rows) >= n or len(rows) == 0:
        for is_byte, ct, dt, size in ((True, BYTE, np.int8, 4), (False, SHORT, np.int16, 8)):
            ts = np.flatnonzero(small == is_byte)
            if not len(ts):
                continue
            padded = np.zeros((len(ts) * n, 4), dtype=dt)  # a row padded to 4 components
            padded[:, :3] = q[ts].reshape(-1, 3)
            view = doc.meshopt(padded, len(ts) * n, size, "morph targets", byte_stride=size)
            for r, t in enumerate(ts):
                out[t] = {"POSITION": doc.accessor(bufferView=view, byteOffset=int(r * n * size),
                                                   componentType=ct, count=n, type="VEC3", min=lo[t],
                                                   max=hi[t])}
        return out
    iv = doc.meshopt(rows.astype(np.uint32), len(rows), 4, "morph targets")
    values = q[:, rows].reshape(-1)  # 3 shorts a row, target after target; coded two rows an element
    values = np.concatenate([values, np.zeros((-len(values)) % 6, dtype=np.int16)])
    vv = doc.meshopt(values, len(values) // 6, 12, "morph targets")
    return [{"POSITION": doc.accessor(
        componentType=SHORT, count=n, type="VEC3", min=lo[t], max=hi[t],
        sparse={"count": int(len(rows)), "indices": {"bufferView": iv, "componentType": UINT},
                "values": {"bufferView": vv, "byteOffset": int(t * len(rows) * 6)}})} for t in range(m)]


def _primitives(doc: _Doc, rig: Rig, attributes: dict, surface, bits: PackBits, scale: float,
                step: float) -> list:
    """The mesh's primitives, one Draco mesh per material group, positions in units of `scale`."""
    J, W = skin_streams(rig)
    F = np.asarray(rig.F, dtype=np.int64)
    jt = UBYTE if J.dtype == np.uint8 else USHORT
    types = {"NORMAL": (FLOAT, "VEC3", False), "COLOR_0": (UBYTE, "VEC4", True)}
    prims = []
    for material, faces in face_groups(F, surface):
        used, local = np.unique(F[faces], return_inverse=True)
        local = local.reshape(-1, 3)
        att = {a: np.asarray(v)[used] for a, v in attributes.items() if a != "POSITION"}
        data, order, ids, Y = draco_primitive(rig.X[used] / scale, local, J[used], W[used], att,
                                              bits.position)
        view = doc.plain(data, "draco mesh")
        nv, acc = len(order), {}
        acc["POSITION"] = doc.accessor(componentType=FLOAT, count=nv, type="VEC3",
                                       min=_f32s(Y.min(axis=0)), max=_f32s(Y.max(axis=0)))
        for name in ids:
            if name == "POSITION":
                continue
            ct, tp, norm = {"JOINTS_0": (jt, "VEC4", None), "WEIGHTS_0": (UBYTE, "VEC4", True)}.get(
                name, types.get(name, (FLOAT, "VEC2", False)))
            acc[name] = doc.accessor(componentType=ct, count=nv, type=tp, normalized=norm or None)
        idx = doc.accessor(componentType=UINT if nv > 65535 else USHORT, count=int(3 * len(local)),
                           type="SCALAR")
        prim = {"attributes": acc, "indices": idx, "mode": 4,
                "extensions": {DRACO_EXT: {"bufferView": view, "attributes": ids}}}
        if material is not None:
            prim["material"] = int(material)
        targets = _targets(doc, np.asarray(rig.morphs)[:, used][:, order], step)
        if targets:
            prim["targets"] = targets
        prims.append(prim)
    return prims


def _animation(doc: _Doc, rig: Rig, bits: PackBits, scale: float) -> tuple[list, list, int]:
    """Joint nodes (at the bind pose: translation c_j), the animation and the inverse bind matrices'
    accessor (scale(s) then translate(-c_j): the mesh is stored in units of s)."""
    k, b, m = rig.n_frames, rig.n_joints, rig.n_morphs
    times = (np.arange(k, dtype=np.float64) / float(rig.fps if rig.fps > 0 else 30.0)).astype(np.float32)
    t_acc = doc.accessor(bufferView=doc.plain(times.tobytes(), "animation times"), componentType=FLOAT,
                         count=k, type="SCALAR", min=[_f32(times[0])], max=[_f32(times[-1])])
    Q = quats_from_matrices(rig.R).astype(np.float32)  # (k,b,4), signs continuous in time
    C = joint_pivots(rig).astype(np.float32).astype(np.float64)
    TP = (rig.T + np.einsum("kjab,jb->kja", rig.R, C)).astype(np.float32)
    rv = doc.meshopt(Q.transpose(1, 0, 2).reshape(-1, 4), b * k, 8, "animation rotation", "QUATERNION",
                     bits.rotation)
    tv = doc.meshopt(TP.transpose(1, 0, 2).reshape(-1, 3), b * k, 12, "animation translation",
                     "EXPONENTIAL", bits.translation)
    nodes, samplers, channels = [], [], []
    for j in range(b):
        nodes.append({"name": rig.names[j], "translation": _f32s(C[j])})
        for path, view, off, ct, tp, norm in (("translation", tv, j * k * 12, FLOAT, "VEC3", None),
                                              ("rotation", rv, j * k * 8, SHORT, "VEC4", True)):
            out = doc.accessor(bufferView=view, byteOffset=off, componentType=ct, normalized=norm, count=k,
                               type=tp)
            samplers.append({"input": t_acc, "output": out})  # LINEAR, the default
            channels.append({"sampler": len(samplers) - 1, "target": {"node": 2 + j, "path": path}})
    if m:
        w = np.rint(np.clip(rig.coefs, 0, 1) * 255).astype(np.uint8).reshape(-1)
        pad = np.zeros((-len(w)) % 4, dtype=np.uint8)
        wv = doc.meshopt(np.concatenate([w, pad]), (len(w) + len(pad)) // 4, 4, "animation weights")
        out = doc.accessor(bufferView=wv, componentType=UBYTE, normalized=True, count=k * m, type="SCALAR")
        samplers.append({"input": t_acc, "output": out})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": 0, "path": "weights"}})
    ibm = np.broadcast_to(np.diag([scale, scale, scale, 1.0]).astype(np.float32), (b, 4, 4)).copy()
    ibm[:, :3, 3] = -C
    ibm = np.ascontiguousarray(ibm.transpose(0, 2, 1))  # column-major
    ibm_acc = doc.accessor(bufferView=doc.meshopt(ibm.reshape(b, 16), b, 64, "inverse binds"),
                           componentType=FLOAT, count=b, type="MAT4")
    return nodes, [{"name": "skingim", "samplers": samplers, "channels": channels}], ibm_acc


def _surface_json(doc: _Doc, surface) -> None:
    """The surface's materials, textures, samplers and images (as `skingim.export.gltf` writes them)."""
    sf = surface_of(surface)
    if sf is None or not sf.materials:
        return
    from pygltflib import GLTF2

    from skingim.export.gltf import Blob, add_materials

    g = GLTF2()
    blob = Blob(g)
    add_materials(g, blob, sf)
    d = json.loads(g.gltf_to_json())
    for key in ("materials", "textures", "samplers"):
        if d.get(key):
            doc.json[key] = d[key]
    images = []
    for img, view in zip(d.get("images", []), g.bufferViews, strict=True):
        data = bytes(blob.data[view.byteOffset:view.byteOffset + view.byteLength])
        images.append({**img, "bufferView": doc.plain(data, "images")})
    if images:
        doc.json["images"] = images
    if d.get("extensionsUsed"):
        doc.json.setdefault("extensionsUsed", []).extend(d["extensionsUsed"])


def write_compact_glb(rig: Rig, path: str, attributes: dict, surface=None,
                      bits: PackBits = PackBits()) -> dict:
    """Write the rig as a compact glb (module docstring) to `path`; returns the bytes by content
    (json, draco mesh, morph targets, animation rotation / translation / weights / times, inverse
    binds, images)."""
    if not is_rotation(rig.R):
        raise SkingimError("--compress draco: a joint scales or shears (a scaled glTF joint); "
                           "use --compress meshopt")
    n, b, m = len(rig.X), rig.n_joints, rig.n_morphs
    if n == 0 or len(rig.F) == 0:
        raise SkingimError("glTF export: the mesh has no vertices or no faces")
    doc = _Doc()
    scale, step = mesh_scale(rig, bits)
    prims = _primitives(doc, rig, attributes, surface, bits, scale, step)
    joint_nodes, animations, ibm = _animation(doc, rig, bits, scale)
    mesh = {"name": rig.name or "skingim", "primitives": prims}
    if m:
        w0 = rig.rest_coefs if rig.rest_coefs is not None else np.zeros(m)
        mesh["weights"] = _f32s(w0)
        mesh["extras"] = {"targetNames": [f"residual{t}" for t in range(m)]}
    doc.json["meshes"] = [mesh]
    doc.json["nodes"] = [{"name": rig.name or "skingim", "mesh": 0, "skin": 0},
                         {"name": "skeleton_root", "children": list(range(2, 2 + b))}] + joint_nodes
    doc.json["skins"] = [{"name": "skeleton", "joints": list(range(2, 2 + b)), "skeleton": 1,
                          "inverseBindMatrices": ibm}]
    doc.json["animations"] = animations
    doc.json["scenes"] = [{"nodes": [0, 1]}]
    doc.json["scene"] = 0
    _surface_json(doc, surface)
    doc.finish()
    required = [DRACO_EXT, MESHOPT_EXT] + ([QUANTIZATION_EXT] if m else [])
    doc.json["extensionsUsed"] = sorted(set(doc.json.get("extensionsUsed", [])) | set(required))
    doc.json["extensionsRequired"] = required
    data = doc.glb()
    with open(path, "wb") as fh:
        fh.write(data)
    return dict(doc.sizes)
