"""Lighting, from overcast to direct sun, and its effect on the ground's colour.

A ``Lighting`` holds the sun (elevation, azimuth, irradiance, colour temperature), the sky's
diffuse light (irradiance, colour temperature), the camera exposure and how strongly small-scale
shadows (between grass stems, in rock grain) show. The camera's white balance is fixed at
5500 K, as on a rover whose images are processed offline, so a warm low sun or a blue overcast
sky shifts hue and saturation as well as brightness: this is what makes a colour classifier
trained on one day worse on another (self-supervised paper, Sec. IV).

``shade_world`` bakes per-cell irradiance (sky term from the surface normal, sun term from
n . s, cast shadows by a horizon march over the heightmap toward the sun) for a whole world,
once per traverse: the sun moves little in a 20-minute traverse.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

__all__ = ["Lighting", "LIGHTING_PRESETS", "lighting_preset", "kelvin_to_rgb", "shade_world", "sun_direction"]

WHITE_BALANCE_K = 5500.0


@dataclass(frozen=True)
class Lighting:
    name: str
    sun_elevation_deg: float
    sun_azimuth_deg: float  # world frame, counter-clockwise from +x (the path direction)
    sun_irradiance: float  # relative; 0 = fully overcast
    sun_temperature_k: float
    sky_irradiance: float
    sky_temperature_k: float
    exposure: float  # camera gain applied to linear radiance
    micro_shadow: float  # 0..1, contrast of stem/grain-scale shadows in the detail textures
    haze_distance_m: float  # e-folding distance of the haze blend toward the sky colour

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Lighting":
        return cls(**d)


LIGHTING_PRESETS = {
    "overcast": Lighting("overcast", 45.0, 120.0, 0.0, 5500.0, 1.0, 7600.0, 0.95, 0.35, 60.0),
    "hazy": Lighting("hazy", 38.0, 150.0, 0.55, 5300.0, 0.55, 7800.0, 0.92, 0.65, 45.0),
    "sun": Lighting("sun", 32.0, 200.0, 1.0, 4400.0, 0.28, 10000.0, 0.85, 1.0, 80.0),
}


def lighting_preset(name: str) -> Lighting:
    try:
        return LIGHTING_PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown lighting {name!r}; expected one of {', '.join(LIGHTING_PRESETS)}") from None


def vary_lighting(base: Lighting, rng: np.random.Generator, amount: float = 1.0) -> Lighting:
    """A nearby lighting (same kind of sky): sun moved, clouds thicker or thinner, other exposure."""
    return replace(
        base,
        sun_elevation_deg=float(np.clip(base.sun_elevation_deg + amount * rng.normal(0, 6), 12, 70)),
        sun_azimuth_deg=float((base.sun_azimuth_deg + amount * rng.normal(0, 25)) % 360),
        sun_irradiance=float(max(0.0, base.sun_irradiance * (1 + amount * rng.normal(0, 0.1)))),
        sun_temperature_k=float(base.sun_temperature_k + amount * rng.normal(0, 200)),
        sky_temperature_k=float(base.sky_temperature_k + amount * rng.normal(0, 400)),
        exposure=float(base.exposure * np.exp(amount * rng.normal(0, 0.08))),
    )


def kelvin_to_rgb(temperature_k: float) -> np.ndarray:
    """Linear RGB of a black body (Tanner Helland's fit), relative to the 5500 K white balance."""

    def raw(k):
        t = k / 100.0
        r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
        g = 99.4708025861 * np.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * np.log(t - 10) - 305.0447927307)
        srgb = np.clip(np.array([r, g, b]) / 255.0, 0, 1)
        return srgb**2.2  # to linear

    return (raw(temperature_k) / raw(WHITE_BALANCE_K)).astype(np.float32)


def sun_direction(lighting: Lighting) -> np.ndarray:
    """Unit vector toward the sun, world frame."""
    el, az = np.radians(lighting.sun_elevation_deg), np.radians(lighting.sun_azimuth_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def cast_shadows(height_m: np.ndarray, resolution_m: float, sun_dir: np.ndarray, max_dist_m: float = 3.0) -> np.ndarray:
    """(rows, cols) float32 in [0, 1]: 1 = lit, 0 = in the shadow of terrain toward the sun.

    Horizon march: a cell is shadowed when some cell toward the sun, at horizontal distance d,
    is higher than the cell by more than d * tan(sun elevation). Distances grow geometrically.
    """
    rows, cols = height_m.shape
    horiz = np.hypot(sun_dir[0], sun_dir[1])
    if horiz < 1e-6:
        return np.ones_like(height_m)
    ux, uy = sun_dir[0] / horiz, sun_dir[1] / horiz
    tan_el = sun_dir[2] / horiz
    excess = np.full(height_m.shape, -np.inf, dtype=np.float32)
    dists = np.unique(np.round(np.geomspace(resolution_m, max_dist_m, 40) / resolution_m).astype(int))
    for k in dists:
        dc, dr = int(round(k * ux)), int(round(k * uy))
        if dc == 0 and dr == 0:
            continue
        d = np.hypot(dc, dr) * resolution_m
        src_r = slice(max(dr, 0), rows + min(dr, 0))
        dst_r = slice(max(-dr, 0), rows + min(-dr, 0))
        src_c = slice(max(dc, 0), cols + min(dc, 0))
        dst_c = slice(max(-dc, 0), cols + min(-dc, 0))
        diff = height_m[src_r, src_c] - height_m[dst_r, dst_c] - np.float32(d * tan_el)
        np.maximum(excess[dst_r, dst_c], diff, out=excess[dst_r, dst_c])
    # soft edge over ~1 cm of clearance (penumbra)
    return np.clip(0.5 - excess / 0.02, 0.0, 1.0).astype(np.float32)


def shade_world(height_m: np.ndarray, normals: np.ndarray, resolution_m: float, lighting: Lighting) -> np.ndarray:
    """(rows, cols, 3) float32 irradiance per cell: sky (by normal) + sun (n . s, shadows), in linear RGB."""
    sky_rgb = kelvin_to_rgb(lighting.sky_temperature_k) * np.float32(lighting.sky_irradiance)
    sky_term = (0.55 + 0.45 * normals[..., 2])[..., None] * sky_rgb
    if lighting.sun_irradiance <= 0:
        return sky_term.astype(np.float32)
    s = sun_direction(lighting).astype(np.float32)
    ndots = np.clip(normals @ s, 0.0, None)
    shadow = cast_shadows(height_m, resolution_m, s)
    sun_rgb = kelvin_to_rgb(lighting.sun_temperature_k) * np.float32(lighting.sun_irradiance * 1.6)
    return (sky_term + (ndots * shadow)[..., None] * sun_rgb).astype(np.float32)
