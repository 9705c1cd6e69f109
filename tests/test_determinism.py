"""The encoder's bytes do not depend on the thread count, and its header floats not on BLAS's last bits.

The thread test runs real encodes in subprocesses under 1 and 2 BLAS / OpenMP threads (and one CPU
through `taskset` where it exists): the icosphere below gave 6,314 and 6,328 bytes before the
encoder held its pools to one thread. The golden files pin the bytes across CPUs
(tests/test_golden.py); docs/format.md ("Reproducibility") says what holds and what does not.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from skingim.codec.packing import portable

ENCODE_SPHERE = r"""
import sys
import numpy as np
import pymeshlab
from skingim.animation import Animation
from skingim.codec.encoder import encode_animation

ms = pymeshlab.MeshSet()
ms.create_sphere(subdiv=2)  # 162 vertices
m = ms.current_mesh()
V = m.vertex_matrix().astype(np.float64)
F = m.face_matrix().astype(np.int64)
P = []
for k in range(8):  # a twist about z growing to 0.6 rad per unit height
    a = 0.6 * k / 7 * V[:, 2:3]
    c, s = np.cos(a), np.sin(a)
    P.append(np.concatenate([c * V[:, :1] - s * V[:, 1:2], s * V[:, :1] + c * V[:, 1:2], V[:, 2:]], axis=1))
encode_animation(Animation(P=np.array(P), F=F, fps=30.0, name="sphere"), sys.argv[1])
"""


def _encode(tmp_path, name: str, threads: int, prefix=()) -> bytes:
    out = tmp_path / f"{name}.sgim"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}
    subprocess.run([*prefix, sys.executable, "-c", ENCODE_SPHERE, str(out)], check=True, env=env,
                   timeout=300)
    return out.read_bytes()


def test_bytes_do_not_depend_on_the_thread_count(tmp_path):
    one = _encode(tmp_path, "one", 1)
    two = _encode(tmp_path, "two", 2)
    assert len(one) > 1000
    assert hashlib.sha256(one).hexdigest() == hashlib.sha256(two).hexdigest()
    if shutil.which("taskset") and len(os.sched_getaffinity(0)) > 1:
        cpu = min(os.sched_getaffinity(0))
        pinned = _encode(tmp_path, "pinned", 2, ("taskset", "-c", str(cpu)))
        assert pinned == one


def test_encoder_holds_blas_to_one_thread_while_it_runs():
    from skingim.codec.encoder import one_thread
    from threadpoolctl import threadpool_info

    seen = one_thread(lambda: [p["num_threads"] for p in threadpool_info()])()
    assert seen and all(t == 1 for t in seen)


def test_portable_floats_absorb_last_bit_noise():
    rng = np.random.default_rng(7)
    x = rng.normal(size=1000) * 10.0 ** rng.integers(-6, 3, size=1000)
    noisy = x * (1 + 4e-16 * rng.choice([-1, 1], size=x.size))  # a few ulps, as another BLAS kernel
    a, b = np.asarray(portable(x)), np.asarray(portable(noisy))
    assert np.mean(a == b) > 0.999  # equal unless within the noise of a float32 rounding boundary
    np.testing.assert_array_equal(a.astype(np.float32), x.astype(np.float32))  # x's float32 decimals
    np.testing.assert_allclose(a, x, rtol=2.0 ** -23)  # within a float32 step
    assert all(len(repr(v)) <= 16 for v in a.tolist())  # short decimals in the JSON
    assert portable(0.1) == pytest.approx(0.1, rel=1e-7) and isinstance(portable(0.1), float)


READ_AND_ENCODE = r"""
import hashlib, json, sys
import numpy as np
from threadpoolctl import threadpool_info
from skingim.codec.encoder import encode_animation
from skingim.io import load_animation

np.ones((4, 4)) @ np.ones((4, 4))  # load the BLAS, to report its kernel
digests = {"kernel": [p.get("architecture") for p in threadpool_info() if p["internal_api"] == "openblas"]}
for path in sys.argv[2:]:
    anim = load_animation(path)
    sk = anim.skeleton
    digests[path] = hashlib.sha256(b"".join(np.ascontiguousarray(x).tobytes()
                                            for x in (anim.P, anim.rest_pose, sk.R, sk.T))).hexdigest()
encode_animation(load_animation(sys.argv[2]), sys.argv[1], target_error=0.3)
print(json.dumps(digests))
"""


def test_skinned_readers_and_their_files_do_not_depend_on_the_blas_kernel(datasets, tmp_path):
    """glTF skins are evaluated in float64 through BLAS (matrix chains, inverses): before the readers
    snapped their results to a float32 grid, RiggedFigure's and CesiumMan's frames differed by up to
    4e-15 between OpenBLAS's Haswell and Prescott kernels, and so did the files (RiggedFigure at 0.3 %:
    5,430 and 5,434 bytes). Both kernels read the same frames, rest pose and skin, and write the same
    file."""
    if not {"avx2", "fma"} <= set(open("/proc/cpuinfo").read().split()):
        pytest.skip("the Haswell kernel needs AVX2 and FMA")
    assets = [datasets / "riggedfigure" / "RiggedFigure.glb", datasets / "cesiumman" / "CesiumMan.glb"]
    runs = {}
    for kernel in ("Haswell", "Prescott"):
        out = tmp_path / f"{kernel}.sgim"
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        r = subprocess.run([sys.executable, "-c", READ_AND_ENCODE, str(out), *map(str, assets)], env=env,
                           check=True, capture_output=True, text=True, timeout=600)
        runs[kernel] = (json.loads(r.stdout.strip().splitlines()[-1]), out.read_bytes())
    (a, file_a), (b, file_b) = runs["Haswell"], runs["Prescott"]
    if not a["kernel"] or a["kernel"] == b["kernel"]:
        pytest.skip(f"numpy's BLAS is not an OpenBLAS with both kernels: {a['kernel']}, {b['kernel']}")
    assert a == {**b, "kernel": a["kernel"]}
    assert len(file_a) > 1000 and file_a == file_b
