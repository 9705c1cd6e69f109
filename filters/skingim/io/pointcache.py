"""Point caches: `.pc2` (3ds Max / Blender Point Cache 2) and `.mdd` (LightWave Motion Designer),
read with numpy, plus the mesh that gives their faces.

The formats (no library reads them; both are a small header and raw float32 positions):

* PC2, little-endian: char[12] "POINTCACHE2\\0", int32 version (1), int32 points, float32 start
  frame, float32 sample rate (frames between samples), int32 samples; then samples x points x 3
  float32. It stores no frame rate: the samples play at `fps`, default 30 / (frames per sample).
* MDD, big-endian: int32 frames, int32 points, float32 times[frames] (seconds), then frames x
  points x 3 float32. Blender's exporter writes one block more than the header's frames, a
  copy of the mesh before the first frame: that block is skipped (a warning says so). The times
  give the rate; times that are not evenly spaced are resampled at `fps` (linear in time, the rule
  of `skingim.io.scene`).

The faces come from a mesh file with the same vertices in the same order: `mesh`, or else the mesh
of the same stem beside the cache (x.pc2 -> x.obj, x.ply, x.off, x.stl). Its vertices become the
animation's rest pose (`Animation.rest`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skingim.animation import Animation
from skingim.errors import FormatError, SkingimError
from skingim.io.scene import frame_times, interpolate, nice_rate

__all__ = ["load_point_cache", "read_pc2", "read_mdd"]

PC2_MAGIC = b"POINTCACHE2\0"
_MAX_POINTS = 1 << 28


def _read(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise SkingimError(f"{path}: cannot read ({exc.strerror})") from None
    if not data:
        raise FormatError(f"{path}: empty file")
    return data


def read_pc2(path) -> tuple[np.ndarray, float, float]:
    """Positions of a PC2 file.

    Returns
    -------
    P : (k,n,3) float64
    start : start frame
    step : frames between samples (the header's "sample rate")
    """
    path = Path(path)
    data = _read(path)
    if len(data) < 32 or not data.startswith(PC2_MAGIC):
        raise FormatError(f"{path}: not a PC2 point cache (no POINTCACHE2 header)")
    version, n = np.frombuffer(data, "<i4", 2, 12)
    start, step = np.frombuffer(data, "<f4", 2, 20)
    k = int(np.frombuffer(data, "<i4", 1, 28)[0])
    if version != 1:
        raise FormatError(f"{path}: PC2 version {int(version)} (only 1 is defined)")
    if not 0 < n < _MAX_POINTS or not 0 < k < _MAX_POINTS:
        raise FormatError(f"{path}: PC2 header declares {int(n)} points and {k} samples")
    if not (np.isfinite(step) and step > 0):
        raise FormatError(f"{path}: PC2 sample rate {float(step):g} is not a positive number of frames")
    need = 32 + k * int(n) * 12
    if len(data) < need:
        raise FormatError(f"{path}: truncated PC2: {len(data)} bytes, the header's {k} samples of {int(n)} "
                          f"points need {need}")
    P = np.frombuffer(data, "<f4", k * int(n) * 3, 32).reshape(k, int(n), 3).astype(np.float64)
    return P, float(start), float(step)


def read_mdd(path) -> tuple[np.ndarray, np.ndarray, bool]:
    """Positions and times of an MDD file.

    Returns
    -------
    P : (k,n,3) float64
    times : (k,) float64 seconds
    extra : the file held one more block than frames (Blender's leading copy), skipped
    """
    path = Path(path)
    data = _read(path)
    if len(data) < 8:
        raise FormatError(f"{path}: not an MDD point cache (shorter than its header)")
    k, n = (int(x) for x in np.frombuffer(data, ">i4", 2, 0))
    if not 0 < n < _MAX_POINTS or not 0 < k < _MAX_POINTS:
        raise FormatError(f"{path}: not an MDD point cache (header declares {k} frames of {n} points)")
    body = len(data) - 8 - 4 * k
    block = 12 * n
    if body < k * block:
        raise FormatError(f"{path}: truncated MDD: {len(data)} bytes, the header's {k} frames of {n} points "
                          f"need {8 + 4 * k + k * block}")
    extra = body >= (k + 1) * block
    times = np.frombuffer(data, ">f4", k, 8).astype(np.float64)
    first = 8 + 4 * k + (block if extra else 0)
    P = np.frombuffer(data, ">f4", k * n * 3, first).reshape(k, n, 3).astype(np.float64)
    if not np.all(np.isfinite(times)):
        raise FormatError(f"{path}: MDD frame time {int(np.argmin(np.isfinite(times)))} is not a number")
    if k > 1 and np.any(np.diff(times) <= 0):
        f = int(np.argmax(np.diff(times) <= 0))
        raise FormatError(f"{path}: MDD frame times are not increasing (frame {f + 1} at {times[f + 1]:g} s "
                          f"after {times[f]:g} s)")
    return P, times, bool(extra)


def _rest_mesh(path: Path, mesh) -> Path:
    if mesh is not None:
        mesh = Path(mesh)
        if not mesh.is_file():
            raise SkingimError(f"{mesh}: no such mesh file (--mesh)")
        return mesh
    from skingim.io import MESH_SUFFIXES

    for suffix in MESH_SUFFIXES:
        for cand in (path.with_suffix(suffix), path.with_suffix(suffix.upper())):
            if cand.is_file():
                return cand
    raise SkingimError(f"{path}: a point cache has no faces: give its mesh with --mesh (or put "
                       f"{path.stem}.obj / .ply beside it)")


def load_point_cache(path, mesh=None, fps: float | None = None) -> Animation:
    """Read a `.pc2` or `.mdd` point cache with the faces of its mesh (see the module docstring).

    Parameters
    ----------
    path : .pc2 or .mdd file
    mesh : mesh file with the cache's vertices in the same order (default: same stem beside it)
    fps : PC2: the frame rate (default 30); MDD: resampling rate for uneven times (default: the
        file's own, evenly spaced, times)

    Returns
    -------
    Animation with P (k,n,3), F from the mesh, rest = the mesh's vertices, fps, meta
    """
    from skingim.io import read_mesh, validate_frames

    path = Path(path)
    where = str(path)
    warnings = []
    if path.suffix.lower() == ".pc2":
        P, start, step = read_pc2(path)
        # no rate in the file: the samples play at fps, else at 30 frames a second / frames per sample
        rate = float(fps) if fps is not None else 30.0 / step
        meta = {"format": "PC2", "start_frame": start, "frames_per_sample": step}
        if fps is None:
            warnings.append(f"{where}: PC2 stores no frame rate; 30 fps assumed (give --fps)")
    else:
        P, t, extra = read_mdd(path)
        times, resampled = frame_times([t], fps, where)
        if resampled:
            P = interpolate(t, P, times)
        own = nice_rate((len(t) - 1) / (t[-1] - t[0]), 6) if len(t) > 1 and t[-1] > t[0] else None
        rate = float(fps) if fps is not None else (own or 30.0)
        meta = {"format": "MDD", "start_time": float(times[0]), "resampled": bool(resampled),
                "sample_rate": own}
        if extra:
            warnings.append(f"{where}: one more position block than frames (a copy before the first "
                            "frame, as Blender writes it): skipped")
    mpath = _rest_mesh(path, mesh)
    V, F = read_mesh(mpath)
    if len(V) != P.shape[1]:
        raise SkingimError(f"{mpath}: {len(V)} vertices, but the point cache {path.name} has {P.shape[1]} "
                           "points (the mesh must be the cache's, vertices in the same order)")
    anim = validate_frames([V] + list(P), [F] * (len(P) + 1), [str(mpath)] + [where] * len(P),
                           first_is_rest=True)
    anim.fps = float(rate)
    anim.warnings.extend(warnings)
    anim.meta = {**meta, "mesh": str(mpath), "meshes": [mpath.stem], "time_samples": int(len(P))}
    d = np.linalg.norm(np.ptp(anim.P[0], axis=0))
    if d > 0 and np.abs(anim.rest - anim.P[0]).max() > 0.5 * d:
        anim.warnings.append(f"{mpath}: the mesh lies far from the cache's first frame (another axis "
                             "or unit convention?)")
    return anim

