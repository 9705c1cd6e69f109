"""`skingim info PATH`: counts and topology of a mesh animation, or what a .sgim file holds."""

from __future__ import annotations


def register(subparsers) -> None:
    from skingim.commands.inputs import add_input_options

    p = subparsers.add_parser(
        "info",
        help="frames, vertices, faces, fps, bbox and topology of an animation",
        description="Print frame, vertex and face counts, fps, bounding-box diagonal and topology "
        "(components, boundary loops and edges, non-manifold edges, unreferenced vertices) of an "
        "animation (folder or .tar.gz of OBJ/PLY frames, .npz, .glb/.gltf, .md2, .abc, .usd/.usda/.usdc/"
        ".usdz, .fbx, .pc2/.mdd with --mesh, or one mesh file), and what a scene file holds (meshes, "
        "time samples, skeleton, blend shapes). Of a .sgim file: frames, vertices, faces, fps, the "
        "encoder's settings from its manifest, member and segment sizes, rest domain and surface, "
        "read from the file alone (no frame is decoded).",
    )
    p.add_argument("path", help="animation file or folder")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate: overrides the file's; Alembic, USD and FBX scenes are resampled at it "
                   "(linear in time), as are uneven MDD times (default: the file's own samples)")
    add_input_options(p, fps=False)
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.set_defaults(func=run)


def info(anim) -> dict:
    """The `info` summary of an Animation as a dict."""
    from skingim.topology import mesh_topology

    topo = mesh_topology(anim.rest_pose, anim.F)
    out = {
        "name": anim.name,
        "frames": anim.n_frames,
        "vertices": anim.n_vertices,
        "faces": anim.n_faces,
        "fps": float(anim.fps),
        "bbox_diagonal": anim.bbox_diagonal(),
        "components": topo["components"],
        "boundary_loops": topo["boundary_loops"],
        "boundary_edges": topo["boundary_edges"],
        "nonmanifold_edges": topo["nonmanifold_edges"],
        "unreferenced_vertices": topo["unreferenced_vertices"],
        "degenerate_faces": topo["degenerate_faces"],
        "has_rest": anim.rest is not None,
        "has_skeleton": anim.skeleton is not None,
        "bones": anim.skeleton.n_bones if anim.skeleton is not None else 0,
        "warnings": list(anim.warnings),
    }
    if anim.skeleton is not None and anim.skeleton.names:
        out["bone_names"] = [str(x) for x in anim.skeleton.names]
    meta = dict(anim.meta)
    if meta:  # what a scene or cache reader found
        out["format"] = meta.pop("format", None)
        out["meshes"] = list(meta.pop("meshes", []))
        out["blend_shapes"] = list(meta.pop("blend_shapes", []))
        out["source"] = meta
    return out


def is_sgim(path) -> bool:
    """Whether `path` is a .sgim file: its suffix, or the container's magic bytes."""
    from pathlib import Path

    from skingim.container import MAGIC

    p = Path(path)
    if p.suffix.lower() == ".sgim":
        return True
    try:
        with open(p, "rb") as fh:
            return fh.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def sgim_info(path) -> dict:
    """The `info` summary of a .sgim file, from its header, manifest and container index (nothing
    is decoded beyond the rest package's checks)."""
    from skingim.codec.decoder import Decoder
    from skingim.codec.encoder import rate_summary
    from skingim.commands.decode import naming
    from skingim.container import ContainerReader
    from skingim.limits import preflight

    with naming(path):
        preflight(path, segments=False)
        with Decoder(path) as d, ContainerReader(path) as r:
            m = d.manifest
            src = m.get("source") or {}
            stream = m.get("stream") or {}
            fix = stream.get("dt_fix") or {}
            poses = stream.get("poses") or {}
            original = dict(m.get("original") or {})
            surface = original.pop("surface", None)
            video = m.get("video") or {}
            segs = r.segments
            out = {
                "name": src.get("name"), "format": f"{m.get('format')} {m.get('format_version')}",
                "frames": d.n_frames, "vertices": int(d.n_vertices), "faces": int(len(d.faces)),
                "fps": float(d.fps), "bbox_diagonal": src.get("diag"),
                "complete": bool(r.complete), "whole_frames": d.available_frames,
                "rest_domain": d.header.rest_domain, "connectivity": d.connectivity,
                # the encoder's settings as the manifest records them
                **{
                    "skinning": (m.get("skinning") or {}).get("method"),
                    "bones": (m.get("skeleton") or {}).get("bones"),
                    "skeleton_source": (m.get("metadata") or {}).get("skeleton_source"),
                    "dt_video": bool(m.get("dt")), "codec": video.get("codec"),
                    "correction_threshold": fix.get("threshold"),
                    "correction_threshold_pct_of_animation_diag":
                        100.0 * fix["threshold"] / src["diag"] if fix.get("threshold") and src.get("diag")
                        else None,
                    "pose_bits": poses.get("bits"),
                    **{k: v for k, v in original.items() if k.endswith("_bits") or k in ("influences",)},
                    "segment_frames": (m.get("segments") or {}).get("frames"),
                },
                "surface": surface,
                "members": {name: int(size) for name, size in r.sizes().items()},
                "segments": len(segs), "segment_members": list((m.get("segments") or {}).get("members", [])),
                "segment_bytes": [int(sg.size) for sg in segs],
                **{k: v for k, v in rate_summary(r.section_sizes(), int(d.n_vertices), int(len(d.faces)),
                                                 d.n_frames, d.fps, r.sizes()).items()
                   if k in ("bytes_rest", "bytes_stream", "bytes_total", "bpvf_total", "bpvf_stream")},
            }
            if not r.complete:
                out["tail_error"] = r.tail_error
    return out


def run(args) -> dict:
    from skingim.commands.inputs import input_options
    from skingim.io import load_animation

    if is_sgim(args.path):
        return {"path": str(args.path), **sgim_info(args.path)}
    return info(load_animation(args.path, **input_options(args)))
