"""`skingim encode PATH -o OUT.sgim`: compress a mesh animation (skinning + differential texture)."""

from __future__ import annotations


def register(sub) -> None:
    from skingim.encoder import DEFAULTS

    p = sub.add_parser("encode", help="compress a mesh animation into a .sgim stream",
                       description="Static conversion (geometry image, skeleton, skinning maps, centers "
                       "of rotation), then per frame the pose and the differential texture, video coded.")
    p.add_argument("path", help="animation (OBJ/PLY folder, .tar.gz, .npz, .glb, ...)")
    p.add_argument("-o", "--output", required=True, help="output .sgim file")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.add_argument("--width", type=int, default=DEFAULTS["width"],
                   help="geometry image width W (default: automatic from the vertex count, 64 for "
                   "horse_gallop; 128 with --connectivity gim)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--bones", type=int, default=DEFAULTS["bones"],
                   help=f"bones of the skinning decomposition (default {DEFAULTS['bones']})")
    g.add_argument("--skeleton", help="skeleton JSON (skingim decompose -o) instead of decomposing")
    p.add_argument("--skinning", choices=["auto", "orcs", "dqs", "lbs"], default=DEFAULTS["skinning"],
                   help="skinning of the texels (default auto: orcs with a given skeleton, lbs with "
                   "the decomposition, which is fitted for lbs)")
    p.add_argument("--codec", default=None, help="DT video codec: mpeg4, mpeg4q, x265, svtav1, vp9, ffv1 "
                   f"(default {DEFAULTS['codec']})")
    q = p.add_mutually_exclusive_group()
    q.add_argument("--quality", type=int, default=None,
                   help="codec quality (crf / qscale; default svtav1 55, other codecs their own)")
    q.add_argument("--target-error", type=float, default=None, metavar="PCT",
                   help="largest error of any output vertex (texel with --connectivity gim), percent of "
                   "each frame's bbox diagonal; picks the cheapest quality")
    p.add_argument("--connectivity", choices=["original", "gim"], default=DEFAULTS["connectivity"],
                   help="original (default): the input's vertices and faces; gim: the geometry image's "
                   "own mesh, as in the paper")
    p.add_argument("--centers", choices=["texture", "recompute"], default=DEFAULTS["centers"],
                   help="ORCS centers: stored texture, or recomputed by the decoder")
    p.add_argument("--scale-quantile", type=float, default=None,
                   help="quantile of |DT| used as the per-frame DT scale (default: encoder default)")
    p.add_argument("--max-texel-error", type=float, default=DEFAULTS["max_texel_error"], metavar="PCT",
                   help="closed-loop corrections above this error, percent of each frame's diagonal "
                   f"(default {DEFAULTS['max_texel_error']}; 0 disables)")
    p.add_argument("--position-bits", type=int, default=DEFAULTS["position_bits"],
                   help=f"bits of the rest positions in the container (default {DEFAULTS['position_bits']})")
    p.add_argument("--pose-bits", type=int, default=DEFAULTS["pose_bits"],
                   help=f"bits of the quantized poses (default {DEFAULTS['pose_bits']})")
    p.add_argument("--dt-scale", type=float, default=None, metavar="PCT",
                   help="fixed DT scale for every frame, percent of the diagonal (default: per frame)")
    p.add_argument("--dt", choices=["auto", "on", "off"], default="auto",
                   help="DT video: auto (default) codes the stream with and without it and keeps the "
                   "smaller (same error bound), on, or off (skinning plus corrections)")
    p.add_argument("--no-dt", action="store_true", help="same as --dt off")
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args) -> dict:
    from skingim.encoder import encode_animation
    from skingim.io import load_animation
    from skingim.outputs import claim_file, install_signal_handlers
    from skingim.progress import TqdmProgress, null_progress

    install_signal_handlers()
    claim_file(args.output, inputs=[args.path, args.skeleton], force=args.force)
    anim = load_animation(args.path)
    bar = null_progress if args.no_progress else TqdmProgress("encode")
    kw = {}
    if args.scale_quantile is not None:
        kw["scale_quantile"] = args.scale_quantile
    try:
        out = encode_animation(anim, args.output, width=args.width, bones=args.bones,
                               skeleton=args.skeleton, skinning=args.skinning, codec=args.codec,
                               quality=args.quality, target_error=args.target_error,
                               connectivity=args.connectivity, centers=args.centers,
                               dt="auto" if args.dt == "auto" and not args.no_dt
                               else (args.dt == "on" and not args.no_dt), progress=bar,
                               max_texel_error=args.max_texel_error or None,
                               position_bits=args.position_bits, pose_bits=args.pose_bits,
                               dt_scale=args.dt_scale, **kw)
    finally:
        if isinstance(bar, TqdmProgress):
            bar.close()
    return {"input": str(args.path), **out}
