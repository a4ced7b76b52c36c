"""Per-patch %TP (Table I's end point): unpredicted patches count as misses, unlabelled ones are skipped."""

from __future__ import annotations

import numpy as np
import pytest

from replay.evaluation.patch_roc import patch_roc, roc_end_point
from replay.evaluation.patch_scores import tp_rates


def test_tp_rates_by_hand_and_as_the_roc_end_point():
    nan = np.nan
    truth = np.array([0, 0, 0, 1, 1, 2, -1])
    proba = np.array([[.9, .1, 0], [.2, .7, .1], [nan, nan, nan], [.1, .8, .1], [.3, .6, .1], [.1, .1, .8],
                      [1, 0, 0]])
    r = tp_rates(truth, proba, ["sand", "rock", "grass"])
    assert r["tp_pct"] == pytest.approx({"sand": 100 / 3, "rock": 100.0, "grass": 100.0})
    assert r["mean_tp_pct"] == pytest.approx((100 / 3 + 200) / 3)
    assert r["accuracy_pct"] == pytest.approx(400 / 6) and r["n_predicted"] == 5
    curves = patch_roc(truth, proba, ["sand", "rock", "grass"])
    for name, curve in curves.items():
        assert roc_end_point(curve)["tp_pct"] == pytest.approx(r["tp_pct"][name])


def test_absent_terrains_are_left_out_and_shapes_checked():
    r = tp_rates([1, 1], [[0.2, 0.8], [0.9, 0.1]], ["sand", "rock"])
    assert r["tp_pct"] == {"rock": 50.0} and r["n_patches"] == {"rock": 2}
    with pytest.raises(ValueError, match="proba must be"):
        tp_rates([0, 1], np.zeros((2, 3)), ["sand", "rock"])
