"""Skinning kernels (LBS, DQS, ORCS), the texel skinner, quaternion utilities, skeleton importers and
the skeleton JSON format (the skinning maps, ISM / WSM, are the codec member `skingim.codec.maps`).

All kernels are pure functions over arrays: V (n,3) rest positions, W (n,b) dense weights or
idx, w (n,4) sparse influences, R (k,b,3,3) and T (k,b,3) per-frame bone transforms.
"""

from skingim.skinning.dqs import dqs
from skingim.skinning.lbs import lbs
from skingim.skinning.orcs import orcs, orcs_centers
from skingim.skinning.quaternion import (
    closest_rotation,
    dual_quaternions,
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
)
from skingim.skinning.skeleton_io import (
    affine_rows_to_rt,
    load_libigl_skeleton,
    read_dmat,
    read_skeleton_json,
    read_tgf,
    read_tmat,
    skeleton_from_dict,
    skeleton_to_dict,
    write_skeleton_json,
)
from skingim.skinning.sparse import prune_weights, skin_sparse, sparse_to_dense
from skingim.skinning.texel import TexelSkinner

__all__ = [
    "lbs",
    "dqs",
    "orcs",
    "orcs_centers",
    "prune_weights",
    "skin_sparse",
    "sparse_to_dense",
    "closest_rotation",
    "dual_quaternions",
    "quat_conjugate",
    "quat_from_matrix",
    "quat_multiply",
    "quat_normalize",
    "quat_to_matrix",
    "read_tgf",
    "read_dmat",
    "read_tmat",
    "affine_rows_to_rt",
    "load_libigl_skeleton",
    "skeleton_to_dict",
    "skeleton_from_dict",
    "read_skeleton_json",
    "write_skeleton_json",
    "TexelSkinner",
]
