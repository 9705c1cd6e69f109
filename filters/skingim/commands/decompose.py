"""`skingim decompose PATH --bones B -o skel.json`: SSDR skinning decomposition of an animation."""

from __future__ import annotations

from pathlib import Path

from skingim.errors import SkingimError


def register(subparsers) -> None:
    from skingim.commands.inputs import add_input_options
    from skingim.decompose import DecomposeParams

    d = DecomposeParams()
    p = subparsers.add_parser(
        "decompose",
        help="skinning decomposition (rigid bones, sparse weights) of an animation",
        description="Fit rigid bones and sparse skinning weights (at most --max-influences per vertex) "
        "to a mesh animation by smooth skinning decomposition with rigid bones (Le & Deng 2012) and "
        "write the skeleton as versioned JSON.",
    )
    p.add_argument("path", help="animation file or folder (anything `skingim info` reads)")
    p.add_argument("--bones", type=int, required=True, help="number of bones, >= 1")
    p.add_argument("--iterations", type=int, default=d.iterations,
                   help=f"alternations of bone and weight updates (default {d.iterations}, >= 0)")
    p.add_argument("--max-influences", type=int, default=d.max_influences,
                   help=f"non-zero weights per vertex (default {d.max_influences}, 1..8)")
    p.add_argument("--seed", type=int, default=d.seed, help=f"random seed (default {d.seed})")
    p.add_argument("--smoothness", type=float, default=d.smoothness,
                   help=f"Laplacian smoothness of the weights (default {d.smoothness:g}, >= 0)")
    p.add_argument("--frame0-rest", action="store_true",
                   help="use frame 0 as rest pose even when the input has its own rest mesh")
    p.add_argument("-o", "--output", required=True, help="skeleton JSON to write")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    add_input_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def _load(path: str, **options):
    try:
        from skingim.io import load_animation
    except ImportError:  # pragma: no cover - fallback before skingim.io existed
        load_animation = None
    if load_animation is not None:
        return load_animation(path, **options)
    import numpy as np

    from skingim.animation import Animation

    try:
        with np.load(path) as z:
            return Animation(P=z["vertices"].astype(np.float64), F=z["faces"].astype(np.int64),
                             fps=float(z["fps"]), name=Path(path).stem)
    except (OSError, KeyError, ValueError) as exc:
        raise SkingimError(f"{path}: cannot read animation ({exc})") from None


def run(args) -> dict:
    from skingim.decompose import DecomposeParams, decompose, params_dict, write_skeleton_json
    from skingim.outputs import apply_umask, claim_file, install_signal_handlers
    from skingim.progress import TqdmProgress, null_progress

    install_signal_handlers()

    params = DecomposeParams(
        bones=args.bones,
        iterations=args.iterations,
        max_influences=args.max_influences,
        seed=args.seed,
        smoothness=args.smoothness,
    ).validate()
    out = claim_file(args.output, inputs=[args.path, args.mesh], force=args.force, create=False)
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise SkingimError(f"{out}: the folder {out.parent} does not exist")
    from skingim.commands.inputs import input_options

    anim = _load(args.path, **input_options(args))
    from skingim.io import require_surface

    require_surface(anim.rest_pose, anim.F, str(args.path))
    if params.bones > anim.n_vertices:
        raise SkingimError(f"{args.path}: --bones {params.bones} exceeds its {anim.n_vertices} vertices")
    rest = None if args.frame0_rest else anim.rest
    progress = null_progress if args.no_progress else TqdmProgress("decompose")
    try:
        dec = decompose(anim.P, anim.F, params, progress=progress, rest=rest)
    finally:
        if isinstance(progress, TqdmProgress):
            progress.close()
    result = {
        "input": str(args.path),
        "output": str(out),
        "frames": anim.n_frames,
        "vertices": anim.n_vertices,
        **dec.metrics(),
        "params": params_dict(params),
    }
    extra = {"rest": dec.V.tolist(), "params": params_dict(params), "metrics": dec.metrics()}
    write_skeleton_json(out, dec.to_skeleton(), extra)
    apply_umask(out)  # the writer's mkstemp leaves 0600
    return result
