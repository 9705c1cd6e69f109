"""Shared pieces of the scene readers (Alembic, USD, FBX): polygon triangulation, frame times from
time samples, linear resampling, and the merge of several meshes into one animation.

Frame-time rule (every time-sampled reader): without a requested rate the frames are the file's
own time samples, which must be evenly spaced (relative tolerance `UNIFORM_RTOL`); samples that are
not, and any requested rate, give frames at t0 + k / fps over the samples' span [t0, t1], each
value interpolated linearly in time between the two samples around it (clamped at the ends).
"""

from __future__ import annotations

import numpy as np

from skingim.errors import FormatError, SkingimError

__all__ = ["UNIFORM_RTOL", "fan_triangles", "frame_times", "interpolate", "merged_animation", "nice_rate"]

UNIFORM_RTOL = 1e-4  # time steps within this fraction of the mean step count as evenly spaced


def fan_triangles(counts: np.ndarray, indices: np.ndarray, where: str, n_vertices: int,
                  reverse: bool = False) -> np.ndarray:
    """Triangles of polygons given as per-face vertex counts and a flat index list.

    Each polygon (v0, v1, ..., v_{c-1}) becomes the fan (v0, v_a, v_{a+1}); `reverse` turns a
    clockwise polygon (Alembic's convention) into (v0, v_{c-1}, ..., v1) first, so the fan keeps
    the diagonals from v0 and only the winding changes. Polygons of fewer than 3 vertices are dropped.

    Parameters
    ----------
    counts : (f,) int vertices per polygon
    indices : (sum(counts),) int vertex indices
    where : file (and mesh) for the messages
    n_vertices : vertex count the indices must stay below

    Returns
    -------
    F : (m,3) int64
    """
    counts = np.asarray(counts, dtype=np.int64).ravel()
    indices = np.asarray(indices, dtype=np.int64).ravel()
    if counts.size and counts.min() < 0:
        raise FormatError(f"{where}: negative polygon vertex count")
    if int(counts.sum()) != len(indices):
        raise FormatError(f"{where}: polygons list {int(counts.sum())} vertex indices, the mesh has "
                          f"{len(indices)}")
    if len(indices) and (indices.min() < 0 or indices.max() >= n_vertices):
        bad = int(indices[(indices < 0) | (indices >= n_vertices)][0])
        raise FormatError(f"{where}: polygon vertex index {bad} out of range 0..{n_vertices - 1}")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]) if counts.size else counts
    keep = counts >= 3
    counts, starts = counts[keep], starts[keep]
    ntri = counts - 2
    face = np.repeat(np.arange(len(counts)), ntri)  # the polygon of every triangle
    a = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1  # 1..c-2 in each polygon
    c = counts[face]
    if reverse:  # corner r of the reversed polygon is corner (c - r) % c of the stored one
        pos = np.stack([np.zeros_like(a), c - a, c - a - 1], axis=1)
    else:
        pos = np.stack([np.zeros_like(a), a, a + 1], axis=1)
    return indices[starts[face][:, None] + pos]


def frame_times(sample_times: list[np.ndarray], fps: float | None, where: str) -> tuple[np.ndarray, bool]:
    """The frame times of an animation whose parts are sampled at `sample_times` (see the module rule).

    Parameters
    ----------
    sample_times : per animated part, its increasing sample times (parts with one sample are static)
    fps : requested rate, or None for the file's own samples
    where : file name for the messages

    Returns
    -------
    times : (k,) float64 frame times
    resampled : whether the times differ from the file's samples (values must be interpolated)
    """
    animated = [np.asarray(t, dtype=np.float64) for t in sample_times if len(t) > 1]
    if not animated:
        t0 = min((float(t[0]) for t in sample_times if len(t)), default=0.0)
        return np.array([t0]), False
    allt = np.unique(np.concatenate(animated))
    if fps is None:
        steps = np.diff(allt)
        mean = (allt[-1] - allt[0]) / (len(allt) - 1)
        if mean > 0 and np.abs(steps - mean).max() <= UNIFORM_RTOL * mean:
            return allt, False
        k = int(np.argmax(np.abs(steps - mean)))
        raise SkingimError(f"{where}: time samples are not evenly spaced (sample {k + 1} at "
                           f"{allt[k + 1]:.6g} after {allt[k]:.6g}, mean step {mean:.6g}); "
                           "give --fps to resample them (linear in time)")
    t0, t1 = float(allt[0]), float(allt[-1])
    k = int(np.floor((t1 - t0) * fps + 1e-6)) + 1
    times = t0 + np.arange(k) / fps
    same = len(times) == len(allt) and np.allclose(times, allt, rtol=0, atol=1e-9 * max(1.0, abs(t1)))
    return (allt, False) if same else (times, True)


def nice_rate(rate: float, digits: int = 9) -> float:
    """A rate computed from sample times, rounded to `digits` significant digits (24.000000000000004
    -> 24; 6 digits for times stored as float32)."""
    return float(f"{float(rate):.{digits}g}")


def interpolate(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Values sampled at `times`, linearly interpolated at the times `t` (clamped to the ends).

    Parameters
    ----------
    times : (s,) increasing sample times
    values : (s, ...) samples
    t : (k,) query times

    Returns
    -------
    (k, ...) float64
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if len(times) == 1:
        return np.repeat(values[:1], len(t), axis=0)
    tc = np.clip(np.asarray(t, dtype=np.float64), times[0], times[-1])
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, len(times) - 2)
    dt = times[i + 1] - times[i]
    u = np.where(dt > 0, (tc - times[i]) / np.where(dt > 0, dt, 1.0), 0.0)
    u = u.reshape((-1,) + (1,) * (values.ndim - 1))
    return (1 - u) * values[i] + u * values[i + 1]


def merged_animation(parts: list[dict], fps: float, where: str):
    """One Animation from several meshes sampled at the same frames: vertices concatenated in order,
    faces offset, then `skingim.io.validate_frames`.

    Parameters
    ----------
    parts : per mesh {"name": str, "P": (k,n,3) or list of k (n_k,3), "F": (m,3) or list of k (m_k,3)}
        (lists when the topology may change between samples: validation then names the frame)
    fps : frame rate of the result
    where : file name for the messages
    """
    from skingim.io import validate_frames

    if not parts:
        raise SkingimError(f"{where}: no polygon mesh with faces in this file")
    k = len(parts[0]["P"])
    Ps, Fs = [], []
    same_faces = all(not isinstance(p["F"], list) for p in parts)
    F_static = None
    for f in range(k):
        offset, Vs, Ts = 0, [], []
        for p in parts:
            V = np.asarray(p["P"][f], dtype=np.float64)
            Fm = p["F"][f] if isinstance(p["F"], list) else p["F"]
            Vs.append(V)
            Ts.append(np.asarray(Fm, dtype=np.int64) + offset)
            offset += len(V)
        Ps.append(np.concatenate(Vs) if len(Vs) > 1 else Vs[0])
        if same_faces:
            if F_static is None:
                F_static = np.concatenate(Ts)
            Fs.append(F_static)
        else:
            Fs.append(np.concatenate(Ts))
    anim = validate_frames(Ps, Fs, [where] * k, stacked=True)
    anim.fps = float(fps)
    return anim
