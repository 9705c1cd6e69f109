"""`export_animation`: an animation or a `.sgim` -> glTF 2.0 (.glb/.gltf) or UsdSkel (.usda/.usdc/.usdz).

An animation is encoded first with the encoder's options (rest domain "vertices", linear blend
skinning: the skin glTF and UsdSkel play), and the rig is read back from that `.sgim` with the
decoder; a `.sgim` gives its rig directly and its decoded frames are the reference. The morph
targets are then fitted in the bind pose (`skingim.export.rig.fit_morphs`) against the reference
frames, with as few targets as keep the bound, and the largest vertex error of every frame is
measured on what the file stores. With compression (gltfpack, or the compact writer of
`skingim.export.pack`) the compressed file's positions, as three.js computes them, are measured
against the reference; if quantization pushed a frame over the
bound the morphs are refitted to a tighter bound (up to `COMPRESS_TRIES` times).

Nothing is left behind on an error: every file goes through a temporary sibling renamed at the end,
and a bound that cannot be met writes nothing unless `force` is given.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from skingim.errors import SkingimError
from skingim.export.pack import PACK_LADDER
from skingim.export.rig import (
    MAX_MORPHS,
    Rig,
    drop_idle_joints,
    fit_morphs,
    frame_diagonals,
    rig_from_decoder,
)

__all__ = ["FORMATS", "Prepared", "prepare", "export_animation", "export_prepared", "output_format",
           "COMPRESS_TRIES", "GLTFPACK_LADDER"]

FORMATS = {".glb": "glb", ".gltf": "gltf", ".usda": "usda", ".usdc": "usdc", ".usdz": "usdz"}
COMPRESS_TRIES = 4  # packings with tighter morph fits (after the last rung of the ladder)
# gltfpack's quantization, tried cheapest first until the packed file keeps the bound: position bits
# (-vp; the morph targets share the position grid, so many of them add up its rounding), translation
# and rotation bits of the joint animation (-at, -ar; rotations about the joints' pivots)
GLTFPACK_LADDER = tuple(
    ("-vp", str(vp), "-at", str(at), "-ar", str(ar))
    for vp, at, ar in ((10, 12, 10), (10, 16, 12), (11, 12, 10), (11, 16, 12), (12, 12, 10), (12, 16, 12),
                       (14, 16, 12), (16, 16, 14))
)  # by position bits first: they cost the most (the morph targets are on their grid)


def output_format(path) -> str:
    """The format of an output path from its suffix (one of `FORMATS`)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise SkingimError(f"{path}: unknown export format {suffix or '(no suffix)'!r}; use "
                           + ", ".join(FORMATS))
    return FORMATS[suffix]


@dataclasses.dataclass
class Prepared:
    """An input made ready to export: its rig (no morphs yet), the reference frames P (k,n,3) the
    error is measured against, the bound, and where they came from."""

    src: str
    rig: Rig
    P: np.ndarray
    target: float | None
    info: dict
    anim: object = None
    seconds: float = 0.0
    surface: object = None  # skingim.animation.Surface on the rig's vertices and faces, or None
    fits: dict = dataclasses.field(default_factory=dict)  # (bound, count) -> (rig, errors)

    def fit(self, bound, count):
        """The morph fit for a bound and a count (`fit_morphs`), computed once per input."""
        key = (bound, count)
        if key not in self.fits:
            self.fits[key] = fit_morphs(self.rig, self.P, bound, count)
        return self.fits[key]


def prepare(src, settings=None, progress=None) -> Prepared:
    """Read (and encode, for an animation) an input once; `export_prepared` writes files from it."""
    from skingim.codec.settings import EncodeSettings

    s = (settings or EncodeSettings()).validate()
    t0 = time.perf_counter()
    rig, P, info, anim, surface = _rig_of(str(src), s, progress)
    if rig.n_frames != len(P):
        raise SkingimError(f"{src}: {rig.n_frames} poses for {len(P)} frames")
    b = rig.n_joints
    rig = drop_idle_joints(rig)
    info["joints_dropped"] = b - rig.n_joints
    target = s.target_error if s.target_error is not None else s.threshold_pct
    return Prepared(str(src), rig, P, target, info, anim, time.perf_counter() - t0, surface=surface)


def _rig_of(src: str, settings, report) -> tuple[Rig, object, dict, object, object]:
    """(rig, reference frames (k,n,3), info, source Animation or None, Surface or None) of an input
    path; the surface (UVs, normals, materials) is the decoder's, on the rig's vertices and faces, or
    the input's when its own skin is the rig."""
    from skingim.codec.decoder import Decoder

    if Path(src).suffix.lower() == ".sgim":
        with Decoder(src) as dec:
            rig = rig_from_decoder(dec)
            P = np.stack(list(dec.frames()))
            surface = dec.surface
        return rig, P, {"reference": "decoded .sgim", "sgim_bytes": os.path.getsize(src)}, None, surface
    from skingim.codec.encoder import encode_animation
    from skingim.codec.vertex_order import in_output_order
    from skingim.io import load_animation, require_surface

    anim = load_animation(src)
    require_surface(anim.rest_pose, anim.F, str(src))
    s = settings
    if s.rest_domain == "gim" or s.connectivity == "gim" or s.dt == "on":
        raise SkingimError("export needs per-vertex weights: rest domain vertices, connectivity original, "
                           "no DT video (drop --rest-domain gim / --connectivity gim / --dt on)")
    s = dataclasses.replace(s, rest_domain="vertices", dt="off",
                            skinning="lbs" if s.skinning == "auto" else s.skinning).validate()
    folder = tempfile.mkdtemp(prefix=".skingim-export-")
    try:
        sgim = os.path.join(folder, "encoded.sgim")
        try:
            summary = encode_animation(anim, sgim, s, progress=report)
        except SkingimError as exc:
            # a skinned input (a glTF skin) whose mesh the vertex rest domain cannot code (Draco
            # splits its vertices): its own skin is the rig, the morphs fit what it misses
            if anim.skeleton is None or "rest domain 'vertices'" not in str(exc):
                raise
            from skingim.export.rig import rig_from_skeleton

            P = np.asarray(anim.P, dtype=np.float64)
            return rig_from_skeleton(anim), P, {"reference": "input", "sgim_bytes": None,
                                                "rig": f"the input's own skin ({exc})"}, anim, anim.surface
        with Decoder(sgim) as dec:
            rig = rig_from_decoder(dec)
            surface = dec.surface
            anim = in_output_order(anim, dec.manifest)  # --vertex-order traversal: the rig's numbering
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rig.name = anim.name or rig.name
    P = np.asarray(anim.P, dtype=np.float64)
    return rig, P, {"reference": "input", "sgim_bytes": int(summary["bytes_total"]),
                    "skinning": summary["skinning"], "rig": "the encoder's"}, anim, surface


def _write_plain(rig: Rig, fmt: str, path: str, attributes: dict, surface=None) -> None:
    if fmt in ("glb", "gltf"):
        from skingim.export.gltf import write_gltf

        with open(path, "wb") as fh:
            write_gltf(rig, fh, fmt, attributes, surface)
    else:
        from skingim.export.usd import write_usd

        write_usd(rig, path, attributes, surface)


def export_animation(src, out, settings=None, *, morph_targets: int | None = None, compress: str = "none",
                     normals: str = "auto", force: bool = False, progress=None) -> dict:
    """Export an animation or a `.sgim` to glTF / USD.

    Parameters
    ----------
    src : input path (any animation `skingim.io.load_animation` reads, or a `.sgim`)
    out : output path; its suffix picks the format (`FORMATS`)
    settings : EncodeSettings (its `target_error`, or else its correction threshold, is the bound)
    morph_targets : morph target count (None: the fewest that keep the bound, at most `MAX_MORPHS`)
    compress : "none", "quantize" (gltfpack: KHR_mesh_quantization), "meshopt" (gltfpack: +
        EXT_meshopt_compression) or "draco" (`skingim.export.pack`: the mesh in
        KHR_draco_mesh_compression, the morph targets and the animation in EXT_meshopt_compression;
        .glb only); glTF only
    normals : "auto" (the input's normals, none when it has none), "compute" (the input's, else
        computed from the bind mesh) or "none" (`skingim.export.gltf.mesh_attributes`)
    force : write the closest file even when the bound is not reached (the report says so)

    Returns
    -------
    dict report: target_error_pct, max_error_pct, frame_errors_pct (k,), morph_targets, bytes, ...
    Raises SkingimError when the bound is not reached and not force (nothing written).
    """
    output_format(out)
    _check_options(out, morph_targets, compress)
    return export_prepared(prepare(src, settings, progress), out, morph_targets=morph_targets,
                           compress=compress, normals=normals, force=force)


def _pack(compress: str, rung, rig: Rig, plain: str, out: str, prep: Prepared, normals: str) -> dict:
    """Write one compressed file `out` at one rung of the ladder: gltfpack on the plain file
    (quantize, meshopt), or the compact writer on the rig (draco). Returns what the report keeps:
    the options and the bytes by content."""
    if compress == "draco":
        from skingim.export.gltf import mesh_attributes
        from skingim.export.pack import write_compact_glb

        attributes = mesh_attributes(rig.X, rig.F, prep.surface, normals)
        sizes = write_compact_glb(rig, out, attributes, prep.surface, rung)
        return {"options": rung.label(), "bytes_by_content": sizes}
    from skingim.export.compress import gltfpack

    rep = gltfpack(plain, out, compress, list(rung))
    return {"options": " ".join(rung), "gltfpack": rep.get("data", {})}


def _check_options(out, morph_targets, compress) -> None:
    from skingim.export.compress import COMPRESS

    fmt = output_format(out)
    if compress not in COMPRESS:
        raise SkingimError(f"--compress must be one of {', '.join(COMPRESS)}, got {compress!r}")
    if compress != "none" and fmt not in ("glb", "gltf"):
        raise SkingimError(f"{out}: --compress {compress} is for glTF (.glb/.gltf) only")
    if compress == "draco" and fmt != "glb":
        raise SkingimError(f"{out}: --compress draco writes a .glb (its streams are in the binary chunk)")
    if morph_targets is not None and not 0 <= int(morph_targets) <= 1024:
        raise SkingimError(f"--morph-targets must be within [0, 1024], got {morph_targets}")


def export_prepared(prep: Prepared, out, *, morph_targets: int | None = None, compress: str = "none",
                    normals: str = "auto", force: bool = False) -> dict:
    """Write one export file of a `Prepared` input (see `export_animation`)."""
    from skingim.export.gltf import NORMALS, mesh_attributes
    from skingim.outputs import atomic_file, temp_file

    fmt = output_format(out)
    _check_options(out, morph_targets, compress)
    if normals not in NORMALS:
        raise SkingimError(f"--normals must be one of {', '.join(NORMALS)}, got {normals!r}")
    t0 = time.perf_counter() - prep.seconds
    src, P, target, info = prep.src, prep.P, prep.target, prep.info
    diags = frame_diagonals(P)
    fitted, err = prep.fit(target, morph_targets)
    plain_err = err
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    compressed = None

    def write(rig: Rig, path) -> None:
        _write_plain(rig, fmt, path, mesh_attributes(rig.X, rig.F, prep.surface, normals), prep.surface)

    with temp_file(folder, out.name, "." + fmt) as tmp:
        write(fitted, tmp)
        if compress != "none":
            err, fitted, plain_err, compressed = _search_packing(
                prep, compress, fitted, plain_err, out, tmp, write, morph_targets=morph_targets,
                normals=normals, force=force, diags=diags)
        reached = bool(err.max() <= target) if target is not None else True
        if not reached and not force:
            raise SkingimError(f"{src}: the export reaches {err.max():.4g} % (frame {int(err.argmax())}) "
                               f"with {fitted.n_morphs} morph targets, above the bound {target:g} %; "
                               "--force writes it anyway")
        with open(tmp, "rb") as fh, atomic_file(out) as dst:
            shutil.copyfileobj(fh, dst)
    return {
        "input": str(src), "output": str(out), "format": fmt, "compress": compress,
        "target_error_pct": target, "max_error_pct": float(err.max()), "bound_reached": reached,
        "frame_errors_pct": [float(x) for x in err], "uncompressed_max_error_pct": float(plain_err.max()),
        "morph_targets": fitted.n_morphs, "joints": fitted.n_joints, "vertices": len(fitted.X),
        "faces": len(fitted.F), "frames": fitted.n_frames, "fps": fitted.fps, "bytes": out.stat().st_size,
        "reference": info["reference"], "sgim_bytes": info["sgim_bytes"], "rig": info.get("rig"),
        "seconds": time.perf_counter() - t0, **({"packing": compressed} if compressed else {}),
    }


def _search_packing(prep: Prepared, compress: str, fitted: Rig, plain_err, out: Path, tmp: str, write, *,
                    morph_targets, normals: str, force: bool, diags) -> tuple:
    """Pack the plain export `tmp` of `out` (written from `fitted`) up the ladder, cheapest first, the error
    measured on what three.js plays; keep the smallest file that keeps the bound (else the closest),
    copied over `tmp` when it keeps the bound or `force`. Returns (errors, rig, its plain errors,
    the report's packing entry)."""
    from skingim.export.compress import match_errors_pct, three_positions
    from skingim.outputs import temp_file

    P, target, fmt, folder = prep.P, prep.target, output_format(out), Path(tmp).parent
    with temp_file(folder, out.name, ".packed." + fmt) as packed, \
            temp_file(folder, out.name, ".best." + fmt) as best_file:
        goal, best, tries, packings = target, None, 0, 0
        rungs = list(PACK_LADDER if compress == "draco" else GLTFPACK_LADDER)

        def attempt(rig, rig_err, rung) -> np.ndarray:
            """Pack and measure; keep the file when it is the best so far. This file's errors."""
            nonlocal best, packings
            packings += 1
            packing = _pack(compress, rung, rig, tmp, packed, prep, normals)
            e = match_errors_pct(P, three_positions(packed), diags)
            keeps = target is not None and e.max() <= target
            size = os.path.getsize(packed)
            if best is None or (keeps and (not best[4] or size < best[5])) or \
                    (not keeps and not best[4] and e.max() < best[0].max()):
                shutil.copyfile(packed, best_file)
                best = (e, rig, rig_err, packing, keeps, size)
            return e

        stop = None
        while True:
            rung = rungs[min(tries, len(rungs) - 1)]
            err = attempt(fitted, plain_err, rung)
            tries += 1
            if target is None or err.max() <= target or tries == stop or \
                    tries >= COMPRESS_TRIES + len(rungs) - 1:
                break
            if compress == "draco" and stop is None and tries < len(rungs) and morph_targets is None:
                # the compact glb grows fast with its bits: the same rung with morphs fitted tighter
                # by its quantization share; when that keeps the bound, one rung more with the first
                # fit, and the smaller file of the two
                share = err.max() - plain_err.max()
                tight = prep.fit(max(target - 1.25 * share, 0.25 * target), None)
                if attempt(*tight, rung).max() <= target:
                    stop = tries + 1
            if tries >= len(rungs):
                if morph_targets is not None or fitted.n_morphs >= MAX_MORPHS:
                    break
                # quantization's share: fit the morphs that much tighter and pack again
                goal = max(goal - 1.25 * (err.max() - plain_err.max()), 0.25 * goal)
                fitted, plain_err = prep.fit(goal, None)
                write(fitted, tmp)
        err, fitted, plain_err, compressed = best[:4]
        compressed["tries"] = packings
        if target is None or err.max() <= target or force:
            shutil.copyfile(best_file, tmp)
    return err, fitted, plain_err, compressed
