"""Stereo-like corruption of a true z-depth image: noise, outliers and holes.

What a correlation stereo system (the paper's Videre "dual DCAM", 9 cm baseline) gives:

- range noise: disparity noise of ``disparity_sd_px`` turns into z-depth noise growing with the
  square of range, sigma_z = z^2 sigma_d / (f B), partly correlated over neighbouring pixels;
- outliers: small blobs (1-4 rows, 1-6 columns) of mismatched range, either much closer than
  the true surface (floating points) or much farther, always by more than 0.5 m, so that the
  2.5-D outlier rule of the self-supervised paper (Sec. II.C) is needed to remove them, and can;
- holes (no range): sky, ranges beyond ``max_range_m``, the left border where the right camera
  has no match, and blobs of low-texture ground (smooth sand; more under flat overcast light).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

__all__ = ["RangeNoise", "corrupt_depth"]


@dataclass(frozen=True)
class RangeNoise:
    baseline_m: float = 0.09
    disparity_sd_px: float = 0.12
    max_range_m: float = 12.0
    outlier_fraction: float = 0.0015  # of valid pixels seeding an outlier blob
    border_fraction: float = 0.05  # of the width, left border without range
    sand_hole_fraction: float = 0.12  # of sand pixels without range (low texture)
    other_hole_fraction: float = 0.015

    def to_dict(self) -> dict:
        return asdict(self)


def _blob_field(shape, rng, scale_px):
    """Smooth random field (unit std) with blobs about ``scale_px`` pixels across."""
    h, w = shape
    ch, cw = max(2, int(np.ceil(h / scale_px)) + 1), max(2, int(np.ceil(w / scale_px)) + 1)
    coarse = rng.standard_normal((ch, cw)).astype(np.float32)
    f = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    return f / (f.std() + 1e-6)


def corrupt_depth(depth_m: np.ndarray, labels: np.ndarray, fx_px: float, rng: np.random.Generator,
                  params: RangeNoise = RangeNoise(), low_texture_boost: float = 1.0) -> np.ndarray:
    """Return a stereo-like float32 z-depth image (NaN = no range) from a true one."""
    H, W = depth_m.shape
    z = depth_m.astype(np.float32).copy()
    valid = np.isfinite(z)
    # range noise ~ z^2: half of the variance white, half correlated over ~4 px
    k = np.float32(params.disparity_sd_px / (fx_px * params.baseline_m))
    white = rng.standard_normal((H, W), dtype=np.float32)
    corr = cv2.resize(rng.standard_normal((max(2, H // 4), max(2, W // 4)), dtype=np.float32), (W, H),
                      interpolation=cv2.INTER_LINEAR) * np.float32(1.4)
    z += k * z * z * np.float32(0.7071) * (white + corr)

    # outliers: seeds, grown into small rectangles, pushed > 0.5 m closer or farther
    n_seed = rng.binomial(int(valid.sum()), params.outlier_fraction) if valid.any() else 0
    if n_seed:
        vi = np.flatnonzero(valid)
        seeds = rng.choice(vi, size=n_seed, replace=False)
        closer = rng.random(n_seed) < 0.6
        value = np.where(closer, rng.uniform(0.25, 0.7, n_seed), rng.uniform(1.4, 2.5, n_seed)).astype(np.float32)
        shape_id = rng.integers(0, 5, n_seed)
        grown = np.zeros((H, W), dtype=np.float32)
        for i, (kh, kw) in enumerate(((1, 1), (2, 3), (3, 2), (4, 5), (1, 6))):
            part = np.zeros(H * W, dtype=np.float32)
            sel = shape_id == i
            part[seeds[sel]] = value[sel]
            grown = np.maximum(grown, cv2.dilate(part.reshape(H, W), np.ones((kh, kw), np.uint8), anchor=(0, 0)))
        m = (grown > 0) & valid
        zz = z[m]
        f = grown[m]
        new = np.where(f < 1, np.minimum(zz * f, zz - 0.6), np.maximum(zz * f, zz + 0.6))
        z[m] = np.maximum(new, 0.3)

    hole = ~valid | (z > params.max_range_m)
    hole[:, : int(round(params.border_fraction * W))] = True
    # low-texture holes: blobs of a smooth field, thresholded per class
    field = _blob_field((H, W), rng, max(8, W // 20))
    sub = field[::3, ::3].ravel()
    sand_q = np.float32(np.quantile(sub, 1 - min(0.9, params.sand_hole_fraction * low_texture_boost)))
    other_q = np.float32(np.quantile(sub, 1 - params.other_hole_fraction))
    hole |= (labels == 0) & (field > sand_q)
    hole |= (labels != 0) & (labels != 255) & (field > other_q)
    z[hole] = np.nan
    return z
