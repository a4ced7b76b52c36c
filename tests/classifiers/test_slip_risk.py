"""Terrain-dependent slip risk (slip paper eqs. 8-10, Table III) on curves of known shape."""

import math

import numpy as np
import pytest

from classifiers.slip_curve import SlipCurve
from classifiers.slip_risk import (
    COMMON_SLIP_THRESHOLDS, RISK_CLASSES, crossing_slope, risk_class, risk_proba, terrain_thresholds,
)


class KnownCurve:
    """A noiseless curve with the interface of a fitted SlipCurve."""

    def __init__(self, f, lo=0.0, hi=25.0):
        self.f, self.slope_range_deg_ = f, (lo, hi)

    def predict(self, x):
        return self.f(np.clip(np.asarray(x, dtype=float), *self.slope_range_deg_))


def sand(x):
    return 0.03 + 0.052 * x


def soil(x):
    return 0.03 + 0.005 * x + 0.85 / (1.0 + np.exp(-(x - 17.0) / 1.5))


def test_table_iii_logic_on_a_linear_curve():
    # sand-like line: phi = (s - 0.03) / 0.052, phi' = phi - tau, s' = s - 0.052 tau
    th = terrain_thresholds(KnownCurve(sand), mae_deg=0.75)
    for k, s in enumerate(COMMON_SLIP_THRESHOLDS):
        phi = (s - 0.03) / 0.052
        assert th.common_slope_deg[k] == pytest.approx(phi, abs=1e-6)
        assert th.slope_deg[k] == pytest.approx(phi - 0.75, abs=1e-6)
        assert th.slip[k] == pytest.approx(s - 0.052 * 0.75, abs=1e-6)
    # Table III's sand row: low s < 0.26 / theta < 4.2, high from 0.55 / 9.3 (our line: 0.261 / 4.44, 0.561 / 10.2)
    assert th.slip[0] == pytest.approx(0.26, abs=0.005) and th.slip[1] == pytest.approx(0.56, abs=0.01)
    rows = th.table_rows()
    assert [r["risk"] for r in rows] == list(RISK_CLASSES)
    assert rows[1]["slope_deg"] == th.slope_deg


def test_a_sharp_rise_lowers_the_slip_thresholds_much_more_than_a_gentle_one():
    # the soil effect: where the curve is steep, one MAE of slope is a large drop in slip
    gentle = terrain_thresholds(KnownCurve(sand), mae_deg=1.15)
    sharp = terrain_thresholds(KnownCurve(soil), mae_deg=1.15)
    drop_gentle = np.subtract(COMMON_SLIP_THRESHOLDS, gentle.slip)
    drop_sharp = np.subtract(COMMON_SLIP_THRESHOLDS, sharp.slip)
    assert np.all(drop_sharp > drop_gentle) and drop_sharp[1] > 2 * drop_gentle[1]
    assert sharp.slip[1] < 0.45
    # shifted slopes are exactly tau below the common ones, and s' = f(phi')
    assert np.allclose(np.subtract(sharp.common_slope_deg, sharp.slope_deg), 1.15)
    assert np.allclose(sharp.slip, soil(np.array(sharp.slope_deg)))


def test_no_shift_without_error_and_unreached_thresholds():
    th = terrain_thresholds(KnownCurve(sand), mae_deg=0.0)
    assert np.allclose(th.slip, COMMON_SLIP_THRESHOLDS)
    low = terrain_thresholds(KnownCurve(lambda x: 0.01 * x, hi=20.0), mae_deg=1.0)  # reaches 0.3? never (max 0.2)
    assert math.isinf(low.slope_deg[0]) and math.isinf(low.slope_deg[1])
    assert low.slip == COMMON_SLIP_THRESHOLDS
    assert np.all(low.risk(np.array([0.0, 10.0, 20.0])) == 0)
    d = low.to_dict()
    assert d["low_medium"]["slope_deg"] is None and d["medium_high"]["slip"] == 0.6
    with pytest.raises(ValueError, match="mae_deg"):
        terrain_thresholds(KnownCurve(sand), mae_deg=-1)


def test_risk_classes_follow_the_shifted_slopes():
    th = terrain_thresholds(KnownCurve(sand), mae_deg=0.75)
    p1, p2 = th.slope_deg
    got = risk_class(np.array([0.0, p1 - 1e-6, p1, p2 - 1e-6, p2, 30.0, np.nan]), th)
    assert got.tolist() == [0, 0, 1, 1, 2, 2, -1]


def test_risk_proba_is_consistent_with_the_class():
    th = terrain_thresholds(KnownCurve(sand), mae_deg=0.75)
    x = np.linspace(0, 20, 81)
    p = risk_proba(sand(x), np.full(x.size, 0.05), th)
    assert np.allclose(p.sum(axis=1), 1.0)
    cls = risk_class(x, th)
    assert np.all((p[:, 2] >= 0.5) == (cls == 2))
    assert np.all(np.diff(p[:, 2]) >= 0)  # P(high) grows with slope on a rising curve
    hard = risk_proba(np.array([0.1, 0.45, 0.9]), np.zeros(3), th)
    assert hard.tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert np.all(np.isnan(risk_proba(np.nan, 0.1, th)))


def test_thresholds_recovered_from_noisy_samples_of_a_known_law():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 22, 600)
    t = soil(x) + rng.normal(0, 0.035, x.size)
    fitted = terrain_thresholds(SlipCurve(random_state=0).fit(x, t), mae_deg=1.15)
    truth = terrain_thresholds(KnownCurve(soil, 0, 22), mae_deg=1.15)
    assert np.allclose(fitted.slope_deg, truth.slope_deg, atol=0.5)


def test_crossing_slope_interpolates():
    assert crossing_slope([0, 1, 2], [0.0, 0.2, 0.4], 0.3) == pytest.approx(1.5)
    assert crossing_slope([0, 1], [0.5, 0.6], 0.3) == 0.0
    assert math.isinf(crossing_slope([0, 1], [0.1, 0.2], 0.3))
