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

__all__ = ["smooth_field", "fractal_field", "FieldSource"]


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


_BLOCK = 64  # lattice nodes per noise block (each block has its own seed)
_MARGIN = 6  # lattice nodes beyond the grid on each side (Gaussian radius 4 + cubic support 2)


def _lattice_noise(seed: int, field_id: int, j0: int, j1: int, i0: int, i1: int) -> np.ndarray:
    """Unit white noise at lattice nodes rows j0..j1-1, columns i0..i1-1 (any integers), the same
    values whichever range asks: each 64 x 64 block of nodes is drawn from its own seed."""
    out = np.empty((j1 - j0, i1 - i0), np.float64)
    off = 1 << 40  # block indices may be negative; seeds must not
    for bj in range(j0 // _BLOCK, (j1 - 1) // _BLOCK + 1):
        for bi in range(i0 // _BLOCK, (i1 - 1) // _BLOCK + 1):
            block = np.random.default_rng([seed, field_id, bj + off, bi + off]).standard_normal((_BLOCK, _BLOCK))
            r0, c0 = bj * _BLOCK, bi * _BLOCK
            ra, rb = max(j0, r0), min(j1, r0 + _BLOCK)
            ca, cb = max(i0, c0), min(i1, c0 + _BLOCK)
            out[ra - j0:rb - j0, ca - i0:cb - i0] = block[ra - r0:rb - r0, ca - c0:cb - c0]
    return out


def _raw_field(seed, field_id, xs, ys, spacing_m):
    i0 = int(np.floor(float(xs[0]) / spacing_m)) - _MARGIN
    i1 = int(np.ceil(float(xs[-1]) / spacing_m)) + _MARGIN + 1
    j0 = int(np.floor(float(ys[0]) / spacing_m)) - _MARGIN
    j1 = int(np.ceil(float(ys[-1]) / spacing_m)) + _MARGIN + 1
    lat = ndimage.gaussian_filter(_lattice_noise(seed, field_id, j0, j1, i0, i1), 1.0, mode="nearest").astype(np.float32)
    mx = (np.asarray(xs, np.float64) / spacing_m - i0).astype(np.float32)
    my = (np.asarray(ys, np.float64) / spacing_m - j0).astype(np.float32)
    map_x = np.broadcast_to(mx[None, :], (my.size, mx.size))
    map_y = np.broadcast_to(my[:, None], (my.size, mx.size))
    return cv2.remap(lat, np.ascontiguousarray(map_x), np.ascontiguousarray(map_y), cv2.INTER_CUBIC)


_SD_CACHE = {}


def _field_sd() -> float:
    """Standard deviation of ``_raw_field`` (stationary; measured once on a fixed reference)."""
    if "sd" not in _SD_CACHE:
        xs = np.arange(0.0, 256.0, 0.25)
        f = _raw_field(1, 0, xs, xs, 1.0)
        _SD_CACHE["sd"] = float(f.std())
    return _SD_CACHE["sd"]


class FieldSource:
    """Smooth random fields addressed by world position: the value at a point does not depend on
    which grid asks for it, so a world can be built window by window, seamlessly.

    Field ``field_id`` with correlation length ``scale_m`` is white noise on a lattice of nodes
    ``scale_m / 2`` apart anchored at the world origin (each 64 x 64 block of nodes seeded from
    ``(seed, field_id, block)``), smoothed by a Gaussian of one node and interpolated bicubically
    to the cells; it has zero mean and unit standard deviation in expectation (not per grid).
    """

    def __init__(self, seed: int, resolution_m: float):
        self.seed = int(seed)
        self.resolution_m = float(resolution_m)

    def smooth(self, field_id: int, xs_m, ys_m, scale_m: float) -> np.ndarray:
        """(len(ys), len(xs)) float32 field at the cell centres ``xs_m`` (columns) x ``ys_m`` (rows)."""
        spacing = max(scale_m / 2.0, self.resolution_m)
        f = _raw_field(self.seed, int(field_id), xs_m, ys_m, spacing)
        f *= np.float32(1.0 / _field_sd())
        return f

    def fractal(self, field_id: int, xs_m, ys_m, scales_m, weights) -> np.ndarray:
        """Weighted sum of independent ``smooth`` octaves, scaled to unit standard deviation."""
        total = np.zeros((len(ys_m), len(xs_m)), np.float32)
        for k, (s, w) in enumerate(zip(scales_m, weights)):
            total += np.float32(w) * self.smooth(field_id * 16 + k, xs_m, ys_m, s)
        total *= np.float32(1.0 / np.sqrt(np.sum(np.square(weights))))
        return total
