"""The encoder's bytes do not depend on the thread count, and its header floats not on BLAS's last bits.

The thread test runs real encodes in subprocesses under 1 and 2 BLAS / OpenMP threads (and one CPU
through `taskset` where it exists): the icosphere below gave 6,314 and 6,328 bytes before the
encoder held its pools to one thread. The golden files pin the bytes across CPUs
(tests/test_golden.py); docs/format.md ("Reproducibility") says what holds and what does not.
"""

from __future__ import annotations

import hashlib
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
