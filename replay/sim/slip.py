"""Per-terrain slip-vs-slope laws, shaped like the slip paper's Fig. 12 and Table III.

Slip ratio s = 1 - v / (r omega) (slip paper eq. 1/11). The mean laws, with theta the uphill
slope along the direction of travel in degrees:

- sand: nearly linear (homogeneous loose grains; drawbar pull grows with slope):
  s = 0.03 + 0.052 theta  -> s = 0.26 near 4.4 deg, 0.55 near 10 deg (Table III: 4.2 / 9.3 deg).
- rock: low, then rising sharply once the slope nears the friction limit (Table III "Soil"):
  s = 0.03 + 0.005 theta + 0.85 sigmoid((theta - 17) / 1.5).
- grass: in between (matted stems give some grip, then pile collapses):
  s = 0.04 + 0.025 theta + 0.35 sigmoid((theta - 14) / 2.5).

Downhill (theta < 0) the slip falls slightly below its level-ground value. Each terrain also has
a noise level (std of the slip ratio, spatially correlated along the path); the simulator adds
it and clips s to [0, 0.95] so the rover always creeps forward.
"""

from __future__ import annotations

import numpy as np

from replay.sim.world import TERRAIN_NAMES

__all__ = ["slip_mean", "SLIP_NOISE_SD", "MAX_SLIP"]

SLIP_NOISE_SD = {"sand": 0.03, "rock": 0.035, "grass": 0.05}
MAX_SLIP = 0.95


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def _uphill(theta):
    return (
        {
            "sand": 0.03 + 0.052 * theta,
            "rock": 0.03 + 0.005 * theta + 0.85 * _sigmoid((theta - 17.0) / 1.5),
            "grass": 0.04 + 0.025 * theta + 0.35 * _sigmoid((theta - 14.0) / 2.5),
        }
    )


def slip_mean(terrain, slope_deg) -> np.ndarray:
    """Mean slip ratio for terrain name(s) or class id(s) and signed slope(s) in degrees."""
    slope = np.asarray(slope_deg, dtype=np.float64)
    t = np.asarray(terrain)
    if t.dtype.kind in "US":
        ids = np.vectorize(TERRAIN_NAMES.index, otypes=[int])(t)
    else:
        ids = t.astype(int)
    if np.any((ids < 0) | (ids >= len(TERRAIN_NAMES))):
        raise ValueError(f"slip_mean: terrain ids must be in 0..{len(TERRAIN_NAMES) - 1}")
    ids, slope = np.broadcast_arrays(ids, slope)
    up = _uphill(np.maximum(slope, 0.0))
    level = _uphill(np.zeros(1))
    out = np.empty(slope.shape, dtype=np.float64)
    for k, name in enumerate(TERRAIN_NAMES):
        m = ids == k
        s = np.where(slope[m] >= 0, up[name][m], level[name][0] + 0.004 * slope[m])
        out[m] = s
    return np.clip(out, 0.0, MAX_SLIP)
