"""Terrain-dependent slip risk: thresholds shifted by the slope-estimation error (slip paper eqs. 8-10).

The slip risk is low below a slip ratio of 0.3, medium up to 0.6, high above (Sec. 3.3.1). On a
fitted slip-vs-slope curve ``f`` each common threshold ``s`` is reached at a slope ``phi`` with
``s = f(phi)`` (eq. 8). Because the slope ahead is only estimated to within a mean absolute error
``tau`` (eq. 10), the boundary is moved ``tau`` degrees down the curve: ``phi' = phi - tau`` and
``s' = f(phi')`` (eq. 9). A terrain whose curve is steep near the threshold (the paper's soil)
gets a much lower slip threshold than one whose curve is gentle (sand): Table III.

Conventions, for curves that are not textbook-monotonic:

- ``phi`` is the *first* slope (from the smallest seen upwards) at which the mean curve reaches
  ``s``, found on a 0.01-degree grid and refined by linear interpolation.
- A curve that never reaches ``s`` within the slopes it has seen has no boundary there
  (``phi = phi' = inf``): every slope seen so far is below it, and ``s' = s``.
- The risk class of a slope ``theta`` (Table III's "slope angle" column) is low for
  ``theta < phi'_1``, medium for ``phi'_1 <= theta < phi'_2``, high for ``theta >= phi'_2``.
- Beyond the paper, :func:`risk_proba` turns the curve's predictive distribution ``N(mean, std)``
  at a slope into class probabilities against the shifted slip thresholds:
  ``P(low) = Phi((s'_1 - mean) / std)``, ``P(high) = 1 - Phi((s'_2 - mean) / std)``. On a
  non-decreasing curve ``P(high) >= 0.5`` whenever the class is high.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

__all__ = ["COMMON_SLIP_THRESHOLDS", "RISK_CLASSES", "RiskThresholds", "crossing_slope", "terrain_thresholds",
           "risk_class", "risk_proba"]

COMMON_SLIP_THRESHOLDS = (0.3, 0.6)
"""Slip ratios between low / medium and medium / high risk (slip paper Sec. 3.3.1)."""
RISK_CLASSES = ("low", "medium", "high")
_GRID_STEP_DEG = 0.01


def crossing_slope(slope_deg, slip, level: float) -> float:
    """First slope at which a sampled curve ``slip(slope_deg)`` reaches ``level``; inf if never.

    ``slope_deg`` must be increasing. Linear interpolation between the two grid points around
    the first crossing; the first point itself if the curve starts at or above ``level``.
    """
    x = np.asarray(slope_deg, dtype=np.float64)
    y = np.asarray(slip, dtype=np.float64)
    above = np.flatnonzero(y >= level)
    if above.size == 0:
        return math.inf
    i = int(above[0])
    if i == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[i - 1], x[i], y[i - 1], y[i]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))


@dataclass(frozen=True)
class RiskThresholds:
    """Terrain-dependent risk boundaries (one row group of Table III).

    ``common_slope_deg``: slopes ``phi`` where the curve reaches the common slip thresholds;
    ``slope_deg``: the shifted slopes ``phi' = phi - mae_deg``; ``slip``: ``s' = f(phi')``.
    inf marks a threshold the curve does not reach within the slopes it has seen.
    """

    mae_deg: float
    common_slip: tuple[float, float]
    common_slope_deg: tuple[float, float]
    slope_deg: tuple[float, float]
    slip: tuple[float, float]
    slope_range_deg: tuple[float, float]

    def risk(self, slope_deg) -> np.ndarray:
        """Risk class index (0 low, 1 medium, 2 high) of each slope; -1 where the slope is NaN."""
        return risk_class(slope_deg, self)

    def table_rows(self) -> list[dict]:
        """Table III's three rows: risk, slip range and slope range as (lower, upper) bounds."""
        s1, s2 = self.slip
        p1, p2 = self.slope_deg
        return [
            {"risk": "low", "slip": (None, s1), "slope_deg": (None, p1)},
            {"risk": "medium", "slip": (s1, s2), "slope_deg": (p1, p2)},
            {"risk": "high", "slip": (s2, None), "slope_deg": (p2, None)},
        ]

    def to_dict(self) -> dict:
        def num(v):
            return None if not math.isfinite(v) else float(v)

        names = ("low_medium", "medium_high")
        return {
            "mae_deg": float(self.mae_deg),
            "slope_range_deg": [float(v) for v in self.slope_range_deg],
            **{name: {"common_slip": float(self.common_slip[k]), "common_slope_deg": num(self.common_slope_deg[k]),
                      "slope_deg": num(self.slope_deg[k]), "slip": float(self.slip[k])}
               for k, name in enumerate(names)},
        }


def terrain_thresholds(curve, mae_deg: float, common_slip=COMMON_SLIP_THRESHOLDS) -> RiskThresholds:
    """Shift the common thresholds on a fitted curve by the slope MAE (eqs. 8-10).

    ``curve`` is anything with ``predict(slope_deg)`` and ``slope_range_deg_`` (a fitted
    :class:`classifiers.slip_curve.SlipCurve`); ``mae_deg`` is the slope estimator's MAE ``tau``.
    """
    tau = float(mae_deg)
    if not (math.isfinite(tau) and tau >= 0):
        raise ValueError(f"mae_deg must be a finite number >= 0; got {mae_deg!r}")
    levels = tuple(float(s) for s in common_slip)
    if len(levels) != 2 or not (0 < levels[0] < levels[1]):
        raise ValueError(f"common_slip must be two increasing positive slip ratios; got {common_slip!r}")
    lo, hi = (float(v) for v in curve.slope_range_deg_)
    n = max(int(math.ceil((hi - lo) / _GRID_STEP_DEG)) + 1, 2)
    grid = np.linspace(lo, hi, n)
    mean = curve.predict(grid)
    phi = tuple(crossing_slope(grid, mean, s) for s in levels)
    phi_shift = tuple(p - tau for p in phi)
    s_shift = tuple(float(curve.predict(np.array([p]))[0]) if math.isfinite(p) else s for p, s in zip(phi_shift, levels))
    return RiskThresholds(mae_deg=tau, common_slip=levels, common_slope_deg=phi, slope_deg=phi_shift, slip=s_shift,
                          slope_range_deg=(lo, hi))


def risk_class(slope_deg, thresholds: RiskThresholds) -> np.ndarray:
    """Risk class index (0 low, 1 medium, 2 high) of each slope by the shifted slope boundaries."""
    x = np.asarray(slope_deg, dtype=np.float64)
    p1, p2 = thresholds.slope_deg
    out = np.where(x >= p2, 2, np.where(x >= p1, 1, 0))
    return np.where(np.isnan(x), -1, out)


def risk_proba(mean, std, thresholds: RiskThresholds) -> np.ndarray:
    """(..., 3) probabilities of low / medium / high slip under ``N(mean, std)`` (see module docs).

    A zero ``std`` gives a hard assignment; NaN inputs give NaN rows.
    """
    m = np.asarray(mean, dtype=np.float64)
    sd = np.asarray(std, dtype=np.float64)
    m, sd = np.broadcast_arrays(m, sd)
    s1, s2 = thresholds.slip
    with np.errstate(divide="ignore", invalid="ignore"):
        z1 = np.where(sd > 0, (s1 - m) / sd, np.where(m < s1, np.inf, -np.inf))
        z2 = np.where(sd > 0, (s2 - m) / sd, np.where(m < s2, np.inf, -np.inf))
    p_low = ndtr(z1)
    p_high = 1.0 - ndtr(z2)
    p_med = np.clip(1.0 - p_low - p_high, 0.0, 1.0)
    out = np.stack([p_low, p_med, p_high], axis=-1)
    bad = np.isnan(m) | np.isnan(sd)
    out[bad] = np.nan
    return out
