"""Skinning decomposition with rigid bones (SSDR class).

Le & Deng 2012, "Smooth Skinning Decomposition with Rigid Bones" (ACM TOG 31(6)). Given frames
P (k,n,3) of a fixed-connectivity animation, find a rest pose V (n,3), sparse convex weights W (n,b)
and rigid bone transforms R (k,b,3,3), T (k,b,3) such that linear blend skinning (LBS)

    P[k, i] ~= sum_j W[i, j] * (R[k, j] @ V[i] + T[k, j])

Algorithm (all kernels are pure numpy over arrays):

1. Initialization by rigid clustering with cluster splitting. All vertices start in one cluster; the
   clusters with the largest reconstruction error are split in two (the new bone takes the patch
   around the worst-fit vertex) until there are `bones` clusters; after every split stage each
   vertex is reassigned to the bone whose rigid motion reproduces its trajectory best and the rigid
   transforms are refitted (unit-weight Kabsch, batched over clusters and frames). Splitting by error
   puts bones on every independently moving part, even on disconnected pieces.
2. Alternation for `iterations` rounds:
   a. Bone update (SSDR): for each bone j, with all other bones fixed, fit its rigid transform in
      every frame to the residual q_i = p_i - sum_{l != j} w_il (R_l v_i + T_l) by weighted
      Procrustes (closed form of Le & Deng, Sec. 4.2), vectorized over frames, only over the
      vertices the bone influences.
   b. Weight update: per vertex, min ||sum_j w_j (R_j v_i + T_j) - p_i||^2 over all frames subject
      to w >= 0, sum w = 1, at most `max_influences` non-zeros, plus optionally
      lambda * ||w - mean of the neighbours' weights||^2 (Laplacian smoothness). The quadratic form is
      assembled for all vertices at once from bone-pair moments C_jl = sum_k M_kj^T M_kl (4x4, M = [R|T]),
      restricted to `candidates` bones per vertex; it is solved by batched accelerated projected
      gradient on the simplex, the largest `max_influences` weights are kept (as in Le & Deng) and the
      problem on that support is solved exactly by enumerating its subsets (equality-constrained least
      squares; the feasible subset with the lowest objective is the exact optimum on the support).
      The old weights are kept for a vertex when they are better, so the data term never increases.

Conventions: i vertex, j bone, k frame; M = [R | T] (3,4) acts on homogeneous v = [x, 1].
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from skingim.animation import Skeleton
from skingim.errors import SkingimError
from skingim.progress import Progress, null_progress
from skingim.skinning.skeleton_io import (
    read_skeleton_json,
    skeleton_from_dict,
    skeleton_to_dict,
    write_skeleton_json,
)

__all__ = [
    "DecomposeParams",
    "Decomposition",
    "decompose",
    "lbs",
    "decomposition_errors",
    "skeleton_to_json_dict",
    "skeleton_from_json_dict",
    "write_skeleton_json",
    "read_skeleton_json",
]


@dataclass(frozen=True)
class DecomposeParams:
    """Parameters of `decompose` (names match the CLI flags).

    Attributes
    ----------
    bones : int, default 20. Number of bones b, >= 1.
    iterations : int, default 30. Alternations of bone update and weight update.
    max_influences : int, default 4. Non-zero weights per vertex, 1..8.
    seed : int, default 0. Seed of the random tie-breaking in the initialization.
    smoothness : float, default 1e-5. Weight of the Laplacian smoothness term, relative to
        frames * bbox diagonal^2 (0 disables it).
    init_iterations : int, default 6. Reassign / refit rounds after each split stage.
    trans_iterations : int, default 1. Sweeps of the per-bone update per iteration.
    candidates : int, default 8. Bones considered per vertex in the weight update.
    solver_iterations : int, default 60. Projected gradient steps of the weight solver.
    tolerance : float, default 1e-4. Stop when the relative RMSE improvement stays below this ...
    patience : int, default 3. ... for this many iterations.
    max_fit_vertices : int, default 16384 (0: no limit). Meshes with more vertices are decomposed
        on an evenly spread sample of this many vertices (initialization and alternation); every
        vertex then gets its weights from `full_iterations` rounds of weight update and bone update
        over all vertices, started from the weights of its nearest sampled vertex. Bones describe
        the motion of parts, which a sample resolves; the cost of the full-mesh rounds is linear.
    full_iterations : int, default 2. Full-mesh rounds after a sampled fit.
    """

    bones: int = 20
    iterations: int = 30
    max_influences: int = 4
    seed: int = 0
    smoothness: float = 1e-5
    init_iterations: int = 6
    trans_iterations: int = 1
    candidates: int = 8
    solver_iterations: int = 60
    tolerance: float = 1e-4
    patience: int = 3
    max_fit_vertices: int = 16384
    full_iterations: int = 2

    def validate(self) -> DecomposeParams:
        checks = [
            (self.bones >= 1, "bones must be >= 1"),
            (self.iterations >= 0, "iterations must be >= 0"),
            (1 <= self.max_influences <= 8, "max_influences must be in 1..8"),
            (self.smoothness >= 0, "smoothness must be >= 0"),
            (self.init_iterations >= 0, "init_iterations must be >= 0"),
            (self.trans_iterations >= 1, "trans_iterations must be >= 1"),
            (self.candidates >= 1, "candidates must be >= 1"),
            (self.solver_iterations >= 1, "solver_iterations must be >= 1"),
            (self.tolerance >= 0, "tolerance must be >= 0"),
            (self.patience >= 1, "patience must be >= 1"),
            (self.max_fit_vertices == 0 or self.max_fit_vertices >= 2 * self.bones,
             "max_fit_vertices must be 0 or at least twice the bones"),
            (self.full_iterations >= 1, "full_iterations must be >= 1"),
        ]
        for ok, msg in checks:
            if not ok:
                raise SkingimError(f"decompose: {msg}")
        return self


@dataclass
class Decomposition:
    """Result of `decompose`.

    Attributes
    ----------
    V : (n,3) float64 rest pose
    W : (n,b) float64 weights, rows sum to one, at most max_influences non-zeros per row
    R : (k,b,3,3) float64 bone rotations
    T : (k,b,3) float64 bone translations
    params : DecomposeParams used
    rmse_pct : float, RMS vertex error over all frames and vertices, % of the bbox diagonal
    kg_error : float, Karni-Gotsman error 100 ||A - A'|| / ||A - E(A)||
    max_vertex_error_pct : float, largest vertex error, % of the bbox diagonal
    seconds : float, wall time of `decompose`
    iterations : int, iterations actually run
    history : list of float, rmse_pct after the initialization and after every iteration
    """

    V: np.ndarray
    W: np.ndarray
    R: np.ndarray
    T: np.ndarray
    params: DecomposeParams
    rmse_pct: float
    kg_error: float
    max_vertex_error_pct: float
    seconds: float
    iterations: int = 0
    history: list[float] = field(default_factory=list)

    @property
    def n_bones(self) -> int:
        return int(self.W.shape[1])

    def reconstruct(self) -> np.ndarray:
        """(k,n,3) the LBS frames."""
        return lbs(self.V, self.W, self.R, self.T)

    def to_skeleton(self) -> Skeleton:
        """A `Skeleton` (no hierarchy: all parents -1, identity bind transforms)."""
        b = self.n_bones
        return Skeleton(
            R=self.R,
            T=self.T,
            W=self.W,
            names=[f"bone{j}" for j in range(b)],
            parents=np.full(b, -1, dtype=np.int64),
            rest=np.tile(np.eye(4), (b, 1, 1)),
        )

    def metrics(self) -> dict:
        return {
            "bones": self.n_bones,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "rmse_pct": self.rmse_pct,
            "kg_error": self.kg_error,
            "max_vertex_error_pct": self.max_vertex_error_pct,
        }


# ----------------------------------------------------------------------------------------------
# LBS and error metrics


def lbs(V: np.ndarray, W: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Linear blend skinning.

    Parameters
    ----------
    V : (n,3) rest pose
    W : (n,b) weights
    R : (k,b,3,3) rotations
    T : (k,b,3) translations

    Returns
    -------
    (k,n,3) float64: P[k,i] = sum_j W[i,j] (R[k,j] V[i] + T[k,j])
    """
    V = np.asarray(V, dtype=np.float64)
    k = R.shape[0]
    out = np.zeros((k, V.shape[0], 3))
    for j in range(W.shape[1]):
        sup = np.flatnonzero(W[:, j])
        if sup.size == 0:
            continue
        moved = np.einsum("kab,ib->kia", R[:, j], V[sup]) + T[:, j, None, :]
        out[:, sup] += W[sup, j][None, :, None] * moved
    return out


def decomposition_errors(P: np.ndarray, Q: np.ndarray) -> dict:
    """Errors of an approximation Q of frames P.

    Parameters
    ----------
    P, Q : (k,n,3) original and approximated frames

    Returns
    -------
    dict with rmse_pct (RMS vertex error over all frames and vertices, % of the diagonal of the
    bounding box of all frames of P), max_vertex_error_pct and kg_error (Karni & Gotsman 2004:
    100 ||P - Q||_F / ||P - E(P)||_F, E(P) each frame's vertex centroid).
    """
    P = np.asarray(P, dtype=np.float64)
    diag = float(np.linalg.norm(P.max(axis=(0, 1)) - P.min(axis=(0, 1))))
    err = np.linalg.norm(P - Q, axis=2)  # (k,n)
    spread = np.linalg.norm(P - P.mean(axis=1, keepdims=True))
    scale = 100.0 / diag if diag > 0 else 0.0
    return {
        "rmse_pct": float(np.sqrt(np.mean(err**2)) * scale),
        "max_vertex_error_pct": float(err.max() * scale),
        "kg_error": float(100.0 * np.linalg.norm(err) / spread) if spread > 0 else 0.0,
    }


# ----------------------------------------------------------------------------------------------
# kernels


def _proper_rotations(H: np.ndarray) -> np.ndarray:
    """(...,3,3) R maximizing tr(R H) (Kabsch), det R = +1."""
    U, _, Vt = np.linalg.svd(H)
    Rm = np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)
    d = np.sign(np.linalg.det(Rm))
    d[d == 0] = 1.0
    Vt = Vt.copy()
    Vt[..., 2, :] *= d[..., None]
    return np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)


def _fit_clusters(Vc: np.ndarray, Pn: np.ndarray, VP: np.ndarray, labels: np.ndarray, b: int):
    """Unit-weight rigid fit of every cluster in every frame.

    Vc (n,3), Pn (n,k,3) frames vertex-major, VP (n,k*9) outer products v_i p_ki^T flattened,
    labels (n,) in [0,b). Returns R (k,b,3,3), T (k,b,3); empty clusters get the identity.
    """
    n, k, _ = Pn.shape
    cnt = np.bincount(labels, minlength=b).astype(np.float64)
    safe = np.maximum(cnt, 1.0)
    import scipy.sparse as sp

    onehot = sp.csr_matrix((np.ones(n), (labels, np.arange(n))), shape=(b, n))
    vbar = (onehot @ Vc) / safe[:, None]  # (b,3)
    pbar = (onehot @ Pn.reshape(n, 3 * k)).reshape(b, k, 3) / safe[:, None, None]
    cross = (onehot @ VP).reshape(b, k, 3, 3)
    H = cross - cnt[:, None, None, None] * vbar[:, None, :, None] * pbar[:, :, None, :]
    R = _proper_rotations(H)  # (b,k,3,3)
    T = pbar - np.einsum("jkab,jb->jka", R, vbar)
    empty = cnt == 0
    R[empty] = np.eye(3)
    T[empty] = 0.0
    return np.ascontiguousarray(R.transpose(1, 0, 2, 3)), np.ascontiguousarray(T.transpose(1, 0, 2))


def _affine(R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(k,b,3,4) M = [R | T]."""
    return np.concatenate([R, T[..., None]], axis=-1)


def _moments(M: np.ndarray, Pn: np.ndarray):
    """Bone moments for quadratic forms in the weights.

    Returns C (b,b,4,4) = sum_k M_kj^T M_kl and D (n,b,4) = sum_k M_kj^T p_ki.
    """
    k, b = M.shape[:2]
    n = Pn.shape[0]
    Mr = M.transpose(0, 2, 1, 3).reshape(3 * k, 4 * b)
    C = (Mr.T @ Mr).reshape(b, 4, b, 4).transpose(0, 2, 1, 3)
    D = (Pn.reshape(n, 3 * k) @ Mr).reshape(n, b, 4)
    return C, D


def _rigid_errors(Vh: np.ndarray, C: np.ndarray, D: np.ndarray, pp: np.ndarray) -> np.ndarray:
    """(n,b) e_ij = sum_k ||M_kj v_i - p_ki||^2, from the moments."""
    b = C.shape[0]
    Cjj = C[np.arange(b), np.arange(b)]  # (b,4,4)
    quad = np.einsum("ia,jab,ib->ij", Vh, Cjj, Vh, optimize=True)
    lin = np.einsum("ija,ia->ij", D, Vh)
    return np.maximum(quad - 2.0 * lin + pp[:, None], 0.0)


def _project_simplex(Y: np.ndarray) -> np.ndarray:
    """Euclidean projection of every row of Y (n,c) onto the probability simplex."""
    c = Y.shape[1]
    U = -np.sort(-Y, axis=1)
    css = np.cumsum(U, axis=1) - 1.0
    ind = np.arange(1, c + 1)
    cond = U - css / ind > 0
    rho = c - 1 - np.argmax(cond[:, ::-1], axis=1)
    theta = css[np.arange(Y.shape[0]), rho] / (rho + 1)
    return np.maximum(Y - theta[:, None], 0.0)


def _simplex_qp_pg(G: np.ndarray, d: np.ndarray, w0: np.ndarray, iters: int) -> np.ndarray:
    """Batched min w^T G w - 2 d^T w on the simplex, accelerated projected gradient (FISTA).

    G (n,c,c) PSD, d (n,c), w0 (n,c) feasible start. Returns (n,c).
    """
    L = np.linalg.eigvalsh(G)[:, -1]
    step = 1.0 / np.maximum(L, 1e-300)
    w = w0.copy()
    y = w0.copy()
    t = 1.0
    for _ in range(iters):
        grad = np.matmul(G, y[:, :, None])[:, :, 0] - d
        w_new = _project_simplex(y - step[:, None] * grad)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y = w_new + ((t - 1.0) / t_new) * (w_new - w)
        w, t = w_new, t_new
    return w


def _quad_value(G: np.ndarray, d: np.ndarray, w: np.ndarray) -> np.ndarray:
    Gw = np.matmul(G, w[:, :, None])[:, :, 0]
    return np.einsum("ij,ij->i", w, Gw - 2.0 * d)


def _simplex_qp_exact(G: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Exact batched min w^T G w - 2 d^T w, w >= 0, sum w = 1, for small c (subset enumeration).

    G (n,c,c), d (n,c). For every non-empty subset S the equality-constrained minimizer on S solves
    the KKT system [[G_SS, 1], [1^T, 0]] [w; mu] = [d_S; 1]; the optimum over the simplex is the
    feasible (w >= 0) one with the lowest objective. A relative ridge keeps singular G solvable.
    """
    n, c, _ = G.shape
    ridge = 1e-12 * np.maximum(np.trace(G, axis1=1, axis2=2) / c, 1e-300)
    best = np.full(n, np.inf)
    out = np.zeros((n, c))
    out[:, 0] = 1.0
    for s in range(1, c + 1):
        for S in itertools.combinations(range(c), s):
            S = list(S)
            K = np.zeros((n, s + 1, s + 1))
            K[:, :s, :s] = G[:, S][:, :, S] + ridge[:, None, None] * np.eye(s)
            K[:, :s, s] = 1.0
            K[:, s, :s] = 1.0
            rhs = np.ones((n, s + 1))
            rhs[:, :s] = d[:, S]
            sol = np.linalg.solve(K, rhs[..., None])[..., 0]
            w = sol[:, :s]
            ok = np.all(w >= -1e-12, axis=1) & np.all(np.isfinite(w), axis=1)
            w = np.maximum(w, 0.0)
            w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
            val = _quad_value(G[:, S][:, :, S], d[:, S], w)
            better = ok & (val < best)
            if np.any(better):
                best[better] = val[better]
                out[better] = 0.0
                out[np.ix_(np.flatnonzero(better), S)] = w[better]
    return out


def _neighbour_mean_matrix(edges: tuple[np.ndarray, np.ndarray], n: int):
    """Sparse (n,n) row-normalized vertex adjacency (uniform Laplacian averaging) of directed
    edges (rows, cols)."""
    import scipy.sparse as sp

    rows, cols = edges
    A = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    inv = np.where(deg > 0, 1.0 / np.maximum(deg, 1), 0.0)
    return sp.diags(inv) @ A, deg > 0


# ----------------------------------------------------------------------------------------------
# the solver


class _State:
    """Working arrays of one decomposition (centred coordinates)."""

    def __init__(self, Vc, Pc):
        self.Vc = Vc  # (n,3)
        self.P = Pc  # (k,n,3)
        self.Pn = np.ascontiguousarray(Pc.transpose(1, 0, 2))  # (n,k,3)
        self.Vh = np.concatenate([Vc, np.ones((Vc.shape[0], 1))], axis=1)  # (n,4)
        self.Pf = self.Pn.reshape(Pc.shape[1], -1)  # (n,k*3)
        self.pp = np.einsum("kic,kic->i", Pc, Pc)  # (n,)


def _split_cluster(st: _State, VP: np.ndarray, members: np.ndarray, s: int, rounds: int = 4) -> np.ndarray:
    """Split one cluster in two by two-bone rigid clustering, trying several starts.

    Starts: the patch of a quarter of the members nearest (rest pose) to the worst-fit vertex s, and
    the halves of the cluster cut at the median along each of its principal axes. Each start is
    refined by `rounds` of: members go to whichever of the two bones reproduces their trajectory
    better, both bones are refitted. The start ending with the lowest error wins. Several spatially
    coherent starts avoid the local minimum where each bone blends two parts (reassignment by
    error alone does not see that a rigid part is contiguous).
    Returns side (len(members),) in {0, 1}.
    """
    size = members.size
    Vc, Pn, Vh = st.Vc[members], st.Pn[members], st.Vh[members]
    pp, VPm = st.pp[members], VP[members]
    starts = []
    m = int(np.clip(size // 4, 1, size - 1))
    near = np.argsort(((Vc - st.Vc[s]) ** 2).sum(axis=1), kind="stable")[:m]
    side = np.zeros(size, dtype=np.int64)
    side[near] = 1
    starts.append(side)
    X = Vc - Vc.mean(axis=0)
    _, _, axes = np.linalg.svd(X.T @ X)
    for ax in axes:
        t = X @ ax
        side = (t > np.median(t)).astype(np.int64)
        if 0 < side.sum() < size:
            starts.append(side)
    best, best_err = starts[0], np.inf
    for side in starts:
        for r in range(rounds + 1):
            R, T = _fit_clusters(Vc, Pn, VPm, side, 2)
            C, D = _moments(_affine(R, T), Pn)
            E = _rigid_errors(Vh, C, D, pp)
            err = float(E[np.arange(size), side].sum())
            new = np.argmin(E, axis=1)
            if r == rounds or new.min() == new.max() or np.array_equal(new, side):
                break
            side = new
        if err < best_err and 0 < side.sum() < size:
            best, best_err = side, err
    return best


def _initialize(st: _State, b: int, iters: int, rng: np.random.Generator, progress: Progress):
    """Rigid clustering with splitting. Returns labels (n,), R (k,b,3,3), T (k,b,3)."""
    n, k, _ = st.Pn.shape
    VP = (st.Vc[:, None, :, None] * st.Pn[:, :, None, :]).reshape(n, 9 * k)
    labels = np.zeros(n, dtype=np.int64)
    nb = 1
    R, T = _fit_clusters(st.Vc, st.Pn, VP, labels, nb)
    tiny = 1e-14 * float(st.pp.sum())  # cluster errors below this are round-off: nothing to split
    stalls = 0
    nb_before = 0
    while True:
        C, D = _moments(_affine(R, T), st.Pn)
        E = _rigid_errors(st.Vh, C, D, st.pp)
        for _ in range(iters if nb > 1 else 0):
            labels = np.argmin(E, axis=1)
            R, T = _fit_clusters(st.Vc, st.Pn, VP, labels, nb)
            C, D = _moments(_affine(R, T), st.Pn)
            E = _rigid_errors(st.Vh, C, D, st.pp)
        labels = np.argmin(E, axis=1)
        # drop empty clusters
        used = np.unique(labels)
        if used.size < nb:
            remap = np.full(nb, -1)
            remap[used] = np.arange(used.size)
            labels = remap[labels]
            R, T, E = R[:, used], T[:, used], E[:, used]
            nb = used.size
        progress(nb, b, "init")
        if nb >= b:
            break
        # splits undone by the reassignment: fewer distinct motions than bones
        stalls = stalls + 1 if nb <= nb_before and nb > 1 else 0
        if stalls >= 2:
            break
        e = E[np.arange(n), labels]
        cluster_err = np.bincount(labels, weights=e, minlength=nb)
        size = np.bincount(labels, minlength=nb)
        order = np.argsort(-cluster_err, kind="stable")
        n_split = min(nb, b - nb)
        split = [c for c in order[:n_split] if size[c] >= 2 and cluster_err[c] > tiny]
        if not split:
            break
        nb_before = nb
        for c in split:
            members = np.flatnonzero(labels == c)
            em = e[members]
            # seed at a worst-fit vertex (random among near-ties, for the seed to matter)
            top = np.flatnonzero(em >= em.max() * (1.0 - 1e-9))
            s = members[top[rng.integers(top.size)]]
            side = _split_cluster(st, VP, members, s)
            labels[members[side == 1]] = nb
            nb += 1
        R, T = _fit_clusters(st.Vc, st.Pn, VP, labels, nb)
    R, T = _fit_clusters(st.Vc, st.Pn, VP, labels, nb)
    if nb < b:
        # fewer distinct motions than bones: pad with copies of bone 0 (zero weight)
        R = np.concatenate([R, np.repeat(R[:, :1], b - nb, axis=1)], axis=1)
        T = np.concatenate([T, np.repeat(T[:, :1], b - nb, axis=1)], axis=1)
    return labels, R, T


def _bone_cols(M: np.ndarray, j: int) -> np.ndarray:
    """(4,3k) bone j's transforms laid out so that Vh @ cols = (n,k*3) moved positions."""
    return M[:, j].transpose(2, 0, 1).reshape(4, -1)


def _reconstruct(st: _State, W: np.ndarray, M: np.ndarray) -> np.ndarray:
    """(n,k*3) LBS of the centred rest pose, vertex-major."""
    n = st.Vc.shape[0]
    Y = np.zeros((n, 3 * M.shape[0]))
    for j in range(W.shape[1]):
        sup = np.flatnonzero(W[:, j])
        if sup.size:
            Y[sup] += W[sup, j][:, None] * (st.Vh[sup] @ _bone_cols(M, j))
    return Y


def _update_bones(st: _State, W: np.ndarray, M: np.ndarray, Y: np.ndarray, sweeps: int) -> None:
    """SSDR bone update in place: M (k,b,3,4) and the vertex-major reconstruction Y (n,k*3).

    Bone j minimizes sum_i ||q_i - w_ij (R v_i + T)||^2 with q_i the residual of the other bones:
    T = p* - R v* with v* = sum w^2 v / sum w^2, p* = sum w q / sum w^2, and R the Kabsch rotation
    of a_i = w_ij (v_i - v*) onto q_i - w_ij p* (Le & Deng 2012, Sec. 4.2).
    """
    b = W.shape[1]
    k = M.shape[0]
    for _ in range(sweeps):
        for j in range(b):
            sup = np.flatnonzero(W[:, j])
            if sup.size == 0:
                continue
            w = W[sup, j]
            v = st.Vc[sup]
            vh = st.Vh[sup]
            own = w[:, None] * (vh @ _bone_cols(M, j))
            q = st.Pf[sup] - Y[sup] + own  # (s,3k)
            sw2 = float(w @ w)
            vstar = (w * w) @ v / sw2
            pstar = (w @ q) / sw2  # (3k,)
            a = w[:, None] * (v - vstar)
            bq = q - w[:, None] * pstar[None, :]
            H = (a.T @ bq).reshape(3, k, 3).transpose(1, 0, 2)
            Rj = _proper_rotations(H)
            Tj = pstar.reshape(k, 3) - Rj @ vstar
            M[:, j, :, :3] = Rj
            M[:, j, :, 3] = Tj
            Y[sup] += w[:, None] * (vh @ _bone_cols(M, j)) - own


def _gram(Vh: np.ndarray, C: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """(n,c,c) G_i[a,b] = vh_i^T C[cand_ia, cand_ib] vh_i, in vertex chunks of bounded memory."""
    n, c = cand.shape
    b = C.shape[0]
    C16 = C.transpose(2, 3, 0, 1).reshape(16, b * b)
    G = np.empty((n, c, c))
    step = max(1, (1 << 22) // (b * b))
    for s in range(0, n, step):
        e = min(n, s + step)
        outer = (Vh[s:e, :, None] * Vh[s:e, None, :]).reshape(e - s, 16)
        full = (outer @ C16).reshape(e - s, b, b)
        cs = cand[s:e]
        G[s:e] = full[np.arange(e - s)[:, None, None], cs[:, :, None], cs[:, None, :]]
    return G


def _update_weights(st: _State, W: np.ndarray, M: np.ndarray, p: DecomposeParams, lam: float, avg) -> None:
    """Sparse convex weight update in place (see module docstring)."""
    n, b = W.shape
    K = min(p.max_influences, b)
    c = min(max(p.candidates, K), b)
    C, D = _moments(M, st.Pn)
    E = _rigid_errors(st.Vh, C, D, st.pp)
    score = E.copy()
    score[W > 0] = -1.0  # keep the current support among the candidates
    if c < b:
        cand = np.argpartition(score, c - 1, axis=1)[:, :c]
    else:
        cand = np.tile(np.arange(b), (n, 1))
    G = _gram(st.Vh, C, cand)
    d = np.einsum("ija,ia->ij", D[np.arange(n)[:, None], cand], st.Vh)
    w_old = np.take_along_axis(W, cand, axis=1)
    if lam > 0:
        wbar = np.take_along_axis(np.asarray(avg[0] @ W), cand, axis=1)
        lam_i = np.where(avg[1], lam, 0.0)
        G = G + lam_i[:, None, None] * np.eye(c)
        d = d + lam_i[:, None] * wbar
    w = _simplex_qp_pg(G, d, w_old, p.solver_iterations)
    if K < c:
        keep = np.argsort(-w, axis=1, kind="stable")[:, :K]
    else:
        keep = np.tile(np.arange(c), (n, 1))
    Gk = np.take_along_axis(np.take_along_axis(G, keep[:, :, None], axis=1), keep[:, None, :], axis=2)
    dk = np.take_along_axis(d, keep, axis=1)
    wk = _simplex_qp_exact(Gk, dk)
    w_new = np.zeros_like(w)
    np.put_along_axis(w_new, keep, wk, axis=1)
    worse = _quad_value(G, d, w_new) > _quad_value(G, d, w_old)
    w_new[worse] = w_old[worse]
    W[:] = 0.0
    np.put_along_axis(W, cand, w_new, axis=1)


def _reseed_dead_bones(st: _State, W: np.ndarray, M: np.ndarray, Y: np.ndarray, VP) -> int:
    """Give bones without influence a new rigid motion fitted around the worst vertices."""
    dead = np.flatnonzero(~np.any(W > 0, axis=0))
    if dead.size == 0:
        return 0
    n = W.shape[0]
    err = np.einsum("ic,ic->i", st.Pf - Y, st.Pf - Y)
    taken = np.zeros(n, dtype=bool)
    m = max(3, n // max(W.shape[1], 1))
    for j in dead:
        s = int(np.argmax(np.where(taken, -1.0, err)))
        near = np.argsort(((st.Vc - st.Vc[s]) ** 2).sum(axis=1), kind="stable")[:m]
        taken[near] = True
        lab = np.zeros(n, dtype=np.int64)
        lab[near] = 1
        R, T = _fit_clusters(st.Vc, st.Pn, VP, lab, 2)
        M[:, j, :, :3] = R[:, 1]
        M[:, j, :, 3] = T[:, 1]
    return int(dead.size)


def decompose(
    P: np.ndarray,
    F: np.ndarray,
    params: DecomposeParams | None = None,
    progress: Progress | None = None,
    rest: np.ndarray | None = None,
) -> Decomposition:
    """Skinning decomposition with rigid bones (SSDR, Le & Deng 2012).

    Parameters
    ----------
    P : (k,n,3) float frames
    F : (m,3) int triangles (used for the smoothness neighbourhoods)
    params : DecomposeParams, defaults when None
    progress : callback progress(done, total, message)
    rest : (n,3) rest pose; frame 0 when None

    Returns
    -------
    Decomposition with V (n,3), W (n,b), R (k,b,3,3), T (k,b,3) and error metrics.
    Deterministic for a given params.seed.
    """
    t0 = time.perf_counter()
    p = (params or DecomposeParams()).validate()
    progress = progress or null_progress
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] < 1 or P.shape[1] < 1:
        raise SkingimError(f"decompose: frames must be (k,n,3), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise SkingimError("decompose: frames contain NaN or infinite coordinates")
    k, n, _ = P.shape
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if F.size and (F.min() < 0 or F.max() >= n):
        raise SkingimError(f"decompose: face indices must be in [0, {n})")
    V = P[0].copy() if rest is None else np.asarray(rest, dtype=np.float64)
    if V.shape != (n, 3):
        raise SkingimError(f"decompose: rest pose must be ({n},3), got {V.shape}")
    if p.max_fit_vertices and n > p.max_fit_vertices:
        dec = _decompose_sampled(P, F, V, p, progress)
    else:
        dec = _solve(P, V, p, lambda: _face_edges(F), progress)
    dec.seconds = time.perf_counter() - t0
    return dec


def _face_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the directed vertex adjacency of triangles F (both directions)."""
    F = np.asarray(F, dtype=np.int64)
    rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    return rows, cols


def _solve(P: np.ndarray, V: np.ndarray, p: DecomposeParams, edges, progress) -> Decomposition:
    """The decomposition proper (module docstring) of frames P (k,n,3) float64 with rest pose V;
    `edges()` gives the (rows, cols) adjacency of the smoothness term."""
    k, n, _ = P.shape
    b = p.bones
    rng = np.random.default_rng(p.seed)

    # centre the data: the homogeneous moments lose precision far from the origin
    c0 = V.mean(axis=0)
    st = _State(V - c0, P - c0)
    diag = float(np.linalg.norm(P.max(axis=(0, 1)) - P.min(axis=(0, 1))))
    lam = p.smoothness * k * diag**2
    avg = _neighbour_mean_matrix(edges(), n) if lam > 0 else None

    labels, R, T = _initialize(st, b, p.init_iterations, rng, progress)
    W = np.zeros((n, b))
    W[np.arange(n), labels] = 1.0
    M = _affine(R, T)
    Y = _reconstruct(st, W, M)
    VP = None

    def rmse(Y):
        return float(np.sqrt(np.sum((st.Pf - Y) ** 2) / (n * k)) * 100.0 / max(diag, 1e-300))

    history = [rmse(Y)]
    done = 0
    stall = 0
    for it in range(p.iterations):
        _update_bones(st, W, M, Y, p.trans_iterations)
        _update_weights(st, W, M, p, lam, avg)
        if not np.all(np.any(W > 0, axis=0)) and it < p.iterations - 1:
            if VP is None:
                VP = (st.Vc[:, None, :, None] * st.Pn[:, :, None, :]).reshape(n, 9 * k)
            Y = _reconstruct(st, W, M)
            _reseed_dead_bones(st, W, M, Y, VP)
        Y = _reconstruct(st, W, M)
        history.append(rmse(Y))
        done = it + 1
        progress(done, p.iterations, f"rmse {history[-1]:.4f}%")
        prev = history[-2]
        stall = stall + 1 if prev - history[-1] < p.tolerance * prev else 0
        if stall >= p.patience:
            break
    # final bone update so the transforms match the final weights
    _update_bones(st, W, M, Y, 1)
    R = np.ascontiguousarray(M[..., :3])
    T = M[..., 3] + c0 - np.einsum("kjab,b->kja", R, c0)
    errs = decomposition_errors(P, Y.reshape(n, k, 3).transpose(1, 0, 2) + c0)
    progress(p.iterations, p.iterations, "done")
    return Decomposition(
        V=V,
        W=W,
        R=R,
        T=np.ascontiguousarray(T),
        params=p,
        iterations=done,
        history=history + [errs["rmse_pct"]],
        seconds=0.0,
        **errs,
    )



def _decompose_sampled(P: np.ndarray, F: np.ndarray, V: np.ndarray, p: DecomposeParams,
                       progress) -> Decomposition:
    """`decompose` of a large mesh: the full solver on a uniform random sample of
    `p.max_fit_vertices` vertices (smoothness over the sample's 6 nearest rest-pose neighbours),
    then `p.full_iterations` rounds of weight update and bone update over every vertex, started
    from the bones of the sample and the weights of each vertex's nearest sampled vertex."""
    from scipy.spatial import cKDTree

    k, n, _ = P.shape
    rng = np.random.default_rng(p.seed)
    sample = np.sort(rng.choice(n, size=int(p.max_fit_vertices), replace=False))
    Vs = V[sample]
    tree = cKDTree(Vs)
    m = len(sample)
    nk = min(7, m)

    def knn_edges():
        _, nb = tree.query(Vs, k=nk)
        rows = np.repeat(np.arange(m), nk - 1)
        cols = nb[:, 1:].ravel()
        return np.concatenate([rows, cols]), np.concatenate([cols, rows])

    sub = _solve(P[:, sample], Vs, p, knn_edges, progress)
    _, near = tree.query(V, k=1)
    W = np.ascontiguousarray(sub.W[near])
    c0 = V.mean(axis=0)
    st = _State(V - c0, P - c0)
    # transforms of the centred coordinates: x' - c0 = R (x - c0) + (T + R c0 - c0)
    M = _affine(sub.R, sub.T + np.einsum("kjab,b->kja", sub.R, c0) - c0)
    diag = float(np.linalg.norm(P.max(axis=(0, 1)) - P.min(axis=(0, 1))))
    lam = p.smoothness * k * diag**2
    avg = _neighbour_mean_matrix(_face_edges(F), n) if lam > 0 else None
    for _ in range(p.full_iterations):
        _update_weights(st, W, M, p, lam, avg)
        Y = _reconstruct(st, W, M)
        _update_bones(st, W, M, Y, 1)
    R = np.ascontiguousarray(M[..., :3])
    T = M[..., 3] + c0 - np.einsum("kjab,b->kja", R, c0)
    errs = decomposition_errors(P, Y.reshape(n, k, 3).transpose(1, 0, 2) + c0)
    return Decomposition(V=V, W=W, R=R, T=np.ascontiguousarray(T), params=p,
                         iterations=sub.iterations + p.full_iterations,
                         history=sub.history + [errs["rmse_pct"]], seconds=0.0, **errs)


def fit_transforms(frames, V: np.ndarray, W: np.ndarray, R0: np.ndarray, T0: np.ndarray,
                   sweeps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Rigid bone transforms of frames for fixed weights: the SSDR bone update alone.

    A decomposition fitted on a subset of the frames gives the weights; the transforms of every
    frame then follow frame by frame (the bone update of one frame does not involve the others), so
    a long animation is fitted in chunks with bounded memory.

    Parameters
    ----------
    frames : (k',n,3) array-like of the frames to fit (a chunk)
    V : (n,3) rest pose; W : (n,b) weights
    R0, T0 : (k',b,3,3), (k',b,3) starting transforms (e.g. those of the nearest fitted frame)
    sweeps : bone update sweeps

    Returns
    -------
    R (k',b,3,3), T (k',b,3)
    """
    V = np.asarray(V, dtype=np.float64)
    c0 = V.mean(axis=0)
    Pc = np.asarray(frames, dtype=np.float64) - c0
    st = _State(V - c0, Pc)
    R0 = np.asarray(R0, dtype=np.float64)
    T0 = np.asarray(T0, dtype=np.float64)
    # transforms of the centred coordinates: x' - c0 = R (x - c0) + (T + R c0 - c0)
    M = _affine(R0, T0 + np.einsum("kjab,b->kja", R0, c0) - c0)
    Y = _reconstruct(st, W, M)
    _update_bones(st, W, M, Y, sweeps)
    R = np.ascontiguousarray(M[..., :3])
    T = M[..., 3] + c0 - np.einsum("kjab,b->kja", R, c0)
    return R, np.ascontiguousarray(T)


# ----------------------------------------------------------------------------------------------
# skeleton JSON: one format, `skingim.skinning.skeleton_io` (names kept for existing imports)
skeleton_to_json_dict = skeleton_to_dict
skeleton_from_json_dict = skeleton_from_dict


def params_dict(p: DecomposeParams) -> dict:
    """The parameters as a plain dict (echoed in outputs)."""
    return dataclasses.asdict(p)
