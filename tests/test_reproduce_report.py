"""The summary arithmetic of `make reproduce` (evaluation/reproduce_report.py) on hand-made curves."""

from __future__ import annotations

import numpy as np
import pytest

from evaluation import reproduce_report as RR
from evaluation.reproduce import _pareto


def pts(*be):
    return [{"bpvf": b, "hd_max_max_pct": e} for b, e in be]


def test_envelope_drops_dominated_points():
    p = pts((1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (4.0, 0.2), (5.0, 0.05))
    assert RR.envelope(p, "hd_max_max_pct") == [(1.0, 0.5), (3.0, 0.1), (5.0, 0.05)]
    assert [x["bpvf"] for x in _pareto(p, "bpvf", "hd_max_max_pct")] == [1.0, 3.0, 5.0]


def test_rate_at_interpolates_log_rate_in_log_error():
    p = pts((1.0, 0.4), (4.0, 0.1))
    b, exact = RR.rate_at(p, "hd_max_max_pct", 0.2)
    # 0.2 is half way between 0.4 and 0.1 in log error: the geometric mean of the rates
    assert exact and b == pytest.approx(2.0)
    assert RR.rate_at(p, "hd_max_max_pct", 0.05) is None
    assert RR.rate_at(p, "hd_max_max_pct", 0.5) == (1.0, False)
    assert RR.rate_at(p, "hd_max_max_pct", 0.1) == (pytest.approx(4.0), True)


def test_headline_ratio_against_best_other():
    rows = []
    for b, e in ((1.0, 0.5), (2.0, 0.1), (4.0, 0.03)):
        rows.append({"dataset": "x", "group": RR.OURS_CURVES["original"], "bpvf": b, "hd_max_max_pct": e})
    for b, e in ((2.0, 0.5), (8.0, 0.03)):
        rows.append({"dataset": "x", "group": RR.OTHERS[2], "bpvf": b, "hd_max_max_pct": e})
    for b, e in ((3.0, 0.3), (20.0, 0.03)):
        rows.append({"dataset": "x", "group": RR.OTHERS[0], "bpvf": b, "hd_max_max_pct": e})
    head = {h["bound"]: h for h in RR.headline(rows, ["x"])}
    h = head[0.03]
    assert h["best_other"] == (pytest.approx(8.0), RR.OTHERS[2])
    assert h["ratio_original"] == pytest.approx(0.5)
    assert h["ratio_gim"] is None  # no gim curve in these rows
    # at 0.3: PCA by interpolation, 2 * 4 ** (log(0.5/0.3) / log(0.5/0.03)); Draco's 3.0 is dearer
    want = 2.0 * 4.0 ** (np.log(0.5 / 0.3) / np.log(0.5 / 0.03))
    assert head[0.3]["best_other"][0] == pytest.approx(want)
    assert head[0.3]["best_other"][1] == RR.OTHERS[2]


def test_our_rate_leaves_the_inputs_own_images_out():
    """A file carrying the input's JPEG (CesiumMan's 210 kB) is compared without it: no other method
    codes images (ours was 9.68 bpvf against Draco's 6.30 at 0.3 % with it, 0.99 without)."""
    from skingim.animation import Animation

    k, n = 4, 10
    P = np.random.default_rng(0).normal(size=(k, n, 3))
    anim = Animation(P=P, F=np.array([[0, 1, 2]]), fps=30.0)
    summary = {"width": 0, "height": 0, "codec": "none", "bpvf_total": 8.0 * 1500 / (k * n),
               "bpvf_total_without_images": 8.0 * 500 / (k * n), "bytes_total": 1500, "bytes_images": 1000,
               "bpvf_stream": 1.0, "ratio_rest_vs_ply": 1.0, "ratio_stream_vs_ply": 1.0, "stream_kBps": 1.0}
    hd = {"frame": [0, 1], "mean_pct": [0.1, 0.1], "max_pct": [0.2, 0.3], "rms": [0.01, 0.01]}
    params = {"dataset": "x", "connectivity": "original", "target_error": 0.3}
    row = RR._ours_row("x", params, {"summary": summary, "hd": hd, "bytes_dt": 0}, anim)
    assert row["total_bytes"] == 500 and row["bpvf"] == pytest.approx(100.0)
    assert row["hd_max_max_pct"] == pytest.approx(0.3)
    del summary["bytes_images"], summary["bpvf_total_without_images"]  # a file without images
    row = RR._ours_row("x", params, {"summary": summary, "hd": hd, "bytes_dt": 0}, anim)
    assert row["total_bytes"] == 1500 and row["bpvf"] == pytest.approx(300.0)
