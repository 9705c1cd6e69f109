"""CI metric regression: the codec's rate and error on a small real subset against the committed baseline.

The subsets, metrics and tolerances are in evaluation/regression.py; the baseline numbers are in
evaluation/metrics_baseline.json (rewrite with `make update-metrics` after an intended change; the
diff shows in review). About 35 s of CPU (horse_gallop frames 0-12 at W=64, elastic_cow 0-30 at W=64).
"""

from __future__ import annotations

import sys

import pytest

from evaluation import regression


def test_baseline_file_matches_subsets():
    base = regression.load_baseline()
    assert set(base["subsets"]) == set(regression.SUBSETS)
    for name, entry in base["subsets"].items():
        assert entry["spec"] == regression.SUBSETS[name]
        assert set(entry["metrics"]) == set(regression.TOLERANCES)
    for key, (rel, ab) in regression.TOLERANCES.items():
        assert base["tolerances"][key] == {"relative": rel, "absolute": ab}


def test_compare_flags_only_worse_beyond_tolerance():
    base = {"bpvf_total": 2.0, "bpvf_stream": 1.0, "hd_mean_pct": 0.05, "hd_max_pct": 0.5}
    same = dict(base)
    assert regression.compare(same, base)[0] == []
    better = {k: v * 0.5 for k, v in base.items()}
    assert regression.compare(better, base)[0] == []
    worse = dict(base, bpvf_total=2.0 * 1.011)  # 1.1 % above a 1 % tolerance
    fails, _ = regression.compare(worse, base)
    assert len(fails) == 1 and "bpvf_total" in fails[0] and "2.022" in fails[0] and "baseline 2" in fails[0]


@pytest.mark.parametrize("name", sorted(regression.SUBSETS))
def test_metric_regression(name, datasets):
    base = regression.load_baseline()["subsets"][name]["metrics"]
    cur = regression.run_subset(name)
    fails, lines = regression.compare(cur, base)
    sys.stdout.write(f"\n{name} ({cur['seconds']:.1f} s)\n  " + "\n  ".join(lines) + "\n")
    assert not fails, f"{name}: metric regression beyond tolerance:\n  " + "\n  ".join(fails)


def test_quantized_residual_bound_and_rate_interpolation(datasets):
    """The residual baseline reconstructs within sqrt(3)/2 of its grid step (real frames, smooth
    synthetic skinning error), and the summary's rate interpolation is exact on a log-log segment."""
    import numpy as np
    from skingim.io import load_animation

    from evaluation.baselines.skin_residual import quantized_residual
    from evaluation.reproduce_report import rate_at

    P = load_animation(datasets / "horse_gallop" / "anim.npz").P[:4]
    S = P + 0.01 * np.sin(7.0 * P[..., ::-1])  # a smooth "skinning error" of ~1 % of the size
    side = float((P.max(axis=(0, 1)) - P.min(axis=(0, 1))).max())
    for bits in (8, 12):
        r = quantized_residual(P, S, bits)
        np.testing.assert_allclose(r["step"], side / (2**bits - 1), rtol=1e-12)
        err = np.linalg.norm(r["decoded"] - P, axis=-1).max()
        assert err <= np.sqrt(3) / 2 * r["step"] * (1 + 1e-9)
        assert err >= 0.25 * r["step"]  # the grid is really that coarse
    # log rate is interpolated linearly in log error: 0.05 lies halfway (in log error) between the
    # points (3, 0.1) and (5, 0.025), so the rate is their geometric mean sqrt(15)
    pts = [{"bpvf": b, "e": 0.2 * 2.0 ** -(b - 2)} for b in (1, 2, 3, 5, 6)]
    v, exact = rate_at(pts, "e", 0.05)
    assert exact
    np.testing.assert_allclose(v, np.sqrt(15.0), rtol=1e-12)
    assert rate_at(pts, "e", 1e-4) is None
    assert rate_at(pts, "e", 1.0) == (1, False)
