"""glTF 2.0 / GLB reader: meshes baked per frame from skins, morph targets and node animation.

Animation channels are sampled at a fixed rate (LINEAR with slerp for rotations, STEP, CUBICSPLINE)
and pushed through the node hierarchy. With a skin, each frame is linear blend skinning of the
bind-pose vertices with the skinning matrices M_kj = global_kj @ inverseBind_j, and the bones are
kept in `Animation.skeleton`, so that P_ki = sum_j W_ij (R_kj rest_i + T_kj). `Animation.rest` is
the bind pose placed in world space by the mesh node's transform Gm (identity in most files), and
R_kj, T_kj are the blocks of M_kj @ Gm^-1, so rest and frames share one coordinate frame.

`Animation.surface` keeps what a renderer needs: every TEXCOORD_s set, the normals of the rest pose
(taken to world space like the positions), COLOR_0, each face's material, and the materials,
textures, samplers and images (the image bytes as they are in the file: bufferView, data URI, or a
file next to the glTF, read under the same rules as buffers).
"""

from __future__ import annotations

import base64
import stat
from pathlib import Path

import numpy as np

from skingim.animation import Animation, Skeleton, Surface
from skingim.errors import FormatError, SkingimError

_COMPONENT = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
# Extensions that do not change geometry, or (quantization) only the accessor types read here.
_SUPPORTED_EXTENSIONS = {"KHR_mesh_quantization", "KHR_materials_unlit", "KHR_texture_transform",
                         "KHR_materials_emissive_strength", "KHR_lights_punctual"}
_NORM_MAX = {"i1": 127.0, "u1": 255.0, "i2": 32767.0, "u2": 65535.0, "u4": 4294967295.0}
MAX_UV_SETS = 8


def _clean(d):
    """A glTF object as plain JSON: None, empty dicts and empty lists dropped, recursively."""
    if isinstance(d, dict):
        out = {k: _clean(v) for k, v in d.items()}
        return {k: v for k, v in out.items() if v is not None and v != {} and v != []}
    if isinstance(d, list):
        return [_clean(v) for v in d]
    return d


def _obj(x) -> dict:
    return _clean(x.to_dict() if hasattr(x, "to_dict") else dict(x))


class _Doc:
    """Buffer and accessor access for one loaded glTF document."""

    def __init__(self, gltf, base: Path, name: str):
        self.g = gltf
        self.base = base
        self.name = name
        self._buffers: dict[int, bytes] = {}

    def buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            buf = self.g.buffers[i]
            uri = buf.uri
            if uri is None:
                data = self.g.binary_blob()
                if data is None:
                    raise FormatError(f"{self.name}: buffer {i} has no data (GLB binary chunk missing)")
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                data = self._external(i, uri, buf.byteLength)
            if len(data) < (buf.byteLength or 0):
                raise FormatError(f"{self.name}: buffer {i} is truncated "
                                  f"({len(data)} of {buf.byteLength} bytes)")
            self._buffers[i] = data
        return self._buffers[i]

    def _external(self, i: int, uri: str, length) -> bytes:
        """An external buffer: a relative URI to a regular file inside the glTF's own folder, read
        up to its declared byteLength (no absolute paths, no `..` out of the folder, no devices)."""
        from urllib.parse import unquote, urlsplit

        parts = urlsplit(uri)
        rel = unquote(parts.path)
        if parts.scheme or parts.netloc or rel.startswith(("/", "\\")) or not rel:
            raise FormatError(f"{self.name}: buffer {i} URI {uri!r} is not a relative path (only files "
                              "next to the glTF are read)")
        base = self.base.resolve()
        target = (base / rel).resolve()
        if base != target and base not in target.parents:
            raise FormatError(f"{self.name}: buffer {i} URI {uri!r} points outside the glTF's folder")
        if isinstance(length, bool) or not isinstance(length, int) or length < 0:
            raise FormatError(f"{self.name}: buffer {i} has no valid byteLength")
        try:
            st = target.stat()
            if not stat.S_ISREG(st.st_mode):
                raise FormatError(f"{self.name}: buffer {i} URI {uri!r} is not a regular file")
            if st.st_size < length:
                raise FormatError(f"{self.name}: buffer {i} is truncated ({st.st_size} of {length} bytes)")
            with open(target, "rb") as fh:
                return fh.read(length)
        except OSError as exc:
            raise FormatError(f"{self.name}: cannot read buffer {uri!r} ({exc.strerror})") from None

    def _view(self, view_index: int, offset: int, count: int, dtype: np.dtype, ncomp: int) -> np.ndarray:
        bv = self.g.bufferViews[view_index]
        data = self.buffer(bv.buffer)
        start = (bv.byteOffset or 0) + offset
        elem = dtype.itemsize * ncomp
        stride = bv.byteStride or elem
        need = start + stride * (count - 1) + elem if count else start
        if need > len(data):
            raise FormatError(f"{self.name}: accessor reads past the end of buffer view {view_index}")
        if stride == elem:
            return np.frombuffer(data, dtype=dtype, count=count * ncomp, offset=start).reshape(count, ncomp)
        raw = np.frombuffer(data, dtype=np.uint8, count=need - start, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
        return np.ascontiguousarray(rows).view(dtype).reshape(count, ncomp)

    def image(self, i: int) -> tuple[str, bytes]:
        """(mime type, bytes) of image i, as stored (bufferView, data URI or a file beside the glTF)."""
        img = self.g.images[i]
        mime = img.mimeType or ""
        if img.bufferView is not None:
            bv = self.g.bufferViews[img.bufferView]
            data = self.buffer(bv.buffer)
            start = bv.byteOffset or 0
            if start + bv.byteLength > len(data):
                raise FormatError(f"{self.name}: image {i} reads past the end of its buffer")
            return mime, bytes(data[start: start + bv.byteLength])
        uri = img.uri or ""
        if uri.startswith("data:"):
            head, _, body = uri.partition(",")
            return mime or head[5:].split(";")[0], base64.b64decode(body)
        if not uri:
            raise FormatError(f"{self.name}: image {i} has neither a bufferView nor a URI")
        path = self.base / uri
        size = path.stat().st_size if path.is_file() else 0
        if not mime:
            mime = "image/png" if uri.lower().endswith(".png") else "image/jpeg"
        return mime, self._external(i, uri, size)

    def accessor(self, i: int) -> np.ndarray:
        """(count, components) array of accessor i (float64 when float or normalized)."""
        try:
            acc = self.g.accessors[i]
            code = _COMPONENT[acc.componentType]
            ncomp = _NCOMP[acc.type]
        except (IndexError, KeyError, TypeError):
            raise FormatError(f"{self.name}: bad accessor {i}") from None
        dtype = np.dtype("<" + code)
        if acc.bufferView is None:
            out = np.zeros((acc.count, ncomp), dtype=dtype)
        else:
            out = self._view(acc.bufferView, acc.byteOffset or 0, acc.count, dtype, ncomp).copy()
        sparse = acc.sparse
        if sparse is not None and sparse.count:
            idt = np.dtype("<" + _COMPONENT[sparse.indices.componentType])
            si, sv = sparse.indices, sparse.values
            idx = self._view(si.bufferView, si.byteOffset or 0, sparse.count, idt, 1)
            val = self._view(sv.bufferView, sv.byteOffset or 0, sparse.count, dtype, ncomp)
            out[idx[:, 0].astype(np.int64)] = val
        if code == "f4":
            return out.astype(np.float64)
        if acc.normalized:
            # glTF normalized integers: c / max, clamped at -1 for signed types.
            return np.maximum(out.astype(np.float64) / _NORM_MAX[code], -1.0)
        return out


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(...,4) unit quaternions (x, y, z, w) -> (...,3,3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _trs(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(k,3), (k,4), (k,3) -> (k,4,4) matrices T @ R @ S."""
    M = np.zeros(t.shape[:-1] + (4, 4))
    M[..., :3, :3] = _quat_to_mat(q) * s[..., None, :]
    M[..., :3, 3] = t
    M[..., 3, 3] = 1.0
    return M


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of (k,4) quaternions at (k,) parameters, shortest arc."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    d = np.sum(q0 * q1, axis=-1)
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-9
    safe = np.where(small, 1.0, sin)
    a = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    b = np.where(small, u, np.sin(u * theta) / safe)
    q = a[:, None] * q0 + b[:, None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def sample_channel(times: np.ndarray, values: np.ndarray, interpolation: str, t: np.ndarray,
                   rotation: bool = False) -> np.ndarray:
    """Values of an animation sampler at times t.

    Parameters
    ----------
    times : (K,) increasing key times
    values : (K,c) key values, or (3K,c) [in-tangent, value, out-tangent] for CUBICSPLINE
    interpolation : "LINEAR", "STEP" or "CUBICSPLINE"
    t : (k,) query times (clamped to the key range)
    rotation : values are (x,y,z,w) quaternions (LINEAR uses slerp; results are normalized)

    Returns
    -------
    (k,c) float64
    """
    times = np.asarray(times, dtype=np.float64).ravel()
    K = len(times)
    cubic = interpolation == "CUBICSPLINE"
    if cubic:
        values = values.reshape(K, 3, -1)
        a, v, b = values[:, 0], values[:, 1], values[:, 2]
    else:
        v = values.reshape(K, -1)
    if K == 1:
        out = np.repeat(v[:1], len(t), axis=0)
        return out / np.linalg.norm(out, axis=1, keepdims=True) if rotation else out
    tc = np.clip(t, times[0], times[-1])
    if interpolation == "STEP":
        idx = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, K - 1)
        return v[idx]
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, K - 2)
    dt = times[i + 1] - times[i]
    u = np.where(dt > 0, (tc - times[i]) / np.where(dt > 0, dt, 1.0), 0.0)
    if cubic:
        u2, u3 = u * u, u * u * u
        out = ((2 * u3 - 3 * u2 + 1)[:, None] * v[i] + ((u3 - 2 * u2 + u) * dt)[:, None] * b[i]
               + (-2 * u3 + 3 * u2)[:, None] * v[i + 1] + ((u3 - u2) * dt)[:, None] * a[i + 1])
        return out / np.linalg.norm(out, axis=1, keepdims=True) if rotation else out
    if rotation:
        return slerp(v[i], v[i + 1], u)
    return (1 - u)[:, None] * v[i] + u[:, None] * v[i + 1]


def _triangles(doc: _Doc, prim, nvert: int, where: str) -> np.ndarray:
    mode = 4 if prim.mode is None else prim.mode
    idx = doc.accessor(prim.indices)[:, 0].astype(np.int64) if prim.indices is not None else np.arange(nvert)
    if mode == 4:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    if mode == 5:  # strip: alternate winding
        tri = np.stack([idx[:-2], idx[1:-1], idx[2:]], axis=1)
        odd = np.arange(len(tri)) % 2 == 1
        tri[odd] = tri[odd][:, [1, 0, 2]]
        return tri
    if mode == 6:  # fan
        return np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
    raise SkingimError(f"{where}: primitive mode {mode} has no triangles")


def load_gltf(path, fps: float = 30.0, animation: int = 0) -> Animation:
    """Bake a glTF/GLB file into an Animation sampled at `fps` (see the module docstring).

    Parameters
    ----------
    path : .gltf or .glb file
    fps : sampling rate of the animation channels
    animation : index of the glTF animation to bake (frames span its first to last key time)
    """
    import pygltflib

    path = Path(path)
    name = str(path)
    import warnings

    # pygltflib (and dataclasses-json under it) warn on odd input: keep those in anim.warnings, one
    # line each, instead of printing them ahead of a clean error line
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if path.stat().st_size == 0:
                raise FormatError(f"{name}: empty file")
            gltf = pygltflib.GLTF2().load(str(path))
        except SkingimError:
            raise
        except Exception as exc:  # pygltflib raises assorted errors on bad input
            msg = " ".join(str(exc).split())
            raise FormatError(f"{name}: unreadable glTF ({type(exc).__name__}: {msg})") from None
    notes = sorted({f"{name}: " + " ".join(str(w.message).split()) for w in caught})
    if gltf is None:
        raise FormatError(f"{name}: unreadable glTF")
    unsupported = set(gltf.extensionsRequired or []) - _SUPPORTED_EXTENSIONS
    if unsupported:
        raise FormatError(f"{name}: needs unsupported glTF extension(s) {', '.join(sorted(unsupported))}")
    doc = _Doc(gltf, path.parent, name)
    try:
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("ignore")
            anim = _bake(doc, fps, animation)
        anim.warnings.extend(notes)
        if len(gltf.animations or []) > 1:
            anim.warnings.append(f"{name}: {len(gltf.animations)} animations, baked animation {animation}")
        return anim
    except (IndexError, KeyError, TypeError, AttributeError, ValueError) as exc:
        if isinstance(exc, SkingimError):
            raise
        raise FormatError(f"{name}: malformed glTF ({type(exc).__name__}: {exc})") from None


def _node_order(g) -> tuple[np.ndarray, list[int]]:
    """(parent (nodes,) int64, -1 for a root; the scene's nodes depth first, parents before children)."""
    nn = len(g.nodes)
    parent = np.full(nn, -1, dtype=np.int64)
    for i, node in enumerate(g.nodes):
        for c in node.children or []:
            parent[c] = i
    # Scene roots: the default scene, else every parentless node.
    if g.scenes:
        roots = list(g.scenes[g.scene or 0].nodes or [])
    else:
        roots = [i for i in range(nn) if parent[i] < 0]
    order: list[int] = []
    stack = list(reversed(roots))
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(g.nodes[i].children or []))
    return parent, order


def _bake(doc: _Doc, fps: float, animation: int) -> Animation:
    g = doc.g
    nn = len(g.nodes)
    parent, order = _node_order(g)

    # Static local transforms as TRS (matrix nodes are not animatable, kept as matrices).
    t0 = np.zeros((nn, 3))
    q0 = np.tile([0.0, 0.0, 0.0, 1.0], (nn, 1))
    s0 = np.ones((nn, 3))
    mat = {}
    for i, node in enumerate(g.nodes):
        if node.matrix is not None and not np.allclose(node.matrix, np.eye(4).ravel()):
            mat[i] = np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T
        if node.translation is not None:
            t0[i] = node.translation
        if node.rotation is not None:
            q0[i] = node.rotation
        if node.scale is not None:
            s0[i] = node.scale

    anims = g.animations or []
    times = np.zeros(1)
    channels = []
    if anims:
        if not 0 <= animation < len(anims):
            raise SkingimError(f"{doc.name}: animation {animation} out of range (file has {len(anims)})")
        anim = anims[animation]
        key_times = []
        for ch in anim.channels:
            if ch.target is None or ch.target.node is None or ch.target.path not in (
                "translation", "rotation", "scale", "weights"
            ):
                continue
            smp = anim.samplers[ch.sampler]
            tin = doc.accessor(smp.input)[:, 0]
            out = doc.accessor(smp.output)
            if len(tin) == 0:
                continue
            channels.append((ch.target.node, ch.target.path, tin, out, smp.interpolation or "LINEAR"))
            key_times.append(tin)
        if key_times:
            lo = min(float(t[0]) for t in key_times)
            hi = max(float(t[-1]) for t in key_times)
            k = int(np.floor((hi - lo) * fps + 1e-6)) + 1
            times = lo + np.arange(k) / fps
    k = len(times)

    T = np.repeat(t0[None], k, axis=0)
    Q = np.repeat(q0[None], k, axis=0)
    S = np.repeat(s0[None], k, axis=0)
    morph: dict[int, np.ndarray] = {}
    for node, tpath, tin, out, interp in channels:
        vals = sample_channel(tin, out, interp, times, rotation=tpath == "rotation")
        if tpath == "translation":
            T[:, node] = vals
        elif tpath == "rotation":
            Q[:, node] = vals
        elif tpath == "scale":
            S[:, node] = vals
        else:
            morph[node] = vals.reshape(k, -1)
    animated = {c[0] for c in channels if c[1] != "weights"}

    G = np.zeros((k, nn, 4, 4))
    for i in order:  # parents come before children
        L = _trs(T[:, i], Q[:, i], S[:, i]) if (i not in mat or i in animated) else mat[i][None]
        G[:, i] = L if parent[i] < 0 else G[:, parent[i]] @ L

    return _meshes(doc, order, G, morph, times, fps)


def _meshes(doc: _Doc, order: list[int], G: np.ndarray, morph: dict, times: np.ndarray,
            fps: float) -> Animation:
    g = doc.g
    k = len(times)
    frames, faces, weights = [], [], []
    uvs, normals, colors, mats = [], [], [], []  # per primitive
    bones: dict[tuple, int] = {}  # (skin, joint node, mesh transform) -> bone column
    bone_M, bone_rest, bone_names, bone_nodes = [], [], [], []
    all_skinned = True
    morph_animated = False
    offset = 0
    for ni in order:
        node = g.nodes[ni]
        if node.mesh is None:
            continue
        mesh = g.meshes[node.mesh]
        for pi, prim in enumerate(mesh.primitives):
            where = f"{doc.name} (mesh {node.mesh} primitive {pi})"
            attrs = prim.attributes
            if attrs.POSITION is None:
                continue
            X = doc.accessor(attrs.POSITION)[:, :3]
            n = len(X)
            if (prim.mode if prim.mode is not None else 4) not in (4, 5, 6):
                continue
            F = _triangles(doc, prim, n, where)
            uvs.append([doc.accessor(getattr(attrs, f"TEXCOORD_{t}"))[:, :2] for t in range(MAX_UV_SETS)
                        if getattr(attrs, f"TEXCOORD_{t}", None) is not None])
            nrm = doc.accessor(attrs.NORMAL)[:, :3] if getattr(attrs, "NORMAL", None) is not None else None
            col = doc.accessor(attrs.COLOR_0) if getattr(attrs, "COLOR_0", None) is not None else None
            if col is not None and col.shape[1] == 3:
                col = np.concatenate([col, np.ones((n, 1))], axis=1)
            colors.append(col)
            mats.append(-1 if prim.material is None else int(prim.material))
            # Morph targets: X_k = X + sum_t w_kt D_t, weights from the node's animation or defaults.
            Xk = np.repeat(X[None], k, axis=0)
            if prim.targets:
                D = np.stack([
                    doc.accessor(tg["POSITION"] if isinstance(tg, dict) else tg.POSITION)[:, :3]
                    if (tg.get("POSITION") if isinstance(tg, dict) else getattr(tg, "POSITION", None))
                    is not None else np.zeros((n, 3))
                    for tg in prim.targets
                ])
                default = getattr(node, "weights", None) or mesh.weights or [0.0] * len(D)
                w = morph.get(ni, np.repeat(np.asarray(default, dtype=np.float64)[None], k, axis=0))
                w = w[:, : len(D)]
                if ni in morph and not np.allclose(w, w[:1]):
                    morph_animated = True
                Xk = Xk + np.einsum("kt,tic->kic", w, D)
            joints = getattr(attrs, "JOINTS_0", None)
            if node.skin is not None and joints is not None and getattr(attrs, "WEIGHTS_0", None) is not None:
                skin = g.skins[node.skin]
                J = [doc.accessor(attrs.JOINTS_0).astype(np.int64)]
                Wt = [doc.accessor(attrs.WEIGHTS_0)]
                if getattr(attrs, "JOINTS_1", None) is not None and attrs.WEIGHTS_1 is not None:
                    J.append(doc.accessor(attrs.JOINTS_1).astype(np.int64))
                    Wt.append(doc.accessor(attrs.WEIGHTS_1))
                J = np.concatenate(J, axis=1)
                Wt = np.concatenate(Wt, axis=1).astype(np.float64)
                nj = len(skin.joints)
                if J.max(initial=0) >= nj:
                    raise FormatError(f"{where}: joint index {int(J.max())} out of range ({nj} joints)")
                if skin.inverseBindMatrices is not None:
                    IBM = doc.accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
                else:
                    IBM = np.repeat(np.eye(4)[None], nj, axis=0)
                # The bind-pose vertices are in mesh space; Gm (the mesh node's transform at the first
                # frame) takes them to the world space of the frames. Bones then act on world points:
                # M'_kj = G_kj IBM_j Gm^-1, which leaves the baked frames unchanged.
                Gm = G[0, ni]
                Gm_inv = np.linalg.inv(Gm)
                Xk = np.einsum("ab,kib->kia", Gm[:3, :3], Xk) + Gm[:3, 3]
                normals.append(_world_normals(nrm, Gm))
                cols = []
                for jj, jnode in enumerate(skin.joints):
                    key = (node.skin, jnode, np.round(Gm, 12).tobytes())
                    if key not in bones:
                        bones[key] = len(bone_M)
                        bone_M.append(G[:, jnode] @ IBM[jj] @ Gm_inv)
                        bone_rest.append(Gm @ np.linalg.inv(IBM[jj]))
                        bone_names.append(g.nodes[jnode].name or f"joint_{jnode}")
                        bone_nodes.append(jnode)
                    cols.append(bones[key])
                cols = np.asarray(cols)
                Wd = np.zeros((n, max(len(bone_M), 1)))
                np.add.at(Wd, (np.repeat(np.arange(n), J.shape[1]), cols[J.ravel()]), Wt.ravel())
                weights.append((offset, Wd))
            else:
                all_skinned = False
                weights.append((offset, None))
                M = G[:, ni]
                normals.append(_world_normals(nrm, M[0]))
                Xk = np.einsum("kab,kib->kia", M[:, :3, :3], Xk) + M[:, None, :3, 3]
            frames.append(Xk)
            faces.append(F + offset)
            offset += n
    if not frames:
        raise SkingimError(f"{doc.name}: no triangle meshes in the glTF scene")

    F = np.concatenate(faces)
    nb = len(bone_M)
    warnings = []
    skeleton = None
    rest = None
    P = np.concatenate(frames, axis=1)  # skinned rows: bind pose (morphed) in world space
    if nb:
        W = np.zeros((offset, nb))
        skinned = np.zeros(offset, dtype=bool)
        for (off, Wd), X in zip(weights, frames, strict=True):
            if Wd is not None:
                W[off : off + X.shape[1], : Wd.shape[1]] = Wd
                skinned[off : off + X.shape[1]] = True
        total = W.sum(axis=1)
        zero = skinned & (total <= 0)
        if zero.any():
            warnings.append(f"{doc.name}: {int(zero.sum())} vertices have no skinning weight")
        W[total > 0] /= total[total > 0, None]
        M = np.stack(bone_M, axis=1)  # (k,b,4,4)
        R, Tb = M[:, :, :3, :3], M[:, :, :3, 3]
        Xr = P.copy() if morph_animated else P[:1].copy()
        # Skinning, blended per bone (loop over bones): P_ki = sum_j W_ij (R_kj X_ki + T_kj).
        Ps = np.zeros((k, offset, 3))
        for j in range(nb):
            wj = W[:, j]
            nz = wj > 0
            if nz.any():
                moved = np.einsum("kab,kib->kia", R[:, j], Xr[:, nz]) + Tb[:, j, None, :]
                Ps[:, nz] += wj[nz, None] * moved
        P[:, skinned] = Ps[:, skinned]
        if not all_skinned:
            warnings.append(f"{doc.name}: skinned and unskinned meshes mixed; skeleton not kept")
        elif morph_animated:
            warnings.append(f"{doc.name}: animated morph targets on a skinned mesh; skeleton not kept")
        else:
            node_to_bone = {nd: b for b, nd in enumerate(bone_nodes)}
            parents = np.full(nb, -1, dtype=np.int64)
            par = {c: i for i, nd in enumerate(g.nodes) for c in (nd.children or [])}
            for b, nd in enumerate(bone_nodes):
                p = par.get(nd)
                while p is not None and p not in node_to_bone:
                    p = par.get(p)
                if p is not None:
                    parents[b] = node_to_bone[p]
            rest = Xr[0]
            skeleton = Skeleton(R=R, T=Tb, W=W, names=bone_names, parents=parents, rest=np.stack(bone_rest))

    from skingim.io import validate_frames

    anim = validate_frames(list(P), [F] * k, [doc.name] * k, stacked=True)
    anim.fps = fps
    anim.rest = rest
    anim.skeleton = skeleton
    anim.warnings.extend(warnings)
    anim.surface = _surface(doc, [X.shape[1] for X in frames], faces,
                            uvs, normals, colors, mats)
    return anim


def _world_normals(N, G):
    """(n,3) normals N taken to world space by the affine G (4,4): inverse transpose, unit length."""
    if N is None:
        return None
    A = np.linalg.inv(G[:3, :3]).T
    Nw = N @ A.T
    return Nw / np.maximum(np.linalg.norm(Nw, axis=1, keepdims=True), 1e-300)


def _surface(doc: _Doc, counts: list, faces: list, uvs: list, normals: list, colors: list,
             mats: list) -> Surface | None:
    """The merged primitives' surface attributes (a set missing from a primitive: zeros there; normals
    only when every primitive has them)."""
    g = doc.g
    sets = max(len(u) for u in uvs)
    uv = [np.concatenate([u[t] if t < len(u) else np.zeros((c, 2)) for u, c in zip(uvs, counts, strict=True)])
          for t in range(sets)]
    nrm = np.concatenate(normals) if all(x is not None for x in normals) else None
    col = None
    if any(x is not None for x in colors):
        col = np.concatenate([x if x is not None else np.ones((c, 4))
                              for x, c in zip(colors, counts, strict=True)])
    fm = np.concatenate([np.full(len(f), m, dtype=np.int64) for f, m in zip(faces, mats, strict=True)])
    materials = [_obj(m) for m in (g.materials or [])]
    surf = Surface(uv=uv, normals=nrm, colors=col, face_material=fm if materials else None,
                   materials=materials, textures=[_obj(t) for t in (g.textures or [])],
                   samplers=[_obj(x) for x in (g.samplers or [])],
                   images=[doc.image(i) for i in range(len(g.images or []))])
    return None if surf.is_empty() else surf
