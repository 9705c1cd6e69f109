"""glTF 2.0 writer of a `Rig`: one skinned mesh with morph targets, one animation (pygltflib).

Layout: node 0 is the mesh (skin 0, mesh 0, the morph weights animated), node 1 the skeleton root
(identity) whose children are the joints, flat. With inverse bind matrices equal to the identity a
joint's skinning matrix is its global transform, so each joint node carries the pose (R_kj, T_kj)
of `skingim.animation.Skeleton` itself: translation T, rotation the unit quaternion of R. A joint
whose linear part is not a rotation (a scaled glTF joint in the source) is written as two nodes,
U S V^T by the singular value decomposition: a parent with translation T, rotation U and scale S,
and the joint itself with rotation V^T (a node's TRS cannot hold a shear alone).

The animation has one keyframe per frame at t = k / fps, LINEAR interpolation: at the keyframes a
player reproduces the stored values exactly.
"""

from __future__ import annotations

import base64
import struct

import numpy as np

from skingim.errors import SkingimError
from skingim.export.rig import Rig, is_rotation, quantize_weights, quats_from_matrices

__all__ = ["mesh_attributes", "vertex_normals", "gltf_document", "write_gltf", "MAX_GLTF_VERTICES"]

FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
MAX_GLTF_VERTICES = (1 << 32) - 1  # uint32 indices (the largest index value is reserved by some)
MAX_BUFFER_BYTES = (1 << 32) - 1  # a GLB chunk length is a uint32


def vertex_normals(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n,3) unit area-weighted vertex normals of the mesh (X (n,3), F (m,3)); a vertex on no face
    (or only on degenerate ones) gets +z."""
    X = np.asarray(X, dtype=np.float64)
    N = np.zeros_like(X)
    if len(F):
        fn = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
        for c in range(3):
            np.add.at(N, F[:, c], fn)
    ln = np.linalg.norm(N, axis=1)
    bad = ln <= 1e-30
    N[bad] = (0.0, 0.0, 1.0)
    ln[bad] = 1.0
    return N / ln[:, None]


def mesh_attributes(X: np.ndarray, F: np.ndarray, source=None) -> dict:
    """The vertex attributes an export writes besides the skin, by glTF attribute name.

    Parameters
    ----------
    X : (n,3) bind positions; F : (m,3) triangles
    source : the input `Animation` or `Decoder` (or None): the normals and UV set 0 of its surface
        (`skingim.animation.Surface`) are kept; otherwise the normals come from the bind mesh.
        Materials and further UV sets are not written yet

    Returns
    -------
    dict name -> float array: POSITION (n,3), NORMAL (n,3) and TEXCOORD_0 (n,2) when the source has UVs
    """
    out = {"POSITION": np.asarray(X, dtype=np.float64)}
    sf = getattr(source, "surface", None)  # an Animation's or a Decoder's `skingim.animation.Surface`
    if sf is not None:
        source = type("_Attributes", (), {"normals": sf.normals, "uv": sf.uv[0] if sf.uv else None})()
    normals = getattr(source, "normals", None)
    if normals is not None and np.shape(normals) == np.shape(X):
        nrm = np.asarray(normals, dtype=np.float64)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        out["NORMAL"] = np.where(ln > 1e-30, nrm / np.maximum(ln, 1e-30), vertex_normals(X, F))
    else:
        out["NORMAL"] = vertex_normals(X, F)
    uv = getattr(source, "uv", None)
    if uv is not None and np.shape(uv) == (len(X), 2):
        out["TEXCOORD_0"] = np.asarray(uv, dtype=np.float64)
    return out


class _Blob:
    """The binary buffer and its views/accessors, 4-byte aligned."""

    def __init__(self, g):
        self.g, self.data = g, bytearray()

    def add(self, arr: np.ndarray, ctype: int, atype: str, target: int | None = None, minmax: bool = False,
            normalized: bool = False) -> int:
        from pygltflib import Accessor, BufferView

        arr = np.ascontiguousarray(arr)
        while len(self.data) % 4:
            self.data.append(0)
        off = len(self.data)
        self.data.extend(arr.tobytes())
        view = BufferView(buffer=0, byteOffset=off, byteLength=arr.nbytes)
        if target is not None:
            view.target = target
        self.g.bufferViews.append(view)
        count = arr.shape[0]
        acc = Accessor(bufferView=len(self.g.bufferViews) - 1, componentType=ctype, count=int(count),
                       type=atype)
        if normalized:
            acc.normalized = True
        if minmax:
            flat = arr.reshape(count, -1)
            acc.min = [float(x) for x in flat.min(axis=0)]
            acc.max = [float(x) for x in flat.max(axis=0)]
        self.g.accessors.append(acc)
        return len(self.g.accessors) - 1


def gltf_document(rig: Rig, attributes: dict | None = None):
    """The pygltflib document of a rig (its binary blob set), ready to save.

    Parameters
    ----------
    rig : Rig (values written as float32)
    attributes : `mesh_attributes` output (default: computed from the rig's bind mesh)
    """
    from pygltflib import (
        GLTF2,
        Animation,
        AnimationChannel,
        AnimationChannelTarget,
        AnimationSampler,
        Asset,
        Attributes,
        Buffer,
        Mesh,
        Node,
        Primitive,
        Scene,
        Skin,
    )

    n, k, b, m = len(rig.X), rig.n_frames, rig.n_joints, rig.n_morphs
    if n == 0 or len(rig.F) == 0:
        raise SkingimError("glTF export: the mesh has no vertices or no faces")
    if n > MAX_GLTF_VERTICES:
        raise SkingimError(f"glTF export: {n} vertices, more than glTF's 32-bit indices address")
    if b > 65535:
        raise SkingimError(f"glTF export: {b} joints, more than JOINTS_0 (unsigned short) can index")
    attributes = attributes or mesh_attributes(rig.X, rig.F)
    g = GLTF2(asset=Asset(version="2.0", generator="skingim export"))
    blob = _Blob(g)
    attrs = Attributes()
    attrs.POSITION = blob.add(attributes["POSITION"].astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, True)
    attrs.NORMAL = blob.add(attributes["NORMAL"].astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
    if "TEXCOORD_0" in attributes:
        attrs.TEXCOORD_0 = blob.add(attributes["TEXCOORD_0"].astype(np.float32), FLOAT, "VEC2", ARRAY_BUFFER)
    jt = np.uint8 if b <= 256 else np.uint16
    wq = quantize_weights(rig.weights)
    attrs.JOINTS_0 = blob.add(np.where(wq > 0, rig.joints, 0).astype(jt), UBYTE if jt is np.uint8 else USHORT,
                              "VEC4", ARRAY_BUFFER)
    attrs.WEIGHTS_0 = blob.add(wq, UBYTE, "VEC4", ARRAY_BUFFER, normalized=True)
    it = np.uint16 if n <= 65535 else np.uint32
    F = np.asarray(rig.F)
    if F.min() < 0 or F.max() >= n:
        raise SkingimError("glTF export: a face refers to a vertex that does not exist")
    prim = Primitive(attributes=attrs, mode=4,
                     indices=blob.add(F.astype(it).reshape(-1), USHORT if it is np.uint16 else UINT, "SCALAR",
                                      ELEMENT_ARRAY_BUFFER, True))
    if m:
        prim.targets = [{"POSITION": blob.add(rig.morphs[t].astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER,
                                              True)} for t in range(m)]
    mesh = Mesh(name=rig.name or "skingim", primitives=[prim])
    if m:
        w0 = rig.rest_coefs if rig.rest_coefs is not None else np.zeros(m)
        mesh.weights = [float(x) for x in np.asarray(w0, dtype=np.float32)]
        mesh.extras = {"targetNames": [f"residual{t}" for t in range(m)]}
    g.meshes.append(mesh)

    rigid = is_rotation(rig.R)
    g.nodes.append(Node(name=rig.name or "skingim", mesh=0, skin=0))
    g.nodes.append(Node(name="skeleton_root", children=[]))
    times = (np.arange(k, dtype=np.float64) / float(rig.fps if rig.fps > 0 else 30.0)).astype(np.float32)
    t_acc = blob.add(times, FLOAT, "SCALAR", None, True)
    samplers, channels, joint_nodes = [], [], []

    def animate(node: int, path: str, values: np.ndarray, atype: str) -> None:
        acc = blob.add(values.astype(np.float32), FLOAT, atype)
        samplers.append(AnimationSampler(input=t_acc, output=acc, interpolation="LINEAR"))
        channels.append(AnimationChannel(sampler=len(samplers) - 1,
                                         target=AnimationChannelTarget(node=node, path=path)))

    if rigid:
        Q = quats_from_matrices(rig.R)  # (k,b,4) x y z w
    else:
        U, S, Vt = np.linalg.svd(rig.R)  # R = U diag(S) Vt
        neg = np.linalg.det(U) < 0  # keep U a rotation (S takes the sign), and Vt too
        U[neg, :, 2] *= -1.0
        S[neg, 2] *= -1.0
        negv = np.linalg.det(Vt) < 0
        Vt[negv, 2, :] *= -1.0
        S[negv, 2] *= -1.0
        QU, QV = quats_from_matrices(U), quats_from_matrices(Vt)
    for j in range(b):
        T0 = [float(x) for x in rig.T[0, j].astype(np.float32)]
        if rigid:
            q0 = [float(x) for x in Q[0, j].astype(np.float32)]
            g.nodes.append(Node(name=rig.names[j], translation=T0, rotation=q0))
            jn = len(g.nodes) - 1
            g.nodes[1].children.append(jn)
            animate(jn, "translation", rig.T[:, j], "VEC3")
            animate(jn, "rotation", Q[:, j], "VEC4")
        else:
            g.nodes.append(Node(name=f"{rig.names[j]}_stretch", translation=T0,
                                rotation=[float(x) for x in QU[0, j].astype(np.float32)],
                                scale=[float(x) for x in S[0, j].astype(np.float32)], children=[]))
            pn = len(g.nodes) - 1
            g.nodes[1].children.append(pn)
            g.nodes.append(Node(name=rig.names[j], rotation=[float(x) for x in QV[0, j].astype(np.float32)]))
            jn = len(g.nodes) - 1
            g.nodes[pn].children.append(jn)
            animate(pn, "translation", rig.T[:, j], "VEC3")
            animate(pn, "rotation", QU[:, j], "VEC4")
            animate(pn, "scale", S[:, j], "VEC3")
            animate(jn, "rotation", QV[:, j], "VEC4")
        joint_nodes.append(jn)
    ibm = np.broadcast_to(np.eye(4, dtype=np.float32), (b, 4, 4))  # column-major identity is itself
    g.skins.append(Skin(name="skeleton", joints=joint_nodes, skeleton=1,
                        inverseBindMatrices=blob.add(np.ascontiguousarray(ibm), FLOAT, "MAT4")))
    if m:
        animate(0, "weights", rig.coefs.reshape(-1), "SCALAR")
    g.animations.append(Animation(name="skingim", samplers=samplers, channels=channels))
    g.scenes.append(Scene(nodes=[0, 1]))
    g.scene = 0
    if len(blob.data) > MAX_BUFFER_BYTES:
        raise SkingimError(f"glTF export: {len(blob.data)} bytes of buffer, more than a GLB chunk holds")
    while len(blob.data) % 4:
        blob.data.append(0)
    g.buffers.append(Buffer(byteLength=len(blob.data)))
    g.set_binary_blob(bytes(blob.data))
    return g


def write_gltf(rig: Rig, fh, kind: str, attributes: dict | None = None) -> None:
    """Write the rig to an open binary file: kind "glb" (binary) or "gltf" (JSON, the buffer embedded
    as a data URI so the file stands alone)."""
    g = gltf_document(rig, attributes)
    data = g.binary_blob()
    if kind == "gltf":
        g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        fh.write(g.gltf_to_json().encode("utf-8"))
        return
    js = g.gltf_to_json(separators=(",", ":")).encode("utf-8")
    js += b" " * ((4 - len(js) % 4) % 4)
    total = 12 + 8 + len(js) + 8 + len(data)
    fh.write(struct.pack("<4sII", b"glTF", 2, total))
    fh.write(struct.pack("<I4s", len(js), b"JSON") + js)
    fh.write(struct.pack("<I4s", len(data), b"BIN\x00") + data)
