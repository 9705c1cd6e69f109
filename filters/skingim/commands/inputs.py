"""The input options the commands that read an animation share: `--fps` and `--mesh`."""

from __future__ import annotations


def add_input_options(p, fps: bool = True) -> None:
    """Add `--mesh` (and `--fps` unless the command has its own) to a command's parser."""
    if fps:
        p.add_argument("--fps", type=float, default=None,
                       help="frame rate: overrides the file's; Alembic, USD and FBX scenes are resampled "
                       "at it (linear in time), as are uneven MDD times (default: the file's own samples)")
    p.add_argument("--mesh", default=None,
                   help="the mesh (OBJ/PLY/OFF/STL) giving the faces and rest pose of a .pc2/.mdd point "
                   "cache (default: the mesh of the same name beside it)")


def input_options(args) -> dict:
    """The `load_animation` keywords of the parsed input options."""
    return {"fps": getattr(args, "fps", None), "mesh": getattr(args, "mesh", None)}
