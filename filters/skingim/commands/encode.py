"""`skingim encode PATH -o OUT.sgim`: compress a mesh animation (skinning + differential texture).

The encoder options are generated from `skingim.codec.settings.EncodeSettings`; this module adds
only the input, the output and the reporting flags.
"""

from __future__ import annotations


def register(sub) -> None:
    from skingim.codec.settings import cli_arguments
    from skingim.commands.inputs import add_input_options

    p = sub.add_parser(
        "encode", help="compress a mesh animation into a .sgim stream",
        description="By default the input's own vertices and faces are kept: a skinning "
        "decomposition (48 bones, linear blend skinning; or the input's own skin or a --skeleton), "
        "the rest mesh, weights and per-frame bone poses are coded, then closed-loop corrections "
        "keep every vertex of every frame within the error bound (0.3 % of that frame's bbox "
        "diagonal: --max-texel-error, or --target-error). The paper's pipeline (a geometry image of "
        "the rest pose and a differential-texture video) is --rest-domain gim / --dt on, or "
        "--connectivity gim for the geometry image's own mesh.")
    p.add_argument("path", help="animation (OBJ/PLY folder, .tar.gz, .npz, .glb, .abc, .usd*, .fbx, "
                   ".pc2/.mdd, ...)")
    out = p.add_argument_group("input and output")
    out.add_argument("-o", "--output", required=True, help="output .sgim file")
    out.add_argument("--force", action="store_true", help="replace an existing output file")
    add_input_options(out)
    out.add_argument("--json", action="store_true", help="print one JSON object on one line")
    bars = out.add_mutually_exclusive_group()
    bars.add_argument("--progress", action="store_true", default=None,
                      help="progress bar on stderr even when it is not a terminal")
    bars.add_argument("--no-progress", dest="progress", action="store_false",
                      help="no progress bar (default: a bar only when stderr is a terminal)")
    cli_arguments(p)
    p.set_defaults(func=run)


def run(args) -> dict:
    from skingim.codec.encoder import encode_animation
    from skingim.codec.settings import settings_from_args
    from skingim.io import load_animation, require_surface
    from skingim.outputs import claim_file, install_signal_handlers
    from skingim.progress import TqdmProgress, null_progress

    settings = settings_from_args(args)
    settings.validate()  # before loading the input: a bad option costs nothing
    install_signal_handlers()
    claim_file(args.output, inputs=[args.path, args.skeleton, args.mesh], force=args.force)
    from skingim.commands.inputs import input_options

    # frames read as the encoder needs them
    anim = load_animation(args.path, lazy=True, **input_options(args))
    require_surface(anim.rest_pose, anim.F, str(args.path))  # nothing to parameterize otherwise
    bar = null_progress if args.progress is False else TqdmProgress("encode", force=bool(args.progress))
    try:
        out = encode_animation(anim, args.output, settings, progress=bar)
    finally:
        if isinstance(bar, TqdmProgress):
            bar.close()
    return {"input": str(args.path), **out}
