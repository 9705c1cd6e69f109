"""`skingim info PATH`: counts and topology of a mesh animation."""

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
        "time samples, skeleton, blend shapes).",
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


def run(args) -> dict:
    from skingim.commands.inputs import input_options
    from skingim.io import load_animation

    return info(load_animation(args.path, **input_options(args)))
