"""glTF 2.0 writer of a `Rig`: one skinned mesh with morph targets, one animation (pygltflib).

Layout: node 0 is the mesh (skin 0, mesh 0, the morph weights animated), node 1 the skeleton root
(identity) whose children are the joints, flat. Each joint j has a pivot c_j (`joint_pivots`: the
centroid of the vertices it moves) and the inverse bind matrix translate(-c_j), so its node carries
the pose (R_kj, T_kj) of `skingim.animation.Skeleton` about the pivot: translation T + R c_j,
rotation the unit quaternion of R; the skinning matrix is (R_kj, T_kj) itself. A joint
whose linear part is not a rotation (a scaled glTF joint in the source) is written as two nodes,
U S V^T by the singular value decomposition: a parent with translation T + R c_j, rotation U and
scale S, and the joint itself with rotation V^T (a node's TRS cannot hold a shear alone).

The animation has one keyframe per frame at t = k / fps, LINEAR interpolation: at the keyframes a
player reproduces the stored values exactly.
"""

from __future__ import annotations

import base64
import copy
import struct

import numpy as np

from skingim.errors import SkingimError
from skingim.export.rig import Rig, is_rotation, quantize_weights, quats_from_matrices

__all__ = ["surface_of", "face_groups", "mesh_attributes", "joint_pivots", "NORMALS", "vertex_normals",
           "gltf_document", "write_gltf", "MAX_GLTF_VERTICES", "Blob", "add_materials"]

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


NORMALS = ("auto", "compute", "none")  # mesh_attributes: the input's / computed when absent / none


def mesh_attributes(X: np.ndarray, F: np.ndarray, source=None, normals: str = "compute") -> dict:
    """The vertex attributes an export writes besides the skin, by glTF attribute name.

    Parameters
    ----------
    X : (n,3) bind positions; F : (m,3) triangles
    source : a `skingim.animation.Surface`, or the input `Animation` or `Decoder` holding one (or None):
        its normals, UV sets and vertex colours are kept (on the rig's vertices, in their order)
    normals : "auto" the source's normals, none when it has none (a viewer shades such a mesh flat
        or computes its own: the bytes of normals the input never had are saved); "compute" the
        source's, else area-weighted normals of the bind mesh; "none" no normals

    Returns
    -------
    dict name -> float array: POSITION (n,3), NORMAL (n,3) unless left out, TEXCOORD_s (n,2) for
    the source's UV sets, COLOR_0 (n,4) for its colours
    """
    if normals not in NORMALS:
        raise SkingimError(f"normals must be one of {', '.join(NORMALS)}, got {normals!r}")
    out = {"POSITION": np.asarray(X, dtype=np.float64)}
    sf = surface_of(source)
    given = sf.normals if sf is not None else getattr(source, "normals", None)
    if given is not None and np.shape(given) == np.shape(X) and normals != "none":
        nrm = np.asarray(given, dtype=np.float64)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        out["NORMAL"] = np.where(ln > 1e-30, nrm / np.maximum(ln, 1e-30), vertex_normals(X, F))
    elif normals == "compute":
        out["NORMAL"] = vertex_normals(X, F)
    uvs = list(sf.uv) if sf is not None else [getattr(source, "uv", None)]
    for s, uv in enumerate(u for u in uvs if u is not None and np.shape(u) == (len(X), 2)):
        out[f"TEXCOORD_{s}"] = np.asarray(uv, dtype=np.float64)
    if sf is not None and sf.colors is not None and np.shape(sf.colors) == (len(X), 4):
        out["COLOR_0"] = np.clip(np.asarray(sf.colors, dtype=np.float64), 0.0, 1.0)
    return out


def surface_of(source):
    """The `skingim.animation.Surface` of a source: a Surface itself, an Animation's or a Decoder's
    ``surface``, or None."""
    from skingim.animation import Surface

    if source is None or isinstance(source, Surface):
        return source
    return getattr(source, "surface", None)


def face_groups(F: np.ndarray, surface) -> list:
    """The primitives of a mesh: [(material index or None, (m_g,) face indices)], one per material
    of the surface's ``face_material`` (faces without one: a primitive without material), in
    material order; one group of every face without materials."""
    sf = surface_of(surface)
    m = len(F)
    if sf is None or not sf.materials:
        return [(None, np.arange(m))]
    fm = sf.face_material
    if fm is None:
        return [(0, np.arange(m))]
    fm = np.asarray(fm, dtype=np.int64)
    if fm.shape != (m,):
        raise SkingimError(f"glTF export: {len(fm)} face materials for {m} faces")
    fm = np.where((fm >= 0) & (fm < len(sf.materials)), fm, -1)
    return [(int(g) if g >= 0 else None, np.flatnonzero(fm == g)) for g in np.unique(fm)]


def joint_pivots(rig: Rig) -> np.ndarray:
    """(b,3) a pivot c_j per joint: the weighted centroid of the bind vertices it moves (the bind
    mesh's centre for a joint that moves none). The joint node then carries the pose about its pivot,
    translation T_kj + R_kj c_j, and its inverse bind matrix is the translation by -c_j: the skinning
    matrix is the same, but a rotation rounded by a compressor (gltfpack ``-ar``) moves a vertex by
    its distance to the pivot, not to the origin, and a viewer draws the joints where the mesh is."""
    b = rig.n_joints
    W = np.zeros((len(rig.X), b))
    np.add.at(W, (np.repeat(np.arange(len(rig.X)), rig.joints.shape[1]), rig.joints.reshape(-1)),
              rig.weights.reshape(-1))
    mass = W.sum(axis=0)
    centre = rig.X.mean(axis=0)
    c = (W.T @ rig.X) / np.maximum(mass, 1e-300)[:, None]
    c[mass <= 1e-12] = centre
    return c


class Blob:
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

    def add_sparse_vec3(self, arr: np.ndarray) -> int:
        """A float VEC3 accessor (n,3) stored as a sparse accessor on zeros when fewer than half of
        its rows are non-zero (a morph target supported on few vertices), else densely."""
        from pygltflib import Accessor, AccessorSparseIndices, AccessorSparseValues, BufferView, Sparse

        arr = np.ascontiguousarray(arr, dtype=np.float32)
        used = np.flatnonzero(np.abs(arr).max(axis=1) > 0)
        if len(used) == 0 or 2 * len(used) >= len(arr):
            return self.add(arr, FLOAT, "VEC3", ARRAY_BUFFER, True)
        views = []
        it = np.uint16 if len(arr) <= 65535 else np.uint32
        for part in (used.astype(it), np.ascontiguousarray(arr[used])):
            while len(self.data) % 4:
                self.data.append(0)
            self.g.bufferViews.append(BufferView(buffer=0, byteOffset=len(self.data), byteLength=part.nbytes))
            self.data.extend(part.tobytes())
            views.append(len(self.g.bufferViews) - 1)
        acc = Accessor(componentType=FLOAT, count=len(arr), type="VEC3",
                       min=[float(x) for x in arr.min(axis=0)], max=[float(x) for x in arr.max(axis=0)],
                       sparse=Sparse(count=len(used), indices=AccessorSparseIndices(
                           bufferView=views[0], componentType=USHORT if it is np.uint16 else UINT),
                           values=AccessorSparseValues(bufferView=views[1])))
        acc.byteOffset = None  # no bufferView: all zeros but the sparse rows
        self.g.accessors.append(acc)
        return len(self.g.accessors) - 1


def gltf_document(rig: Rig, attributes: dict | None = None, surface=None):
    """The pygltflib document of a rig (its binary blob set), ready to save.

    Parameters
    ----------
    rig : Rig (values written as float32)
    attributes : `mesh_attributes` output (default: computed from the rig's bind mesh)
    surface : `skingim.animation.Surface` on the rig's vertices and faces (or what holds one), or None:
        its materials (glTF material objects, pbrMetallicRoughness with their textures), textures,
        samplers and images (embedded in the buffer as they were, not re-encoded) are written, the
        faces split into one primitive per material (`face_groups`), the primitives sharing the
        vertex attributes, the skin and the morph targets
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
    blob = Blob(g)
    attrs = Attributes()
    attrs.POSITION = blob.add(attributes["POSITION"].astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, True)
    if "NORMAL" in attributes:
        attrs.NORMAL = blob.add(attributes["NORMAL"].astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
    for name in sorted(a for a in attributes if a.startswith("TEXCOORD_")):
        setattr(attrs, name, blob.add(attributes[name].astype(np.float32), FLOAT, "VEC2", ARRAY_BUFFER))
    if "COLOR_0" in attributes:
        attrs.COLOR_0 = blob.add(attributes["COLOR_0"].astype(np.float32), FLOAT, "VEC4", ARRAY_BUFFER)
    jt = np.uint8 if b <= 256 else np.uint16
    wq = quantize_weights(rig.weights)
    attrs.JOINTS_0 = blob.add(np.where(wq > 0, rig.joints, 0).astype(jt), UBYTE if jt is np.uint8 else USHORT,
                              "VEC4", ARRAY_BUFFER)
    attrs.WEIGHTS_0 = blob.add(wq, UBYTE, "VEC4", ARRAY_BUFFER, normalized=True)
    it = np.uint16 if n <= 65535 else np.uint32
    F = np.asarray(rig.F)
    if F.min() < 0 or F.max() >= n:
        raise SkingimError("glTF export: a face refers to a vertex that does not exist")
    targets = [{"POSITION": blob.add_sparse_vec3(rig.morphs[t])} for t in range(m)]
    prims = []
    for material, faces in face_groups(F, surface):
        idx = blob.add(F[faces].astype(it).reshape(-1), USHORT if it is np.uint16 else UINT, "SCALAR",
                       ELEMENT_ARRAY_BUFFER, True)
        prim = Primitive(attributes=copy.copy(attrs), mode=4, indices=idx)
        if material is not None:
            prim.material = material
        if m:
            prim.targets = [dict(t) for t in targets]
        prims.append(prim)
    add_materials(g, blob, surface_of(surface))
    mesh = Mesh(name=rig.name or "skingim", primitives=prims)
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
    C = joint_pivots(rig).astype(np.float32).astype(np.float64)
    TP = rig.T + np.einsum("kjab,jb->kja", rig.R, C)  # the pivots' trajectories
    for j in range(b):
        T0 = [float(x) for x in TP[0, j].astype(np.float32)]
        if rigid:
            q0 = [float(x) for x in Q[0, j].astype(np.float32)]
            g.nodes.append(Node(name=rig.names[j], translation=T0, rotation=q0))
            jn = len(g.nodes) - 1
            g.nodes[1].children.append(jn)
            animate(jn, "translation", TP[:, j], "VEC3")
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
            animate(pn, "translation", TP[:, j], "VEC3")
            animate(pn, "rotation", QU[:, j], "VEC4")
            animate(pn, "scale", S[:, j], "VEC3")
            animate(jn, "rotation", QV[:, j], "VEC4")
        joint_nodes.append(jn)
    ibm = np.broadcast_to(np.eye(4), (b, 4, 4)).copy()
    ibm[:, :3, 3] = -C
    ibm = np.ascontiguousarray(ibm.transpose(0, 2, 1), dtype=np.float32)  # glTF: column-major
    g.skins.append(Skin(name="skeleton", joints=joint_nodes, skeleton=1,
                        inverseBindMatrices=blob.add(ibm, FLOAT, "MAT4")))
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


def add_materials(g, blob: Blob, sf) -> None:
    """The surface's materials, textures, samplers and images into the document (images as buffer
    views of the binary buffer, with their MIME type); the extensions they name go in extensionsUsed."""
    if sf is None or not sf.materials:
        return
    from pygltflib import BufferView

    g.materials = [copy.deepcopy(x) for x in sf.materials]
    g.textures = [copy.deepcopy(x) for x in sf.textures]
    g.samplers = [copy.deepcopy(x) for x in sf.samplers]
    for mime, data in sf.images:
        while len(blob.data) % 4:
            blob.data.append(0)
        g.bufferViews.append(BufferView(buffer=0, byteOffset=len(blob.data), byteLength=len(data)))
        blob.data.extend(bytes(data))
        g.images.append({"bufferView": len(g.bufferViews) - 1, "mimeType": str(mime)})
    used = set()

    def walk(x):
        if isinstance(x, dict):
            used.update(x.get("extensions", {}) or {})
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk([g.materials, g.textures, g.samplers])
    if used:
        g.extensionsUsed = sorted(set(g.extensionsUsed or []) | used)


def write_gltf(rig: Rig, fh, kind: str, attributes: dict | None = None, surface=None) -> None:
    """Write the rig to an open binary file: kind "glb" (binary) or "gltf" (JSON, the buffer embedded
    as a data URI so the file stands alone); `surface`: its materials (`gltf_document`)."""
    g = gltf_document(rig, attributes, surface)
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
