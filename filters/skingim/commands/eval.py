"""`skingim eval PATH IN.sgim`: distortion and rate of a .sgim stream against its source.

Vertex errors (connectivity "original") are given in percent of each frame's own bbox diagonal,
the encoder's guarantee and `skingim batch`'s ``max_error_pct``: ``max_vertex_error_pct_frame_diag``
(and the mean), checked against the file's own bound, ``error_bound_pct`` (the manifest's correction
threshold in percent of the smallest frame diagonal, which the encoder set from --target-error or
--max-texel-error) in ``within_bound``. ``max_vertex_error_pct_animation_diag`` is the same maximum
over the whole animation's diagonal (the Dem Bones convention; smaller). The key
``max_vertex_error_pct`` of earlier versions was that figure and is gone, as its name did not say
which diagonal it used.
"""

from __future__ import annotations

from skingim.errors import SkingimError


def register(sub) -> None:
    from skingim.commands.inputs import add_input_options

    p = sub.add_parser("eval", help="error and rate of a .sgim stream against the source animation",
                       description="Per-frame symmetric Hausdorff distance (percent of each input "
                       "frame's bbox diagonal, pymeshlab both ways), KG error and the largest vertex "
                       "error with the original connectivity (percent of each frame's bbox diagonal, "
                       "checked against the file's error bound: within_bound; also over the whole "
                       "animation's diagonal), the same for skinning only, and the rate figures.")
    import re

    p._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?\d*:-?\d*$")  # --frames -3:
    p.add_argument("path", help="the source animation")
    p.add_argument("input", help=".sgim file")
    p.add_argument("--frames", default=None, help="frame range A:B (default all)")
    p.add_argument("--samples", type=int, default=None, help="Hausdorff samples per direction")
    add_input_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def evaluate(anim, sgim_path, frames: tuple[int, int] | None = None, samples: int | None = None,
             progress=None) -> dict:
    """Compare a decoded stream with its source; see the module docstring for the keys."""
    import numpy as np

    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import rate_summary
    from skingim.codec.vertex_order import in_output_order
    from skingim.metrics import HausdorffEvaluator, kg_error, max_vertex_error_pct, mean_vertex_error_pct

    with Decoder(sgim_path) as d:
        src = d.manifest.get("source", {})
        if int(src.get("vertices", anim.n_vertices)) != anim.n_vertices or d.n_frames != anim.n_frames:
            raise SkingimError(f"{sgim_path} was encoded from {src.get('frames')} frames of "
                               f"{src.get('vertices')} vertices, the animation has {anim.n_frames} of "
                               f"{anim.n_vertices}")
        anim = in_output_order(anim, d.manifest)  # vertex order "traversal": the output's numbering
        start, stop = frames or (0, d.n_frames)
        # Hausdorff and vertex errors: percent of each reference frame's own bbox diagonal (as
        # skingim.metrics.hausdorff_animation, make reproduce, the anchors and the encoder's bound);
        # the vertex error also over the whole animation's diagonal (the Dem Bones convention)
        diag = anim.bbox_diagonal()
        ev = HausdorffEvaluator(samples)
        original = d.connectivity == "original"
        per_frame = []
        full, skin = [], []
        for f, (Y, Ys) in enumerate(zip(d.frames(start, stop), d.frames(start, stop, dt=False), strict=True),
                                     start):
            ev.set_reference(anim.P[f], anim.F)
            h = ev.compare(Y, d.faces)
            hs = ev.compare(Ys, d.faces)
            row = {"frame": f, "mean_pct": h["mean_pct"], "max_pct": h["max_pct"], "rms_pct": h["rms_pct"],
                   "skinning_only_mean_pct": hs["mean_pct"], "skinning_only_max_pct": hs["max_pct"]}
            if original:
                full.append(Y)
                skin.append(Ys)
            per_frame.append(row)
            if progress is not None:
                progress(f - start + 1, stop - start, "hausdorff")
        with __import__("skingim.container", fromlist=["ContainerReader"]).ContainerReader(sgim_path) as r:
            rates = rate_summary(r.section_sizes(), anim.n_vertices, anim.n_faces, d.n_frames, d.fps,
                                 r.sizes())
        out = {
            "frames_evaluated": stop - start,
            "hausdorff_mean_pct": float(np.mean([r["mean_pct"] for r in per_frame])),
            "hausdorff_max_pct": float(np.max([r["max_pct"] for r in per_frame])),
            "hausdorff_rms_pct": float(np.sqrt(np.mean([r["rms_pct"] ** 2 for r in per_frame]))),
            "hausdorff_mean_of_max_pct": float(np.mean([r["max_pct"] for r in per_frame])),
            "kg_error": None, "max_vertex_error_pct_frame_diag": None,
            "mean_vertex_error_pct_frame_diag": None, "max_vertex_error_pct_animation_diag": None,
            "error_bound_pct": None, "within_bound": None,
            "skinning_only_hausdorff_mean_pct":
                float(np.mean([r["skinning_only_mean_pct"] for r in per_frame])),
            "skinning_only_hausdorff_max_pct": float(np.max([r["skinning_only_max_pct"] for r in per_frame])),
            "skinning_only_kg_error": None,
        }
        if original:
            A = anim.P[start:stop]
            out["kg_error"] = kg_error(A, np.stack(full))
            Y = np.stack(full)
            out["max_vertex_error_pct_frame_diag"] = max_vertex_error_pct(A, Y, per_frame=True)
            out["mean_vertex_error_pct_frame_diag"] = mean_vertex_error_pct(A, Y, per_frame=True)
            out["max_vertex_error_pct_animation_diag"] = max_vertex_error_pct(A, Y, diag)
            bound = error_bound_pct(d.manifest, anim)
            if bound is not None:
                out["error_bound_pct"] = bound
                # the bound is relative to the smallest frame diagonal: every frame's error in percent
                # of its own diagonal is at most it (up to the float32 rounding of the frames, 1e-7)
                out["within_bound"] = bool(out["max_vertex_error_pct_frame_diag"] <= bound * (1 + 1e-6))
            for row, e in zip(per_frame, _frame_max_pct(A, Y), strict=True):
                row["vertex_max_pct"] = e
            out["skinning_only_kg_error"] = kg_error(A, np.stack(skin))
        out.update(rates)
        gi = d.gim  # None with rest domain "vertices" (no geometry image, no video)
        out.update({"width": 0 if gi is None else gi.width, "height": 0 if gi is None else gi.height,
                    "bones": d.skinner.b, "codec": d.video.get("codec"), "connectivity": d.connectivity,
                    "rest_domain": d.header.rest_domain})
        out["per_frame"] = per_frame
    return out


def _frame_max_pct(A, Y) -> list:
    """Largest vertex error of every frame, percent of that frame's bbox diagonal; A, Y (k,n,3)."""
    import numpy as np

    diag = np.linalg.norm(A.max(axis=1) - A.min(axis=1), axis=-1)
    return [float(v) for v in 100.0 * np.linalg.norm(Y - A, axis=-1).max(axis=1) / diag]


def error_bound_pct(manifest: dict, anim) -> float | None:
    """The error bound a file was encoded with, percent of each frame's bbox diagonal: its correction
    threshold (the manifest's stream.dt_fix.threshold, absolute) over the source's smallest frame
    diagonal, as the encoder set it; None for a file without corrections (no bound)."""
    import numpy as np

    fix = (manifest.get("stream") or {}).get("dt_fix") or {}
    tau = fix.get("threshold")
    if not tau:
        return None
    P = anim.P
    smallest = min(float(np.linalg.norm(P[k].max(axis=0) - P[k].min(axis=0))) for k in range(anim.n_frames))
    return 100.0 * float(tau) / smallest


def run(args) -> dict:
    from skingim.codec.decoder import Decoder
    from skingim.commands.decode import naming, parse_frames
    from skingim.io import load_animation
    from skingim.limits import preflight
    from skingim.progress import TqdmProgress, null_progress

    with naming(args.input):
        preflight(args.input)
    from skingim.commands.inputs import input_options

    anim = load_animation(args.path, **input_options(args))
    with naming(args.input), Decoder(args.input) as d:
        k = d.n_frames
        frames = parse_frames(args.frames, k)
    bar = null_progress if args.no_progress else TqdmProgress("eval")
    try:
        with naming(args.input):
            return {"input": str(args.input), **evaluate(anim, args.input, frames, args.samples, bar)}
    finally:
        if isinstance(bar, TqdmProgress):
            bar.close()
