"""Alembic (`.abc`) reader: polygon meshes with animated positions, through the Alembic library's
Python bindings (PyAlembic, packaged on PyPI as `alembic3d`).

Every PolyMesh (and SubD, read as its control cage) of the archive is read with the transform of
its Xform ancestors applied (an Xform that does not inherit drops the ones above it); several meshes
are merged in archive order, as the glTF reader does. Frames and rate follow the archive's own time
sampling (`skingim.io.scene` gives the rule; `fps` resamples, linear in time, for positions and
for the Xform matrices alike). Alembic polygons wind clockwise: they are reversed to the
counter-clockwise winding of the other readers (`fan_triangles(reverse=True)`), which keeps the
fans' diagonals. Positions are stored as float32; frames are returned as float64 of those values.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skingim.animation import Animation
from skingim.errors import FormatError, SkingimError
from skingim.io.scene import fan_triangles, frame_times, interpolate, merged_animation, nice_rate

__all__ = ["load_alembic"]


def _library():
    try:
        import alembic3d.Abc as Abc
        import alembic3d.AbcGeom as AbcGeom
    except ImportError:
        raise SkingimError("reading Alembic needs the Alembic Python bindings: pip install "
                           "alembic3d==1.8.12.1") from None
    return Abc, AbcGeom


def _times(schema) -> np.ndarray:
    ts = schema.getTimeSampling()
    return np.array([ts.getSampleTime(i) for i in range(max(1, schema.getNumSamples()))], dtype=np.float64)


def load_alembic(path, fps: float | None = None) -> Animation:
    """Read an Alembic archive's polygon meshes as one animation (see the module docstring).

    Parameters
    ----------
    path : .abc file (Ogawa or HDF5 archive)
    fps : None: the archive's own time samples (evenly spaced, else SkingimError asking for a rate);
        a rate: frames at t0 + k / fps over the samples' span, linear in time

    Returns
    -------
    Animation with P (k,n,3) in world space, F (m,3) int64, fps, and `meta` (format, meshes, samples)
    """
    path = Path(path)
    where = str(path)
    Abc, AbcGeom = _library()
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise SkingimError(f"{where}: cannot read ({exc.strerror})") from None
    if not head:
        raise FormatError(f"{where}: empty file")
    if not head.startswith((b"Ogawa", b"\x89HDF")):
        raise FormatError(f"{where}: not an Alembic archive (neither Ogawa nor HDF5)")
    try:
        archive = Abc.IArchive(str(path))
        top = archive.getTop()
    except SkingimError:
        raise
    except Exception as exc:  # the bindings raise RuntimeError (and Boost errors) on a bad file
        raise FormatError(f"{where}: unreadable Alembic archive, truncated or corrupt "
                          f"({' '.join(str(exc).split())[:160]})") from None
    try:
        return _read(archive, top, Abc, AbcGeom, where, fps)
    except SkingimError:
        raise
    except Exception as exc:
        raise FormatError(f"{where}: malformed Alembic archive ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())})") from None


def _read(archive, top, Abc, AbcGeom, where: str, fps: float | None) -> Animation:
    wrap = Abc.WrapExistingFlag.kWrapExisting
    near = Abc.ISampleSelector.TimeIndexType.kFloorIndex

    def selector(t: float):
        return Abc.ISampleSelector(float(t), near)

    # walk the object tree: meshes with the chain of Xform schemas above them (outermost first)
    meshes, skipped = [], []
    stack = [(top.getChild(i), ()) for i in reversed(range(top.getNumChildren()))]
    while stack:
        obj, chain = stack.pop()
        md = obj.getMetaData()
        if AbcGeom.IXform.matches(md):
            chain = chain + (AbcGeom.IXform(obj, wrap).getSchema(),)
        elif AbcGeom.IPolyMesh.matches(md):
            meshes.append((obj.getFullName(), AbcGeom.IPolyMesh(obj, wrap).getSchema(), chain))
        elif AbcGeom.ISubD.matches(md):
            meshes.append((obj.getFullName(), AbcGeom.ISubD(obj, wrap).getSchema(), chain))
        elif md.get("schema"):
            skipped.append(obj.getFullName())
        stack.extend((obj.getChild(i), chain) for i in reversed(range(obj.getNumChildren())))
    if not meshes:
        raise SkingimError(f"{where}: no polygon mesh in this Alembic archive"
                           + (f" (only {', '.join(skipped[:3])})" if skipped else ""))

    parts_times = []
    for _, schema, chain in meshes:
        parts_times.append(_times(schema))
        parts_times.extend(_times(x) for x in chain)
    times, resampled = frame_times(parts_times, fps, where)

    parts, names, warnings = [], [], []
    for name, schema, chain in meshes:
        mwhere = f"{where} ({name})"
        mt = _times(schema)
        variance = schema.getTopologyVariance()
        changing = variance == AbcGeom.MeshTopologyVariance.kHeterogenousTopology
        if changing:  # each frame its own sample (the floor one when resampling): no interpolation
            samples = [schema.getValue(selector(t)) for t in times]
        else:
            samples = [schema.getValue(selector(t)) for t in mt]
        Ps, Fs = [], []
        for s, smp in enumerate(samples):
            pos = smp.getPositions()
            V = np.array(pos, dtype=np.float64).reshape(-1, 3) if pos is not None else np.zeros((0, 3))
            if s == 0 and len(V) == 0:
                Fs.append(np.zeros((0, 3), dtype=np.int64))
                Ps.append(V)
                break
            if s == 0 or changing:
                counts = np.array(smp.getFaceCounts(), dtype=np.int64)
                idx = np.array(smp.getFaceIndices(), dtype=np.int64)
                Fs.append(fan_triangles(counts, idx, f"{mwhere} (sample {s})", len(V), reverse=True))
            Ps.append(V)
        if len(Ps[0]) == 0:
            warnings.append(f"{mwhere}: empty mesh (no vertices), skipped")
            continue
        if not changing:
            if len(Fs[0]) == 0:
                warnings.append(f"{mwhere}: empty mesh (no vertices or no faces), skipped")
                continue
            counts = {len(V) for V in Ps}
            if len(counts) > 1:
                s = next(s for s, V in enumerate(Ps) if len(V) != len(Ps[0]))
                raise SkingimError(f"{mwhere}: sample {s} has {len(Ps[s])} vertices, sample 0 has "
                                   f"{len(Ps[0])} (the topology is declared constant)")
            P = np.stack(Ps)
            P = interpolate(mt, P, times)  # exact at the samples' own times
        else:
            P = Ps
        M = _world(chain, times, selector)
        if M is not None:
            P = [np.asarray(Pk) @ M[f, :3, :3] + M[f, 3, :3] for f, Pk in enumerate(P)]
            P = np.stack(P) if not changing else P
        parts.append({"name": name, "P": P, "F": Fs if changing else Fs[0]})
        names.append(name)
    animated = [t for t in parts_times if len(t) > 1]
    samples = np.unique(np.concatenate(animated)) if animated else times[:1]
    if len(samples) > 1 and samples[-1] > samples[0]:
        rate = nice_rate((len(samples) - 1) / (samples[-1] - samples[0]))  # the archive's mean rate
    else:
        ts_type = meshes[0][1].getTimeSampling().getTimeSamplingType()
        tpc = ts_type.getTimePerCycle() if ts_type.isUniform() else 0.0
        rate = 1.0 / tpc if tpc and tpc > 0 else 30.0
    if not parts:
        raise SkingimError(f"{where}: no polygon mesh with faces in this Alembic archive "
                           f"({'; '.join(w.split(': ', 1)[1] for w in warnings[:2])})")
    anim = merged_animation(parts, fps if fps is not None else rate, where)
    anim.warnings.extend(warnings)
    anim.meta = {"format": "Alembic", "meshes": names, "time_samples": int(len(samples)),
                 "sample_rate": float(rate), "start_time": float(times[0]), "resampled": bool(resampled)}
    return anim


def _world(chain, times: np.ndarray, selector) -> np.ndarray | None:
    """(k,4,4) row-vector world matrices (p_world = [p 1] @ M) of a chain of Xform schemas at the
    frame times, or None without Xforms. Each Xform's matrices are interpolated linearly in time."""
    if not chain:
        return None
    k = len(times)
    M = np.repeat(np.eye(4)[None], k, axis=0)
    for x in chain:  # outermost first: p @ L_inner @ ... @ L_outer
        xt = _times(x)
        vals = [x.getValue(selector(t)) for t in xt]
        L = np.stack([np.array(v.getMatrix(), dtype=np.float64).reshape(4, 4) for v in vals])
        inherits = np.array([bool(v.getInheritsXforms()) for v in vals])
        if len(xt) > 1:
            Lk = interpolate(xt, L, times)
            ik = inherits[np.clip(np.searchsorted(xt, times, side="right") - 1, 0, len(xt) - 1)]
        else:
            Lk = np.repeat(L[:1], k, axis=0)
            ik = np.repeat(inherits[:1], k)
        M = _compose(Lk, M, ik)
    return M


def _compose(L: np.ndarray, M_outer: np.ndarray, inherits: np.ndarray) -> np.ndarray:
    """World matrix of a child Xform: L @ M_outer where it inherits, L alone where it does not."""
    out = L @ M_outer
    out[~inherits] = L[~inherits]
    return out
