"""Ray-cast colour, z-depth and per-pixel labels from the world, for the mast camera.

Each pixel's ray is marched over the heightmap with a step that grows with range (nearest-cell
heights, cheap), then the crossing is refined by bisection on the bilinear surface, so steep rock
faces occlude what lies behind them. Rays are cast on a grid ``cast_stride`` pixels apart and
their ranges upsampled to every pixel (nearest where neighbouring ranges jump, i.e. at occluding
edges; linear elsewhere); colour and labels are then looked up per pixel at the hit point, so
textures stay sharp. All of it is vectorised numpy over rays; the active set shrinks as rays hit.

Colour = albedo x detail texture x baked irradiance (see ``lighting``), with haze toward the
sky colour and vignetting, then the camera's auto exposure and white balance (``camera``; or a
fixed setting), clipping, gamma and sensor noise. Pixels whose ray leaves the world or
passes ``max_range_m`` see the sky and get label 255.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from agent.rover import CameraModel, T_body_camera_from_mount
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
    T = T_body_camera_from_mount((CAMERA_X_M, 0.0, MAST_HEIGHT_M), pitch_down_deg=tilt_deg)
    return CameraModel(width_px=width_px, height_px=height_px, fx_px=f, fy_px=f,
                       cx_px=(width_px - 1) / 2.0, cy_px=(height_px - 1) / 2.0, T_body_camera=T)


def _rotate(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``v @ R.T`` for (n, 3) rows, without BLAS (whose thread pool costs more than it saves here)."""
    out = np.empty(v.shape, dtype=v.dtype)
    R = R.astype(v.dtype)
    for i in range(3):
        np.multiply(v[:, 0], R[i, 0], out=out[:, i])
        out[:, i] += v[:, 1] * R[i, 1]
        out[:, i] += v[:, 2] * R[i, 2]
    return out


@dataclass
class RenderedFrame:
    colour_rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 true z-depth, NaN = sky
    labels: np.ndarray  # (H, W) uint8 class index, 255 = sky / no ground
    _pts: np.ndarray  # (n_ground, 3) world points of the ground pixels
    _ground: np.ndarray  # (n_ground,) flat pixel indices

    @property
    def hit_xyz_m(self) -> np.ndarray:
        """(H, W, 3) float32 world point seen by each pixel (NaN = sky)."""
        H, W = self.labels.shape
        hit = np.full((H * W, 3), np.nan, dtype=np.float32)
        hit[self._ground] = self._pts
        return hit.reshape(H, W, 3)


class Renderer:
    """Renders frames of one world under one lighting; build once per traverse."""

    def __init__(self, world, albedo_rgb: np.ndarray, irradiance_rgb: np.ndarray, textures: DetailTextures,
                 lighting: Lighting, camera: CameraModel, *, cast_stride: int = 2, max_range_m: float = 20.0,
                 noise_seed: int = 0, warm_factor: float = 0.7, response=None):
        self.world = world
        self.camera = camera
        self.lighting = lighting
        self.textures = textures
        self.cast_stride = int(cast_stride)
        self.max_range_m = float(max_range_m)
        self.warm_factor = float(warm_factor)
        self._prev = None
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
        bank_rng = np.random.default_rng(np.random.SeedSequence(noise_seed))
        self._noise_bank = (bank_rng.standard_normal((H + 32, W + 32, 1), dtype=np.float32) * np.float32(1.6)
                            + bank_rng.standard_normal((H + 32, W + 32, 3), dtype=np.float32) * np.float32(0.8))
        from replay.sim.camera import ExposureState, camera_response

        self.response = response if response is not None else camera_response("auto")
        self.exposure = ExposureState(self.response, lighting.exposure, (H, W))
        self._prev_right = None
        self._gain = self._vignette.astype(np.float32)
        self._rays_full32 = self._rays_full.reshape(-1, 3).astype(np.float32)
        self._gamma_lut = (np.linspace(0, 1, 4096, dtype=np.float64) ** (1 / 2.2) * 255.0).astype(np.float32)

    # --- ray casting ------------------------------------------------------------------------
    def cast(self, origin, dirs, warm_start=None) -> np.ndarray:
        """Range (m) along unit ``dirs`` (n, 3) from ``origin`` to the first ground hit; NaN = none.

        ``warm_start`` (n,) optional: a range at which each ray is believed still above the
        ground (from the previous, nearby frame); it is checked, and ignored where it is not.
        """
        n = dirs.shape[0]
        w = self.world
        rows, cols = w.height_m.shape
        res = w.resolution_m
        col0 = int(np.clip((origin[0] - w.origin_xy_m[0]) / res - 5, 0, cols - 1))
        if n and float(dirs[:, 0].min()) >= 0:  # every ray heads toward +x: only ground ahead can be hit
            zmax = float(self._colmax_cum[col0]) + 0.01
        else:
            zmax = float(self._colmax_cum[0]) + 0.01
        dz = dirs[:, 2]
        t0 = np.full(n, 0.3)
        if origin[2] > zmax:
            with np.errstate(divide="ignore"):
                t_enter = (origin[2] - zmax) / np.maximum(-dz, 1e-9)
            t0 = np.maximum(t0, np.where(dz < 0, t_enter, np.inf))
        # leave the march where the ray exits the grid (so cell indices stay inside it)
        gx = (origin[0] - w.origin_xy_m[0]) / res
        gy = (origin[1] - w.origin_xy_m[1]) / res
        dgx = dirs[:, 0] / res
        dgy = dirs[:, 1] / res
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(dgx > 0, (cols - 1.5 - gx) / dgx, np.where(dgx < 0, (0.5 - gx) / dgx, np.inf))
            ty = np.where(dgy > 0, (rows - 1.5 - gy) / dgy, np.where(dgy < 0, (0.5 - gy) / dgy, np.inf))
        t_end = np.minimum(np.minimum(tx, ty), self.max_range_m)
        if warm_start is not None:
            ws = np.asarray(warm_start, dtype=np.float64)
            cand = np.nonzero(np.isfinite(ws) & (ws > t0) & (ws < t_end))[0]
            if cand.size:
                tw = ws[cand]
                cc = (gx + 0.5 + tw * dgx[cand]).astype(np.intp)
                rr = (gy + 0.5 + tw * dgy[cand]).astype(np.intp)
                above = origin[2] + tw * dz[cand] > self._hflat[rr * cols + cc] + 0.02
                t0[cand[above]] = tw[above]
        idx = np.nonzero(t0 < t_end)[0]
        t = t0[idx].astype(np.float32)
        t_end_a = t_end[idx].astype(np.float32)
        gxa = np.float32(gx + 0.5)
        gya = np.float32(gy + 0.5)
        dgx_a = dgx[idx].astype(np.float32)
        dgy_a = dgy[idx].astype(np.float32)
        dz_a = dz[idx].astype(np.float32)
        oz = np.float32(origin[2])
        hflat = self._hflat
        hit_idx, hit_lo, hit_hi = [], [], []
        t_prev = t.copy()
        step = 0
        while idx.size:
            c = (gxa + t * dgx_a).astype(np.intp)
            r = (gya + t * dgy_a).astype(np.intp)
            h = hflat[r * cols + c]
            hit = (oz + t * dz_a) <= h
            done = hit | (t >= t_end_a)
            step += 1
            if hit.any():
                hit_idx.append(idx[hit])
                hit_lo.append(t_prev[hit])
                hit_hi.append(t[hit])
            if done.any():
                keep = ~done
                idx, t, t_prev, t_end_a = idx[keep], t[keep], t_prev[keep], t_end_a[keep]
                dgx_a, dgy_a, dz_a = dgx_a[keep], dgy_a[keep], dz_a[keep]
            t_prev = t
            t = np.minimum(t * np.float32(1.03) + np.float32(0.015), t_end_a)
        rng_out = np.full(n, np.nan)
        if hit_idx:
            hi_idx = np.concatenate(hit_idx)
            rng_out[hi_idx] = self._refine(origin, dirs[hi_idx], np.concatenate(hit_lo).astype(np.float64),
                                           np.concatenate(hit_hi).astype(np.float64))
        return rng_out

    def _bilinear32(self, x, y):
        """Bilinear height at float32 world points known to lie inside the grid."""
        w = self.world
        cols = w.height_m.shape[1]
        inv = np.float32(1.0 / w.resolution_m)
        fc = (x - np.float32(w.origin_xy_m[0])) * inv
        fr = (y - np.float32(w.origin_xy_m[1])) * inv
        c0 = fc.astype(np.intp)
        r0 = fr.astype(np.intp)
        ac = fc - c0
        ar = fr - r0
        i = r0 * cols + c0
        h = self._hflat
        h00, h01, h10, h11 = h[i], h[i + 1], h[i + cols], h[i + cols + 1]
        top = h00 + ac * (h01 - h00)
        bot = h10 + ac * (h11 - h10)
        return top + ar * (bot - top)

    def _refine(self, origin, d, t_lo, t_hi, iterations: int = 4):
        """Bisection on the bilinear surface, then one secant step inside the final bracket."""
        o = origin.astype(np.float32)
        d = d.astype(np.float32)
        t_lo = t_lo.astype(np.float32)
        t_hi = t_hi.astype(np.float32)

        def gap(tm):
            return o[2] + tm * d[:, 2] - self._bilinear32(o[0] + tm * d[:, 0], o[1] + tm * d[:, 1])

        for _ in range(iterations):
            tm = np.float32(0.5) * (t_lo + t_hi)
            below = gap(tm) <= 0
            t_hi = np.where(below, tm, t_hi)
            t_lo = np.where(below, t_lo, tm)
        g_lo, g_hi = gap(t_lo), gap(t_hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.clip(g_lo / (g_lo - g_hi), 0.0, 1.0)
        frac = np.where(np.isfinite(frac), frac, np.float32(0.5))
        return (t_lo + frac * (t_hi - t_lo)).astype(np.float64)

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
    def reset(self) -> None:
        """Forget the previous frames (warm starts, the camera's loops): the next frame starts a traverse."""
        from replay.sim.camera import ExposureState

        self._prev = None
        self._prev_right = None
        self.exposure = ExposureState(self.response, self.lighting.exposure, (self.camera.height_px, self.camera.width_px))

    def render_right(self, T_world_body: np.ndarray, rng: np.random.Generator) -> RenderedFrame:
        """The right camera of the stereo pair (``camera.baseline_m`` to the right of the left one, rows
        aligned: a rectified pair), exposed with the setting the left frame just used."""
        if not self.camera.baseline_m:
            raise ValueError("render_right: the camera has no stereo baseline (camera.baseline_m)")
        return self.render(T_world_body, rng, right=True)

    def render(self, T_world_body: np.ndarray, rng: np.random.Generator, t_s: float | None = None, *,
               right: bool = False) -> RenderedFrame:
        """One frame seen from the body pose ``T_world_body`` at time ``t_s`` (for the camera's
        exposure and white-balance loops; None: as if the camera had settled)."""
        cam = self.camera
        H, W = cam.height_px, cam.width_px
        T_bc = cam.T_body_camera
        if right:
            shift = np.eye(4)
            shift[0, 3] = float(cam.baseline_m)  # along the camera's x axis (to the right)
            T_bc = T_bc @ shift
        T_wc = T_world_body @ T_bc
        R, o = T_wc[:3, :3], T_wc[:3, 3]
        dirs_cast = _rotate(self._rays_cast.reshape(-1, 3), R)
        warm = None
        prev = self._prev_right if right else self._prev
        if prev is not None:
            T_prev, r_prev = prev
            moved = np.linalg.norm(T_prev[:3, 3] - T_wc[:3, 3])
            turned = np.degrees(np.arccos(np.clip((np.trace(T_prev[:3, :3].T @ R) - 1) / 2, -1, 1)))
            if moved < 0.3 and turned < 4.0:
                warm = self.warm_factor * r_prev.ravel()
        r_cast = self.cast(o, dirs_cast, warm).reshape(self._rays_cast.shape[:2])
        if right:
            self._prev_right = (T_wc, r_cast) if self.warm_factor > 0 else None
        else:
            self._prev = (T_wc, r_cast) if self.warm_factor > 0 else None
        rng_full = self._upsample_range(r_cast)
        rflat = rng_full.ravel()
        ok = np.nonzero(np.isfinite(rflat))[0]
        rays_ok = self._rays_full32[ok]
        r_ok = rflat[ok].astype(np.float32)
        pts = _rotate(rays_ok, R.astype(np.float32))
        pts *= r_ok[:, None]
        pts += o.astype(np.float32)[None, :]
        w = self.world
        rows, cols = w.height_m.shape
        inv = np.float32(1.0 / w.resolution_m)
        c = ((pts[:, 0] - np.float32(w.origin_xy_m[0])) * inv + np.float32(0.5)).astype(np.intp)
        r = ((pts[:, 1] - np.float32(w.origin_xy_m[1])) * inv + np.float32(0.5)).astype(np.intp)
        np.clip(c, 0, cols - 1, out=c)
        np.clip(r, 0, rows - 1, out=r)
        flat = r * cols + c
        cls = self._cls_flat[flat]
        radiance = self._lit[flat]
        radiance *= self.textures.sample(cls, pts[:, 0], pts[:, 1], r_ok * np.float32(1.0 / cam.fx_px),
                                         self.lighting.micro_shadow)
        haze = np.exp(r_ok * np.float32(-1.0 / self.lighting.haze_distance_m))[:, None]
        radiance *= haze
        radiance += (np.float32(0.6) * self._sky_rgb)[None, :] * (np.float32(1) - haze)

        img = np.empty((H * W, 3), dtype=np.float32)
        miss = np.ones(H * W, dtype=bool)
        miss[ok] = False
        if miss.any():
            # sky: brighter toward the horizon
            sky_dz = _rotate(self._rays_full32[miss], R.astype(np.float32))[:, 2]
            img[miss] = self._sky_rgb[None, :] * (1.0 - 0.35 * np.clip(sky_dz, 0, 1))[:, None]
        img[ok] = radiance
        img = img.reshape(H, W, 3)
        img *= self._gain[..., None]  # vignetting (optics), then the camera's exposure and balance
        np.maximum(img, np.float32(0.0), out=img)
        img = self.exposure.apply(img) if right else self.exposure.expose(img, t_s)
        img = self._gamma_lut[(img * np.float32(4095)).astype(np.intp)]
        dy, dx = rng.integers(0, 32, size=2)
        img += self._noise_bank[dy:dy + H, dx:dx + W]
        colour = np.clip(np.rint(img), 0, 255).astype(np.uint8)

        labels = np.full(H * W, UNLABELLED, dtype=np.uint8)
        labels[ok] = cls
        depth = (rng_full * self._zfac_full).astype(np.float32)
        return RenderedFrame(colour, depth, labels.reshape(H, W), pts, ok)
