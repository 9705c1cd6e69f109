"""The residual basis of the vertex-domain stream (`skingim.codec.basis`, `skingim.codec.stages.basis`):
its choice on a closed-form low-rank residual, its bytes and error bound on a real animation, and its
members' checks."""

from __future__ import annotations

import numpy as np
import pytest
from skingim.codec.basis import BasisInfo, decode_basis, decode_coefs, encode_basis
from skingim.codec.decoder import Decoder
from skingim.codec.encoder import encode_animation
from skingim.codec.stages.basis import fit_basis, training_segments
from skingim.container import ContainerReader
from skingim.errors import FormatError
from skingim.io import load_animation


def _low_rank_residual(t=40, n=300, rank=3, seed=0):
    rng = np.random.default_rng(seed)
    fields = rng.normal(size=(rank, n, 3))
    phase = np.linspace(0, 2 * np.pi, t)[:, None] * (1 + np.arange(rank))
    return np.einsum("tr,rna->tna", np.sin(phase) + 0.3, fields)


def test_fit_basis_takes_a_low_rank_residual_with_few_components():
    X = _low_rank_residual()
    tau = 0.01 * np.abs(X).max()
    b = fit_basis(X, np.arange(X.shape[1]), tau, diag=10.0, k_total=len(X))
    assert b is not None and 3 <= b.info.components <= 8
    C, off = b.coefficients(X)
    left = np.linalg.norm(X - off, axis=2)
    # three directions carry the whole residual: what is left is quantization, below tau
    assert np.quantile(left, 0.99) < tau, np.quantile(left, 0.99)
    # the estimates name every count tried and the "no basis" cost is the largest
    assert b.estimate["0"] == max(b.estimate.values())


def test_fit_basis_declines_noise():
    """White noise has no direction worth sending: no basis."""
    X = np.random.default_rng(1).normal(size=(30, 200, 3))
    assert fit_basis(X, np.arange(200), tau=1.0, diag=10.0, k_total=30) is None


def test_training_segments_keep_the_budget():
    bounds = [(a, min(a + 30, 1000)) for a in range(0, 1000, 30)]
    assert training_segments(bounds, 10) == bounds  # 10,000 vertex-frames fit
    some = training_segments(bounds, 10_000, budget=1_000_000)  # 3 segments of 30 frames fit
    assert len(some) == 3 and some[0] == bounds[0] and some[-1] == bounds[-1]
    assert training_segments(bounds, 10_000, budget=1) == [bounds[0]]  # at least one


def _worst_vertex_error_pct(path, P):
    worst = 0.0
    with Decoder(path) as d:
        for f, Y in enumerate(d.frames()):
            diag = float(np.linalg.norm(P[f].max(0) - P[f].min(0)))
            worst = max(worst, float(np.linalg.norm(Y - P[f], axis=1).max()) / diag * 100)
    return worst


def test_basis_halves_the_corrections_on_horse_collapse(datasets, tmp_path):
    """On the collapsing horse (53 frames) the basis is chosen, the file is much smaller than with
    corrections only, and every vertex of every frame stays within the 0.3 % bound."""
    src = datasets / "horse_collapse" / "anim.npz"
    P = load_animation(src).P
    sizes, worst = {}, {}
    for mode in ("auto", "off"):
        out = tmp_path / f"{mode}.sgim"
        r = encode_animation(load_animation(src, lazy=True), out, target_error=0.3, basis=mode)
        sizes[mode], worst[mode] = r["bytes_total"], _worst_vertex_error_pct(out, P)
        assert (r["basis_components"] > 0) == (mode == "auto")
        assert worst[mode] <= 0.3 * (1 + 1e-9), worst
    assert sizes["auto"] < 0.85 * sizes["off"], sizes
    with ContainerReader(tmp_path / "auto.sgim") as r:
        m, b = r.manifest, r.manifest["stream"]["basis"]
        assert "basis" in r.names() and b["components"] == len(b["scales"])
        assert m["segments"]["members"][:3] == ["header", "poses", "coefs"]


def test_fixed_component_count(datasets, tmp_path):
    src = datasets / "elastic_cow" / "anim.npz"
    anim = load_animation(src)
    short = type(anim)(**{**anim.__dict__, "P": anim.P[:12]})
    out = tmp_path / "cow.sgim"
    r = encode_animation(short, out, target_error=0.3, basis_components=5)
    assert r["basis_components"] == 5
    assert _worst_vertex_error_pct(out, short.P) <= 0.3 * (1 + 1e-9)


def test_members_and_manifest_entry_are_checked():
    order = np.array([2, 0, 1])
    B = np.arange(18).reshape(2, 3, 3) - 9
    data = encode_basis(B, order)
    assert np.array_equal(decode_basis(data, 2, 3, order), B)
    with pytest.raises(FormatError, match="basis member"):
        decode_basis(data, 3, 3, order)  # declared more components than stored
    with pytest.raises(FormatError, match="coefs member"):
        decode_coefs(data, 2, 2)
    with pytest.raises(FormatError, match="components"):
        BasisInfo.from_json({"components": 300, "scales": [1.0] * 300})
    with pytest.raises(FormatError, match="components"):
        BasisInfo.from_json({"components": 2, "scales": [1.0, float("nan")]})
    with pytest.raises(FormatError, match="malformed"):
        BasisInfo.from_json({"components": "two"})
