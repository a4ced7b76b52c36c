"""Smooth random fields on a regular grid: the raw material for heights, patches and albedo.

A field is white noise drawn on a coarse lattice (one value per ``scale_m``), smoothed with a
Gaussian and interpolated up to the target grid. Generating on the coarse lattice keeps world
generation fast (no large-sigma filtering of millions of cells) and makes the correlation
length an explicit parameter in metres.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

__all__ = ["smooth_field", "fractal_field"]


def smooth_field(shape: tuple[int, int], resolution_m: float, scale_m: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-std random field of ``shape`` cells with correlation length ``scale_m``."""
    rows, cols = shape
    step = max(scale_m / resolution_m / 2.0, 1.0)  # lattice spacing in cells (2 lattice points per scale)
    n_r = int(np.ceil(rows / step)) + 1
    n_c = int(np.ceil(cols / step)) + 1
    coarse = ndimage.gaussian_filter(rng.standard_normal((n_r, n_c)), 1.0, mode="wrap").astype(np.float32)
    f = cv2.resize(coarse, (cols, rows), interpolation=cv2.INTER_CUBIC)
    f -= f.mean()
    sd = f.std()
    return (f / sd if sd > 0 else f).astype(np.float32)


def fractal_field(shape, resolution_m, scales_m, weights, rng) -> np.ndarray:
    """Weighted sum of ``smooth_field`` octaves; normalised to zero mean and unit std."""
    total = np.zeros(shape, dtype=np.float32)
    for s, w in zip(scales_m, weights):
        total += np.float32(w) * smooth_field(shape, resolution_m, s, rng)
    total -= total.mean()
    sd = total.std()
    return total / sd if sd > 0 else total
