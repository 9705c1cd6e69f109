"""`skingim gim`: the multi-chart geometry image of one frame."""

from __future__ import annotations

import time


def register(sub) -> None:
    from skingim.commands.inputs import add_input_options

    p = sub.add_parser("gim", help="build the multi-chart geometry image of one frame",
                       description="Build the multi-chart geometry image (MCGIM) of one frame of a mesh "
                       "or animation; writes gim.json, gim.png and reconstructed.ply into DIR.")
    p.add_argument("path", help="mesh or animation (OBJ/PLY folder, .tar.gz, .npz, .glb, single mesh)")
    p.add_argument("--frame", type=int, default=0, help="frame to convert (default 0)")
    p.add_argument("--width", type=int, default=256, help="image width W, 32 to 1024 (default 256)")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--normals", action="store_true", help="also write an 8-bit normal map")
    p.add_argument("--max-cost", type=float, default=None,
                   help="xatlas chart growth cost limit (larger: fewer, larger charts; xatlas default 2)")
    add_input_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.set_defaults(func=run)


GIM_OUTPUTS = ("gim.json", "gim.png", "normals.png", "reconstructed.ply")


def run(args) -> dict:
    from pathlib import Path

    from skingim.animation import Animation
    from skingim.errors import SkingimError
    from skingim.gim import generate_gim, gim_report
    from skingim.io import load_animation, require_surface, save_animation
    from skingim.outputs import apply_umask, claim_frame_folder, install_signal_handlers
    from skingim.progress import TqdmProgress

    install_signal_handlers()
    out = claim_frame_folder(args.output, inputs=[args.path], ours=lambda n: n in GIM_OUTPUTS,
                             what="geometry-image outputs")
    if not 32 <= args.width <= 1024:
        raise SkingimError(f"{args.path}: --width {args.width} is outside 32..1024")
    if args.max_cost is not None and not args.max_cost > 0:
        raise SkingimError(f"{args.path}: --max-cost {args.max_cost} must be positive")
    from skingim.commands.inputs import input_options

    anim = load_animation(args.path, **input_options(args))
    if not 0 <= args.frame < anim.n_frames:
        raise SkingimError(f"{args.path}: frame {args.frame} out of range (the file has {anim.n_frames})")
    V, F = anim.P[args.frame], anim.F
    require_surface(V, F, f"{args.path} (frame {args.frame})")
    chart_options = {} if args.max_cost is None else {"max_cost": args.max_cost}
    t0 = time.perf_counter()
    bar = TqdmProgress("geometry image")
    gi = generate_gim(V, F, width=args.width, chart_options=chart_options, normals=args.normals,
                      progress=bar)
    Vr, Fr = gi.reconstruct()
    seconds = time.perf_counter() - t0
    sizes = gi.save(out)
    save_animation(Animation(P=Vr[None], F=Fr), Path(out) / "reconstructed.ply")
    for name in GIM_OUTPUTS:  # gim's writer uses mkstemp (0600): give them the umask's mode
        if (Path(out) / name).exists():
            apply_umask(Path(out) / name)
    return gim_report(gi, V, F, sizes=sizes, seconds=seconds)
