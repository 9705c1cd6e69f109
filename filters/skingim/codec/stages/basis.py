"""The residual basis (rest domain "vertices"): fitted on the skinning residual of sampled segments,
its size chosen by the bytes it saves.

Steps:

1. training: the segments' poses are fitted, coded and decoded as the stream stage will do (the
   coded poses are kept, so those segments are not fitted twice) and the residual r_f = P_f -
   skin(pose_f) of their frames gathered, at most `TRAIN_VERTEX_FRAMES` vertex-frames from
   evenly spaced segments;
2. the principal directions of the residual matrix (t, 3n) (eigenvectors of its t x t Gram
   matrix when t < 3n);
3. for every candidate component count m: direction j quantized on the step BASIS_SHARE * tau /
   max_f |c_fj| (so its rounding moves a frame by at most BASIS_SHARE * tau / 2 per axis),
   coefficients on the step COEF_SHARE * tau / (sqrt(m) max |B_j|), the coefficients fitted by
   least squares against the decoded fields; its cost is the basis member plus, scaled to the whole
   animation, the coefficients and the corrections the training frames still need (estimated at a
   faster lzma preset). The counts are tried in increasing order until two in a row do not lower
   the cost; the cheapest wins, "no basis" included.

The bound does not depend on the choice: the stream stage corrects every vertex the basis leaves
above tau.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skingim.codec.basis import BasisInfo, basis_fields, encode_basis, encode_coefs
from skingim.codec.corrections import FIX_STEP, encode_corrections
from skingim.codec.packing import portable

__all__ = ["ResidualBasis", "TRAIN_VERTEX_FRAMES", "fit_basis", "training_segments"]

TRAIN_VERTEX_FRAMES = 1_200_000  # vertex-frames of residual the basis is fitted on
COMPONENTS = (4, 8, 16, 24, 32, 48, 64)  # candidate component counts, tried in turn
BASIS_SHARE = 0.6  # basis precision, share of tau (see the module docstring)
COEF_SHARE = 0.5
ESTIMATE_PRESET = 1  # lzma preset of the cost estimates (the members are then coded at preset 9e)


@dataclass
class ResidualBasis:
    info: BasisInfo
    B: np.ndarray  # (m,n,3) int64 fields
    fields: np.ndarray  # (m,3n) float64 w_j B_j, as the decoder forms them
    solve: np.ndarray  # (3n,m) least-squares projection onto the fields
    member: bytes
    estimate: dict  # bytes of every candidate on the training frames, scaled to the animation

    def coefficients(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals R (f,n,3) -> (integer coefficients (f,m), their offsets (f,n,3))."""
        Rf = np.asarray(R, dtype=np.float64).reshape(len(R), -1)
        C = np.rint(Rf @ self.solve).astype(np.int64)
        return C, (C.astype(np.float64) @ self.fields).reshape(R.shape)


def training_segments(bounds: list, n: int, budget: int = TRAIN_VERTEX_FRAMES) -> list:
    """The (first, stop) segments the basis is fitted on: all of them when their frames fit the
    budget of vertex-frames, else evenly spaced ones."""
    frames = sum(b - a for a, b in bounds)
    if frames * n <= budget:
        return list(bounds)
    per = max(b - a for a, b in bounds)
    take = max(1, min(len(bounds), budget // max(1, per * n)))
    idx = np.unique(np.linspace(0, len(bounds) - 1, take).round().astype(np.int64))
    return [bounds[i] for i in idx]


def _correction_bytes(E: np.ndarray, tau: float) -> int:
    """Bytes of the corrections the residuals E (t,n,3) need (one run, previous-frame prediction)."""
    step = tau * FIX_STEP
    out = []
    for e in E:
        ids = np.flatnonzero(np.linalg.norm(e, axis=1) > tau)
        out.append((ids, np.rint(e[ids] / step).astype(np.int64)))
    return len(encode_corrections(out, len(E), E.shape[1], preset=ESTIMATE_PRESET))


def _directions(M: np.ndarray, count: int) -> np.ndarray:
    """(count', 3n) leading principal directions (unit rows) of M (t, 3n), uncentered."""
    t = len(M)
    if t < M.shape[1]:
        G = M @ M.T
        ev, U = np.linalg.eigh(G)
        keep = np.argsort(ev)[::-1][:count]
        keep = keep[ev[keep] > 1e-12 * max(float(ev.max()), 1e-300)]
        V = U[:, keep].T @ M
        return V / np.linalg.norm(V, axis=1, keepdims=True)
    _, S, Vt = np.linalg.svd(M, full_matrices=False)
    return Vt[:count][S[:count] > 1e-6 * max(float(S[0]), 1e-300)]


def _candidate(M: np.ndarray, D: np.ndarray, tau: float, share: float, diag: float):
    """Quantize directions D (m,3n) for residuals M (t,3n): (B (m,3n) int, scales (m,)) or None."""
    C = M @ D.T
    cmax = np.abs(C).max(axis=0)
    keep = cmax > 1e-9 * diag
    if not keep.any():
        return None
    D, cmax = D[keep], cmax[keep]
    qB = share * tau / cmax
    B = np.rint(D / qB[:, None]).astype(np.int64)
    bmax = np.abs(B).max(axis=1).astype(np.float64)
    ok = bmax > 0
    if not ok.any():
        return None
    B, qB, bmax = B[ok], qB[ok], bmax[ok]
    qc = COEF_SHARE * tau / np.sqrt(len(B)) / (bmax * qB)
    return B, np.asarray(portable(qB * qc))  # the manifest's scales, the same on every machine


def fit_basis(residuals: np.ndarray, order: np.ndarray, tau: float, diag: float,
              k_total: int, components: int | None = None) -> ResidualBasis | None:
    """Choose the residual basis on training residuals (t,n,3); None when no basis saves bytes.

    `order` is the traversal order of the ``mesh`` member, `k_total` the animation's frame count
    (the coefficient and correction bytes of the training frames are scaled to it); `components`
    fixes the component count (at most t - 1, fewer when the residual has fewer directions) instead
    of choosing it."""
    X = np.asarray(residuals, dtype=np.float64)
    t, n = X.shape[:2]
    if t < 2:
        return None
    M = X.reshape(t, 3 * n)
    scale = max(1.0, float(k_total) / t)
    estimate = {"0": int(round(_correction_bytes(X, tau) * scale))}
    counts = COMPONENTS if components is None else (int(components),)
    D_all = _directions(M, min(max(counts), t - 1))
    counts = sorted({min(m, len(D_all)) for m in counts} - {0})  # the residual may have fewer directions
    best, worse = None, 0
    for m in counts:
        if worse == 2:  # stop after two candidates that do not improve
            break
        q = _candidate(M, D_all[:m], tau, BASIS_SHARE, diag)
        if q is None:
            continue
        B, w = q
        fields = basis_fields(B, w)
        solve = _projection(fields)
        C = np.rint(M @ solve).astype(np.int64)
        E = (M - C.astype(np.float64) @ fields).reshape(t, n, 3)
        cost = (len(encode_basis(B.reshape(-1, n, 3), order, ESTIMATE_PRESET))
                + (len(encode_coefs(C)) + _correction_bytes(E, tau)) * scale)
        estimate[str(len(B))] = int(round(cost))
        if best is None or cost < best[0]:
            best, worse = (cost, B, w, fields, solve), 0
        else:
            worse += 1
    if best is None or (components is None and best[0] >= estimate["0"]):
        return None
    _, B, w, fields, solve = best
    info = BasisInfo(len(B), [float(x) for x in w])
    B = B.reshape(-1, n, 3)
    return ResidualBasis(info, B, fields, solve, encode_basis(B, order), estimate)


def _projection(fields: np.ndarray) -> np.ndarray:
    """(3n,m) least-squares projection onto the rows of `fields` (m,3n): F^T (F F^T)^-1."""
    return np.linalg.solve(fields @ fields.T, fields).T


def train_basis(P, bounds: list, s, box, sk, rest, V: np.ndarray, k_total: int,
                report) -> tuple[ResidualBasis | None, dict]:
    """Fit the residual basis on the training segments of P (an array or a FrameSource).

    Returns (the basis or None, {first frame: `coded_segment` result} of the segments coded, their
    poses and residuals for the stream stage to reuse; at most the training budget)."""
    from skingim.codec.stages.stream import coded_segment, pose_coding

    chosen = training_segments(bounds, len(V))
    coding = pose_coding(s, sk, V, rest)
    cache, res = {}, []
    for i, (a, b) in enumerate(chosen):
        cache[a] = coded_segment(sk, rest, a, np.asarray(P[a:b], dtype=np.float64), coding)
        seg = cache[a][2]
        res.extend(seg.residual(j) for j in range(b - a))
        report(i + 1, len(chosen), "residual basis")
    basis = fit_basis(np.stack(res), rest.order, box.tau, box.diag, k_total, s.basis_components)
    return basis, cache
