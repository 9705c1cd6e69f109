"""Decoder of `.sgim` files (Algorithm 1 of Fusek et al. 2021, vectorized).

Everything static is prepared once when a `Decoder` opens a file: the rest positions of the texels
(MCGIM, 16 bits), their 4 bone indices and weights (ISM / WSM), their centers of rotation (CoR
texture, or recomputed from the decoded rest mesh and weights when the encoder chose so), the
decoded poses, the DT scales and the output faces. Each frame then costs one skinning of the texels
(`TexelSkinner`), one decoded video frame and one multiply-add:

    p_i = skin_i(pose_k) + (D_k(i) - 0.5) * 2 s_k [+ c_ki]   (s_k: the frame's per-axis DT scale)

(the encoder wrote D = 0.5 + DT / (2 s), so the DT range [-s, s] maps to [0, 1]; c_ki are the
closed-loop corrections of the `dt_fix` member for the few texels whose video error exceeded the
encoder's threshold). With connectivity "original" an output vertex is v_j = sum_c b_jc p_(t_jc)
over three texels t_jc, and the corrections apply to the output vertices instead.

Members (names in the manifest's ``members``): rest ``mask`` (valid texels of the chart rows, packed
bits), ``seam`` (seam strip triangles and excluded cells), ``mcgim`` (positions, `position_bits`),
``ism`` / ``wsm`` (skinning maps), optional ``cor`` (ORCS centers), ``faces`` / ``vertex_map``
(connectivity "original"); stream ``poses``, ``dt_video``, ``dt_scales`` (float32 (k,3)), optional
``dt_fix``. Manifest keys: ``format`` "skingim.sgim", ``format_version`` 2, ``gim`` (the geometry
image main dict without its seam strings), ``rest`` (position_bits, strip/excluded counts,
encodings), ``skeleton``, ``skinning`` (method, map_bits, centers), ``textures``, ``video`` (member,
codec, quality, shape, frames, fps), ``stream`` (poses header, dt_scales, dt_fix step/threshold),
``connectivity``, ``original``, ``source`` (input counts, fps, diagonal), ``metadata``. Seam texels are
single texels shared by both charts of a seam, so every seam vertex decodes to one position whatever
the lossy video does to it. With connectivity "original" the output vertices are fixed barycentric
combinations of reconstructed vertices (a sparse (n, nv) matrix, `skingim.connectivity`), the
vertex numbering is the input's and the faces are the input's triangles in canonical order (each
rotated to start at its smallest index, sorted); the ``seam`` member is then absent.

Frames are produced one by one (`frames`); memory does not depend on the frame count beyond the
poses and scales (a few dozen bytes per bone and frame).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from skingim.container import ContainerReader
from skingim.errors import FormatError, SkingimError
from skingim.gim import GeometryImage, dequantize
from skingim.poses import decode_poses
from skingim.skinning.maps import decode_ism, decode_wsm

__all__ = ["Decoder", "TexelSkinner", "FORMAT", "FORMAT_VERSION"]

FORMAT = "skingim.sgim"
FORMAT_VERSION = 2


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v (n,3) by unit quaternions q (n,4) (w, x, y, z)."""
    u = q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + q[:, :1] * t + np.cross(u, t)


class TexelSkinner:
    """Skinning of fixed points with 4 influences each, one frame at a time.

    Parameters
    ----------
    X : (n,3) float rest positions
    idx : (n,s) int bone indices; w : (n,s) float weights (rows sum to one)
    n_bones : b
    method : "lbs", "dqs" or "orcs"
    C : (n,3) centers of rotation (orcs only)

    Calling ``skinner(R, T, q)`` with one frame's R (b,3,3), T (b,3) and unit quaternions q (b,4)
    (needed by orcs / dqs; computed from R when None) returns the (n,3) skinned positions. The encoder
    and the decoder use this same object, so the encoder's residual is exactly relative to what the
    decoder computes.
    """

    def __init__(self, X, idx, w, n_bones: int, method: str = "orcs", C=None):
        if method not in ("lbs", "dqs", "orcs"):
            raise SkingimError(f"skinning method must be lbs, dqs or orcs, got {method!r}")
        self.X = np.ascontiguousarray(X, dtype=np.float64)
        self.idx = np.ascontiguousarray(idx, dtype=np.int64)
        self.w = np.ascontiguousarray(w, dtype=np.float64)
        self.b = int(n_bones)
        self.method = method
        n, s = self.idx.shape
        rows = np.repeat(np.arange(n), s)
        self.S = sp.csr_matrix((self.w.ravel(), (rows, self.idx.ravel())), shape=(n, self.b))
        if method == "orcs":
            if C is None:
                raise SkingimError("orcs skinning needs centers of rotation")
            self.C = np.ascontiguousarray(C, dtype=np.float64)
            self.XC = self.X - self.C
        else:
            self.C = None

    def _blend(self, R, T) -> np.ndarray:
        A = np.concatenate([R, T[:, :, None]], axis=2).reshape(self.b, 12)
        return np.asarray(self.S @ A).reshape(-1, 3, 4)

    @staticmethod
    def _apply(M, P) -> np.ndarray:
        return np.einsum("nab,nb->na", M[:, :, :3], P) + M[:, :, 3]

    def _blend_quat(self, q: np.ndarray) -> np.ndarray:
        qi = q[self.idx]  # (n,s,4)
        d = np.einsum("nsa,na->ns", qi, qi[:, 0])
        ws = np.where(d < 0, -self.w, self.w)
        qb = np.einsum("ns,nsa->na", ws, qi)
        return qb / np.maximum(np.linalg.norm(qb, axis=1, keepdims=True), 1e-300)

    def __call__(self, R: np.ndarray, T: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        if self.method == "lbs":
            return self._apply(self._blend(R, T), self.X)
        if q is None:
            from skingim.skinning.quaternion import quat_from_matrix

            q = quat_from_matrix(R)
        if self.method == "orcs":
            qb = self._blend_quat(q)
            return _qrot(qb, self.XC) + self._apply(self._blend(R, T), self.C)
        from skingim.skinning.sparse import skin_sparse

        return skin_sparse(self.X, self.idx, self.w, R[None], T[None], "dqs")[0]


def _get(m: dict, *keys):
    cur = m
    try:
        for k in keys:
            cur = cur[k]
    except (KeyError, TypeError, IndexError):
        raise FormatError(f"manifest lacks {'.'.join(map(str, keys))}") from None
    return cur


class Decoder:
    """Decode a `.sgim` file written by `skingim.encoder.encode_animation`.

    Parameters
    ----------
    path : the container file

    Attributes
    ----------
    faces : (m,3) int64 output triangles (reconstructed mesh, or the input's with connectivity
        "original")
    n_frames, n_vertices (output), fps, manifest, connectivity
    rest_vertices : (nv,3) decoded rest positions of the reconstruction's vertices
    """

    def __init__(self, path):
        self.path = Path(path)
        self.reader = ContainerReader(path)
        m = self.reader.manifest
        self.manifest = m
        if m.get("format") != FORMAT:
            raise FormatError(f"{path}: not a skingim animation stream (format {m.get('format')!r})")
        if m.get("format_version") != FORMAT_VERSION:
            raise FormatError(f"{path}: unsupported stream version {m.get('format_version')!r} "
                              f"(this build reads {FORMAT_VERSION})")
        try:
            self._load_static(m)
        except FormatError as exc:
            msg = str(exc)
            raise FormatError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise FormatError(f"{path}: malformed stream ({type(exc).__name__}: {exc})") from None

    # ---------------------------------------------------------------------------------------------
    def _load_static(self, m: dict) -> None:
        gi, ism, wsm, cor = read_rest_package(self.reader, m)
        self.gim = gi
        self.lin = gi.vertex_texels()
        nv = len(self.lin)
        X = gi.positions().reshape(-1, 3)[self.lin]
        self.rest_vertices = X
        sk = _get(m, "skinning")
        bits = int(sk["map_bits"])
        idx = decode_ism(ism, bits)
        w = decode_wsm(wsm, bits)
        b = int(_get(m, "skeleton", "bones"))
        if idx.size and idx.max() >= b:
            raise FormatError("index skinning map refers to a bone beyond the skeleton")
        method = sk["method"]
        C = None
        if method == "orcs":
            if sk.get("centers") == "texture":
                if cor is None:
                    raise FormatError("the centers-of-rotation texture is missing")
                C = dequantize(cor, gi.offset, gi.size)
            else:
                from skingim.skinning.orcs import orcs_centers

                C = orcs_centers(X, gi.faces(), (idx, w))
        self.skinner = TexelSkinner(X, idx, w, b, method, C)
        ph = _get(m, "stream", "poses")
        self.R, self.T, self.q = decode_poses(self.reader.read(ph["member"]), ph)
        k = int(_get(m, "video", "frames"))
        if self.R.shape[:2] != (k, b):
            raise FormatError(f"poses are {self.R.shape[:2]}, expected ({k}, {b})")
        self.n_frames = k
        sc = np.frombuffer(self.reader.read(_get(m, "stream", "dt_scales", "member")), dtype="<f4")
        if sc.size != 3 * k:
            raise FormatError(f"dt_scales holds {sc.size} values, expected {3 * k}")
        self.scales = sc.reshape(k, 3).astype(np.float64)
        self.video = _get(m, "video")
        self.fps = float(self.video.get("fps", 30.0))
        self.connectivity = m.get("connectivity", "gim")
        if self.connectivity == "original":
            from skingim.connectivity import decode_faces, decode_vertex_map

            o = _get(m, "original")
            n, mf = int(o["vertices"]), int(o["faces"])
            self.faces, order = decode_faces(self.reader.read("faces"), str(o.get("face_encoding")), n, mf)
            self.map = decode_vertex_map(self.reader.read("vertex_map"), n, self.lin, order)
            self.n_vertices = n
        elif self.connectivity == "gim":
            self.faces = gi.faces()
            self.map = None
            self.n_vertices = nv
        else:
            raise FormatError(f"unknown connectivity {self.connectivity!r}")
        self.fixes = None
        fx = _get(m, "stream").get("dt_fix")
        if fx is not None:
            # texel corrections (added before the vertex map) or output-vertex corrections (after)
            self.fix_domain = fx.get("domain", "texel")
            if self.fix_domain not in ("texel", "vertex"):
                raise FormatError(f"unknown correction domain {self.fix_domain!r}")
            bound = self.n_vertices if self.fix_domain == "vertex" else nv
            pred = fx.get("prediction", "none")
            if pred not in ("none", "previous-frame"):
                raise FormatError(f"unknown correction prediction {pred!r}")
            self.fixes = FixStream(self.reader.read(fx["member"]), k, bound, float(fx["step"]),
                                   temporal=pred == "previous-frame")

    # ---------------------------------------------------------------------------------------------
    def skinned(self, k: int) -> np.ndarray:
        """(nv,3) skinned texel positions of frame k (no DT)."""
        return self.skinner(self.R[k], self.T[k], None if self.q is None else self.q[k])

    def _out(self, Y: np.ndarray) -> np.ndarray:
        return Y if self.map is None else self.map @ Y

    def frames(self, start: int = 0, stop: int | None = None, *, dt: bool = True) -> Iterator[np.ndarray]:
        """Yield the decoded frames start .. stop-1, each (n_vertices,3) float64.

        dt=False gives skinning only (the video is not read).
        """
        k = self.n_frames
        stop = k if stop is None else int(stop)
        start = int(start)
        if not (0 <= start <= stop <= k):
            raise SkingimError(f"frame range {start}:{stop} outside 0:{k}")
        if not dt:
            for f in range(start, stop):
                yield self._out(self.skinned(f))
            return
        from skingim.video import decode_video

        H, W = self.video["shape"]
        stream = self.reader.open_stream(self.video["member"])
        gen = decode_video(stream, self.video["codec"], (int(H), int(W)))
        fixes = self.fixes.frames() if self.fixes is not None else None
        try:
            f = 0
            for img in gen:
                if f >= stop:
                    break
                fix = next(fixes) if fixes is not None else None  # every frame: the prediction runs on
                if f >= start:
                    D = img.reshape(-1, 3)[self.lin]
                    Y = self.skinned(f) + (D - 0.5) * (2.0 * self.scales[f])
                    if fix is not None and self.fix_domain == "texel":
                        Y[fix[0]] += fix[1]
                    Y = self._out(Y)
                    if fix is not None and self.fix_domain == "vertex":
                        Y[fix[0]] += fix[1]
                    yield Y
                f += 1
            if f < stop:
                raise FormatError(f"{self.path}: DT video holds {f} frames, expected {k}")
        finally:
            gen.close()
            stream.close()

    def close(self) -> None:
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# -------------------------------------------------------------------------------------------------
# Predictive lossless texel coding ("pred-lzma"), the container's texture encoding.
#
# Chart texels (rows < chart_rows) are predicted in raster order from already decoded neighbours:
# left + up - up-left when all three are valid, else left, else up, else 0; seam texels (one row
# range, in boundary order) from the previous seam texel. Residuals are zigzag-mapped to unsigned
# 32-bit integers, split into 4 byte planes per channel and lzma-compressed. The valid mask of the
# chart rows travels in the same member as packed bits. Decoding is vectorized per image row (a
# run of valid texels is a segmented cumulative sum), so it costs a few milliseconds.


def _zigzag(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.int64)
    return np.where(x >= 0, 2 * x, -2 * x - 1).astype(np.uint64)


def _unzigzag(z: np.ndarray) -> np.ndarray:
    z = z.astype(np.int64)
    return np.where(z & 1, -((z + 1) >> 1), z >> 1)


def _byte_planes(z: np.ndarray) -> bytes:
    """(c, p) uint64 (< 2^32) -> 4 byte planes per channel, most significant first."""
    z = z.astype(np.uint64)
    return b"".join(((z >> np.uint64(8 * s)) & np.uint64(0xFF)).astype(np.uint8).tobytes()
                    for s in (3, 2, 1, 0))


def _from_byte_planes(data: bytes, c: int, p: int) -> np.ndarray:
    a = np.frombuffer(data, dtype=np.uint8)
    if a.size != 4 * c * p:
        raise FormatError(f"texture residuals hold {a.size} bytes, expected {4 * c * p}")
    a = a.reshape(4, c, p).astype(np.uint64)
    return (a[0] << np.uint64(24)) | (a[1] << np.uint64(16)) | (a[2] << np.uint64(8)) | a[3]


def chart_predictions(I: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Predictor of every texel from its left, up and up-left neighbours (see module notes).

    I : (h,w,c) int64 values; valid : (h,w) bool. Returns (h,w,c) int64 predictions.
    """
    h, w = valid.shape
    L = np.zeros_like(I)
    L[:, 1:] = I[:, :-1]
    U = np.zeros_like(I)
    U[1:] = I[:-1]
    UL = np.zeros_like(I)
    UL[1:, 1:] = I[:-1, :-1]
    Lv = np.zeros((h, w), bool)
    Lv[:, 1:] = valid[:, :-1]
    Uv = np.zeros((h, w), bool)
    Uv[1:] = valid[:-1]
    ULv = np.zeros((h, w), bool)
    ULv[1:, 1:] = valid[:-1, :-1]
    plane = (Lv & Uv & ULv)[..., None]
    return np.where(plane, L + U - UL, np.where(Lv[..., None], L, np.where(Uv[..., None], U, 0)))


def decode_chart_texels(res: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Inverse of the chart predictor: res (p,c) residuals of the valid texels in raster order ->
    (h,w,c) int64 image (zero where invalid)."""
    h, w = valid.shape
    c = res.shape[1]
    I = np.zeros((h, w, c), dtype=np.int64)
    pos = 0
    prev = np.zeros((w, c), dtype=np.int64)
    prev_valid = np.zeros(w, dtype=bool)
    for y in range(h):
        xs = np.flatnonzero(valid[y])
        if xs.size == 0:
            prev_valid = valid[y]
            prev = I[y]
            continue
        r = res[pos: pos + xs.size]
        pos += xs.size
        has_l = np.zeros(xs.size, bool)
        has_l[1:] = xs[1:] == xs[:-1] + 1
        has_u = prev_valid[xs]
        has_ul = np.where(xs > 0, prev_valid[np.maximum(xs - 1, 0)], False)
        up = np.where(has_u[:, None], prev[xs], 0)
        upleft = np.where(has_ul[:, None], prev[np.maximum(xs - 1, 0)], 0)
        term = np.where(has_l[:, None], r + np.where((has_u & has_ul)[:, None], up - upleft, 0), r + up)
        cs = np.cumsum(term, axis=0)
        start = np.flatnonzero(~has_l)
        run = np.cumsum(~has_l) - 1
        base = np.concatenate([np.zeros((1, c), np.int64), cs[start[1:] - 1]])  # cs before each run
        I[y, xs] = cs - base[run]
        prev, prev_valid = I[y], valid[y]
    return I


def decode_texture(data: bytes, valid_charts: np.ndarray, n_seam: int, channels: int) -> tuple:
    """Decode a "pred-lzma" texture member.

    Returns (chart values (h,w,c) int64, seam values (n_seam,c) int64).
    """
    import lzma

    try:
        raw = lzma.decompress(data)
    except lzma.LZMAError as exc:
        raise FormatError(f"texture data is corrupt: {exc}") from None
    p = int(valid_charts.sum())
    need = 4 * channels * (p + n_seam)
    if len(raw) != need:
        raise FormatError(f"texture holds {len(raw)} bytes, expected {need}")
    res = _unzigzag(_from_byte_planes(raw[: 4 * channels * p], channels, p)).T
    seam = _unzigzag(_from_byte_planes(raw[4 * channels * p:], channels, n_seam)).T
    return decode_chart_texels(res, valid_charts), np.cumsum(seam, axis=0)


def decode_mask(data: bytes, h: int, w: int) -> np.ndarray:
    import lzma

    try:
        bits = np.frombuffer(lzma.decompress(data), dtype=np.uint8)
    except lzma.LZMAError as exc:
        raise FormatError(f"valid mask is corrupt: {exc}") from None
    if bits.size != -(-h * w // 8):
        raise FormatError("valid mask has the wrong size")
    return np.unpackbits(bits)[: h * w].reshape(h, w).astype(bool)


def requantize16(qb: np.ndarray, bits: int) -> np.ndarray:
    """bits-bit values -> the 16-bit grid (round(qb * 65535 / (2^bits - 1)), exact integers)."""
    L = (1 << int(bits)) - 1
    return ((np.asarray(qb, dtype=np.int64) * 65535 + L // 2) // L).astype(np.uint16)


def _planes_lzma_decode(data: bytes, dtype, rows: int, cols: int, what: str) -> np.ndarray:
    import lzma

    try:
        raw = lzma.decompress(data)
    except lzma.LZMAError as exc:
        raise FormatError(f"{what} is corrupt: {exc}") from None
    dt = np.dtype(dtype)
    if len(raw) != rows * cols * dt.itemsize:
        raise FormatError(f"{what} holds {len(raw)} bytes, expected {rows * cols * dt.itemsize}")
    return np.frombuffer(raw, dtype=dt).reshape(cols, rows).T.copy()


def read_rest_package(reader, m: dict):
    """Decode the rest members of a container (layout written by `skingim.encoder`).

    Returns (gi GeometryImage, ism (nv,3), wsm (nv,3), cor (nv,3) uint16 or None), texel order.
    """
    main = dict(_get(m, "gim"))
    rp = _get(m, "rest")
    H, W = int(main["height"]), int(main["width"])
    cr, seam_row, n_seam = int(main["chart_rows"]), int(main["seam_row"]), int(main["n_seam"])
    if not (0 < cr < seam_row <= H and seam_row * W + n_seam <= H * W):
        raise FormatError("geometry image layout is inconsistent")
    vc = decode_mask(reader.read("mask"), cr, W)
    bits = int(rp["position_bits"])
    I, S = decode_texture(reader.read("mcgim"), vc, n_seam, 3)
    valid = np.zeros((H, W), dtype=bool)
    valid[:cr] = vc
    seam_lin = seam_row * W + np.arange(n_seam)
    valid.ravel()[seam_lin] = True
    rgba = np.zeros((H * W, 4), dtype=np.uint16)
    rgba[: cr * W, :3] = requantize16(I.reshape(-1, 3), bits)
    rgba[seam_lin, :3] = requantize16(S, bits)
    rgba[valid.ravel(), 3] = 65535
    rgba[~valid.ravel(), :3] = 0
    empty = __import__("base64").b64encode(zlib.compress(b"", 9)).decode("ascii")
    main["seam"] = {"strip_triangles": empty, "excluded_cells": empty}
    gi = GeometryImage.from_arrays(main, rgba.reshape(H, W, 4))
    has_seam = "seam" in _get(m, "members")
    n_strip, n_exc = (int(rp["strip_triangles"]), int(rp["excluded_cells"])) if has_seam else (0, 0)
    import lzma

    try:
        seam = reader.read("seam") if has_seam else lzma.compress(b"")
        raw = np.frombuffer(lzma.decompress(seam), dtype="<i4")
    except lzma.LZMAError as exc:
        raise FormatError(f"seam table is corrupt: {exc}") from None
    if raw.size != 3 * n_strip + n_exc:
        raise FormatError("seam table has the wrong size")
    a = raw[: 3 * n_strip].reshape(3, n_strip).T.astype(np.int64)
    first = np.cumsum(a[:, 0])
    strip = np.stack([first, first + a[:, 1], first + a[:, 2]], axis=1)
    exc = np.cumsum(raw[3 * n_strip:].astype(np.int64))
    n = H * W
    if strip.size and (strip.min() < 0 or strip.max() >= n or not valid.ravel()[strip].all()):
        raise FormatError("seam table refers to texels that are not valid")
    gi.strip, gi.excluded_cells = strip, exc
    nv = int(valid.sum())
    mb = int(_get(m, "skinning", "map_bits"))
    dt = np.uint8 if mb == 8 else np.uint16
    ism = _planes_lzma_decode(reader.read("ism"), dt, nv, 3, "index skinning map")
    wsm = _planes_lzma_decode(reader.read("wsm"), dt, nv, 3, "weight skinning map")
    cor = None
    if "cor" in reader.names():
        Ic, Sc = decode_texture(reader.read("cor"), vc, n_seam, 3)
        img = np.zeros((H * W, 3), dtype=np.int64)
        img[: cr * W] = Ic.reshape(-1, 3)
        img[seam_lin] = Sc
        cor = img[valid.ravel()].astype(np.uint16)
    return gi, ism, wsm, cor


class FixStream:
    """The corrections of `skingim.encoder.encode_fixes`, decoded frame by frame.

    Only the decompressed member is kept (16 bytes per correction, against several full-size
    integer and float copies when every frame is decoded at once: that made the decoder's memory
    grow with the frame count). `frames()` yields (ids (p,), corrections (p,3) float64) in frame
    order; with "previous-frame" prediction every frame must be read in order, which `frames`
    does.
    """

    def __init__(self, data: bytes, k: int, nv: int, step: float, temporal: bool = False):
        import lzma

        try:
            raw = lzma.decompress(data)
        except lzma.LZMAError as exc:
            raise FormatError(f"DT corrections are corrupt: {exc}") from None
        if len(raw) % 4:
            raise FormatError("DT corrections have a bad size")
        self.raw = np.frombuffer(raw, dtype=np.uint8)
        self.N = len(raw) // 4
        counts = self._values(0, k) if self.N >= k else np.zeros(0, np.int64)
        total = int(counts.sum()) if counts.size == k else -1
        if counts.size != k or counts.min(initial=0) < 0 or self.N != k + 4 * total:
            raise FormatError("DT corrections are inconsistent with the frame count")
        self.counts, self.total, self.k, self.nv = counts, total, k, nv
        self.step, self.temporal = float(step), bool(temporal)

    def _values(self, a: int, b: int) -> np.ndarray:
        """Elements a..b-1 of the zigzag body (4 byte planes of N elements, most significant first)."""
        N = self.N
        planes = [self.raw[s * N + a: s * N + b].astype(np.uint64) for s in range(4)]
        z = ((planes[0] << np.uint64(24)) | (planes[1] << np.uint64(16))
             | (planes[2] << np.uint64(8)) | planes[3])
        return _unzigzag(z)

    def frames(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        k, T, nv = self.k, self.total, self.nv
        prev = np.zeros((nv, 3), dtype=np.int64) if self.temporal else None
        has = np.zeros(nv, dtype=bool) if self.temporal else None
        last = np.zeros(0, dtype=np.int64)
        pos = 0
        for c in self.counts:
            c = int(c)
            i = np.cumsum(self._values(k + pos, k + pos + c))
            if c and (i.min() < 0 or i.max() >= nv):
                raise FormatError("DT corrections refer to texels outside the image")
            base = k + T + pos
            v = np.stack([self._values(base + a * T, base + a * T + c) for a in range(3)], axis=1)
            if self.temporal:
                v = v + np.where(has[i][:, None], prev[i], 0)
                has[last] = False
                has[i] = True
                prev[i] = v
                last = i
            pos += c
            yield i, v * self.step
