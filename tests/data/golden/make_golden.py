"""Regenerate the golden `.sgim` files that pin the encoder's output byte for byte.

    .venv/bin/python tests/data/golden/make_golden.py          # rewrite the files
    .venv/bin/python tests/data/golden/make_golden.py --check  # re-encode and compare, exit 1 on a diff

Stream files: the first 12 frames of horse_gallop and the first 30 of elastic_cow (the shared datasets'
anim.npz), each with the encoder defaults (rest domain "vertices"), with the rest package in the
geometry image (``rest_domain="gim"``: the files that were the defaults until the vertex-domain
rest package, unchanged byte for byte), with connectivity "gim", and elastic_cow with vertex order
"traversal". tests/test_golden.py
re-encodes them and asserts the bytes are identical: a refactoring of the codec must not change
its output. Rewrite the files only on a deliberate format or encoder change.

Members (``--members``): members.json holds, for every member pair of `skingim.codec`, the bytes its
encoder writes for a small closed-form input (`member_cases`); tests/test_codec_members.py checks
that the encoder still writes them, that the decoder reads them back and that every truncation of
them is refused with a FormatError.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

# name -> (dataset, frames, encoder keyword arguments)
CASES = {
    "horse_gallop_12_default": ("horse_gallop", 12, {}),
    "horse_gallop_12_original_gim": ("horse_gallop", 12, {"rest_domain": "gim"}),
    "horse_gallop_12_gim": ("horse_gallop", 12, {"connectivity": "gim"}),
    "elastic_cow_30_default": ("elastic_cow", 30, {}),
    "elastic_cow_30_original_gim": ("elastic_cow", 30, {"rest_domain": "gim"}),
    "elastic_cow_30_gim": ("elastic_cow", 30, {"connectivity": "gim"}),
    "elastic_cow_30_traversal": ("elastic_cow", 30, {"vertex_order": "traversal"}),
}


def load_case(datasets: Path, name: str):
    """The animation of a case: the dataset's anim.npz cut to its first frames."""
    from skingim.io import load_animation

    dataset, frames, _ = CASES[name]
    anim = load_animation(datasets / dataset / "anim.npz")
    return dataclasses.replace(anim, P=anim.P[:frames])


def encode_case(datasets: Path, name: str, out: Path) -> None:
    from skingim.codec.encoder import encode_animation

    encode_animation(load_case(datasets, name), out, **CASES[name][2])


def frames_digest(path: Path) -> str:
    """SHA-256 of the frames a file decodes to, as the float32 that `skingim decode` writes."""
    import hashlib

    import numpy as np
    from skingim.codec.decoder import Decoder

    sha = hashlib.sha256()
    with Decoder(path) as d:
        for X in d.frames():
            sha.update(np.ascontiguousarray(X, dtype=np.float32).tobytes())
    return sha.hexdigest()


def member_cases() -> dict:
    """name -> (encode() -> bytes, decode(bytes) -> value, expected value) of every member pair."""
    import numpy as np
    from skingim.codec import (
        basis,
        corrections,
        faces,
        maps,
        mask,
        poses,
        rest_mesh,
        scales,
        seam,
        texture,
        vertex_centers,
        vertex_map,
        vertex_weights,
    )

    valid = np.arange(35).reshape(5, 7) % 3 != 0
    strip = np.array([[0, 1, 5], [1, 2, 6], [3, 4, 8]])
    excluded = np.array([2, 9])
    tv = np.ones((3, 4), bool)
    tv[0, 0] = tv[2, 3] = False
    img = np.where(tv[..., None], np.arange(36).reshape(3, 4, 3) * 7 % 23, 0)
    seam_vals = np.array([[5, 6, 7], [5, 8, 9], [1, 0, 2], [4, 4, 4]])
    ism = (np.arange(18).reshape(6, 3) * 5 % 11).astype(np.uint8)
    sc = (np.arange(9).reshape(3, 3) / 8 + 0.125).astype("<f4")
    fixes = [(np.array([1, 4]), np.array([[1, -2, 0], [3, 0, -1]])), (np.array([4]), np.array([[2, 0, -1]])),
             (np.zeros(0, np.int64), np.zeros((0, 3), np.int64))]
    octa = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    degenerate = np.array([[0, 1, 2], [0, 0, 1], [1, 2, 3]])  # Draco drops [0, 0, 1]: canon-lzma
    lin = np.array([0, 2, 3, 5, 8])
    ids = np.array([[0, 1, 2], [4, 3, 3], [1, 1, 1], [2, 4, 0]])
    bary = np.array([[0.5, 0.25, 0.25], [0.75, 0.25, 0.0], [1.0, 0.0, 0.0], [-0.125, 0.5, 0.625]])
    order = np.array([2, 0, 3, 1])
    ang = np.array([[0.0, 0.5], [0.1, 0.4], [0.2, 0.3]])
    c, s_ = np.cos(ang), np.sin(ang)
    R = np.zeros((3, 2, 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s_, s_, c, 1.0
    T = np.stack([ang, -ang, ang * 2], axis=-1)
    pose_bytes, pose_header = poses.encode_poses(R, T, bits=12, centers=np.array([[0.5, 0, 0], [0, 1, 0]]))
    quat_bytes, quat_header = poses.encode_poses(R, T, mode="quat16", bits=12,
                                                 centers=np.array([[0.5, 0, 0], [0, 1, 0]]))

    def pose_close(decoded):
        pairs = zip(decoded[:2], (R, T), (2e-3, 1e-3), strict=True)
        return [float(np.abs(a - b).max()) < tol for a, b, tol in pairs]

    def fix_frames(data):
        return [(i.tolist(), v.tolist()) for i, v in corrections.Corrections(data, 3, 6, 0.5, True).frames()]

    def vmap(data):
        return vertex_map.decode_vertex_map(data, 4, lin, order).toarray().round(4).tolist()

    def want_vmap():
        M = np.zeros((4, 5))
        q = np.clip(np.rint(bary * 16), -8, 247) / 16  # 1/16 steps; the first takes the rest
        q[:, 0] = 1 - q[:, 1:].sum(axis=1)
        for r in range(4):
            for t in range(3):
                M[r, ids[r, t]] += q[r, t]
        return M.round(4).tolist()

    # rest domain "vertices": an octahedron on the 8-bit grid of the box [0, 255]^3 (exact), weights
    # that are multiples of 1/255 (exact at 8 bits), 16-bit centers
    octa_v = np.array([[0, 127, 127], [255, 127, 127], [127, 0, 127], [127, 255, 127], [127, 127, 0],
                       [127, 127, 255]], dtype=np.float64)
    Wd = np.zeros((6, 6))
    Wd[0, 2] = 1.0
    Wd[1, [1, 5]] = [204 / 255, 51 / 255]
    Wd[2, [0, 3, 4]] = [102 / 255, 102 / 255, 51 / 255]
    Wd[3, [0, 1, 2, 5]] = [0.4, 0.2, 0.2, 0.2]
    Wd[4, 4] = 1.0
    Wd[5, [3, 4]] = [0.6, 0.4]
    worder = np.array([2, 0, 4, 1, 3, 5])
    want_idx = [[2, 2, 2, 2], [1, 5, 5, 5], [0, 3, 4, 4], [0, 1, 2, 5], [4, 4, 4, 4], [3, 4, 4, 4]]
    want_w = [[1, 0, 0, 0], [0.8, 0.2, 0, 0], [0.4, 0.4, 0.2, 0], [0.4, 0.2, 0.2, 0.2], [1, 0, 0, 0],
              [0.6, 0.4, 0, 0]]
    Qc = np.array([[0, 65535, 7], [300, 65000, 7], [299, 1, 8], [65535, 0, 0]], dtype=np.uint16)
    corder = np.array([3, 1, 0, 2])
    # the residual basis: 2 fields of 4 vertices (signed, beyond one byte), 3 frames of coefficients
    Bf = np.array([[[3, -1, 0], [700, 2, -5], [-300, 0, 1], [1, 1, 1]],
                   [[0, 0, 0], [-2, 40000, 3], [5, -6, 7], [-70000, 8, 0]]])
    Cf = np.array([[4, -9], [5, -9], [-120, 300]])

    def mesh_out(layout):
        def out(data):
            X, Fo, order_ = rest_mesh.decode_rest_mesh(data, 6, 8, layout)
            return [X.tolist(), Fo.tolist(), sorted(order_.tolist())]
        return out

    def weights_out(layout):
        def out(data):
            i, w = vertex_weights.decode_vertex_weights(data, 6, 4, 6, 8, worder, layout, octa)
            return [i.tolist(), np.round(w, 6).tolist()]
        return out

    def mesh_in(layout):
        return lambda: rest_mesh.encode_rest_mesh(octa_v, octa, 8, np.zeros(3), np.full(3, 255.0), layout)[0]

    def weights_in(layout):
        return lambda: vertex_weights.encode_vertex_weights(
            *vertex_weights.quantize_vertex_weights(Wd, 4, 8), worder, 6, 8, layout, octa)

    want_mesh = [octa_v.tolist(), faces.canonical_faces(octa).tolist(), list(range(6))]
    first = vertex_weights.LAYOUTS[None]  # the first weights layout (manifest: no "weights")

    return {
        # rest domain "vertices": the current layouts and the first ones (files written before them)
        "rest_mesh": (mesh_in("draco-order"), mesh_out("draco-order"), want_mesh),
        "rest_mesh_index": (mesh_in("draco"), mesh_out("draco"), want_mesh),
        "vertex_weights": (weights_in("previous-vertex"), weights_out("previous-vertex"), [want_idx, want_w]),
        "vertex_weights_first": (weights_in(first), weights_out(None), [want_idx, want_w]),
        "vertex_centers": (lambda: vertex_centers.encode_vertex_centers(Qc, corder),
                           lambda d: vertex_centers.decode_vertex_centers(d, 4, corder).tolist(),
                           Qc.tolist()),
        "basis": (lambda: basis.encode_basis(Bf, corder),
                  lambda d: basis.decode_basis(d, 2, 4, corder).tolist(), Bf.tolist()),
        "coefs": (lambda: basis.encode_coefs(Cf), lambda d: basis.decode_coefs(d, 3, 2).tolist(),
                  Cf.tolist()),
        "mask": (lambda: mask.encode_mask(valid), lambda d: mask.decode_mask(d, 5, 7).tolist(),
                 valid.tolist()),
        "seam": (lambda: seam.encode_seam(strip, excluded),
                 lambda d: [a.tolist() for a in seam.decode_seam(d, 3, 2, np.ones(20, bool))],
                 [strip.tolist(), excluded.tolist()]),
        "texture": (lambda: texture.encode_texture(img, tv, seam_vals),
                    lambda d: [a.tolist() for a in texture.decode_texture(d, tv, 4, 3)],
                    [img.tolist(), seam_vals.tolist()]),
        "maps": (lambda: maps.encode_map(ism), lambda d: maps.decode_map(d, 8, 6, 3, "ism").tolist(),
                 ism.tolist()),
        "scales": (lambda: scales.encode_scales(sc), lambda d: scales.decode_scales(d, 3).tolist(),
                   sc.tolist()),
        "corrections": (lambda: corrections.encode_corrections(fixes, 3, 6), fix_frames,
                        [(i.tolist(), (v * 0.5).tolist()) for i, v in fixes]),
        "faces": (lambda: faces.encode_faces(octa, 6)[0],
                  lambda d: faces.decode_faces(d, "draco-index", 6, 8)[0].tolist(),
                  faces.canonical_faces(octa).tolist()),
        "faces_canon": (lambda: faces.encode_faces(degenerate, 4)[0],
                        lambda d: faces.decode_faces(d, "canon-lzma", 4, 3)[0].tolist(),
                        faces.canonical_faces(degenerate).tolist()),
        "vertex_map": (lambda: vertex_map.encode_vertex_map(ids, bary, order, lin), vmap, want_vmap()),
        # 12 bits: quaternion components within 1/4094, translations within span/8190 (the bounds of
        # skingim.codec.poses)
        "poses": (lambda: pose_bytes, lambda d: pose_close(poses.decode_poses(d, pose_header)), [True, True]),
        # the coding of files written before rotvec, still decoded
        "poses_quat16": (lambda: quat_bytes, lambda d: pose_close(poses.decode_poses(d, quat_header)),
                         [True, True]),
    }


def main(argv=None) -> int:
    sys.path.insert(0, str(HERE.parents[2] / "filters"))
    from skingim.datasets import datasets_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare instead of rewriting")
    ap.add_argument("--members", action="store_true", help="rewrite members.json (the member pairs)")
    ap.add_argument("cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)
    if args.members:
        import json

        hexes = {name: enc().hex() for name, (enc, _, _) in member_cases().items()}
        (HERE / "members.json").write_text(json.dumps(hexes, indent=1) + "\n")
        sys.stdout.write(f"members.json: {len(hexes)} members\n")
        return 0
    bad = 0
    for name in args.cases:
        golden = HERE / f"{name}.sgim"
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / golden.name
            encode_case(datasets_dir(), name, out)
            data = out.read_bytes()
        if args.check:
            same = golden.read_bytes() == data
            bad += not same
            sys.stdout.write(f"{name}: {'identical' if same else 'DIFFERENT'} ({len(data)} bytes)\n")
        else:
            golden.write_bytes(data)
            sys.stdout.write(f"{name}: wrote {len(data)} bytes\n")
    if not args.check:  # the decoded frames of every golden file, pinned by digest
        import json

        digests = {name: frames_digest(HERE / f"{name}.sgim") for name in CASES}
        (HERE / "frames.json").write_text(json.dumps(digests, indent=1) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
