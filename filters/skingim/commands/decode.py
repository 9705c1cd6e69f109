"""`skingim decode IN.sgim -o OUT`: play a .sgim stream back into mesh frames."""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

from skingim.errors import FormatError, SkingimError


def parse_frames(spec: str | None, k: int) -> tuple[int, int]:
    """'A:B' (either side optional, Python slice semantics without step) -> (start, stop)."""
    if spec is None:
        return 0, k
    try:
        a, b = spec.split(":") if ":" in spec else (spec, str(int(spec) + 1))
        start = int(a) if a.strip() else 0
        stop = int(b) if b.strip() else k
    except ValueError:
        raise SkingimError(f"--frames must look like A:B, got {spec!r}") from None
    if start < 0:
        start += k
    if stop < 0:
        stop += k
    if not (0 <= start < stop <= k):
        raise SkingimError(f"--frames {spec} is outside the {k} frames of the stream")
    return start, stop


@contextlib.contextmanager
def naming(path):
    """Errors raised inside the block name `path` (prefixed when their message does not) and stay
    on one line (a CR or LF from the file is escaped); a MemoryError becomes one such line instead
    of a traceback."""
    p = str(path)
    try:
        yield
    except SkingimError as exc:
        msg = str(exc)
        one = msg.replace("\r", "\\r").replace("\n", "\\n")  # text from the file stays on one line
        if one == msg and msg.startswith(p):
            raise
        raise type(exc)(one if one.startswith(p) else f"{p}: {one}") from None
    except MemoryError:
        raise SkingimError(f"{p}: out of memory while decoding (the stream's declared size exceeds "
                           "this machine; see SKINGIM_MAX_* in docs/format.md)") from None


def register(sub) -> None:
    p = sub.add_parser("decode", help="decode a .sgim stream into mesh frames",
                       description="Reconstruct frames from a .sgim file alone (Algorithm 1). A folder "
                       "output must be new, empty, or hold only frames of an earlier decode.")
    # "--frames -3:" is a value, not an option (argparse only knows plain negative numbers)
    p._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?\d*:-?\d*$")
    p.add_argument("input", help=".sgim file")
    p.add_argument("-o", "--output", required=True, help="output: folder (ply/obj) or .npz file")
    p.add_argument("--format", choices=["ply", "obj", "npz"], default=None,
                   help="output format (default: npz if OUT ends in .npz, else ply)")
    p.add_argument("--frames", default=None, help="frame range A:B (default all; -3: the last three)")
    p.add_argument("--no-dt", action="store_true", help="skinning only")
    p.add_argument("--force", action="store_true", help="replace an existing .npz output file")
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.set_defaults(func=run)


def finite_frames(frames):
    """The decoded frames, unchanged, refusing any coordinate that is not finite in float32 (the
    npz and PLY outputs' type): a stream whose numbers overflow is corrupt or hostile, and a frame
    of NaN is never written."""
    import numpy as np

    for k, V in enumerate(frames):
        with np.errstate(over="ignore", invalid="ignore"):
            ok = np.isfinite(np.asarray(V).astype(np.float32)).all()
        if not ok:
            raise SkingimError(f"frame {k} decodes to non-finite coordinates (corrupt stream)")
        yield V


def _surface_files(sf) -> tuple[dict, list, str | None]:
    """The files beside textured frames: ({name: bytes} of materials.mtl and the images, material
    names, the first image's file name)."""
    from skingim.codec.surface import base_color_image, image_file_name

    images = [image_file_name(i, mime) for i, (mime, _) in enumerate(sf.images)]
    files = {name: data for name, (_, data) in zip(images, sf.images, strict=True)}
    names, mtl = [], []
    for i, mat in enumerate(sf.materials):
        name = f"material_{i}"
        names.append(name)
        pbr = mat.get("pbrMetallicRoughness", {})
        r, g, b, a = (list(pbr.get("baseColorFactor", [1, 1, 1, 1])) + [1, 1, 1, 1])[:4]
        mtl.append(f"newmtl {name}\nKd {r:.6g} {g:.6g} {b:.6g}\nd {a:.6g}\n")
        src = base_color_image(sf, mat)
        if src is not None:
            mtl.append(f"map_Kd {images[src]}\n")
    if names:
        files["materials.mtl"] = "".join(mtl).encode("ascii")
    return files, names, images[0] if images else None


def _write_folder(frames, faces, out: Path, fmt: str, n_frames: int, d=None, start: int = 0) -> int:
    """Stream frames into `out` through `outputs.FrameFolder` (nothing in `out` changes on failure).
    With a decoder `d` whose file has a surface, the frames carry its UVs and normals (the normals
    of each frame by the file's rule) and the folder its materials.mtl and images."""
    from skingim.io.obj import format_obj
    from skingim.io.ply import format_ply
    from skingim.outputs import FrameFolder

    sf = None if d is None else d.surface
    files, names, texture = _surface_files(sf) if sf is not None else ({}, [], None)
    uv = sf.uv[0] if sf is not None and sf.uv else None
    count = 0
    width = max(4, len(str(n_frames - 1)))
    with FrameFolder(out) as folder:
        for name, data in files.items():
            folder.write(name, data)
        for k, V in enumerate(finite_frames(frames)):
            N = d.frame_normals(start + k, V) if sf is not None else None
            if fmt == "obj":
                data = format_obj(V, faces, 9, uv=uv, normals=N, mtllib="materials.mtl" if names else None,
                                  face_material=None if sf is None else sf.face_material,
                                  material_names=names)
            else:
                data = format_ply(V, faces, uv=uv, normals=N, texture=texture)
            folder.write(f"frame_{k:0{width}d}.{fmt}", data)
            count += 1
    return count


# suffixes of single-file formats decode does not write: such an output name is a mistake, not a folder
_NOT_WRITTEN = (".glb", ".gltf", ".usd", ".usda", ".usdc", ".usdz", ".obj", ".ply", ".off", ".stl", ".fbx",
                ".abc", ".dae", ".pc2", ".mdd", ".md2", ".sgim", ".zip", ".gz", ".tgz", ".tar")


def check_output_name(output, fmt: str) -> None:
    """Refuse an output whose suffix names a file format other than the one `fmt` writes (a folder
    of PLY / OBJ frames, or one .npz): `-o out.glb` would otherwise become a folder named out.glb."""
    name = str(output).rstrip("/\\")
    suffix = Path(name).suffix.lower()
    if suffix not in _NOT_WRITTEN:
        return
    what = "one .npz file" if fmt == "npz" else f"a folder of {fmt.upper()} frames"
    raise SkingimError(f"{output}: decode writes {what}, not a {suffix} file: for glTF / USD use "
                       f"`skingim export`; else give a folder name (--format ply / obj) or an .npz file")


def run(args) -> dict:
    from skingim.outputs import claim_file, claim_frame_folder, install_signal_handlers

    install_signal_handlers()
    fmt = args.format or ("npz" if str(args.output).endswith(".npz") else "ply")
    from skingim.outputs import check_not_input

    check_not_input(Path(args.output), [args.input])  # "would overwrite the input" comes first
    check_output_name(args.output, fmt)
    if fmt == "npz":
        out = claim_file(args.output, inputs=[args.input], force=args.force, create=False)
    else:
        out = claim_frame_folder(args.output, inputs=[args.input])
    with naming(args.input):  # the Decoder checks the file before it allocates anything
        return _decode(args, out, fmt)


def _decode(args, out: Path, fmt: str) -> dict:
    import time

    from skingim.codec.decoder import Decoder
    from skingim.io import write_npz_frames
    from skingim.outputs import atomic_file

    with Decoder(args.input) as d:
        start, stop = parse_frames(args.frames, d.n_frames)
        whole = d.available_frames
        if stop > whole:  # a file cut off inside its segments: say what it still holds
            tail = d.reader.tail_error or "cut off"
            have = (f"only frames 0:{whole} are whole; decode them with --frames "
                    f"{start if start < whole else 0}:{whole}") if whole else "no frame is whole"
            raise FormatError(f"{args.input}: frames {start}:{stop} asked, the file holds {d.n_frames} but "
                              f"{tail}: {have}")
        t0 = time.perf_counter()
        frames = d.frames(start, stop, dt=not args.no_dt)
        if fmt == "npz":  # one (k,n,3) float32 array, written frame by frame
            with atomic_file(out) as fh:
                count = write_npz_frames(finite_frames(frames), stop - start, d.n_vertices, d.faces,
                                         d.fps, fh)
        else:  # frame files are streamed: memory does not grow with the frame count
            count = _write_folder(frames, d.faces, out, fmt, stop - start, d, start)
        seconds = time.perf_counter() - t0
        nv, nf = d.n_vertices, len(d.faces)
    return {"input": str(args.input), "output": str(out), "format": fmt, "frames": count,
            "vertices": int(nv), "faces": int(nf), "seconds": seconds,
            "frames_per_second": count / max(seconds, 1e-9)}
