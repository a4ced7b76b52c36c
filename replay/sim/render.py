"""Ray-cast colour, z-depth and per-pixel labels from the world, for the mast camera.

Each pixel's ray is marched over the heightmap with a step that grows with range (nearest-cell
heights, cheap), then the crossing is refined by bisection on the bilinear surface, so steep rock
faces occlude what lies behind them. Rays are cast on a grid ``cast_stride`` pixels apart and
their ranges upsampled to every pixel (nearest where neighbouring ranges jump, i.e. at occluding
edges; linear elsewhere); colour and labels are then looked up per pixel at the hit point, so
textures stay sharp. All of it is vectorised numpy over rays; the active set shrinks as rays hit.

Colour = albedo x detail texture x baked irradiance (see ``lighting``), with haze toward the
sky colour, vignetting, exposure, gamma and sensor noise. Pixels whose ray leaves the world or
passes ``max_range_m`` see the sky and get label 255.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agent.rover import CameraModel, rotation_rpy
from replay.sim.lighting import Lighting, kelvin_to_rgb
from replay.sim.textures import DetailTextures

__all__ = ["make_camera", "RenderedFrame", "Renderer", "MAST_HEIGHT_M", "CAMERA_TILT_DEG"]

MAST_HEIGHT_M = 0.90
CAMERA_X_M = 0.25
CAMERA_TILT_DEG = 27.0
UNLABELLED = 255


def make_camera(width_px: int = 640, height_px: int = 480, fx_at_640_px: float = 520.0,
                tilt_deg: float = CAMERA_TILT_DEG) -> CameraModel:
    """Forward mast camera: optical centre 0.9 m above the ground, tilted down ``tilt_deg``."""
    f = fx_at_640_px * width_px / 640.0
    # camera axes in body coordinates for a level camera: z_c -> x_b, x_c -> -y_b, y_c -> -z_b
    R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    R = rotation_rpy(0.0, -np.radians(tilt_deg), 0.0) @ R0  # nose-down pitch of the camera
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (CAMERA_X_M, 0.0, MAST_HEIGHT_M)
    return CameraModel(width_px=width_px, height_px=height_px, fx_px=f, fy_px=f,
                       cx_px=(width_px - 1) / 2.0, cy_px=(height_px - 1) / 2.0, T_body_camera=T)


@dataclass
class RenderedFrame:
    colour_rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 true z-depth, NaN = sky
    labels: np.ndarray  # (H, W) uint8 class index, 255 = sky / no ground
    hit_xyz_m: np.ndarray  # (H, W, 3) float32 world points (NaN = sky)


class Renderer:
    """Renders frames of one world under one lighting; build once per traverse."""

    def __init__(self, world, albedo_rgb: np.ndarray, irradiance_rgb: np.ndarray, textures: DetailTextures,
                 lighting: Lighting, camera: CameraModel, *, cast_stride: int = 2, max_range_m: float = 20.0):
        self.world = world
        self.camera = camera
        self.lighting = lighting
        self.textures = textures
        self.cast_stride = int(cast_stride)
        self.max_range_m = float(max_range_m)
        self._lit = (albedo_rgb * irradiance_rgb).reshape(-1, 3).astype(np.float32)
        self._h = world.height_m
        self._hflat = world.height_m.ravel()
        self._cls_flat = world.class_map.ravel()
        self._colmax = world.height_m.max(axis=0)
        self._colmax_cum = np.maximum.accumulate(self._colmax[::-1])[::-1]  # max over x >= column
        self._sky_rgb = (kelvin_to_rgb(lighting.sky_temperature_k) * np.array([0.80, 0.86, 1.0], np.float32)
                         * (0.55 + 0.45 * lighting.sky_irradiance + 0.5 * lighting.sun_irradiance))
        rays = camera.rays_camera()
        self._rays_full = (rays / np.linalg.norm(rays, axis=-1, keepdims=True)).astype(np.float64)
        self._zfac_full = (1.0 / np.linalg.norm(rays, axis=-1)).astype(np.float32)  # z-depth per unit range
        s = self.cast_stride
        self._rays_cast = self._rays_full[(s - 1) // 2::s, (s - 1) // 2::s]
        H, W = camera.height_px, camera.width_px
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((xx - camera.cx_px) ** 2 + (yy - camera.cy_px) ** 2) / (camera.fx_px**2)
        self._vignette = (1.0 / (1.0 + r2) ** 2).astype(np.float32) ** 0.5

    # --- ray casting ------------------------------------------------------------------------
    def _nearest_height(self, x, y):
        w = self.world
        rows, cols = w.height_m.shape
        c = ((x - w.origin_xy_m[0]) * (1.0 / w.resolution_m) + 0.5).astype(np.intp)
        r = ((y - w.origin_xy_m[1]) * (1.0 / w.resolution_m) + 0.5).astype(np.intp)
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        idx = np.where(inside, r * cols + c, 0)
        return np.where(inside, self._hflat[idx], -np.inf)

    def cast(self, origin, dirs) -> np.ndarray:
        """Range (m) along unit ``dirs`` (n, 3) from ``origin`` to the first ground hit; NaN = none."""
        n = dirs.shape[0]
        w = self.world
        col0 = int(np.clip((origin[0] - w.origin_xy_m[0]) / w.resolution_m - 5, 0, w.height_m.shape[1] - 1))
        zmax = float(self._colmax_cum[col0]) + 0.01
        dz = dirs[:, 2]
        t_near = 0.3
        t0 = np.full(n, t_near)
        above = origin[2] > zmax
        if above:
            with np.errstate(divide="ignore"):
                t_enter = (origin[2] - zmax) / np.maximum(-dz, 1e-9)
            t0 = np.maximum(t0, np.where(dz < 0, t_enter, np.inf))
        rng_out = np.full(n, np.nan)
        active = np.nonzero(t0 < self.max_range_m)[0]
        t = t0[active]
        t_prev = t.copy()
        d = dirs[active]
        ox, oy, oz = origin
        while active.size:
            x = ox + t * d[:, 0]
            y = oy + t * d[:, 1]
            z = oz + t * d[:, 2]
            h = self._nearest_height(x, y)
            hit = z <= h
            if hit.any():
                hi = np.nonzero(hit)[0]
                rng_out[active[hi]] = self._refine(origin, d[hi], t_prev[hi], t[hi])
            gone = hit | (t >= self.max_range_m) | (np.isneginf(h) & (d[:, 2] >= 0))
            if gone.any():
                keep = ~gone
                active, t, d = active[keep], t[keep], d[keep]
            t_prev = t
            t = np.minimum(t + 0.015 + 0.02 * t, self.max_range_m)
        return rng_out

    def _refine(self, origin, d, t_lo, t_hi, iterations: int = 7):
        for _ in range(iterations):
            tm = 0.5 * (t_lo + t_hi)
            x = origin[0] + tm * d[:, 0]
            y = origin[1] + tm * d[:, 1]
            z = origin[2] + tm * d[:, 2]
            below = z <= self.world.height_at(x, y)
            t_hi = np.where(below, tm, t_hi)
            t_lo = np.where(below, t_lo, tm)
        return 0.5 * (t_lo + t_hi)

    def _upsample_range(self, r_cast):
        s = self.cast_stride
        H, W = self.camera.height_px, self.camera.width_px
        if s == 1:
            return r_cast
        filled = np.where(np.isnan(r_cast), 1e4, r_cast).astype(np.float32)
        # cast sample (i, j) sits at pixel ((s-1)/2 + s*i); cv2.resize aligns centres the same way
        lin = cv2.resize(filled, (W, H), interpolation=cv2.INTER_LINEAR)
        near = cv2.resize(filled, (W, H), interpolation=cv2.INTER_NEAREST)
        k = np.ones((2, 2), np.uint8)
        hi = cv2.dilate(filled, k)
        lo = cv2.erode(filled, k)
        jump = cv2.resize(((hi - lo) > 0.03 * lo).astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
        jump = cv2.dilate(jump, np.ones((3, 3), np.uint8)).astype(bool)
        out = np.where(jump, near, lin).astype(np.float64)
        out[out > 1e3] = np.nan
        return out

    # --- shading ----------------------------------------------------------------------------
    def render(self, T_world_body: np.ndarray, rng: np.random.Generator) -> RenderedFrame:
        cam = self.camera
        H, W = cam.height_px, cam.width_px
        T_wc = T_world_body @ cam.T_body_camera
        R, o = T_wc[:3, :3], T_wc[:3, 3]
        dirs_cast = (self._rays_cast.reshape(-1, 3) @ R.T)
        r_cast = self.cast(o, dirs_cast).reshape(self._rays_cast.shape[:2])
        rng_full = self._upsample_range(r_cast)
        dirs = self._rays_full.reshape(-1, 3) @ R.T
        rflat = rng_full.ravel()
        ok = np.isfinite(rflat)
        pts = o[None, :] + dirs[ok] * rflat[ok, None]
        w = self.world
        rows, cols = w.height_m.shape
        c = np.clip(((pts[:, 0] - w.origin_xy_m[0]) / w.resolution_m + 0.5).astype(np.intp), 0, cols - 1)
        r = np.clip(((pts[:, 1] - w.origin_xy_m[1]) / w.resolution_m + 0.5).astype(np.intp), 0, rows - 1)
        flat = r * cols + c
        cls = self._cls_flat[flat]
        lit = self._lit[flat]
        footprint = rflat[ok] / cam.fx_px
        detail = self.textures.sample(cls, pts[:, 0], pts[:, 1], footprint, self.lighting.micro_shadow)
        radiance = lit * detail
        haze = np.exp(-rflat[ok] / self.lighting.haze_distance_m).astype(np.float32)[:, None]
        radiance = radiance * haze + self._sky_rgb[None, :] * 0.6 * (1 - haze)

        img = np.empty((H * W, 3), dtype=np.float32)
        # sky: brighter toward the horizon
        sky_el = np.clip(dirs[~ok, 2], 0, 1).astype(np.float32)[:, None]
        img[~ok] = self._sky_rgb[None, :] * (1.0 - 0.35 * sky_el)
        img[ok] = radiance
        img = img.reshape(H, W, 3) * (self.lighting.exposure * self._vignette)[..., None]
        img = np.clip(img, 0, 1) ** (1 / 2.2) * 255.0
        img += rng.normal(0.0, 1.6, size=(H, W, 1)).astype(np.float32) + rng.normal(0.0, 0.8, size=(H, W, 3)).astype(np.float32)
        colour = np.clip(np.rint(img), 0, 255).astype(np.uint8)

        labels = np.full(H * W, 255, dtype=np.uint8)
        labels[ok] = cls
        depth = (rng_full * self._zfac_full).astype(np.float32)
        hit = np.full((H * W, 3), np.nan, dtype=np.float32)
        hit[ok] = pts
        return RenderedFrame(colour, depth, labels.reshape(H, W), hit.reshape(H, W, 3))
