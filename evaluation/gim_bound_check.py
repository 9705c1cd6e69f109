"""One gim encode at a bound and the exact per-frame distances both ways.

Usage: ``python evaluation/gim_bound_check.py horse_gallop 6 0.3`` (dataset, first frames, bound %):
decoded vertices to the input faces (and the candidate-only estimate), input vertices to the decoded
faces, percent of each frame's bbox diagonal.
"""

import dataclasses
import json
import sys

import numpy as np
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.datasets import datasets_dir
from skingim.gim.bound import point_mesh_distance
from skingim.io import load_animation

name, k, B = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
a = load_animation(datasets_dir() / name / "anim.npz")
a = dataclasses.replace(a, P=a.P[:k])
out = f"/tmp/gim_bound_check_{name}{k}.sgim"
s = encode_animation(a, out, connectivity="gim", target_error=B)
print(json.dumps({x: s[x] for x in ("width", "height", "bytes_total", "bpvf_total")}), flush=True)
with Decoder(out) as d:
    for i, Y in enumerate(d.frames()):
        X = a.P[i]
        diag = np.linalg.norm(X.max(0) - X.min(0))
        Y = np.asarray(Y, float)
        f1 = point_mesh_distance(Y, X, a.F).max() / diag * 100
        e1 = point_mesh_distance(Y, X, a.F, exact=True).max() / diag * 100
        e2 = point_mesh_distance(X, Y, d.faces, exact=True).max() / diag * 100
        print(i, "out->in fast %.3f exact %.3f  in->out exact %.3f" % (f1, e1, e2), flush=True)
