"""Skeleton importers (libigl TGF + DMAT + per-pose .Tmat) and a versioned JSON-ready dict form.

glTF, USD and FBX skins are read by `skingim.io.load_animation`; `read_skeleton` takes the skin of
such a file as a skeleton for another animation of the same mesh. This module also covers the
libigl files of the cow_gt_skeleton data and the project's own skeleton serialization.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from skingim.animation import Skeleton
from skingim.errors import FormatError
from skingim.skinning.quaternion import closest_rotation

SKELETON_SCHEMA = "skingim.skeleton"
SKELETON_VERSION = 1


def _floats(path, text: str) -> np.ndarray:
    try:
        return np.array(text.split(), dtype=np.float64)
    except ValueError as exc:
        raise FormatError(f"{path}: non-numeric value ({exc})") from None


def read_tgf(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a libigl TGF skeleton.

    The file lists joints ("index x y z ...") up to a line "#", then bone edges ("a b ...",
    1-based joint indices; extra columns are ignored) up to an optional second "#".

    Returns
    -------
    C : (J,3) float64 joint positions
    BE : (b,2) int64 bone edges, 0-based (parent joint, child joint)
    """
    with open(path) as fh:
        lines = [ln.split() for ln in fh]
    joints, edges, section = [], [], 0
    for num, tok in enumerate(lines, 1):
        if not tok:
            continue
        if tok[0] == "#":
            section += 1
            continue
        try:
            if section == 0:
                if len(tok) < 4:
                    raise ValueError("a joint needs an index and 3 coordinates")
                joints.append([float(x) for x in tok[1:4]])
            elif section == 1:
                if len(tok) < 2:
                    raise ValueError("an edge needs 2 joint indices")
                edges.append([int(tok[0]) - 1, int(tok[1]) - 1])
        except ValueError as exc:
            raise FormatError(f"{path}:{num}: {exc}") from None
    C = np.array(joints, dtype=np.float64).reshape(-1, 3)
    BE = np.array(edges, dtype=np.int64).reshape(-1, 2)
    if len(C) == 0 or len(BE) == 0:
        raise FormatError(f"{path}: no joints or no bone edges")
    if BE.min() < 0 or BE.max() >= len(C):
        raise FormatError(f"{path}: bone edge refers to a joint outside 1..{len(C)}")
    return C, BE


def read_dmat(path: str | os.PathLike) -> np.ndarray:
    """Read a libigl DMAT matrix (ASCII, or binary with the "0 0" marker header).

    The header gives "cols rows"; values follow column by column (column-major).

    Returns
    -------
    M : (rows, cols) float64
    """
    with open(path, "rb") as fh:
        data = fh.read()
    first, _, rest = data.partition(b"\n")
    try:
        cols, rows = (int(x) for x in first.split())
    except ValueError:
        raise FormatError(f"{path}: DMAT header must be 'cols rows'") from None
    if cols == 0 and rows == 0:  # binary: second header line, then raw float64, column-major
        second, _, raw = rest.partition(b"\n")
        try:
            cols, rows = (int(x) for x in second.split())
        except ValueError:
            raise FormatError(f"{path}: binary DMAT needs a second 'cols rows' header") from None
        if len(raw) < 8 * rows * cols:
            raise FormatError(f"{path}: truncated: {len(raw)} bytes for {rows}x{cols} doubles")
        vals = np.frombuffer(raw[: 8 * rows * cols], dtype="<f8").astype(np.float64)
    else:
        vals = _floats(path, rest.decode("ascii", "replace"))
    if cols < 0 or rows < 0 or vals.size != rows * cols:
        raise FormatError(f"{path}: header says {rows}x{cols} but {vals.size} values follow")
    return vals.reshape(cols, rows).T.copy()


def read_tmat(path: str | os.PathLike, n_bones: int | None = None) -> np.ndarray:
    """Read a .Tmat file: stacked 4x3 affine bone transforms, row-vector convention [x 1] @ M.

    Returns
    -------
    M : (b,4,3) float64 (rows 0-2: transposed linear part, row 3: translation)
    """
    with open(path) as fh:
        vals = _floats(path, fh.read())
    if vals.size == 0 or vals.size % 12:
        raise FormatError(f"{path}: {vals.size} values is not a whole number of 4x3 transforms")
    M = vals.reshape(-1, 4, 3)
    if n_bones is not None and len(M) != n_bones:
        raise FormatError(f"{path}: {len(M)} transforms, expected {n_bones} bones")
    return M


def affine_rows_to_rt(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column-vector form of row-vector affine transforms: [x 1] @ M = (A x + t)^T.

    Parameters
    ----------
    M : (...,4,3) float

    Returns
    -------
    A : (...,3,3) linear parts, A = M[:3]^T
    t : (...,3) translations, t = M[3]
    """
    M = np.asarray(M, dtype=np.float64)
    return np.swapaxes(M[..., :3, :], -1, -2).copy(), M[..., 3, :].copy()


def bone_parents(BE: np.ndarray) -> np.ndarray:
    """(b,) parent bone of each bone edge: the bone whose child joint is this bone's parent joint."""
    BE = np.asarray(BE, dtype=np.int64)
    child_of = {int(c): j for j, c in enumerate(BE[:, 1])}
    return np.array([child_of.get(int(p), -1) for p in BE[:, 0]], dtype=np.int64)


def load_libigl_skeleton(
    tgf: str | os.PathLike,
    dmat: str | os.PathLike,
    tmats: Sequence[str | os.PathLike],
    exact: bool = False,
) -> Skeleton:
    """Skeleton from libigl files: TGF bones, DMAT weights (n,b) and one .Tmat per pose.

    Bone j is the j-th TGF edge and the j-th DMAT column and .Tmat transform. Its rest transform is
    the translation to its parent joint (TGF has no bone orientation).

    Parameters
    ----------
    tgf, dmat : paths
    tmats : paths of the per-pose transforms, one frame each, in order
    exact : False (default): R is the closest rotation to each affine linear part A, and T is
        chosen so the rigid and affine transforms agree at the bone's midpoint,
        T = t + (A - R) m. True: R holds A itself (not a rotation when the source is not rigid),
        so that `lbs` reproduces the poses exactly; DQS/ORCS need the default.

    Returns
    -------
    Skeleton with R (k,b,3,3), T (k,b,3), W (n,b), parents, rest (b,4,4), names "j{a}-j{b}"
    """
    C, BE = read_tgf(tgf)
    W = read_dmat(dmat)
    b = len(BE)
    if W.shape[1] != b:
        raise FormatError(f"{dmat}: {W.shape[1]} weight columns but {tgf} has {b} bones")
    if np.any(W < -1e-9) or np.abs(W.sum(axis=1) - 1).max() > 1e-3:
        raise FormatError(f"{dmat}: weights must be non-negative with rows summing to one")
    if len(tmats) == 0:
        raise FormatError("no .Tmat pose files given")
    A, t = affine_rows_to_rt(np.stack([read_tmat(p, b) for p in tmats]))
    if exact:
        R, T = A, t
    else:
        R = closest_rotation(A)
        mid = 0.5 * (C[BE[:, 0]] + C[BE[:, 1]])  # (b,3)
        T = t + np.einsum("kjab,jb->kja", A - R, mid)
    rest = np.tile(np.eye(4), (b, 1, 1))
    rest[:, :3, 3] = C[BE[:, 0]]
    names = [f"j{a + 1}-j{c + 1}" for a, c in BE]
    return Skeleton(R=R, T=T, W=W, names=names, parents=bone_parents(BE), rest=rest)


def skeleton_to_dict(skel: Skeleton, extra: dict | None = None, weight_threshold: float = 0.0) -> dict:
    """The skeleton JSON form (schema "skingim.skeleton", `SKELETON_VERSION`): counts, bone names,
    parents (null without a hierarchy), R (k,b,3,3) and T (k,b,3) as nested lists, the weights
    sparse as [[bone, weight], ...] per vertex, and the bones' rest transforms (b,4,4) under
    "bone_rest" when known. `extra` entries (e.g. the decomposition's parameters and metrics) are
    added at the top level; readers ignore them.

    Floats are Python floats, so `json.dumps` / `json.loads` round-trips them exactly.

    Parameters
    ----------
    skel : Skeleton
    extra : informative entries to add
    weight_threshold : weights at or below it are not stored (default 0: only zeros dropped)
    """
    W = np.asarray(skel.W, dtype=np.float64)
    n, b = W.shape
    rows, cols = np.nonzero(W > weight_threshold)
    bounds = np.searchsorted(rows, np.arange(n + 1))
    bones, values = cols.tolist(), W[rows, cols].tolist()
    weights = [[[bones[t], values[t]] for t in range(bounds[i], bounds[i + 1])] for i in range(n)]
    out = {
        "schema": SKELETON_SCHEMA,
        "version": SKELETON_VERSION,
        "n_vertices": int(n),
        "n_bones": int(b),
        "n_frames": int(np.shape(skel.R)[0]),
        "names": [str(x) for x in skel.names] or [f"bone{j}" for j in range(b)],
        "parents": None if skel.parents is None else [int(x) for x in skel.parents],
        "R": np.asarray(skel.R, dtype=np.float64).tolist(),
        "T": np.asarray(skel.T, dtype=np.float64).tolist(),
        "weights": weights,
    }
    if skel.rest is not None:
        out["bone_rest"] = np.asarray(skel.rest, np.float64).tolist()
    return {**out, **(extra or {})}


def skeleton_from_dict(d: dict) -> Skeleton:
    """Inverse of `skeleton_to_dict`; raises FormatError on a wrong schema, version or shape."""
    if not isinstance(d, dict) or d.get("schema") != SKELETON_SCHEMA:
        got = d.get("schema") if isinstance(d, dict) else None
        raise FormatError(f"not a skeleton file (schema {got!r}, expected {SKELETON_SCHEMA!r})")
    if d.get("version") != SKELETON_VERSION:
        raise FormatError(f"unsupported skeleton version {d.get('version')!r} (expected {SKELETON_VERSION})")
    try:
        n, b = int(d["n_vertices"]), int(d["n_bones"])
        R = np.asarray(d["R"], dtype=np.float64).reshape(-1, b, 3, 3)
        T = np.asarray(d["T"], dtype=np.float64).reshape(len(R), b, 3)
        rows = d["weights"]
        if len(rows) != n:
            raise FormatError(f"skeleton has {len(rows)} weight rows, expected {n}")
        counts = np.array([len(r) for r in rows], dtype=np.int64)
        pairs = np.array([p for r in rows for p in r], dtype=np.float64).reshape(-1, 2)
        bone = pairs[:, 0].astype(np.int64)
        if bone.size and (bone.min() < 0 or bone.max() >= b or np.any(bone != pairs[:, 0])):
            raise FormatError(f"skeleton weights refer to bones outside 0..{b - 1}")
        W = np.zeros((n, b))
        W[np.repeat(np.arange(n), counts), bone] = pairs[:, 1]
        parents = None if d.get("parents") is None else np.asarray(d["parents"], np.int64).reshape(b)
        rest = (np.tile(np.eye(4), (b, 1, 1)) if d.get("bone_rest") is None
                else np.asarray(d["bone_rest"], np.float64).reshape(b, 4, 4))
        names = [str(x) for x in d.get("names", [])]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FormatError(f"malformed skeleton file: {exc}") from None
    return Skeleton(R=R, T=T, W=W, names=names, parents=parents, rest=rest)


def write_skeleton_json(path, skel: Skeleton, extra: dict | None = None) -> None:
    """Write a skeleton JSON atomically (temporary file in the same folder, then rename)."""
    import json
    import tempfile

    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    from skingim.outputs import temp_prefix  # a name `outputs.sweep` recognises after a SIGKILL

    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(os.path.basename(path)), suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(skeleton_to_dict(skel, extra), fh, separators=(",", ":"))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_skeleton_json(path) -> Skeleton:
    """Read a skeleton JSON written by `write_skeleton_json` (`skingim decompose -o`)."""
    import json

    try:
        with open(path) as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}: not JSON ({exc})") from None
    except OSError as exc:
        raise FormatError(f"{path}: {exc.strerror}") from None
    try:
        return skeleton_from_dict(data)
    except FormatError as exc:
        raise FormatError(f"{path}: {exc}") from None


def read_skeleton(path) -> Skeleton:
    """A skeleton file for `skingim encode --skeleton`: a skeleton JSON (`read_skeleton_json`, with
    the poses of every frame), or the skin of a mesh file that `skingim.io.load_animation` reads with
    a skeleton (FBX skin clusters, glTF skins, UsdSkel, an npz with skeleton arrays).

    From a mesh file the skeleton gives the bones, their weights, hierarchy and bind transforms, and
    the skin's bind-pose mesh (`Skeleton.bind`); its R and T are None: the poses of the animation
    being encoded are fitted to its frames for those weights (the encoder's `PoseFit`), since the
    file's own animation, if any, is not that animation.

    Raises
    ------
    FormatError when the file has no skin with weights.
    """
    from pathlib import Path

    p = Path(path)
    if p.suffix.lower() == ".json":
        return read_skeleton_json(p)
    from skingim.io import load_animation

    anim = load_animation(p)
    if anim.skeleton is None:
        why = "; ".join(w for w in anim.warnings if "skeleton" in w or "skin" in w)
        raise FormatError(f"{p}: no skin (bones with vertex weights) in this file"
                          + (f" ({why})" if why else ""))
    s = anim.skeleton
    return Skeleton(R=None, T=None, W=s.W, names=list(s.names), parents=s.parents, rest=s.rest,
                    bind=np.asarray(anim.rest_pose, dtype=np.float64))
