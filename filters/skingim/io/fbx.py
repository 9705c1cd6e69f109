"""FBX reader through Blender's own FBX importer (the `bpy` module from PyPI).

The file is imported into an empty Blender scene in its own coordinates (no axis conversion, no
unit scale: the points come out as the file stores them), then every mesh object is evaluated at
each frame by Blender's depsgraph (skin clusters as armature deformation, blend shapes as shape
keys, object animation and parenting), placed in world space and merged in the order of their
names. Frames: the integer frames of the file's takes (the union of the imported actions' frame
ranges) at the file's frame rate; a file without animation is one frame, its bind pose as
imported. `fps` resamples at that rate (Blender evaluates sub-frames). Polygons are
fan-triangulated.

Skins: when every mesh is deformed by armatures (and its shape keys, if any, are not animated) the
bones are kept in `Animation.skeleton`, as the glTF reader keeps skins: `rest` is the undeformed
(bind pose) mesh in world space at the first frame and, with A the armature's world matrix, S_kj
the pose of bone j (pose matrix times the inverse of its rest matrix) and O the mesh object's world
matrix, M_kj = A_k S_kj A_k^-1 O_k O_0^-1, so P_ki = sum_j W_ij (R_kj rest_i + T_kj). The skeleton is
kept only if it reproduces the evaluated frames (1e-4 of the bbox diagonal), else a warning says why.

Blender runs in a child process (`run_blender`, `python -m skingim.io.fbx`): its bundled libraries
clash with those of other packages in one process (after pymeshlab, `import bpy` fails on Embree
symbols), its scene is global state, and it prints from C; the child's console output is discarded,
so `--json` output and one-line errors stay clean. The frames come back through an npz. bpy's wheel
pins numpy<2 while this project runs numpy 2, so `make setup` installs it with `--no-deps` (its
C core then runs without numpy's C API, which it says on import; the FBX importer is unaffected).
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.errors import FormatError, SkingimError
from skingim.io.scene import fan_triangles, frame_times, merged_animation

__all__ = ["load_fbx", "import_bpy", "quiet_output", "run_blender", "worker"]

BPY_PIN = "bpy==5.0.1"


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            stream.flush()
    with contextlib.suppress(Exception):  # C stdio buffers too (Blender's printf)
        import ctypes

        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def quiet_output():
    """Output of the block discarded: Python's sys.stdout / sys.stderr (the importer prints) and file
    descriptors 1 and 2 (Blender prints from C)."""
    import io

    _flush()
    saved = []
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        null = None
    try:
        for fd in (1, 2) if null is not None else ():
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(null, fd)
            except OSError:
                pass
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            yield
    finally:
        _flush()  # what C or an unredirected stream buffered goes to /dev/null, not after the block
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        if null is not None:
            os.close(null)


def import_bpy():
    """The `bpy` module (imported quietly once), or SkingimError saying how to install it."""
    if "bpy" in sys.modules:
        return sys.modules["bpy"]
    try:
        with quiet_output():
            import bpy
    except ImportError:
        raise SkingimError("reading FBX needs Blender's bpy module: "
                           f"pip install --no-deps {BPY_PIN}") from None
    return bpy


def load_fbx(path, fps: float | None = None) -> Animation:
    """Read the meshes of an FBX file as one animation (see the module docstring).

    Blender runs in a child process (`run_blender`): its bundled libraries (Embree, OpenImageIO,
    USD, ...) clash with those of other packages loaded in this one (pymeshlab's Embree makes
    `import bpy` fail), and its scene is global state.

    Parameters
    ----------
    path : binary .fbx file (Blender's importer reads FBX 7.1 and later, not ASCII FBX)
    fps : None: the file's frames at its own rate; a rate: frames at t0 + k / fps over the takes

    Returns
    -------
    Animation (P world space, F, fps, skeleton for armature-deformed meshes, meta)
    """
    path = Path(path)
    where = str(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(32)
    except OSError as exc:
        raise SkingimError(f"{where}: cannot read ({exc.strerror})") from None
    if size == 0:
        raise FormatError(f"{where}: empty file")
    if not head.startswith(b"Kaydara FBX Binary"):
        ascii_fbx = b"FBX" in head or head.lstrip().startswith(b";")
        raise FormatError(f"{where}: not a binary FBX file" + (" (ASCII FBX is not read: save it as binary)"
                                                                if ascii_fbx else ""))
    rate = "" if fps is None else repr(float(fps))
    return _unpack(run_blender("skingim.io.fbx", [str(path.resolve()), where, rate], where))


def run_blender(module: str, args: list[str], where: str, path: list[str] | None = None) -> dict:
    """Run `python -m module OUT.npz *args` (a module whose main is `worker`) in a child process with
    this skingim (and the folders `path`) on its path, and return the arrays it saved; its
    SkingimError comes back as one, a crash as a FormatError naming `where`. The child's console
    output is discarded."""
    import json
    import subprocess
    import tempfile

    # this skingim (the folder above the package), then this process's module search path (an
    # embedding host, MeshLab, adds the venv's by hand)
    roots = [str(Path(__file__).resolve().parents[2]), *(path or []),
             *(p for p in sys.path if p and Path(p).is_dir())]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(roots))
    with tempfile.TemporaryDirectory(prefix="skingim-blender-") as tmp:
        out = Path(tmp) / "out.npz"
        proc = subprocess.run([_python(), "-m", module, str(out), *args], env=env,
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, check=False)
        if proc.returncode == 0 and out.is_file():
            with np.load(out, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        err = Path(tmp) / "out.npz.error"
        if err.is_file():
            info = json.loads(err.read_text())
            raise (FormatError if info.get("format") else SkingimError)(info["error"])
    tail = proc.stderr.decode("utf-8", "replace").strip().splitlines()
    last = tail[-1][:160] if tail else f"exit status {proc.returncode}"
    raise FormatError(f"{where}: Blender failed on this file ({last})")


def _python() -> str:
    """The Python interpreter for the child: this one, or (embedded in MeshLab, where sys.executable
    is the host) the prefix's python3, else the first python3 on PATH."""
    import shutil

    exe = sys.executable or ""
    if Path(exe).name.startswith("python"):
        return exe
    for prefix in (sys.prefix, sys.base_prefix):
        cand = Path(prefix) / "bin" / "python3"
        if cand.is_file():
            return str(cand)
    found = shutil.which("python3")
    if found is None:
        raise SkingimError("reading FBX runs Blender in a child Python process: no python3 interpreter found")
    return found


def worker(argv: list[str], job) -> int:
    """Child-process side of `run_blender`: `job(bpy, *args)` -> dict of arrays, saved to OUT.npz;
    a SkingimError is saved as OUT.npz.error (JSON) for the parent to raise."""
    import json

    out, args = argv[0], argv[1:]
    try:
        bpy = import_bpy()
        with quiet_output():
            arrays = job(bpy, *args)
        np.savez(out, **arrays)
        return 0
    except SkingimError as exc:
        info = {"error": str(exc), "format": isinstance(exc, FormatError)}
        Path(out + ".error").write_text(json.dumps(info))
        return 2


def _load_job(bpy, path: str, where: str, fps: str) -> dict:
    anim = _import_and_read(bpy, Path(path), where, float(fps) if fps else None)
    return _pack(anim)


def _import_and_read(bpy, path: Path, where: str, fps: float | None) -> Animation:
    unit, binds = _file_facts(path, where)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        # the importer scales by global_scale * UnitScaleFactor / 100 (metric scene, scale 1)
        # and converts the axes: both undone, so the points are the file's own
        bpy.ops.import_scene.fbx(filepath=str(path), use_manual_orientation=True,
                                 axis_forward="Y", axis_up="Z", global_scale=100.0 / unit,
                                 use_anim=True, ignore_leaf_bones=False, automatic_bone_orientation=False,
                                 use_image_search=False, use_custom_normals=False)
    except Exception as exc:  # RuntimeError carrying the importer's report
        raise FormatError(f"{where}: unreadable FBX ({' '.join(str(exc).split())[:200]})") from None
    try:
        anim = _read(bpy, where, fps)
    except SkingimError:
        raise
    except Exception as exc:
        raise FormatError(f"{where}: malformed FBX scene ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:200]})") from None
    anim.meta["bind_poses"] = binds
    return anim


def _pack(anim: Animation) -> dict:
    """An Animation as npz arrays (meta and warnings as JSON text)."""
    import json

    out = {"P": np.asarray(anim.P, dtype=np.float64), "F": np.asarray(anim.F, dtype=np.int64),
           "fps": np.float64(anim.fps), "meta": np.array(json.dumps(anim.meta)),
           "warnings": np.array(json.dumps(anim.warnings))}
    if anim.rest is not None:
        out["rest"] = anim.rest
    s = anim.skeleton
    if s is not None:
        out.update(skel_R=s.R, skel_T=s.T, skel_W=s.W, skel_names=np.array(json.dumps(list(s.names))),
                   skel_parents=s.parents, skel_rest=s.rest)
    return out


def _unpack(d: dict) -> Animation:
    """Inverse of `_pack` (the frames were validated in the child, by `merged_animation`)."""
    import json

    anim = Animation(P=d["P"], F=d["F"], fps=float(d["fps"]), rest=d.get("rest"),
                     warnings=json.loads(str(d["warnings"])), meta=json.loads(str(d["meta"])))
    if "skel_W" in d:
        anim.skeleton = Skeleton(R=d["skel_R"], T=d["skel_T"], W=d["skel_W"],
                                 names=json.loads(str(d["skel_names"])), parents=d["skel_parents"],
                                 rest=d["skel_rest"])
    return anim


def _file_facts(path: Path, where: str) -> tuple[float, int]:
    """The file's UnitScaleFactor and its number of bind poses, read by Blender's own FBX parser
    (the importer's first step, done here to undo the unit scale)."""
    from io_scene_fbx import import_fbx, parse_fbx

    try:
        root, version = parse_fbx.parse(str(path))
    except Exception as exc:  # the parser raises on truncated or corrupt data
        msg = " ".join(str(exc).split())[:160]
        raise FormatError(f"{where}: unreadable FBX ({type(exc).__name__}: {msg})") from None
    if version < 7100:
        raise FormatError(f"{where}: FBX version {version} is not read (7100 or later)")
    settings = import_fbx.elem_find_first(root, b"GlobalSettings")
    props = import_fbx.elem_find_first(settings, b"Properties70") if settings is not None else None
    if props is None:
        raise FormatError(f"{where}: FBX without GlobalSettings")
    unit = float(import_fbx.elem_props_get_number(props, b"UnitScaleFactor", 1.0))
    if not np.isfinite(unit) or unit <= 0:
        raise FormatError(f"{where}: FBX UnitScaleFactor {unit:g} is not a positive number")
    objects = import_fbx.elem_find_first(root, b"Objects")
    binds = sum(1 for e in (objects.elems if objects is not None else [])
                if e.id == b"Pose" and len(e.props) > 2 and e.props[2] == b"BindPose")
    return unit, binds


def _actions(bpy) -> list:
    out = []
    for ob in bpy.context.scene.objects:
        for owner in (ob, getattr(ob.data, "shape_keys", None)):
            ad = getattr(owner, "animation_data", None)
            if ad is not None and ad.action is not None:
                out.append(ad.action)
    return out


def _read(bpy, where: str, fps: float | None) -> Animation:
    scene = bpy.context.scene
    objs = sorted((ob for ob in scene.objects if ob.type == "MESH"), key=lambda ob: ob.name)
    if not objs:
        raise SkingimError(f"{where}: no mesh in this FBX file")
    file_fps = scene.render.fps / (scene.render.fps_base or 1.0)
    actions = _actions(bpy)
    if actions:
        lo = int(np.floor(min(a.frame_range[0] for a in actions) + 1e-6))
        hi = int(np.ceil(max(a.frame_range[1] for a in actions) - 1e-6))
        own = np.arange(lo, hi + 1) / file_fps
    else:
        own = np.array([scene.frame_current / file_fps])
    times, resampled = frame_times([own], fps, where)
    frames = times * file_fps

    # topology from the original meshes; positions from the evaluated ones
    parts_info, warnings = [], []
    for ob in objs:
        me = ob.data
        n = len(me.vertices)
        counts = np.zeros(len(me.polygons), dtype=np.int64)
        starts = np.zeros(len(me.polygons), dtype=np.int64)
        me.polygons.foreach_get("loop_total", counts)
        me.polygons.foreach_get("loop_start", starts)
        loops = np.zeros(len(me.loops), dtype=np.int64)
        me.loops.foreach_get("vertex_index", loops)
        order = np.concatenate([np.arange(s, s + c) for s, c in zip(starts, counts, strict=True)]) \
            if len(counts) else np.zeros(0, dtype=np.int64)
        F = fan_triangles(counts, loops[order], f"{where} ({ob.name})", n)
        if n == 0 or len(F) == 0:
            warnings.append(f"{where} ({ob.name}): empty mesh (no vertices or no faces), skipped")
            continue
        base = np.zeros(3 * n)
        me.vertices.foreach_get("co", base)
        keys = me.shape_keys
        blend = [kb.name for kb in keys.key_blocks if kb != keys.reference_key] if keys is not None else []
        parts_info.append({"ob": ob, "F": F, "n": n, "base": base.reshape(n, 3), "blend": blend,
                           "blend_animated": keys is not None and keys.animation_data is not None
                           and keys.animation_data.action is not None})

    k = len(frames)
    P = {id(p["ob"]): np.zeros((k, p["n"], 3)) for p in parts_info}
    O = {id(p["ob"]): np.zeros((k, 4, 4)) for p in parts_info}
    arms = _armatures(parts_info)
    poses = {name: np.zeros((k, len(bones), 4, 4)) for name, (_, bones) in arms.items()}
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for f, fr in enumerate(frames):
        whole = int(np.floor(fr + 1e-9))
        scene.frame_set(whole, subframe=float(min(max(fr - whole, 0.0), 0.999999)))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for p in parts_info:
            ev = p["ob"].evaluated_get(depsgraph)
            me = ev.to_mesh()
            try:
                if len(me.vertices) != p["n"]:
                    raise SkingimError(f"{where} ({p['ob'].name}) (frame {f}): {len(me.vertices)} vertices "
                                       f"after deformation, {p['n']} in the mesh")
                co = np.zeros(3 * p["n"])
                me.vertices.foreach_get("co", co)
            finally:
                ev.to_mesh_clear()
            M = np.array(ev.matrix_world, dtype=np.float64)
            O[id(p["ob"])][f] = M
            P[id(p["ob"])][f] = co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]
        for name, (arm, bones) in arms.items():
            ev = arm.evaluated_get(depsgraph)
            A = np.array(ev.matrix_world, dtype=np.float64)
            Ainv = np.linalg.inv(A)
            for j, b in enumerate(bones):
                S = np.array(ev.pose.bones[b.name].matrix, dtype=np.float64) @ \
                    np.linalg.inv(np.array(b.matrix_local, dtype=np.float64))
                poses[name][f, j] = A @ S @ Ainv

    parts = [{"name": p["ob"].name, "P": P[id(p["ob"])], "F": p["F"]} for p in parts_info]
    rate = float(file_fps)
    anim = merged_animation(parts, fps if fps is not None else rate, where)
    anim.warnings.extend(warnings)
    blend = sorted({b for p in parts_info for b in p["blend"]})
    anim.meta = {"format": "FBX", "meshes": [p["ob"].name for p in parts_info], "frame_rate": rate,
                 "frames_in_file": int(len(own)), "first_frame": float(own[0] * file_fps),
                 "resampled": bool(resampled), "armatures": sorted(arms), "blend_shapes": blend,
                 "blend_shapes_animated": any(p["blend_animated"] for p in parts_info)}
    if arms:
        _keep_skeleton(anim, parts_info, arms, poses, O, where)
    return anim


def _armatures(parts_info: list) -> dict:
    """name -> (armature object, its deform bones) for the armatures deforming the meshes."""
    arms = {}
    for p in parts_info:
        for mod in p["ob"].modifiers:
            if mod.type == "ARMATURE" and mod.object is not None and mod.object.type == "ARMATURE":
                arm = mod.object
                if arm.name not in arms:
                    arms[arm.name] = (arm, [b for b in arm.data.bones if b.use_deform])
    return arms


def _keep_skeleton(anim: Animation, parts_info: list, arms: dict, poses: dict, O: dict, where: str) -> None:
    """Set `anim.skeleton` (see the module docstring) when it reproduces the frames."""
    cols, names, parents, rest_bones = {}, [], [], []
    for name, (arm, bones) in arms.items():
        Aw = np.array(arm.matrix_world, dtype=np.float64)
        for b in bones:
            cols[(name, b.name)] = len(names)
            names.append(b.name)
            rest_bones.append(Aw @ np.array(b.matrix_local, dtype=np.float64))
        for b in bones:
            par = b.parent
            while par is not None and (name, par.name) not in cols:
                par = par.parent
            parents.append(cols[(name, par.name)] if par is not None else -1)
    nb = len(names)
    n = anim.n_vertices
    k = anim.n_frames
    W = np.zeros((n, nb))
    rest = np.zeros((n, 3))
    M = np.zeros((k, nb, 4, 4))
    off = 0
    reason = None
    for p in parts_info:
        ob, nv = p["ob"], p["n"]
        O0 = O[id(ob)][0]
        rest[off : off + nv] = p["base"] @ O0[:3, :3].T + O0[:3, 3]
        mods = [m for m in ob.modifiers if m.show_viewport]
        arm_mods = [m for m in mods
                    if m.type == "ARMATURE" and m.object is not None and m.object.name in arms]
        if len(arm_mods) != 1 or len(mods) != 1:
            reason = f"{ob.name} is not deformed by exactly one armature"
        elif p["blend_animated"]:
            reason = f"{ob.name} has animated blend shapes"
        else:
            arm = arm_mods[0].object
            _, bones = arms[arm.name]
            groups = {g.index: g.name for g in ob.vertex_groups}
            bone_col = {b.name: cols[(arm.name, b.name)] for b in bones}
            rel = O[id(ob)] @ np.linalg.inv(O0)[None]  # the mesh object's motion since frame 0
            for b in bones:
                j = cols[(arm.name, b.name)]
                M[:, j] = poses[arm.name][:, bones.index(b)] @ rel
            for v in ob.data.vertices:
                for g in v.groups:
                    col = bone_col.get(groups.get(g.group))
                    if col is not None and g.weight > 0:
                        W[off + v.index, col] += g.weight
        off += nv
    if reason is None:
        total = W.sum(axis=1)
        if (total <= 0).any():
            reason = f"{int((total <= 0).sum())} vertices have no bone weight"
        else:
            W /= total[:, None]
            R, T = M[:, :, :3, :3], M[:, :, :3, 3]
            Y = np.zeros_like(anim.P)
            for j in range(nb):
                nz = W[:, j] > 0
                if nz.any():
                    Y[:, nz] += W[nz, j, None] * (np.einsum("kab,ib->kia", R[:, j], rest[nz]) + T[:, j, None])
            err = float(np.abs(Y - anim.P).max())
            if err > 1e-4 * max(anim.bbox_diagonal(), 1e-12):
                reason = f"the bones do not reproduce the evaluated frames (max {err:.3g})"
    if reason is not None:
        anim.warnings.append(f"{where}: skin not kept as a skeleton: {reason}")
        return
    anim.rest = rest
    anim.skeleton = Skeleton(R=R.copy(), T=T.copy(), W=W, names=names,
                             parents=np.asarray(parents, dtype=np.int64), rest=np.stack(rest_bones))
    anim.meta["skeleton_bones"] = nb


if __name__ == "__main__":
    sys.exit(worker(sys.argv[1:], _load_job))
