"""The ``poses`` member (kept for existing imports): `skingim.codec.poses`."""

from skingim.codec.poses import decode_poses, encode_poses, is_rigid, pose_error_bound

__all__ = ["encode_poses", "decode_poses", "pose_error_bound", "is_rigid"]
