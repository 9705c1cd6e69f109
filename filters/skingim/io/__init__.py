"""Reading and writing mesh animations.

`load_animation` reads a folder (or `.tar.gz`) of OBJ/PLY frames, a single mesh file, the shared
`anim.npz` schema, glTF/GLB (skins and morph targets, baked per frame), Quake II MD2, and the scene
and cache formats of `skingim.io.alembic`, `.usd`, `.fbx` and `.pointcache`.
`save_animation` writes an OBJ or PLY sequence or an npz, through a temporary path renamed at the end.
Every reader ends in `validate_frames`, which raises `SkingimError` naming the file and frame.
"""

from __future__ import annotations

import re
import tarfile
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path, PurePosixPath

import numpy as np

from skingim.animation import Animation, Skeleton
from skingim.errors import FormatError, SkingimError
from skingim.io.obj import format_obj, parse_obj
from skingim.io.ply import format_ply, parse_ply

__all__ = ["load_animation", "save_animation", "read_mesh", "validate_frames", "natural_key", "check_fps",
           "require_surface", "check_animation", "write_npz", "write_npz_frames"]

FRAME_SUFFIXES = (".obj", ".ply")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
ARCHIVE_RATIO = 100  # an archive's frames may expand to this many times its size (text meshes: ~3-10)
ARCHIVE_FLOOR = 64 << 20  # ... or to this many bytes, whichever is larger
MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl")
# Stems that name a rest (reference, bind) pose rather than a frame.
_REST_STEM = re.compile(r"^(rest|reference|ref|bind|base|neutral)([_\-. ].*)?$", re.IGNORECASE)


def natural_key(name: str) -> list:
    """Sort key that orders digit runs by value: '2.obj' before '10.obj'."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", str(name))]


def load_animation(path, *, fps: float | None = None, lazy: bool = False, mesh=None) -> Animation:
    """Read a mesh animation.

    Parameters
    ----------
    path : str or Path. A folder of OBJ/PLY frames (natural sort order; a folder holding `anim.npz`
        reads that), a `.tar.gz`/`.tgz`/`.tar` of such a folder, an `.npz` in the shared schema
        (vertices (k,n,3), faces (m,3), fps), a `.gltf`/`.glb`, an `.md2`, an Alembic `.abc`, a USD
        `.usd`/`.usda`/`.usdc`/`.usdz`, an `.fbx`, a `.pc2`/`.mdd` point cache (with `mesh`), or a single
        `.obj`/`.ply`/`.off`/`.stl` mesh (one frame).
    fps : playback rate; overrides the file's (glTF animations are sampled at this rate, default 30;
        Alembic, USD and FBX scenes are resampled at it, linear in time, see `skingim.io.scene`).
    lazy : for an `.npz` and a folder of OBJ/PLY frames, `Animation.P` is a
        `skingim.io.frames.FrameSource` that reads frames when indexed (the encoder's memory then
        does not grow with the frame count); the first frame is read and checked at once, every
        other frame when it is read. Other inputs are read whole.
    mesh : the rest mesh (OBJ/PLY/...) of a `.pc2`/`.mdd` point cache (default: the mesh of the same
        stem beside it); refused for other inputs.

    Returns
    -------
    Animation with P (k,n,3) float64 and F (m,3) int64. A rest mesh found next to the frames (a
    single mesh file outside the frame folder, or one named rest/reference/bind) goes to
    `Animation.rest`, not into the frames. Unreferenced vertices are listed in `warnings`.

    Raises
    ------
    SkingimError naming the file (and frame) when the input is missing, unreadable or inconsistent.
    """
    path = Path(path)
    if not path.exists():
        raise SkingimError(f"{path}: no such file or folder")
    name = path.name
    lower = name.lower()
    if path.is_dir():
        anim = _load_folder(path, lazy)
    elif lower.endswith((".tar.gz", ".tgz", ".tar", ".tar.bz2", ".tar.xz")):
        anim = _load_tar(path)
    elif lower.endswith(".npz"):
        anim = _load_npz(path, lazy)
    elif lower.endswith((".glb", ".gltf")):
        from skingim.io.gltf import load_gltf

        anim = load_gltf(path, fps=30.0 if fps is None else check_fps(fps, f"{path} (--fps)"))
    elif lower.endswith(".md2"):
        from skingim.io.md2 import load_md2

        anim = load_md2(path)
    elif lower.endswith(".abc"):
        from skingim.io.alembic import load_alembic

        anim = load_alembic(path, fps=_rate(fps, path))
    elif lower.endswith(USD_SUFFIXES):
        from skingim.io.usd import load_usd

        anim = load_usd(path, fps=_rate(fps, path))
    elif lower.endswith(".fbx"):
        from skingim.io.fbx import load_fbx

        anim = load_fbx(path, fps=_rate(fps, path))
    elif lower.endswith((".pc2", ".mdd")):
        from skingim.io.pointcache import load_point_cache

        anim = load_point_cache(path, mesh=mesh, fps=_rate(fps, path))
    elif lower.endswith(MESH_SUFFIXES):
        V, F = read_mesh(path)
        anim = validate_frames([V], [F], [str(path)])
    else:
        raise SkingimError(f"{path}: unknown animation format (expected a folder, .tar.gz, .npz, .glb, "
                           ".gltf, .md2, .abc, .usd/.usda/.usdc/.usdz, .fbx, .pc2, .mdd, .obj, .ply, .off "
                           "or .stl)")
    if lower.endswith((".glb", ".gltf", ".abc", ".fbx", *USD_SUFFIXES)):
        _float32_values(anim)
    if mesh is not None and not lower.endswith((".pc2", ".mdd")):
        raise SkingimError(f"{path}: --mesh gives the rest mesh of a point cache (.pc2, .mdd), not of "
                           f"a {path.suffix or 'folder'} input")
    if not anim.name:
        anim.name = _stem(path)
    anim.source = str(path)
    if fps is not None:
        anim.fps = check_fps(fps, f"{path} (--fps)")
    anim.fps = check_fps(anim.fps, str(path))
    return anim


def _float32_values(anim: Animation) -> None:
    """Snap the values a reader computed (skinned or transformed frames, the rest pose, the skin's
    transforms and bind mesh, the normals) to a grid of float32 precision, in place.

    These readers evaluate skins and transform chains in float64 with BLAS and LAPACK (matrix
    products, inverses), whose last bits depend on the CPU's kernels (FMA or not): CesiumMan's and
    RiggedFigure's frames differed between OpenBLAS's Haswell and Prescott kernels by up to 4e-15,
    and so did the bounding box and error threshold in the file. The noise is absolute (of the
    operands' size), so each array is snapped to multiples of the float32 step of its largest
    value (2^-23 of it, a power of two: exact), the precision the source stores and engines skin in.
    The values are then the same on every machine unless one lies within the noise of a grid
    boundary (about 1 in 10^8)."""
    def snap(x, scale=None):
        if x is None:
            return None
        x = np.asarray(x, dtype=np.float64)
        big = float(np.max(np.abs(x), initial=0.0)) if scale is None else scale
        if not np.isfinite(big) or big <= 0:
            return x
        step = 2.0 ** (np.floor(np.log2(big)) - 23)
        return np.rint(x / step) * step

    P = np.asarray(anim.P, dtype=np.float64)
    rest = None if anim.rest is None else np.asarray(anim.rest, dtype=np.float64)
    size = max(float(np.max(np.abs(P), initial=0.0)), 0.0 if rest is None else float(np.max(np.abs(rest))))
    anim.P, anim.rest = snap(P, size), snap(rest, size)
    sk = anim.skeleton
    if sk is not None:
        sk.R, sk.T, sk.rest, sk.bind = snap(sk.R, 1.0), snap(sk.T, size), snap(sk.rest), snap(sk.bind, size)
    if anim.surface is not None and anim.surface.normals is not None:
        anim.surface.normals = snap(anim.surface.normals, 1.0)


def _rate(fps, path: Path) -> float | None:
    return None if fps is None else check_fps(fps, f"{path} (--fps)")


def check_fps(value, where: str) -> float:
    """A playback rate as a float: a finite positive real scalar, else SkingimError naming `where`."""
    arr = np.asarray(value)
    if arr.ndim != 0 or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)) \
            or np.issubdtype(arr.dtype, np.bool_):
        raise FormatError(f"{where}: fps must be one number, got {arr.dtype} of shape {arr.shape}")
    fps = float(arr)
    if not np.isfinite(fps) or fps <= 0:
        raise SkingimError(f"{where}: fps must be a positive finite number, got {fps:g}")
    return fps


def require_surface(V: np.ndarray, F: np.ndarray, where: str) -> None:
    """Refuse a mesh with no area (every triangle degenerate): a geometry image, a skinning
    decomposition or an encoder cannot parameterize it."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        raise SkingimError(f"{where}: the mesh has no faces")
    a = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    scale = float(np.ptp(V, axis=0).max()) if len(V) else 0.0
    if not scale > 0 or not (a > 1e-12 * scale * scale).any():
        raise SkingimError(f"{where}: every triangle has zero area (nothing to parameterize)")


def check_animation(anim: Animation, where: str | None = None) -> None:
    """The input checks of every encoder entry point (the CLI, `skingim batch`, the Python API), for
    an Animation read by `load_animation` or built in memory.

    Checks P (k,n,3) with k, n >= 1 and finite coordinates (an array: every frame; a lazy
    FrameSource checks each frame when it is read), F (m,3) integers in 0..n-1 with m >= 1, the rest
    pose and a given skeleton against those shapes, the fps, and that the rest mesh has some area
    (`require_surface`). `where` (default: the animation's source file, else its name) starts every
    message.

    Raises
    ------
    SkingimError, one line naming `where`.
    """
    from skingim.io.frames import FrameSource, frame_blocks

    where = where or anim.source or anim.name or "animation"
    P = anim.P
    shape = tuple(P.shape) if isinstance(P, FrameSource) else np.shape(P)
    if len(shape) != 3 or shape[2] != 3 or shape[0] < 1 or shape[1] < 1:
        raise SkingimError(f"{where}: vertices have shape {shape}, expected (frames, n, 3) with at least "
                           "one frame and one vertex")
    k, n = shape[0], shape[1]
    if not isinstance(P, FrameSource):
        if not np.issubdtype(np.asarray(P[:1]).dtype, np.number):
            raise SkingimError(f"{where}: vertices are not numbers ({np.asarray(P[:1]).dtype})")
        for a, block in frame_blocks(P, 64):
            bad = ~np.isfinite(block).all(axis=2)
            if bad.any():
                f, i = np.argwhere(bad)[0]
                raise SkingimError(f"{where} (frame {a + int(f)}): vertex {int(i)} has a NaN or infinite "
                                   f"coordinate ({int(bad[f].sum())} such vertices)")
    F = np.asarray(anim.F)
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise SkingimError(f"{where}: faces have shape {F.shape}, expected (m, 3) with at least one triangle")
    if not np.issubdtype(F.dtype, np.integer):
        raise SkingimError(f"{where}: face indices are {F.dtype}, not integers")
    if F.min() < 0 or F.max() >= n:
        bad = int(np.argmax((F < 0).any(axis=1) | (F >= n).any(axis=1)))
        raise SkingimError(f"{where}: face {bad} has vertex index {F[bad].tolist()} out of range 0..{n - 1}")
    if anim.rest is not None:
        R = np.asarray(anim.rest)
        if R.shape != (n, 3) or not np.isfinite(R).all():
            raise SkingimError(f"{where}: the rest pose has shape {R.shape} or a non-finite coordinate, "
                               f"expected ({n}, 3) finite")
    sk = anim.skeleton
    if sk is not None:
        W, Rs, T = np.asarray(sk.W), np.asarray(sk.R), np.asarray(sk.T)
        b = W.shape[1] if W.ndim == 2 else -1
        if W.shape != (n, b) or b < 1 or Rs.shape != (k, b, 3, 3) or T.shape != (k, b, 3):
            raise SkingimError(f"{where}: skeleton weights {W.shape}, rotations {Rs.shape}, translations "
                               f"{T.shape} do not fit {k} frames of {n} vertices")
        if not (np.isfinite(W).all() and np.isfinite(Rs).all() and np.isfinite(T).all()):
            raise SkingimError(f"{where}: the skeleton holds a NaN or infinite number")
    check_fps(anim.fps, where)
    require_surface(anim.rest_pose, F, where)  # nothing to parameterize otherwise


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".tar.gz", ".tar.bz2", ".tar.xz", ".tgz", ".tar"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    if path.is_dir() or name == "anim.npz":
        return path.resolve().name if path.is_dir() else path.resolve().parent.name
    return path.stem


# ----------------------------------------------------------------------------------------------
# single meshes


def parse_mesh(data: bytes, name: str) -> tuple[np.ndarray, np.ndarray]:
    """V (n,3) float64, F (m,3) int64 of OBJ or PLY bytes (format from the name's suffix)."""
    if not data.strip():
        raise FormatError(f"{name}: empty file")
    if name.lower().endswith(".ply"):
        return parse_ply(data, name)
    return parse_obj(data, name)


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Read one mesh file: V (n,3) float64, F (m,3) int64 (OBJ and PLY by numpy, others by pymeshlab)."""
    path = Path(path)
    if path.suffix.lower() in FRAME_SUFFIXES:
        return parse_mesh(_read_bytes(path), str(path))
    try:
        if path.stat().st_size == 0:
            raise FormatError(f"{path}: empty file")
    except OSError as exc:
        raise SkingimError(f"{path}: cannot read ({exc.strerror})") from None
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as exc:
        raise FormatError(f"{path}: unreadable mesh ({str(exc).strip().splitlines()[0]})") from None
    m = ms.current_mesh()
    return m.vertex_matrix().astype(np.float64), m.face_matrix().astype(np.int64)


def _read_bytes(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise SkingimError(f"{path}: cannot read ({exc.strerror})") from None


# ----------------------------------------------------------------------------------------------
# frame sequences: folders and archives


def _split_rest(names: list[str]) -> tuple[list[str], str | None]:
    """Frames (natural order) and the rest mesh, if any, among relative posix paths of mesh files.

    The frames are the files of the folder holding most of them. A rest mesh is either a single
    file outside that folder (e.g. `horse-gallop.obj` next to `frames/`), or inside it, a file named
    rest/reference/bind/..., or the only file without digits in its name when all others have some.
    """
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(str(PurePosixPath(n).parent), []).append(n)
    main = max(groups, key=lambda g: (len(groups[g]), -g.count("/")))
    frames = sorted(groups[main], key=natural_key)
    others = [n for n in names if n not in set(frames)]
    rest = None
    if len(others) == 1 and len(frames) > 1:
        rest = others[0]
    elif others:
        raise SkingimError(f"mesh files in several folders ({', '.join(sorted(groups))}); "
                           "expected one folder of frames and at most one rest mesh")
    if rest is None and len(frames) > 1:
        stems = [PurePosixPath(n).stem for n in frames]
        named = [n for n, s in zip(frames, stems, strict=True) if _REST_STEM.match(s)]
        digitless = [n for n, s in zip(frames, stems, strict=True) if not re.search(r"\d", s)]
        if len(named) == 1:
            rest = named[0]
        elif len(digitless) == 1:
            rest = digitless[0]
        if rest is not None:
            frames.remove(rest)
    return frames, rest


def _load_sequence(names: list[str], read: Callable[[str], bytes], label: Callable[[str], str],
                   lazy: bool = False) -> Animation:
    if not names:
        raise SkingimError("no OBJ or PLY frames found")
    frames, rest_name = _split_rest(names)
    if lazy and len(frames) > 1:
        return _lazy_sequence(frames, rest_name, read, label)
    Ps, Fs = [], []
    for n in frames:
        V, F = parse_mesh(read(n), label(n))
        Ps.append(V)
        Fs.append(F)
    rest = None
    if rest_name is not None:
        rest, Fr = parse_mesh(read(rest_name), label(rest_name))
        anim = validate_frames([rest] + Ps, [Fr] + Fs, [label(rest_name)] + [label(n) for n in frames],
                               first_is_rest=True)
        return anim
    return validate_frames(Ps, Fs, [label(n) for n in frames])


def _lazy_sequence(frames: list[str], rest_name: str | None, read, label) -> Animation:
    """The frames as a `FileFrames` source: the first frame (and the rest mesh) read and checked now."""
    from skingim.io.frames import FileFrames

    def where(i: int) -> str:
        return f"{label(frames[i])} (frame {i})"

    V0, F0 = parse_mesh(read(frames[0]), label(frames[0]))
    if rest_name is not None:
        rest, Fr = parse_mesh(read(rest_name), label(rest_name))
        head = validate_frames([rest, V0], [Fr, F0], [label(rest_name), label(frames[0])], first_is_rest=True)
    else:
        head = validate_frames([V0], [F0], [where(0)])
    head.P = FileFrames(len(frames), lambda i: parse_mesh(read(frames[i]), label(frames[i])), where,
                        head.P[0], head.F)
    return head


def _load_folder(path: Path, lazy: bool = False) -> Animation:
    if (path / "anim.npz").is_file():
        anim = _load_npz(path / "anim.npz", lazy)
        if (path / "rest.obj").is_file() and anim.rest is None:
            V, F = read_mesh(path / "rest.obj")
            if V.shape == anim.P.shape[1:] and np.array_equal(F, anim.F) and np.all(np.isfinite(V)):
                anim.rest = V
            else:
                anim.warnings.append(f"{path / 'rest.obj'}: does not match anim.npz, ignored")
        return anim
    names = sorted(
        p.relative_to(path).as_posix()
        for p in path.rglob("*")
        if p.suffix.lower() in FRAME_SUFFIXES and p.is_file()
        and not any(part.startswith(".") for part in p.relative_to(path).parts)
    )
    if not names:
        raise SkingimError(f"{path}: no OBJ or PLY frames in this folder")
    return _load_sequence(names, lambda n: _read_bytes(path / n), lambda n: str(path / n), lazy)


def _load_tar(path: Path) -> Animation:
    try:
        tf = tarfile.open(path, "r:*")
    except (tarfile.TarError, OSError, EOFError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__  # tarfile's messages span lines
        if "could not be opened successfully" in reason:  # tarfile lists every method it tried
            reason = "not a tar archive, plain or gzip / bzip2 / xz compressed"
        if path.stat().st_size == 0:
            reason = "empty file"
        raise FormatError(f"{path}: unreadable archive ({reason})") from None
    # Read the members in archive order: seeking backwards in a gzip stream decompresses it again.
    # The frames read are bounded (ARCHIVE_RATIO times the archive's size, at least ARCHIVE_FLOOR):
    # a small compressed archive cannot make the reader hold gigabytes.
    budget = max(ARCHIVE_FLOOR, ARCHIVE_RATIO * path.stat().st_size)
    blobs: dict[str, bytes] = {}
    total = 0
    with tf:
        try:
            for m in tf:
                parts = PurePosixPath(m.name).parts
                if m.isfile() and m.name.lower().endswith(FRAME_SUFFIXES) and not any(
                    part.startswith(".") for part in parts
                ):
                    if total + m.size > budget:
                        raise FormatError(f"{path}: the frames expand to more than {budget} bytes ("
                                          f"{ARCHIVE_RATIO} times the archive's size, at least "
                                          f"{ARCHIVE_FLOOR >> 20} MiB; {m.name} holds {m.size}): a "
                                          "compression bomb, or unpack it and give the folder")
                    data = tf.extractfile(m).read(m.size)  # the header's size, never more
                    total += len(data)
                    blobs[m.name] = data
        except (tarfile.TarError, OSError, EOFError, zlib.error) as exc:
            raise FormatError(f"{path}: corrupt archive ({exc})") from None
    if not blobs:
        raise SkingimError(f"{path}: no OBJ or PLY frames in this archive")
    return _load_sequence(sorted(blobs), blobs.pop, lambda n: f"{path}:{n}")


# ----------------------------------------------------------------------------------------------
# npz


def _load_npz(path: Path, lazy: bool = False) -> Animation:
    try:
        with np.load(path, allow_pickle=False) as d:
            keys = set(d.files)
            missing = {"vertices", "faces"} - keys
            if missing:
                raise FormatError(f"{path}: npz lacks {', '.join(sorted(missing))} "
                                  "(expected vertices (k,n,3), faces (m,3), fps)")
            if lazy:
                from skingim.io.frames import npz_frames

                P = npz_frames(path)
            else:
                P = np.asarray(d["vertices"], dtype=np.float64)
            F = np.asarray(d["faces"])
            fps = check_fps(d["fps"], f"{path} (fps)") if "fps" in keys else 30.0
            rest = np.asarray(d["rest"], dtype=np.float64) if "rest" in keys else None
            skel = None
            if {"skeleton_R", "skeleton_T", "skeleton_W"} <= keys:
                skel = Skeleton(
                    R=np.asarray(d["skeleton_R"], dtype=np.float64),
                    T=np.asarray(d["skeleton_T"], dtype=np.float64),
                    W=np.asarray(d["skeleton_W"], dtype=np.float64),
                    names=[str(s) for s in d["skeleton_names"]] if "skeleton_names" in keys else [],
                    parents=np.asarray(d["skeleton_parents"], dtype=np.int64)
                    if "skeleton_parents" in keys else None,
                    rest=np.asarray(d["skeleton_rest"], dtype=np.float64)
                    if "skeleton_rest" in keys else None,
                )
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        if isinstance(exc, SkingimError):
            raise
        raise FormatError(f"{path}: unreadable npz ({exc})") from None
    if P.ndim != 3 or P.shape[-1] != 3:
        raise FormatError(f"{path}: vertices has shape {P.shape}, expected (frames, n, 3)")
    if F.ndim != 2 or F.shape[-1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise FormatError(f"{path}: faces has shape {F.shape} dtype {F.dtype}, expected (m, 3) integers")
    if lazy:  # the first frame now, every other one as it is read (NaN checks in `NpyFrames`)
        anim = validate_frames([P[0]], [F], [f"{path}"], stacked=True)
        anim.P = P
    else:
        anim = validate_frames(list(P), [F] * len(P), [f"{path}"] * len(P), stacked=True)
    anim.fps = fps
    if rest is not None:
        _check_array(rest, f"{path} (rest)", anim.n_vertices)
        anim.rest = rest
    anim.skeleton = skel
    return anim


# ----------------------------------------------------------------------------------------------
# validation


def _check_array(V: np.ndarray, where: str, n: int | None = None) -> None:
    if V.ndim != 2 or V.shape[1] != 3:
        raise SkingimError(f"{where}: vertices have shape {V.shape}, expected (n, 3)")
    if len(V) == 0:
        raise SkingimError(f"{where}: no vertices")
    if n is not None and len(V) != n:
        raise SkingimError(f"{where}: {len(V)} vertices, expected {n}")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise SkingimError(f"{where}: vertex {int(np.argmax(bad))} has a NaN or infinite coordinate "
                           f"({int(bad.sum())} such vertices)")


def validate_frames(Ps: list[np.ndarray], Fs: list[np.ndarray], sources: list[str], *,
                    first_is_rest: bool = False, stacked: bool = False) -> Animation:
    """Check frames for a common mesh and build the Animation.

    Parameters
    ----------
    Ps : list of (n,3) float arrays, one per frame
    Fs : list of (m,3) int arrays, one per frame (must all be equal)
    sources : file name of every frame, for the messages
    first_is_rest : the first entry is a rest mesh (goes to Animation.rest, not into P)
    stacked : all frames come from one file (messages name the frame index)

    Raises
    ------
    SkingimError (one line naming the file and frame) for differing vertex counts or faces, NaN or
    infinite coordinates, no vertices, no faces, or face indices out of range.
    """
    if not Ps:
        raise SkingimError("no frames")

    def where(k: int) -> str:
        if first_is_rest:
            return f"{sources[k]} (rest mesh)" if k == 0 else f"{sources[k]} (frame {k - 1})"
        return f"{sources[k]} (frame {k})" if stacked or len(Ps) > 1 else sources[k]

    F0 = np.asarray(Fs[0])
    n0 = len(Ps[0])
    _check_array(np.asarray(Ps[0]), where(0))
    if F0.ndim != 2 or F0.shape[1] != 3 or len(F0) == 0:
        raise SkingimError(f"{where(0)}: no faces (at least one triangle is needed)")
    if F0.min() < 0 or F0.max() >= n0:
        bad = int(np.argmax((F0 < 0).any(axis=1) | (F0 >= n0).any(axis=1)))
        raise SkingimError(f"{where(0)}: face {bad} has vertex index {F0[bad].tolist()} out of range "
                           f"0..{n0 - 1}")
    for k in range(1, len(Ps)):
        _check_array(np.asarray(Ps[k]), where(k))
        if len(Ps[k]) != n0:
            raise SkingimError(f"{where(k)}: {len(Ps[k])} vertices, but {where(0)} has {n0}")
        if Fs[k] is not Fs[0] and (Fs[k].shape != F0.shape or not np.array_equal(Fs[k], F0)):
            if len(Fs[k]) != len(F0):
                raise SkingimError(f"{where(k)}: {len(Fs[k])} faces, but {where(0)} has {len(F0)}")
            bad = int(np.argmax((Fs[k] != F0).any(axis=1)))
            raise SkingimError(f"{where(k)}: face {bad} is {Fs[k][bad].tolist()}, but {F0[bad].tolist()} "
                               f"in {where(0)} (the faces must be the same in every frame)")
    P = np.stack(Ps).astype(np.float64, copy=False)
    anim = Animation(P=P[1:] if first_is_rest else P, F=F0.astype(np.int64))
    if first_is_rest:
        anim.rest = P[0]
    unref = n0 - len(np.unique(anim.F))
    if unref:
        anim.warnings.append(f"{sources[0]}: {unref} unreferenced vertices (in no face)")
    return anim


# ----------------------------------------------------------------------------------------------
# writers


def save_animation(anim: Animation, path, format: str | None = None, *, precision: int = 9) -> Path:
    """Write an animation.

    Parameters
    ----------
    anim : Animation
    path : target. `x.npz` (or format="npz"): the shared schema (vertices float32, faces int32, fps),
        plus `rest` and `skeleton_*` arrays when present. Otherwise a folder of frame_0000.obj ...
        (format "obj", the default) or frame_0000.ply ... (format "ply": binary little-endian float32);
        a path ending in .obj/.ply writes a one-frame animation as that single file.
    precision : significant digits of OBJ coordinates (9 is exact for float32 data, 17 for float64)

    Returns
    -------
    The written path. Output goes to a temporary sibling first and is renamed when complete, so a
    failure leaves no partial output. An existing file target is replaced; an existing folder target
    is accepted only when empty or holding nothing but frame files (`skingim.outputs`), so a folder
    of other files is never emptied.
    """
    from skingim.outputs import FrameFolder, atomic_file, claim_frame_folder

    path = Path(path)
    fmt = (format or "").lower().lstrip(".")
    suffix = path.suffix.lower()
    if not fmt:
        fmt = {".npz": "npz", ".ply": "ply"}.get(suffix, "obj")
    if fmt not in ("obj", "ply", "npz"):
        raise SkingimError(f"unknown output format {format!r} (expected obj, ply or npz)")
    if suffix in (".obj", ".ply") and fmt != "npz" and anim.n_frames > 1:
        raise SkingimError(f"{path}: a {anim.n_frames}-frame animation goes to a folder (or .npz), "
                           f"not one {suffix} file")
    if fmt == "npz" or suffix in (".obj", ".ply"):
        if path.is_dir():
            raise SkingimError(f"{path}: is a folder; give a file name")
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(path) as fh:
            if fmt == "npz":
                write_npz(anim, fh)
            else:
                fh.write(format_obj(anim.P[0], anim.F, precision) if fmt == "obj"
                         else format_ply(anim.P[0], anim.F))
        return path
    claim_frame_folder(path)
    with FrameFolder(path) as folder:
        width = max(4, len(str(anim.n_frames - 1)))
        for k in range(anim.n_frames):
            data = format_obj(anim.P[k], anim.F, precision) if fmt == "obj" else format_ply(anim.P[k], anim.F)
            folder.write(f"frame_{k:0{width}d}.{fmt}", data)
        if anim.rest is not None:
            data = format_obj(anim.rest, anim.F, precision) if fmt == "obj" else format_ply(anim.rest, anim.F)
            # Outside the frame folder naming: the reader takes a 'rest' stem as the rest mesh.
            folder.write(f"rest.{fmt}", data)
    return path


def write_npz_frames(frames, k: int, n: int, F: np.ndarray, fps: float, fh) -> int:
    """Write frames (an iterable of (n,3) arrays, k of them) to the open binary file `fh` in the
    shared npz schema, one frame at a time: the vertices member is a deflated .npy whose header
    declares (k, n, 3) float32, so memory does not grow with k. Returns the frames written
    (SkingimError when the iterable holds other than k)."""
    import zipfile as zf

    count = 0
    with zf.ZipFile(fh, "w", compression=zf.ZIP_DEFLATED) as z:
        with z.open("vertices.npy", "w", force_zip64=True) as m:
            np.lib.format.write_array_header_1_0(
                m, {"descr": "<f4", "fortran_order": False, "shape": (int(k), int(n), 3)})
            for V in frames:
                V = np.ascontiguousarray(V, dtype="<f4")
                if V.shape != (n, 3) or count >= k:
                    raise SkingimError(f"frame {count}: shape {V.shape} or count beyond the {k} declared")
                m.write(V.tobytes())
                count += 1
        if count != k:
            raise SkingimError(f"{count} frames written, {k} declared")
        for name, arr in (("faces", np.asarray(F, dtype=np.int32)), ("fps", np.float64(fps))):
            with z.open(f"{name}.npy", "w") as m:
                np.lib.format.write_array(m, np.asanyarray(arr), allow_pickle=False)
    return count


def write_npz(anim: Animation, fh) -> None:
    """Write `anim` to the open binary file `fh` in the shared npz schema."""
    arrays = {
        "vertices": np.asarray(anim.P, dtype=np.float32),
        "faces": np.asarray(anim.F, dtype=np.int32),
        "fps": np.float64(anim.fps),
    }
    if anim.rest is not None:
        arrays["rest"] = np.asarray(anim.rest, dtype=np.float64)
    s = anim.skeleton
    if s is not None:
        arrays.update(skeleton_R=s.R, skeleton_T=s.T, skeleton_W=s.W,
                      skeleton_names=np.array(list(s.names), dtype=str))
        if s.parents is not None:
            arrays["skeleton_parents"] = np.asarray(s.parents, dtype=np.int64)
        if s.rest is not None:
            arrays["skeleton_rest"] = np.asarray(s.rest, dtype=np.float64)
    np.savez_compressed(fh, **arrays)
