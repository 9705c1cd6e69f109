"""Error and rate metrics for mesh animation compression.

Every function states its source and its exact formula. Units: errors are percentages of a bounding-box
diagonal unless stated, rates are bits per vertex per frame (bpvf) over the ORIGINAL vertex count.

Notation: an animation is ``P`` (k,n,3) (k frames, n vertices, i vertex, k frame); the matrix ``A`` of
Karni & Gotsman is the same numbers arranged as (3n, k), so Frobenius norms of ``A`` equal
``sqrt(sum(P**2))``.

Definitions
-----------
hausdorff (one frame)
    Symmetric Hausdorff distance measured with MeshLab's sampling filter (Cignoni, Rocchini, Scopigno:
    "Metro: measuring error on simplified surfaces", 1998; pymeshlab ``get_hausdorff_distance``, or
    the same vcglib code in the skingim MeshLab plugin: ``use_vcg_sampler``).
    Samples are taken on the vertices, edges and faces of the sampled mesh and their distance to the
    closest point of the other surface is measured, once reference -> test and once test -> reference.
    With ``d_r`` the distances of the ``N_r`` samples taken on the reference and ``d_t`` those of the
    ``N_t`` samples taken on the test mesh::

        max  = max(max(d_r), max(d_t))
        mean = (N_r * mean(d_r) + N_t * mean(d_t)) / (N_r + N_t)
        rms  = sqrt((N_r * rms(d_r)**2 + N_t * rms(d_t)**2) / (N_r + N_t))

    i.e. mean and RMS are those of the pooled sample set of both directions. Each is reported as
    ``100 * value / diag`` where ``diag`` is the bounding-box diagonal of the REFERENCE mesh (or a
    given ``diag``). ``maxdist`` is set to 4 diagonals so that no sample is discarded.
hausdorff_animation
    Per frame k, ``hausdorff(P_ref[k], F_ref, P_test[k], F_test, diag=diag_k)`` with ``diag_k`` the
    bounding-box diagonal of reference frame k (unless one ``diag`` is given for all frames), and
    the averages over frames of the per-frame mean, max and RMS ("average of mean", "average of
    max", as in Payan & Antonini 2008 and the skingim paper's Table 1).
kg_error
    Karni & Gotsman, "Compression of soft-body animation sequences", Computers & Graphics 28(1),
    2004: ``100 * ||A - A'||_F / ||A - E(A)||_F`` where E(A) replaces every vertex of frame k by the
    centroid of the vertices of frame k.
sma_distortion
    The "percent distortion" of James & Twigg, "Skinning mesh animations", SIGGRAPH 2005, which they
    take from Karni & Gotsman: ``100 * ||A - A'||_F / ||A - Abar||_F``. The symbol ``Abar`` has been
    read two ways; the default ``mean="frame"`` follows the reading agreed in the dynamic-mesh
    compression community (the reference C# code of http://meshcompression.org "A note on
    computation of KG error": every vertex of frame k replaced by the centroid of frame k), so the
    default equals ``kg_error``. ``mean="temporal"`` replaces vertex i by its position averaged over
    all frames (the "mean shape" reading); it normalizes by the motion only and is several times
    larger on articulated data (Draco q8 on horse_gallop: 0.58 frame, 2.57 temporal). Tables must
    say which one they report.
hausdorff_distortion
    The skingim paper's Table 2 variant of ``sma_distortion`` for output of another connectivity:
    the vertex-wise error norm is replaced by per-frame symmetric Hausdorff RMS distances scaled to
    the vertex count, keeping the same denominator::

        100 * sqrt(sum_k n * rms_k**2) / ||A - Abar||_F

    where ``rms_k`` is the pooled two-way RMS distance of frame k (absolute units), so that
    ``n * rms_k**2`` stands for the sum of squared vertex errors of frame k. Closest-point distances
    do not see tangential error, so on same-connectivity output this is below ``sma_distortion``
    (Draco q8 on horse_gallop, all 48 frames: 0.24 against 0.58; evaluation/bench_draco.py).
max_vertex_error_pct, mean_vertex_error_pct, rmse_pct
    Corresponding-vertex errors (same connectivity): ``100 * max_{k,i} |p_ki - p'_ki| / diag``,
    the same with the mean, and ``100 * sqrt(mean_{k,i} |p_ki - p'_ki|**2) / diag`` (the Dem Bones
    RMSE, in percent); ``diag`` = bounding-box diagonal of the whole reference animation (all
    frames), or of each reference frame with ``per_frame=True``, unless given.
bpvf, ply_frame_bytes, compression_ratio, stream_kBps
    ``8 * total_bytes / (n_vertices * n_frames)``; the exact byte size of one binary little-endian
    PLY frame (float32 x, y, z; uchar count and 3 int32 per triangle; the minimal header written by
    ``ply_frame_header``); ``original_bytes / compressed_bytes``; ``bytes_per_frame * fps / 1000``.
"""

from __future__ import annotations

import numpy as np

from skingim.progress import Progress

__all__ = [
    "HausdorffEvaluator",
    "bbox_diagonal",
    "bpvf",
    "compression_ratio",
    "default_hausdorff_samples",
    "hausdorff",
    "hausdorff_animation",
    "hausdorff_distortion",
    "kg_error",
    "max_vertex_error_pct",
    "mean_vertex_error_pct",
    "ply_frame_bytes",
    "ply_frame_header",
    "rmse_pct",
    "sma_distortion",
    "stream_kBps",
    "use_vcg_sampler",
    "vcg_sampler_in_use",
]


def bbox_diagonal(V: np.ndarray) -> float:
    """Length of the axis-aligned bounding-box diagonal of points ``V`` (..., 3) (all leading axes pooled)."""
    X = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(X.max(axis=0) - X.min(axis=0)))


def default_hausdorff_samples(n_vertices: int, n_faces: int) -> int:
    """Default MeshLab ``samplenum``: ``max(2 * n_faces, n_vertices, 30000)``.

    MeshLab draws ``samplenum`` face samples and ``samplenum`` edge samples, and at most ``samplenum``
    vertex samples, so ``samplenum >= n_vertices`` keeps every vertex in the sample set. Measured on
    horse_gallop (8431 v, 16843 f) against an 8-bit quantized frame: the pooled mean with this
    default (33686) is within 1 % of the value at 10^6 samples and the max is identical, at about
    0.2 s per symmetric call on an idle 2-core machine (10^6 samples: 4 s). MeshLab's face and edge
    samples are random: repeated calls differ by about 0.1 % in the mean.
    """
    return int(max(2 * int(n_faces), int(n_vertices), 30000))


def _check_mesh(V, F, name: str) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise ValueError(f"{name}: vertices must be (n,3) with n > 0, got shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise ValueError(f"{name}: faces must be (m,3) with m > 0, got shape {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        raise ValueError(f"{name}: faces must be integers, got {F.dtype}")
    if F.min() < 0 or F.max() >= len(V):
        raise ValueError(f"{name}: face indices must lie in [0, {len(V)}), got [{F.min()}, {F.max()}]")
    if not np.isfinite(V).all():
        raise ValueError(f"{name}: vertices contain NaN or inf")
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int32)


# The vcglib sampler of a loaded skingim MeshLab plugin (see use_vcg_sampler), or None.
_VCG_SAMPLER = None
_VCG_SAMPLE_ALL = 1 | 2 | 4  # vertices, edges, faces (skingim_vcg_hausdorff's flags)


def use_vcg_sampler(sampler) -> None:
    """Measure Hausdorff distances with the vcglib of a skingim MeshLab plugin instead of pymeshlab.

    A MeshLab process cannot import pymeshlab (its module needs pymeshlab's own Qt build, and the
    process already runs the system's Qt), so the plugin, when it runs a filter in MeshLab, hands
    over its ``skingim_vcg_hausdorff``: the host's vcglib running the code of MeshLab's "Hausdorff
    Distance" filter (the one pymeshlab's ``get_hausdorff_distance`` runs), at the host's precision.
    Every ``HausdorffEvaluator`` created afterwards without an explicit backend uses it.

    Parameters
    ----------
    sampler : the address (int) of ``skingim_vcg_hausdorff`` in the process, a path of a plugin file
        (``libfilter_skingim_{float,double}.so``; loaded with ctypes, its libmeshlab-common must
        be loaded or findable), or None to go back to pymeshlab.
    """
    global _VCG_SAMPLER
    import ctypes

    proto = ctypes.CFUNCTYPE(
        ctypes.c_int,
        ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64,
        ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64,
        ctypes.c_int64, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int64)
    if sampler is None or (isinstance(sampler, int) and sampler == 0):
        _VCG_SAMPLER = None
    elif isinstance(sampler, int):
        _VCG_SAMPLER = proto(sampler)
    else:
        lib = ctypes.CDLL(str(sampler))
        _VCG_SAMPLER = proto(ctypes.cast(lib.skingim_vcg_hausdorff, ctypes.c_void_p).value)
        _VCG_SAMPLER._lib = lib  # keep the library loaded


def vcg_sampler_in_use() -> bool:
    """Whether new ``HausdorffEvaluator``s measure with a plugin's vcglib (``use_vcg_sampler``)."""
    return _VCG_SAMPLER is not None


def _vcg_one_way(fn, Vs, Fs, Vt, Ft, samplenum: int, maxdist: float) -> dict:
    import ctypes

    out = np.zeros(5, dtype=np.float64)
    err = ctypes.create_string_buffer(512)
    rc = fn(Vs.ctypes.data, len(Vs), Fs.ctypes.data, len(Fs), Vt.ctypes.data, len(Vt), Ft.ctypes.data,
            len(Ft), int(samplenum), float(maxdist), _VCG_SAMPLE_ALL, out.ctypes.data, err, len(err))
    if rc != 0:
        msg = err.value.decode(errors="replace")
        raise ValueError(f"hausdorff: the MeshLab plugin's sampler failed: {msg}")
    return {"n_samples": int(out[0]), "min": out[1], "max": out[2], "mean": out[3], "RMS": out[4]}


class HausdorffEvaluator:
    """Symmetric Hausdorff distances against one reference mesh, with MeshLab's sampling.

    Backends: ``"pymeshlab"`` (one MeshSet reused across calls, the reference added once per
    ``set_reference``) or ``"vcg"`` (the sampler of a skingim MeshLab plugin, see
    ``use_vcg_sampler``; what the filters use inside MeshLab). Both run the same vcglib code; the
    face and edge samples are random, so the two agree to the sampling noise, not to the bit.

    Parameters
    ----------
    samples : MeshLab ``samplenum`` per direction, or None for ``default_hausdorff_samples`` of the
        sampled mesh.
    backend : ``"pymeshlab"``, ``"vcg"`` or None: ``"vcg"`` when ``use_vcg_sampler`` has been
        given a sampler, else ``"pymeshlab"``.

    Examples
    --------
    >>> ev = HausdorffEvaluator()
    >>> ev.set_reference(V, F)
    >>> ev.compare(V2, F2)["max_pct"]
    """

    def __init__(self, samples: int | None = None, backend: str | None = None):
        if backend is None:
            backend = "vcg" if _VCG_SAMPLER is not None else "pymeshlab"
        self.backend = backend
        self.samples = samples
        self._ref: tuple[np.ndarray, np.ndarray] | None = None
        self._ref_diag = 0.0
        if backend == "vcg":
            if _VCG_SAMPLER is None:
                raise ValueError("HausdorffEvaluator: backend 'vcg' needs use_vcg_sampler(...) first")
            self._vcg = _VCG_SAMPLER
        elif backend == "pymeshlab":
            import pymeshlab

            self._ml = pymeshlab
            self.ms = pymeshlab.MeshSet()
            self._ref_id: int | None = None
            self._test_id: int | None = None
        else:
            raise ValueError(f"HausdorffEvaluator: backend must be 'pymeshlab' or 'vcg', got {backend!r}")

    def _add(self, V: np.ndarray, F: np.ndarray) -> int:
        self.ms.add_mesh(self._ml.Mesh(vertex_matrix=V, face_matrix=F))
        return self.ms.current_mesh_id()

    def _drop(self, mesh_id: int | None) -> None:
        if mesh_id is not None and self.ms.mesh_id_exists(mesh_id):
            self.ms.set_current_mesh(mesh_id)
            self.ms.delete_current_mesh()

    def set_reference(self, V_ref: np.ndarray, F_ref: np.ndarray) -> None:
        """Add the reference mesh ``V_ref`` (n,3), ``F_ref`` (m,3), replacing the previous one."""
        V, F = _check_mesh(V_ref, F_ref, "reference")
        self._ref = (V, F)
        self._ref_diag = bbox_diagonal(V)
        if self.backend == "pymeshlab":
            self._drop(self._ref_id)
            self._ref_id = self._add(V, F)

    def _samples_for(self, V: np.ndarray, F: np.ndarray) -> int:
        return int(self.samples if self.samples is not None else default_hausdorff_samples(len(V), len(F)))

    def _pml_one_way(self, sampled: int, target: int, s: int, maxdist: float) -> dict:
        return self.ms.get_hausdorff_distance(
            sampledmesh=sampled,
            targetmesh=target,
            savesample=False,
            samplevert=True,
            sampleedge=True,
            samplefauxedge=False,
            sampleface=True,
            samplenum=s,
            maxdist=self._ml.PureValue(maxdist),
        )

    def _both_ways(self, V: np.ndarray, F: np.ndarray, maxdist: float) -> tuple[dict, dict]:
        Vr, Fr = self._ref
        s_ref, s_test = self._samples_for(Vr, Fr), self._samples_for(V, F)
        if self.backend == "vcg":
            return (_vcg_one_way(self._vcg, Vr, Fr, V, F, s_ref, maxdist),
                    _vcg_one_way(self._vcg, V, F, Vr, Fr, s_test, maxdist))
        self._drop(self._test_id)
        self._test_id = self._add(V, F)
        return (self._pml_one_way(self._ref_id, self._test_id, s_ref, maxdist),
                self._pml_one_way(self._test_id, self._ref_id, s_test, maxdist))

    def compare(self, V_test: np.ndarray, F_test: np.ndarray, *, diag: float | None = None) -> dict:
        """Symmetric Hausdorff distance between the reference and ``V_test`` (n',3), ``F_test`` (m',3).

        Returns
        -------
        dict with ``mean_pct``, ``max_pct``, ``rms_pct`` (pooled two-way, percent of ``diag``),
        ``max_ref_to_test_pct``, ``max_test_to_ref_pct``, ``mean_ref_to_test_pct``,
        ``mean_test_to_ref_pct``, ``mean``, ``max``, ``rms`` (absolute units), ``n_samples`` (both
        directions) and ``diag`` (the normalization used: the reference's bbox diagonal unless given).
        """
        if self._ref is None:
            raise ValueError("HausdorffEvaluator.compare: call set_reference first")
        V, F = _check_mesh(V_test, F_test, "test")
        diag = self._ref_diag if diag is None else float(diag)
        if not diag > 0:
            raise ValueError(f"hausdorff: the diagonal must be positive, got {diag}")
        # No sample may be dropped: any distance between the two meshes is below the diagonal of
        # their joint bbox, which is below diag_ref + diag_test + the distance of their centres.
        maxdist = 4.0 * max(bbox_diagonal(np.vstack([V, self._ref[0]])), diag)
        a, b = self._both_ways(V, F, maxdist)
        na, nb = int(a["n_samples"]), int(b["n_samples"])
        mean = (na * a["mean"] + nb * b["mean"]) / (na + nb)
        rms = float(np.sqrt((na * a["RMS"] ** 2 + nb * b["RMS"] ** 2) / (na + nb)))
        mx = max(a["max"], b["max"])
        pct = 100.0 / diag
        return {
            "mean_pct": mean * pct,
            "max_pct": mx * pct,
            "rms_pct": rms * pct,
            "max_ref_to_test_pct": a["max"] * pct,
            "max_test_to_ref_pct": b["max"] * pct,
            "mean_ref_to_test_pct": a["mean"] * pct,
            "mean_test_to_ref_pct": b["mean"] * pct,
            "mean": float(mean),
            "max": float(mx),
            "rms": rms,
            "n_samples": na + nb,
            "diag": diag,
        }


def hausdorff(
    V_ref: np.ndarray,
    F_ref: np.ndarray,
    V_test: np.ndarray,
    F_test: np.ndarray,
    *,
    samples: int | None = None,
    diag: float | None = None,
    evaluator: HausdorffEvaluator | None = None,
) -> dict:
    """Symmetric Hausdorff distance of one frame, in percent of the reference's bbox diagonal.

    Parameters
    ----------
    V_ref : (n,3) float reference vertices; F_ref : (m,3) int reference triangles
    V_test : (n',3) float test vertices; F_test : (m',3) int test triangles (any connectivity)
    samples : MeshLab ``samplenum`` per direction (default ``default_hausdorff_samples``)
    diag : normalization length (default: bbox diagonal of ``V_ref``)
    evaluator : a ``HausdorffEvaluator`` to reuse (its ``samples`` is then used)

    Returns
    -------
    dict, see ``HausdorffEvaluator.compare`` (formulas in the module docstring).
    """
    ev = evaluator if evaluator is not None else HausdorffEvaluator(samples)
    ev.set_reference(V_ref, F_ref)
    return ev.compare(V_test, F_test, diag=diag)


def hausdorff_animation(
    P_ref: np.ndarray,
    F_ref: np.ndarray,
    P_test: np.ndarray,
    F_test: np.ndarray,
    progress: Progress | None = None,
    *,
    samples: int | None = None,
    diag: float | None = None,
) -> dict:
    """Per-frame symmetric Hausdorff distances of an animation and their averages over frames.

    Parameters
    ----------
    P_ref : (k,n,3) reference frames; F_ref : (m,3) reference triangles
    P_test : (k,n',3) test frames; F_test : (m',3) test triangles
    progress : callback ``progress(done, total, message)``
    samples : MeshLab ``samplenum`` per direction (default per ``default_hausdorff_samples``)
    diag : one normalization for all frames; default: each reference frame's own bbox diagonal

    Returns
    -------
    dict with lists ``mean_pct``, ``max_pct``, ``rms_pct``, ``rms`` (absolute) of length k, and
    ``avg_mean_pct``, ``avg_max_pct``, ``avg_rms_pct`` (averages over frames), ``max_max_pct``.
    """
    P_ref = np.asarray(P_ref)
    P_test = np.asarray(P_test)
    if P_ref.ndim != 3 or P_test.ndim != 3 or len(P_ref) != len(P_test):
        raise ValueError(
            f"hausdorff_animation: frames must be (k,n,3) with equal k, got {P_ref.shape} and {P_test.shape}"
        )
    k = len(P_ref)
    ev = HausdorffEvaluator(samples)
    rows = []
    for f in range(k):
        ev.set_reference(P_ref[f], F_ref)
        rows.append(ev.compare(P_test[f], F_test, diag=diag))
        if progress is not None:
            progress(f + 1, k, "hausdorff")
    out = {key: [r[key] for r in rows] for key in ("mean_pct", "max_pct", "rms_pct", "rms", "diag")}
    out["avg_mean_pct"] = float(np.mean(out["mean_pct"]))
    out["avg_max_pct"] = float(np.mean(out["max_pct"]))
    out["avg_rms_pct"] = float(np.mean(out["rms_pct"]))
    out["max_max_pct"] = float(np.max(out["max_pct"]))
    return out


def _check_frames(P_ref, P_test) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(P_ref, dtype=np.float64)
    B = np.asarray(P_test, dtype=np.float64)
    if A.ndim == 2:
        A, B = A[None], B[None]
    if A.shape != B.shape or A.ndim != 3 or A.shape[-1] != 3:
        raise ValueError(f"frames must both be (k,n,3) of the same shape, got {A.shape} and {B.shape}")
    return A, B


def kg_error(P_ref: np.ndarray, P_test: np.ndarray) -> float:
    """Karni-Gotsman error ``100 * ||A - A'||_F / ||A - E(A)||_F``, E(A) = per-frame vertex centroid.

    Parameters
    ----------
    P_ref, P_test : (k,n,3) corresponding vertex positions
    """
    A, B = _check_frames(P_ref, P_test)
    return float(100.0 * np.linalg.norm(A - B) / _spread_norm(A, "frame"))


def _spread_norm(A: np.ndarray, mean: str) -> float:
    if mean == "frame":
        return float(np.linalg.norm(A - A.mean(axis=1, keepdims=True)))
    if mean == "temporal":
        return float(np.linalg.norm(A - A.mean(axis=0, keepdims=True)))
    raise ValueError(f"mean must be 'frame' or 'temporal', got {mean!r}")


def sma_distortion(P_ref: np.ndarray, P_test: np.ndarray, mean: str = "frame") -> float:
    """James-Twigg percent distortion ``100 * ||A - A'||_F / ||A - Abar||_F``.

    Parameters
    ----------
    P_ref, P_test : (k,n,3) corresponding vertex positions
    mean : ``"frame"`` (Abar = per-frame vertex centroid; equals ``kg_error``) or ``"temporal"``
        (Abar = each vertex's mean position over frames; needs a moving reference)
    """
    A, B = _check_frames(P_ref, P_test)
    den = _spread_norm(A, mean)
    if not den > 0:
        raise ValueError(f"sma_distortion: ||A - Abar|| = 0 for mean={mean!r}")
    return float(100.0 * np.linalg.norm(A - B) / den)


def hausdorff_distortion(P_ref: np.ndarray, rms_per_frame, mean: str = "frame") -> float:
    """Table 2 variant: ``100 * sqrt(sum_k n * rms_k**2) / ||A - Abar||_F``.

    Parameters
    ----------
    P_ref : (k,n,3) reference frames (gives n and the denominator of ``sma_distortion``)
    rms_per_frame : (k,) pooled two-way Hausdorff RMS distance of every frame in ABSOLUTE units
        (``hausdorff_animation(...)["rms"]``)
    mean : the ``Abar`` of ``sma_distortion``
    """
    A = np.asarray(P_ref, dtype=np.float64)
    rms = np.asarray(rms_per_frame, dtype=np.float64)
    if A.ndim != 3 or rms.shape != (len(A),):
        raise ValueError(
            f"hausdorff_distortion: need (k,n,3) frames and k RMS values, got {A.shape}, {rms.shape}"
        )
    den = _spread_norm(A, mean)
    if not den > 0:
        raise ValueError(f"hausdorff_distortion: ||A - Abar|| = 0 for mean={mean!r}")
    return float(100.0 * np.sqrt(A.shape[1] * np.sum(rms**2)) / den)


def _vertex_errors_pct(P_ref, P_test, diag, per_frame: bool) -> np.ndarray:
    A, B = _check_frames(P_ref, P_test)
    e = np.sqrt(np.sum((A - B) ** 2, axis=-1))
    if diag is not None:
        d = np.full((len(A), 1), float(diag))
    elif per_frame:
        d = np.linalg.norm(A.max(axis=1) - A.min(axis=1), axis=-1)[:, None]
    else:
        d = np.full((len(A), 1), bbox_diagonal(A))
    return 100.0 * e / d


def max_vertex_error_pct(
    P_ref: np.ndarray, P_test: np.ndarray, diag: float | None = None, *, per_frame: bool = False
) -> float:
    """``100 * max_{k,i} |p_ki - p'_ki| / diag``.

    ``diag`` defaults to the bbox diagonal of all of ``P_ref``; with ``per_frame=True`` each frame's
    errors are divided by that frame's own diagonal (the convention of /work/shared/ANCHORS.md).
    """
    return float(_vertex_errors_pct(P_ref, P_test, diag, per_frame).max())


def mean_vertex_error_pct(
    P_ref: np.ndarray, P_test: np.ndarray, diag: float | None = None, *, per_frame: bool = False
) -> float:
    """``100 * mean_{k,i} |p_ki - p'_ki| / diag`` (``diag`` as in ``max_vertex_error_pct``)."""
    return float(_vertex_errors_pct(P_ref, P_test, diag, per_frame).mean())


def rmse_pct(
    P_ref: np.ndarray, P_test: np.ndarray, diag: float | None = None, *, per_frame: bool = False
) -> float:
    """``100 * sqrt(mean_{k,i} |p_ki - p'_ki|**2) / diag`` (Dem Bones RMSE in percent of ``diag``)."""
    return float(np.sqrt(np.mean(_vertex_errors_pct(P_ref, P_test, diag, per_frame) ** 2)))


def bpvf(total_bytes: float, n_vertices: int, n_frames: int) -> float:
    """Bits per vertex per frame: ``8 * total_bytes / (n_vertices * n_frames)``."""
    if n_vertices <= 0 or n_frames <= 0:
        raise ValueError(f"bpvf: need positive counts, got n_vertices={n_vertices}, n_frames={n_frames}")
    return 8.0 * float(total_bytes) / (int(n_vertices) * int(n_frames))


def ply_frame_header(n: int, m: int) -> bytes:
    """The minimal binary little-endian PLY header for n float32 vertices and m triangles."""
    return (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {int(n)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {int(m)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")


def ply_frame_bytes(n: int, m: int) -> int:
    """Exact size in bytes of one binary PLY frame: header + 12 n + 13 m.

    12 bytes per vertex (3 float32), 13 per triangle (uchar 3 + 3 int32); header from
    ``ply_frame_header``. The paper's "340 kB" snake frame (9179 v, ~18.4k triangles) fits.
    """
    return len(ply_frame_header(n, m)) + 12 * int(n) + 13 * int(m)


def compression_ratio(original_bytes: float, compressed_bytes: float) -> float:
    """``original_bytes / compressed_bytes`` (e.g. ``ply_frame_bytes`` over bytes per streamed frame)."""
    if not compressed_bytes > 0:
        raise ValueError(f"compression_ratio: compressed size must be positive, got {compressed_bytes}")
    return float(original_bytes) / float(compressed_bytes)


def stream_kBps(bytes_per_frame: float, fps: float) -> float:
    """Stream rate in kilobytes (1000 bytes) per second: ``bytes_per_frame * fps / 1000``."""
    return float(bytes_per_frame) * float(fps) / 1000.0
