"""The simulated beach: a heightmap and a terrain-class map, built around the rover's path.

Wingaersheek-style ground (self-supervised paper, Sec. III.B): sand flats with gentle dunes and
ripples, rock outcrops with steep faces (ramps of at most ~25 deg where the path climbs them),
and matted piles of beach grass. Patches are the arg-max of smooth random "potential" fields, one
per terrain, with a bonus along the path for the terrain each path segment is meant to cross, so
boundaries are natural curves (not stripes) yet every path really crosses its terrains, and other
outcrops and grass lie ahead and to the sides, in the camera's view.

Grid convention (as in the log's ``ground_truth/terrain_map.npz``): arrays are indexed
``[row, col]`` with rows along world y and columns along world x; cell (0, 0) is centred at
``origin_xy_m``; cells are ``resolution_m`` square.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from replay.sim.fields import fractal_field, smooth_field

__all__ = ["TERRAIN_NAMES", "World", "make_world", "smoothstep"]

TERRAIN_NAMES = ("sand", "rock", "grass")
"""Class names in class-index order; every simulated log uses all three, so ids agree across logs."""

SAND, ROCK, GRASS = 0, 1, 2


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass
class World:
    """Heightmap + class map on a regular grid, and the path segments the world was made for."""

    height_m: np.ndarray  # (rows, cols) float32
    class_map: np.ndarray  # (rows, cols) uint8, index into TERRAIN_NAMES
    origin_xy_m: tuple[float, float]
    resolution_m: float
    segments: list = field(default_factory=list)  # [(s_start_m, s_end_m, class_id)] along the wheel track (arc length)
    path: object = None  # the replay.sim.path.PlannedPath the world was laid out around

    @property
    def shape(self):
        return self.height_m.shape

    def cell_of(self, x_m, y_m):
        """Nearest cell (row, col) of world points, clipped to the grid."""
        rows, cols = self.height_m.shape
        c = np.clip(np.rint((np.asarray(x_m) - self.origin_xy_m[0]) / self.resolution_m), 0, cols - 1).astype(np.intp)
        r = np.clip(np.rint((np.asarray(y_m) - self.origin_xy_m[1]) / self.resolution_m), 0, rows - 1).astype(np.intp)
        return r, c

    def height_at(self, x_m, y_m) -> np.ndarray:
        """Bilinear height (m) at world points; clamped at the grid edge."""
        rows, cols = self.height_m.shape
        fc = np.clip((np.asarray(x_m, dtype=np.float64) - self.origin_xy_m[0]) / self.resolution_m, 0, cols - 1.001)
        fr = np.clip((np.asarray(y_m, dtype=np.float64) - self.origin_xy_m[1]) / self.resolution_m, 0, rows - 1.001)
        c0 = fc.astype(np.intp)
        r0 = fr.astype(np.intp)
        ac = fc - c0
        ar = fr - r0
        h = self.height_m
        top = h[r0, c0] * (1 - ac) + h[r0, c0 + 1] * ac
        bot = h[r0 + 1, c0] * (1 - ac) + h[r0 + 1, c0 + 1] * ac
        return top * (1 - ar) + bot * ar

    def class_at(self, x_m, y_m) -> np.ndarray:
        r, c = self.cell_of(x_m, y_m)
        return self.class_map[r, c]

    def normals(self) -> np.ndarray:
        """(rows, cols, 3) unit surface normals (world frame) from central differences."""
        gy, gx = np.gradient(self.height_m.astype(np.float32), self.resolution_m)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n.astype(np.float32)

    def slope_deg(self) -> np.ndarray:
        gy, gx = np.gradient(self.height_m.astype(np.float32), self.resolution_m)
        return np.degrees(np.arctan(np.hypot(gx, gy)))


def _segments(length_m, class_ids, rng, x0_m):
    """Split the wheel track [x0, x0 + L] into one segment per class, each >= 20 % of the path."""
    n = len(class_ids)
    frac = 0.2 + (1 - 0.2 * n) * rng.dirichlet(np.full(n, 2.0))
    edges = x0_m + length_m * np.concatenate([[0.0], np.cumsum(frac)])
    edges[-1] = x0_m + length_m
    return [(float(edges[i]), float(edges[i + 1]), int(class_ids[i])) for i in range(n)]


def _grid_around(path, length_m, behind_m, ahead_m, half_width_m, res):
    """Origin and shape of the grid bounding the strip of ``half_width_m`` around a curved path."""
    strip = (path.s_m >= -behind_m - 1e-9) & (path.s_m <= length_m + ahead_m + 1e-9)
    ex, ey = [], []
    for d in (-half_width_m, half_width_m):
        px, py = path.to_world(path.s_m[strip], np.full(int(strip.sum()), d))
        ex += [px.min(), px.max()]
        ey += [py.min(), py.max()]
    x0, y0 = float(np.floor(min(ex) / res) * res), float(np.floor(min(ey) / res) * res)
    cols = int(np.ceil((max(ex) - x0) / res)) + 1
    rows = int(np.ceil((max(ey) - y0) / res)) + 1
    return x0, y0, rows, cols


def make_world(
    length_m: float,
    terrains,
    rng: np.random.Generator,
    *,
    resolution_m: float = 0.02,
    ahead_m: float = 20.0,
    behind_m: float = 3.0,
    half_width_m: float = 11.5,
    wheel_x_m: float = 0.30,
    track_y_m: float = -0.25,
    max_path_slope_deg: float = 15.0,
    rock_ramp_slope_deg: float = 22.0,
    path=None,
) -> World:
    """Build a world around a path of ``length_m`` starting at the world origin heading +x.

    ``path``: a ``replay.sim.path.PlannedPath`` (default: straight along world +x at y = 0).
    The world is laid out in path coordinates (arc length, lateral offset), so terrain
    segments, the climbable ramps and the grid's extent (``behind_m`` behind the start,
    ``ahead_m`` past the end, ``half_width_m`` to each side) follow the path however it curves.
    ``terrains``: terrain names in the order the path crosses them (2-3 of TERRAIN_NAMES).
    The vibration wheel (at body x=``wheel_x_m``, y=``track_y_m``) crosses each in turn.
    """
    from replay.sim.path import make_path

    bad = [t for t in terrains if t not in TERRAIN_NAMES]
    if bad or not terrains:
        raise ValueError(f"make_world: terrains must be names from {TERRAIN_NAMES}; got {list(terrains)}")
    class_ids = [TERRAIN_NAMES.index(t) for t in terrains]
    present = sorted(set(class_ids))
    res = resolution_m
    if path is None:
        path = make_path("straight", length_m, None, behind_m=behind_m, ahead_m=ahead_m)
    if path.is_straight:  # (the original layout, cell for cell)
        x0, y0 = -behind_m, -half_width_m
        cols = int(np.ceil((length_m + behind_m + ahead_m) / res)) + 1
        rows = int(np.ceil(2 * half_width_m / res)) + 1
    else:
        x0, y0, rows, cols = _grid_around(path, length_m, behind_m, ahead_m, half_width_m, res)
    xs = (x0 + res * np.arange(cols)).astype(np.float32)
    ys = (y0 + res * np.arange(rows)).astype(np.float32)
    X = xs[None, :]
    Y = ys[:, None]
    # path coordinates of every cell: S along the path, D to its left (= X and Y on a straight path)
    S, D = path.path_coordinates(xs, ys)

    segments = _segments(length_m, class_ids, rng, wheel_x_m)

    # --- terrain classes: arg-max of smooth potentials, with a bonus along the path
    # the path bonus is domain-warped (by up to ~1 m) so that boundaries wander naturally
    warp_x = 0.7 * smooth_field((rows, cols), res, 2.5, rng) * smoothstep((np.abs(D - track_y_m) - 0.3) / 1.5)
    warp_y = 0.8 * smooth_field((rows, cols), res, 3.0, rng)
    near_path = np.exp(-((D - track_y_m + warp_y) / 2.0) ** 2).astype(np.float32)
    XW = S + warp_x  # wheel track itself (|d - track| < 0.3 m) is not warped along the path
    potentials = np.full((len(TERRAIN_NAMES), rows, cols), -np.inf, dtype=np.float32)
    for c in present:
        pot = fractal_field((rows, cols), res, (0.6, 1.5, 4.0, 9.0), (0.25, 0.45, 0.7, 1.0), rng)
        if c == SAND:
            pot += 0.6  # beach: sand is the background
        along = np.zeros((rows, cols), dtype=np.float32)
        for xa, xb, cid in segments:
            if cid == c:
                edge = 0.25
                along = np.maximum(along, smoothstep((XW - xa) / edge + 0.5) * smoothstep((xb - XW) / edge + 0.5))
        potentials[c] = pot + 3.5 * along * near_path
    del warp_x, warp_y, XW
    class_map = np.argmax(potentials, axis=0).astype(np.uint8)
    del potentials

    # --- heights: dunes (base), then terrain layers
    base = fractal_field((rows, cols), res, (3.0, 7.0, 15.0), (0.4, 0.8, 1.0), rng)
    gy, gx = np.gradient(base, res)
    p99 = float(np.percentile(np.hypot(gx, gy)[::7, ::7], 99))
    height = base * np.float32(np.tan(np.radians(max_path_slope_deg)) / max(p99, 1e-9))
    del gx, gy, base
    # sand ripples (~12 cm wavelength, a few mm) with a wandering phase
    theta = rng.uniform(0, np.pi)
    phase = 2.5 * smooth_field((rows, cols), res, 1.0, rng)
    ripple = 0.0015 * np.sin(2 * np.pi * (X * np.cos(theta) + Y * np.sin(theta)) / 0.12 + phase)
    height += ripple.astype(np.float32) * (class_map == SAND)
    del ripple, phase

    dist_path = np.abs(D - track_y_m)  # off-path faces are steep, on-path ramps climbable
    del S, D
    if ROCK in present:
        mask = class_map == ROCK
        d_in = ndimage.distance_transform_edt(mask).astype(np.float32) * res
        h_out = 0.22 + 0.3 * (0.5 + 0.5 * np.tanh(smooth_field((rows, cols), res, 4.0, rng)))
        w_on = 1.5 * h_out / np.tan(np.radians(rock_ramp_slope_deg))
        w_off = 0.12 + 0.0 * h_out
        blend = smoothstep((dist_path - 0.8) / 1.2)
        w = w_on * (1 - blend) + w_off * blend
        rough = 0.025 * fractal_field((rows, cols), res, (0.08, 0.3, 1.0), (0.5, 1.0, 0.6), rng)
        height += (h_out * smoothstep(d_in / w) + rough * smoothstep(d_in / 0.1)).astype(np.float32)
        del d_in, h_out, w_on, w, rough, mask
    if GRASS in present:
        mask = class_map == GRASS
        d_in = ndimage.distance_transform_edt(mask).astype(np.float32) * res
        h_pile = 0.06 + 0.06 * (0.5 + 0.5 * np.tanh(smooth_field((rows, cols), res, 2.0, rng)))
        bumps = 0.02 * fractal_field((rows, cols), res, (0.06, 0.15, 0.4), (0.6, 1.0, 0.5), rng)
        height += (h_pile * smoothstep(d_in / 0.3) + bumps * smoothstep(d_in / 0.1)).astype(np.float32)
        del d_in, h_pile, bumps, mask
    height = ndimage.gaussian_filter(height, 0.7).astype(np.float32)
    # put the start of the path at z = 0
    height -= np.float32(height[int(round(-y0 / res)), int(round(-x0 / res))])
    return World(height_m=height, class_map=class_map, origin_xy_m=(float(x0), float(y0)), resolution_m=res,
                 segments=segments, path=path)
