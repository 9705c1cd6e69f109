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
