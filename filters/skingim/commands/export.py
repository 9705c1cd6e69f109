"""`skingim export IN -o OUT.glb|.gltf|.usda|.usdc|.usdz`: a skinned, morphing glTF 2.0 or UsdSkel file.

IN is an animation (encoded on the way with the encoder's options, which this command takes too)
or a `.sgim`. The export fits bind-pose morph targets so that every vertex of every frame stays
within ``--target-error`` (percent of the frame's bbox diagonal; default the encoder's correction
threshold) and reports the error it reached; a bound it cannot reach is one error line (exit 2) and
no file, unless ``--force``, which writes the closest file and still exits 2. ``--force`` also
replaces an existing output.
"""

from __future__ import annotations

import json
import sys


def register(sub) -> None:
    from skingim.codec.settings import cli_arguments

    p = sub.add_parser("export", help="export to glTF 2.0 (skin, morph targets) or USD (UsdSkel)",
                       description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("path", help="animation (OBJ/PLY folder, .tar.gz, .npz, .glb, ...) or .sgim")
    p.add_argument("-o", "--output", required=True, help="output .glb, .gltf, .usda, .usdc or .usdz")
    p.add_argument("--morph-targets", type=int, default=None,
                   help="morph targets to write (default: the fewest that keep the bound)")
    p.add_argument("--compress", choices=("none", "quantize", "meshopt", "draco"), default="none",
                   help="glTF: gltfpack with KHR_mesh_quantization (quantize) and EXT_meshopt_compression "
                   "(meshopt); draco (.glb, the smallest): the mesh in KHR_draco_mesh_compression, the "
                   "morph targets and the animation in EXT_meshopt_compression; the error is measured "
                   "after it, on the positions three.js computes")
    p.add_argument("--normals", choices=("auto", "compute", "none"), default="auto",
                   help="auto: the input's normals, none when it has none (viewers shade flat or compute "
                   "their own); compute: the input's, else computed from the bind mesh; none")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output; write the closest file when the bound is not reached")
    cli_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.set_defaults(func=run)


def run(args) -> dict:
    from skingim.codec.settings import EncodeSettings, options
    from skingim.errors import SkingimError
    from skingim.export.api import export_animation, output_format
    from skingim.outputs import claim_file, install_signal_handlers
    from skingim.progress import TqdmProgress

    output_format(args.output)
    settings = EncodeSettings.from_options(**{name: getattr(args, name) for name, _, _ in options()})
    settings.validate()
    install_signal_handlers()
    claim_file(args.output, inputs=[args.path, args.skeleton], force=args.force)
    bar = TqdmProgress("export")  # a bar only when stderr is a terminal
    try:
        out = export_animation(args.path, args.output, settings, morph_targets=args.morph_targets,
                               compress=args.compress, normals=args.normals, force=args.force,
                               progress=bar)
    finally:
        bar.close()
    if not out["bound_reached"]:
        if args.json:
            # the report holds plain numbers and lists only (the CLI prints nothing after an error)
            sys.stdout.write(json.dumps(out, separators=(",", ":")) + "\n")
        raise SkingimError(f"{args.path}: the bound {out['target_error_pct']:g} % is not reached "
                           f"({out['max_error_pct']:.4g} % with {out['morph_targets']} morph targets); "
                           f"{args.output} written anyway (--force)")
    if not args.json:  # the per-frame list is for --json
        out = {key: v for key, v in out.items() if key != "frame_errors_pct"}
    return out
