"""Per-terrain albedo and fine detail textures, fixed in world coordinates.

Appearance follows the self-supervised paper (Sec. III.B): sand a uniform grey-tan with faint
grain; rock tan to orange with a fine uniform grain and darker cracks; beach grass highly
textured, matted stems of mixed browns with dark gaps between them. Each terrain has a mean
albedo (linear RGB), a slowly varying albedo field over the world (patches a few metres across)
and a periodic detail tile (4 mm texels, ~4 m period, far larger than a frame's footprint of
one patch) holding a multiplicative RGB factor around 1 and a "gap" channel (how deep in the
stems or cracks a texel is) that the lighting turns into small-scale shadow. Mip levels
(box-filtered) keep distant ground from aliasing.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

__all__ = ["ALBEDO", "DetailTextures", "make_detail_textures", "material_library", "albedo_grid", "albedo_window"]

ALBEDO = {
    "sand": np.array([0.43, 0.40, 0.34], dtype=np.float32),
    "rock": np.array([0.52, 0.35, 0.21], dtype=np.float32),
    "grass": np.array([0.36, 0.28, 0.18], dtype=np.float32),
}
TEXEL_M = 0.004
TILE_PX = 1024
N_LEVELS = 4


def _noise(rng, size, sigma_px):
    n = rng.standard_normal((size, size)).astype(np.float32)
    if sigma_px > 0:
        pad = int(4 * sigma_px) + 2
        n = cv2.GaussianBlur(np.pad(n, pad, mode="wrap"), (0, 0), sigma_px)[pad:-pad, pad:-pad]
    n /= n.std() + 1e-12
    return n


def _wrap_filter(img, kernel):
    pad = kernel.shape[0]
    big = np.pad(img, pad, mode="wrap")
    out = cv2.filter2D(big, -1, kernel)
    return out[pad:-pad, pad:-pad]


def _line_kernel(length_px, angle_rad):
    k = np.zeros((length_px, length_px), dtype=np.float32)
    c = (length_px - 1) / 2
    dx, dy = np.cos(angle_rad) * c, np.sin(angle_rad) * c
    cv2.line(k, (int(round(c - dx)), int(round(c - dy))), (int(round(c + dx)), int(round(c + dy))), 1.0, 1)
    return k / k.sum()


def _sand_tile(rng, s):
    lum = 1 + 0.035 * _noise(rng, s, 0.6) + 0.025 * _noise(rng, s, 4)
    tint = 0.012 * _noise(rng, s, 2)
    rgb = np.stack([lum + tint, lum, lum - tint], axis=-1)
    gap = np.clip(0.3 * _noise(rng, s, 1.0), 0, 1)
    return rgb, gap


def _rock_tile(rng, s):
    grain = 0.09 * _noise(rng, s, 0.7) + 0.05 * _noise(rng, s, 2.5)
    ridge = np.abs(_noise(rng, s, 6)) + 0.6 * np.abs(_noise(rng, s, 3))
    cracks = np.clip(1 - ridge / 0.08, 0, 1) * (_noise(rng, s, 20) > 0.3)  # short thin dark cracks
    lum = 1 + grain
    orange = 0.06 * _noise(rng, s, 12)
    rgb = np.stack([lum + orange, lum, lum - 1.5 * orange], axis=-1)
    return rgb, np.clip(0.6 * cracks + 0.3 * np.clip(-grain * 5, 0, 1), 0, 1)


def _grass_tile(rng, s):
    layers = []
    for a in rng.uniform(0, np.pi, 5):
        n = _noise(rng, s, 0.8)
        layers.append(_wrap_filter(n, _line_kernel(31, a)))
    st = np.stack(layers)
    st /= st.std(axis=(1, 2), keepdims=True)
    blade = st.max(axis=0)  # topmost stem wins
    which = st.argmax(axis=0)
    b = np.clip((blade - 0.6) / 1.6, 0, 1)  # 0 = deep gap, 1 = stem top
    straw = np.array([1.30, 1.25, 1.20], dtype=np.float32)
    dark = np.array([0.55, 0.50, 0.42], dtype=np.float32)
    mix = (which % 2 == 0).astype(np.float32)[..., None] * 0.5 + 0.25 * _noise(rng, s, 20)[..., None]
    base = straw * np.clip(mix, 0, 1) + dark * (1 - np.clip(mix, 0, 1))
    rgb = base * (0.55 + 0.6 * b[..., None])
    return rgb.astype(np.float32), np.clip(1 - b, 0, 1) ** 1.5


class DetailTextures:
    """Stacked detail tiles: ``rgb[level]`` (n_classes, S, S, 3) and ``gap[level]`` (n_classes, S, S)."""

    def __init__(self, rgb_levels, gap_levels, texel_m=TEXEL_M):
        self.rgb = rgb_levels
        self.gap = gap_levels
        self.texel_m = texel_m

    def sample(self, cls, x_m, y_m, footprint_m, micro_shadow: float) -> np.ndarray:
        """(n, 3) multiplicative factors at world points for classes ``cls``.

        The mip level follows the pixel's footprint on the ground; all levels live in one flat
        table, so the lookup is a single gather.
        """
        if not hasattr(self, "_flat_rgb"):
            sizes = [r.shape[1] for r in self.rgb]
            self._flat_rgb = np.concatenate([r.reshape(-1, 3) for r in self.rgb])
            self._flat_gap = np.concatenate([g.reshape(-1) for g in self.gap])
            self._offsets = np.cumsum([0] + [r.shape[0] * s * s for r, s in zip(self.rgb, sizes)])[:-1].astype(np.int64)
            self._sizes = np.array(sizes, dtype=np.int64)
            self._scales = np.array([1.0 / (self.texel_m * 2**lv) for lv in range(len(sizes))], dtype=np.float32)
        level = np.log2(np.maximum(footprint_m, np.float32(1e-6)) * np.float32(1.0 / self.texel_m))
        level = np.clip(level, 0, len(self.rgb) - 1).astype(np.intp)
        size = self._sizes[level]
        scale = self._scales[level]
        iu = np.floor(x_m * scale).astype(np.int64) & (size - 1)
        iv = np.floor(y_m * scale).astype(np.int64) & (size - 1)
        flat = self._offsets[level] + (cls.astype(np.int64) * size + iv) * size + iu
        out = self._flat_rgb[flat]
        out *= (np.float32(1) - np.float32(micro_shadow * 0.75) * self._flat_gap[flat])[:, None]
        return out


TEXTURE_SEED = 2008
"""The detail tiles are a fixed material library (same for every log); per-log variety comes from
the albedo fields, the world and the lighting."""


@functools.lru_cache(maxsize=2)
def material_library(tile_px: int = TILE_PX) -> DetailTextures:
    """The shared detail textures (built once per process, ~1 s)."""
    return make_detail_textures(np.random.default_rng(TEXTURE_SEED), tile_px)


def make_detail_textures(rng: np.random.Generator, tile_px: int = TILE_PX) -> DetailTextures:
    tiles = [_sand_tile(rng, tile_px), _rock_tile(rng, tile_px), _grass_tile(rng, tile_px)]
    rgb0 = np.stack([t[0] for t in tiles]).astype(np.float32)
    gap0 = np.stack([t[1] for t in tiles]).astype(np.float32)
    # normalise each class's factor to mean 1 (so the mean albedo stays ALBEDO under no shadow)
    rgb0 /= rgb0.mean(axis=(1, 2), keepdims=True)
    rgb_levels, gap_levels = [rgb0], [gap0]
    for _ in range(1, N_LEVELS):
        prev_rgb, prev_gap = rgb_levels[-1], gap_levels[-1]
        n, s = prev_rgb.shape[0], prev_rgb.shape[1] // 2
        rgb_levels.append(prev_rgb.reshape(n, s, 2, s, 2, 3).mean(axis=(2, 4)))
        gap_levels.append(prev_gap.reshape(n, s, 2, s, 2).mean(axis=(2, 4)))
    return DetailTextures(rgb_levels, gap_levels)


def albedo_grid(class_map: np.ndarray, resolution_m: float, rng: np.random.Generator) -> np.ndarray:
    """(rows, cols, 3) float32 albedo: class mean times slowly varying patches (few-metre scale)."""
    from replay.sim.fields import smooth_field
    from replay.sim.world import TERRAIN_NAMES

    base = np.stack([ALBEDO[n] for n in TERRAIN_NAMES])
    alb = base[class_map]
    lum = smooth_field(class_map.shape, resolution_m, 2.5, rng)
    hue = smooth_field(class_map.shape, resolution_m, 4.0, rng)
    amp_lum = np.array([0.05, 0.09, 0.12], dtype=np.float32)[class_map]
    amp_hue = np.array([0.015, 0.06, 0.04], dtype=np.float32)[class_map]
    alb *= (1 + amp_lum * lum)[..., None]
    alb[..., 0] *= 1 + amp_hue * hue
    alb[..., 2] *= 1 - amp_hue * hue
    return alb.astype(np.float32)


def albedo_window(world, fields) -> np.ndarray:
    """``albedo_grid`` for any window of a world, from location-addressed fields
    (``replay.sim.fields.FieldSource``): windows over the same ground get the same albedo."""
    from replay.sim.world import TERRAIN_NAMES

    rows, cols = world.class_map.shape
    res = world.resolution_m
    c0 = int(round(world.origin_xy_m[0] / res))
    r0 = int(round(world.origin_xy_m[1] / res))
    xs = (c0 + np.arange(cols)) * res
    ys = (r0 + np.arange(rows)) * res
    cm = world.class_map
    base = np.stack([ALBEDO[n] for n in TERRAIN_NAMES])
    alb = base[cm]
    lum = fields.smooth(1, xs, ys, 2.5)
    hue = fields.smooth(2, xs, ys, 4.0)
    amp_lum = np.array([0.05, 0.09, 0.12], dtype=np.float32)[cm]
    amp_hue = np.array([0.015, 0.06, 0.04], dtype=np.float32)[cm]
    alb *= (1 + amp_lum * lum)[..., None]
    alb[..., 0] *= 1 + amp_hue * hue
    alb[..., 2] *= 1 - amp_hue * hue
    return alb.astype(np.float32)
