"""The rig an export writes: bind mesh, four influences a vertex, joint poses and bind-space morphs.

glTF 2.0 and UsdSkel both deform a mesh by linear blend skinning of its bind positions plus morph
targets (blend shapes) that are added in the bind pose, before skinning:

    p_ki = M_ki (x_i + sum_m c_km d_mi) + t_ki,   M_ki = sum_j w_ij R_kj,   t_ki = sum_j w_ij T_kj

(our skinning, `skingim.animation.Skeleton`, is v' = sum_j w_ij (R_kj v + T_kj)). The codec's residual
basis is fitted after skinning, so it cannot be reused as morph targets: the export fits its own
basis in the bind pose. Per frame k and vertex i the bind-space displacement that makes the skinned
position exact is

    e_ki = M_ki^{-1} (P_ki - M_ki x_i - t_ki)

and the morph targets d_m are the principal directions of the (k, 3n) matrix of e (uncentred: a
morph weight of zero is the bare skin), their weights c_km the projections. The count is the
smallest that keeps every vertex of every frame within the bound (percent of that frame's bbox
diagonal, the encoder's `target_error`), evaluated on exactly the float32 values a file stores.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from skingim.errors import SkingimError

__all__ = ["Rig", "MAX_MORPHS", "INFLUENCES", "drop_idle_joints",
           "rig_from_decoder", "rig_from_skeleton", "blend",
           "bind_displacements",
           "fit_morphs", "quantize_weights", "rig_positions", "frame_errors_pct", "frame_diagonals",
           "quats_from_matrices", "matrices_from_quats",
           "is_rotation"]

INFLUENCES = 4  # JOINTS_0 / WEIGHTS_0: four influences a vertex
MAX_MORPHS = 256  # the automatic search stops here (each target is 3n values in the file)


@dataclass
class Rig:
    """What an export file holds.

    Attributes
    ----------
    X : (n,3) float64 bind positions (the input's vertex order)
    F : (m,3) int64 triangles
    joints : (n,4) int64 joint indices; weights : (n,4) float64, rows sum to one
    R : (k,b,3,3) float64 joint linear parts; T : (k,b,3) float64 joint translations
    names : list of b joint names
    fps : float
    morphs : (M,n,3) float64 bind-space morph targets (M may be 0); coefs : (k,M) float64 weights
        in [0, 1] on the grid of 8-bit normalized values (what gltfpack keeps)
    rest_coefs : (M,) the mesh's default morph weights (those that give the input's rest mesh), or None
    """

    X: np.ndarray
    F: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    R: np.ndarray
    T: np.ndarray
    names: list
    fps: float
    morphs: np.ndarray
    coefs: np.ndarray
    name: str = ""
    rest_coefs: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.R.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.R.shape[1])

    @property
    def n_morphs(self) -> int:
        return int(self.morphs.shape[0])

    def stored(self) -> Rig:
        """The rig as a file stores it: float32 values, unit quaternions for rotations, weights whose
        rows sum to one in float32."""
        f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731
        R = self.R
        if is_rotation(R):
            R = matrices_from_quats(f32(quats_from_matrices(R)))
        w = quantize_weights(self.weights) / 255.0
        return dataclasses.replace(self, X=f32(self.X), weights=w, R=f32(R), T=f32(self.T),
                                   morphs=f32(self.morphs),
                                   coefs=np.rint(np.clip(self.coefs, 0, 1) * 255) / 255)


def quantize_weights(w: np.ndarray) -> np.ndarray:
    """(n,s) weights -> (n,s) uint8 whose rows sum to exactly 255 (largest remainders get the
    rounding), the WEIGHTS_0 a file stores: normalized unsigned bytes (what gltfpack keeps too)."""
    w = np.clip(np.asarray(w, dtype=np.float64), 0.0, None)
    w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300) * 255.0
    q = np.floor(w)
    short = (255 - q.sum(axis=1)).astype(np.int64)
    order = np.argsort(-(w - q), axis=1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(w.shape[1])[None, :].repeat(len(w), 0), axis=1)
    q += rank < short[:, None]
    return q.astype(np.uint8)


def is_rotation(R: np.ndarray, tol: float = 1e-5) -> bool:
    """True when every (..,3,3) matrix is a rotation (orthonormal, determinant +1) within tol."""
    R = np.asarray(R, dtype=np.float64)
    if R.size == 0:
        return True
    eye = np.einsum("...ab,...cb->...ac", R, R) - np.eye(3)
    return bool(np.abs(eye).max() < tol and np.abs(np.linalg.det(R) - 1.0).max() < tol)


def quats_from_matrices(R: np.ndarray) -> np.ndarray:
    """(...,3,3) rotations -> (...,4) unit quaternions (x, y, z, w) as glTF orders them, with signs
    continuous along the first axis (the frames) so that interpolation takes the short way."""
    from scipy.spatial.transform import Rotation

    shape = R.shape[:-2]
    q = Rotation.from_matrix(np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)).as_quat()
    q = q.reshape(shape + (4,))
    if q.ndim >= 2:
        for k in range(1, q.shape[0]):
            flip = np.sum(q[k] * q[k - 1], axis=-1) < 0
            q[k][flip] *= -1.0
    return q


def matrices_from_quats(q: np.ndarray) -> np.ndarray:
    """(...,4) quaternions (x, y, z, w), normalized here -> (...,3,3) rotations."""
    from scipy.spatial.transform import Rotation

    shape = q.shape[:-1]
    R = Rotation.from_quat(np.asarray(q, dtype=np.float64).reshape(-1, 4)).as_matrix()
    return R.reshape(shape + (3, 3))


def blend(joints: np.ndarray, weights: np.ndarray, R: np.ndarray, T: np.ndarray):
    """LBS blended transforms of one frame.

    Parameters
    ----------
    joints, weights : (n,s) influences; R : (b,3,3); T : (b,3)

    Returns
    -------
    M : (n,3,3) sum_j w_ij R_j ; t : (n,3) sum_j w_ij T_j
    """
    M = np.einsum("ns,nsab->nab", weights, R[joints])
    t = np.einsum("ns,nsa->na", weights, T[joints])
    return M, t


def skin(rig: Rig, k: int, X: np.ndarray) -> np.ndarray:
    """(n,3) LBS of bind positions X (n,3) at frame k."""
    M, t = blend(rig.joints, rig.weights, rig.R[k], rig.T[k])
    return np.einsum("nab,nb->na", M, X) + t


def rig_positions(rig: Rig, k: int) -> np.ndarray:
    """(n,3) positions of frame k: skin(x + sum_m c_km d_m)."""
    X = rig.X
    if rig.n_morphs:
        X = X + np.einsum("m,mna->na", rig.coefs[k], rig.morphs)
    return skin(rig, k, X)


def bind_displacements(rig: Rig, P) -> np.ndarray:
    """(k,n,3) bind-space displacements e_ki = M_ki^{-1} (P_ki - M_ki x_i - t_ki) that make the skin
    exact (a singular blend gets the least-squares solution)."""
    k, n = rig.n_frames, len(rig.X)
    E = np.empty((k, n, 3))
    for f in range(k):
        M, t = blend(rig.joints, rig.weights, rig.R[f], rig.T[f])
        r = np.asarray(P[f], dtype=np.float64) - np.einsum("nab,nb->na", M, rig.X) - t
        try:
            E[f] = np.linalg.solve(M, r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            E[f] = np.einsum("nab,nb->na", np.linalg.pinv(M), r)
    return E


def frame_diagonals(P) -> np.ndarray:
    """(k,) bbox diagonal of every frame."""
    return np.array([float(np.linalg.norm(np.ptp(np.asarray(P[f]), axis=0))) for f in range(len(P))])


def frame_errors_pct(rig: Rig, P, diags: np.ndarray | None = None) -> np.ndarray:
    """(k,) largest vertex error of every frame of the rig against P, percent of that frame's bbox
    diagonal (the bound `target_error` of the encoder)."""
    diags = frame_diagonals(P) if diags is None else diags
    out = np.empty(rig.n_frames)
    for f in range(rig.n_frames):
        e = np.linalg.norm(rig_positions(rig, f) - np.asarray(P[f], dtype=np.float64), axis=1)
        out[f] = 100.0 * e.max() / diags[f]
    return out


def fit_morphs(rig: Rig, P, target_pct: float | None, count: int | None = None,
               max_morphs: int = MAX_MORPHS) -> tuple[Rig, np.ndarray]:
    """Fit bind-space morph targets to frames P and choose their count.

    The targets are supported on the vertices that need them: those whose bare-skin error exceeds
    a share (`ACTIVE_SHARES`) of the bound in some frame; the others keep that margin for the
    file's quantization and cost nothing in a compressed file (zeros). Of the shares tried the one
    with the fewest target values (count x supported vertices) that keeps the bound wins; when none
    does, the targets cover every vertex.

    Parameters
    ----------
    rig : Rig without morphs (its own are ignored)
    P : (k,n,3) target frames
    target_pct : bound in percent of each frame's diagonal (None: only `count` decides)
    count : morph count to use (None: the smallest meeting the bound, at most `max_morphs`)

    Returns
    -------
    rig with morphs and coefs, as stored (float32); (k,) the per-frame largest errors it reaches
    """
    k, n = rig.n_frames, len(rig.X)
    diags = frame_diagonals(P)
    # the displacements are those of the stored skin (float32 poses, byte weights)
    base = dataclasses.replace(rig, morphs=np.zeros((0, n, 3)), coefs=np.zeros((k, 0))).stored()
    vertex_err = np.zeros(n)
    err0 = np.empty(k)
    for f in range(k):
        e = np.linalg.norm(rig_positions(base, f) - np.asarray(P[f], dtype=np.float64), axis=1)
        e *= 100.0 / diags[f]
        vertex_err = np.maximum(vertex_err, e)
        err0[f] = e.max()
    if count == 0 or (count is None and target_pct is not None and err0.max() <= target_pct):
        return base, err0
    E = bind_displacements(base, P)  # (k,n,3)
    supports = [np.ones(n, dtype=bool)]
    if target_pct is not None and count is None:
        supports = [vertex_err > a * target_pct for a in ACTIVE_SHARES] + supports
    best = None  # (cost, error, rig, errors)
    for sup in supports:
        r, err = _fit_support(base, P, diags, E, sup, target_pct, count, max_morphs)
        ok = target_pct is None or err.max() <= target_pct
        cost = (0 if ok else 1, r.n_morphs * int(sup.sum()) if ok else err.max())
        if best is None or cost < best[0]:
            best = (cost, r, err)
    return best[1], best[2]


ACTIVE_SHARES = (0.5, 0.7, 0.85)  # fit_morphs: supports tried, shares of the bound


def _fit_support(base: Rig, P, diags, E, sup, target_pct, count, max_morphs) -> tuple[Rig, np.ndarray]:
    """Morphs on the vertices `sup` (n,) bool: principal directions of their displacements E
    (k,n,3), the count by bisection (or `count`)."""
    k, n = base.n_frames, len(base.X)
    cols = np.flatnonzero(sup)
    U, S, Vt = np.linalg.svd(E[:, cols].reshape(k, -1), full_matrices=False)
    limit = min(len(S), max_morphs if count is None else int(count))

    def with_m(m: int) -> Rig:
        # weights within [0, 1] (gltfpack stores them as normalized unsigned bytes): c = lo + s c',
        # so the targets are s d (their own size: few levels of a position quantizer) and the
        # bind positions x + sum lo d; the mesh's default weights -lo / s give back x
        C = U[:, :m] * S[None, :m]
        lo, hi = C.min(axis=0), C.max(axis=0)
        span = np.maximum(hi - lo, 1e-300)
        V = np.zeros((m, n, 3))
        V[:, cols] = Vt[:m].reshape(m, len(cols), 3)
        X = base.X + np.einsum("m,mna->na", lo, V)
        return dataclasses.replace(base, X=X, morphs=V * span[:, None, None], coefs=(C - lo) / span,
                                   rest_coefs=-lo / span).stored()

    if count is not None or limit == 0:
        r = with_m(limit)
        return r, frame_errors_pct(r, P, diags)
    best = None
    lo, hi = 1, limit  # the error falls with the count (almost always): bisection, keeping the best seen
    while lo <= hi:
        m = (lo + hi) // 2
        r = with_m(m)
        err = frame_errors_pct(r, P, diags)
        ok = target_pct is not None and err.max() <= target_pct
        key = (0, m) if ok else (1, err.max())
        if best is None or key < best[0]:
            best = (key, r, err)
        if ok:
            hi = m - 1
        else:
            lo = m + 1
    return best[1], best[2]


def drop_idle_joints(rig: Rig) -> Rig:
    """The rig without the joints that move no vertex (no influence whose byte weight is above zero):
    each costs a node, two animation channels and their samplers in a file, and changes nothing. The
    remaining joints keep their order; the joint indices are renumbered."""
    wq = quantize_weights(rig.weights)
    used = np.zeros(rig.n_joints, dtype=bool)
    used[rig.joints[wq > 0]] = True
    if used.all() or not used.any():
        return rig
    new = np.cumsum(used) - 1
    joints = np.where(wq > 0, new[rig.joints], 0)
    return dataclasses.replace(rig, joints=joints, R=rig.R[:, used], T=rig.T[:, used],
                               names=[nm for nm, u in zip(rig.names, used, strict=True) if u])


def rig_from_decoder(dec) -> Rig:
    """The rig of a decoded `.sgim` (`skingim.codec.decoder.Decoder`, rest domain "vertices"): its
    rest mesh as bind mesh, its vertex weights (at most 4 influences) and every frame's pose."""
    if dec.header.rest_domain != "vertices":
        raise SkingimError(f"{dec.path}: rest domain {dec.header.rest_domain!r} has no per-vertex weights "
                           "to export; encode with --rest-domain vertices (the default with connectivity "
                           "original)")
    idx, w = dec.skinner.idx, dec.skinner.w
    s = idx.shape[1]
    if s > INFLUENCES:
        raise SkingimError(f"{dec.path}: {s} influences a vertex, glTF's JOINTS_0 holds {INFLUENCES}")
    joints = np.zeros((len(idx), INFLUENCES), dtype=np.int64)
    weights = np.zeros((len(idx), INFLUENCES))
    joints[:, :s], weights[:, :s] = idx, w
    weights[weights < 0] = 0.0
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)
    joints[weights == 0] = 0  # glTF: unused influences point at joint 0 with weight 0
    Rs, Ts = [], []
    for sg in dec.reader.segments:
        sd = dec.segment(sg.index)
        Rs.append(np.asarray(sd.R, dtype=np.float64))
        Ts.append(np.asarray(sd.T, dtype=np.float64))
    if not Rs:
        raise SkingimError(f"{dec.path}: no frames to export")
    m = dec.header
    names = list(m.skeleton.names) if m.skeleton.names else [f"bone{j}" for j in range(m.skeleton.bones)]
    b = m.skeleton.bones
    return Rig(X=np.asarray(dec.rest_vertices, dtype=np.float64), F=np.asarray(dec.faces, dtype=np.int64),
               joints=joints, weights=weights, R=np.concatenate(Rs)[:, :b], T=np.concatenate(Ts)[:, :b],
               names=_unique(names, b), fps=float(dec.fps), morphs=np.zeros((0, len(idx), 3)),
               coefs=np.zeros((sum(len(r) for r in Rs), 0)), name=str(m.source.get("name", "")))


def rig_from_skeleton(anim) -> Rig:
    """The rig of an animation that carries its own skin (`Animation.skeleton`, e.g. a glTF skin):
    its rest pose, its 4 largest weights a vertex (renormalized) and its per-frame transforms."""
    sk = anim.skeleton
    W = np.asarray(sk.W, dtype=np.float64)
    n, b = W.shape
    joints = np.argsort(-W, axis=1, kind="stable")[:, :INFLUENCES]
    if b < INFLUENCES:
        joints = np.concatenate([joints, np.zeros((n, INFLUENCES - b), dtype=np.int64)], axis=1)
    weights = np.take_along_axis(W, joints, axis=1) if b >= INFLUENCES else \
        np.concatenate([W[np.arange(n)[:, None], joints[:, :b]], np.zeros((n, INFLUENCES - b))], axis=1)
    weights = np.clip(weights, 0.0, None)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)
    joints[weights == 0] = 0
    k = anim.n_frames
    return Rig(X=np.asarray(anim.rest_pose, dtype=np.float64), F=np.asarray(anim.F, dtype=np.int64),
               joints=joints.astype(np.int64), weights=weights, R=np.asarray(sk.R, dtype=np.float64),
               T=np.asarray(sk.T, dtype=np.float64), names=_unique(list(sk.names or []), b),
               fps=float(anim.fps if anim.fps and anim.fps > 0 else 30.0), morphs=np.zeros((0, n, 3)),
               coefs=np.zeros((k, 0)), name=anim.name)


def _unique(names: list, b: int) -> list:
    """b distinct joint names (glTF and USD need them distinct; USD also needs valid identifiers)."""
    import re

    out, seen = [], set()
    for j in range(b):
        base = re.sub(r"[^A-Za-z0-9_]", "_", str(names[j]) if j < len(names) else f"bone{j}") or f"bone{j}"
        if base[0].isdigit():
            base = "j" + base
        nm, c = base, 1
        while nm in seen:
            nm, c = f"{base}_{c}", c + 1
        seen.add(nm)
        out.append(nm)
    return out
