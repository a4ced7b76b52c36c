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


__all__ = ["TERRAIN_NAMES", "World", "WorldSpec", "make_world", "smoothstep"]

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


def _cell_box_around(path, s_lo, s_hi, half_width_m, res):
    """(col0, row0, cols, rows) in cells of ``res`` (cell k centred at k * res): the world-axis
    bounding box of the strip of ``half_width_m`` around the path between arc lengths s_lo, s_hi."""
    strip = (path.s_m >= s_lo - 1e-9) & (path.s_m <= s_hi + 1e-9)
    ex, ey = [], []
    for d in (-half_width_m, half_width_m):
        px, py = path.to_world(path.s_m[strip], np.full(int(strip.sum()), d))
        ex += [px.min(), px.max()]
        ey += [py.min(), py.max()]
    c0, r0 = int(np.floor(min(ex) / res + 1e-6)), int(np.floor(min(ey) / res + 1e-6))
    c1, r1 = int(np.ceil(max(ex) / res - 1e-6)), int(np.ceil(max(ey) / res - 1e-6))
    return c0, r0, c1 - c0 + 1, r1 - r0 + 1


_DUNE_SCALES, _DUNE_WEIGHTS = (3.0, 7.0, 15.0), (0.4, 0.8, 1.0)
_DUNE_P99 = {}


def _dune_gradient_p99(res: float) -> float:
    """99th percentile of the dune field's gradient (per m), measured once on a fixed reference."""
    if res not in _DUNE_P99:
        from replay.sim.fields import FieldSource

        xs = np.arange(0, 3000) * res
        ys = np.arange(0, 1200) * res
        base = FieldSource(2008, res).fractal(1, xs, ys, _DUNE_SCALES, _DUNE_WEIGHTS)
        gy, gx = np.gradient(base, res)
        _DUNE_P99[res] = float(np.percentile(np.hypot(gx, gy)[::7, ::7], 99))
    return _DUNE_P99[res]


class WorldSpec:
    """Everything that defines a world, from which any window of it can be built on demand.

    All randomness is drawn here (segments, a seed for the location-addressed fields, the
    ripple direction); ``build(box)`` then makes the cells of any box of the world, and cells
    common to two boxes get the same values (to float rounding), so a traverse can be rendered
    window by window with memory bounded on any length. ``build()`` makes the whole world.
    """

    HALO_M = 3.0  # the farthest any cell's value depends on others: cast shadows (3 m), rock ramps (< 2 m)
    MAX_PIECE_CELLS = 1_000_000  # a window is built in pieces of at most this many cells (plus halo)

    def __init__(self, length_m, terrains, rng, *, resolution_m=0.02, ahead_m=20.0, behind_m=3.0, half_width_m=11.5,
                 wheel_x_m=0.30, track_y_m=-0.25, max_path_slope_deg=15.0, rock_ramp_slope_deg=22.0, path=None):
        from replay.sim.fields import FieldSource
        from replay.sim.path import make_path

        bad = [t for t in terrains if t not in TERRAIN_NAMES]
        if bad or not terrains:
            raise ValueError(f"make_world: terrains must be names from {TERRAIN_NAMES}; got {list(terrains)}")
        self.length_m = float(length_m)
        self.class_ids = [TERRAIN_NAMES.index(t) for t in terrains]
        self.present = sorted(set(self.class_ids))
        self.res = float(resolution_m)
        self.ahead_m, self.behind_m, self.half_width_m = float(ahead_m), float(behind_m), float(half_width_m)
        self.track_y_m = float(track_y_m)
        self.max_path_slope_deg = float(max_path_slope_deg)
        self.rock_ramp_slope_deg = float(rock_ramp_slope_deg)
        self.path = path if path is not None else make_path("straight", length_m, None, behind_m=behind_m, ahead_m=ahead_m)
        self.segments = _segments(length_m, self.class_ids, rng, wheel_x_m)
        self.fields = FieldSource(int(rng.integers(2**62)), self.res)
        self.theta = float(rng.uniform(0, np.pi))
        self._z0 = None

    def full_box(self):
        """(col0, row0, cols, rows) of the whole world: 3 m behind, 20 m ahead, 11.5 m to each side."""
        res = self.res
        if self.path.is_straight:  # (the original layout, cell for cell)
            cols = int(np.ceil((self.length_m + self.behind_m + self.ahead_m) / res)) + 1
            rows = int(np.ceil(2 * self.half_width_m / res)) + 1
            return int(round(-self.behind_m / res)), int(round(-self.half_width_m / res)), cols, rows
        return _cell_box_around(self.path, -self.behind_m, self.length_m + self.ahead_m, self.half_width_m, res)

    def strip_box(self, s_lo_m, s_hi_m, half_width_m=None):
        """(col0, row0, cols, rows) bounding the strip around the path between two arc lengths."""
        return _cell_box_around(self.path, s_lo_m, s_hi_m, self.half_width_m if half_width_m is None else half_width_m,
                                self.res)

    @property
    def z0(self) -> float:
        """Raw height at the world origin (subtracted everywhere, so the path starts at z = 0)."""
        if self._z0 is None:
            n = int(round(1.0 / self.res))
            h, _ = self._cells(-n, -n, 2 * n + 1, 2 * n + 1, halo=True)
            self._z0 = float(h[n, n])
        return self._z0

    def build(self, box=None) -> World:
        """The world's cells in ``box`` (col0, row0, cols, rows), or all of it; a window is built with a
        halo of ``HALO_M`` (cropped), so it agrees with the whole world's cells."""
        if box is None:
            c0, r0, cols, rows = self.full_box()
            h, cm = self._cells(c0, r0, cols, rows, halo=False)
        else:
            c0, r0, cols, rows = box
            # in pieces of at most MAX_PIECE_CELLS (each with its halo), so the temporaries of
            # building stay small however large the window
            n = max(1, int(np.ceil(cols * rows / self.MAX_PIECE_CELLS)))
            if n == 1:
                h, cm = self._cells(c0, r0, cols, rows, halo=True)
            else:
                h = np.empty((rows, cols), np.float32)
                cm = np.empty((rows, cols), np.uint8)
                edges = np.linspace(0, cols, n + 1).round().astype(int)
                for a, b in zip(edges[:-1], edges[1:]):
                    h[:, a:b], cm[:, a:b] = self._cells(c0 + a, r0, b - a, rows, halo=True)
        h -= np.float32(self.z0)
        return World(height_m=h, class_map=cm, origin_xy_m=(c0 * self.res, r0 * self.res), resolution_m=self.res,
                     segments=self.segments, path=self.path)

    def _cells(self, c0, r0, cols, rows, halo: bool):
        """Raw heights and classes of a box of cells (computed with a halo when asked, then cropped)."""
        res = self.res
        k = int(np.ceil(self.HALO_M / res)) if halo else 0
        c0h, r0h, colsh, rowsh = c0 - k, r0 - k, cols + 2 * k, rows + 2 * k
        xs = (c0h + np.arange(colsh)) * res
        ys = (r0h + np.arange(rowsh)) * res
        h, cm = self._raw(xs, ys)
        return np.ascontiguousarray(h[k:k + rows, k:k + cols]), np.ascontiguousarray(cm[k:k + rows, k:k + cols])

    def _raw(self, xs, ys):
        res, F, track_y_m = self.res, self.fields, self.track_y_m
        rows, cols = ys.size, xs.size
        X = xs.astype(np.float32)[None, :]
        Y = ys.astype(np.float32)[:, None]
        # path coordinates of every cell: S along the path, D to its left (= X and Y on a straight path)
        S, D = self.path.path_coordinates(xs.astype(np.float32), ys.astype(np.float32))

        # --- terrain classes: arg-max of smooth potentials, with a bonus along the path
        # the path bonus is domain-warped (by up to ~1 m) so that boundaries wander naturally
        warp_x = 0.7 * F.smooth(1, xs, ys, 2.5) * smoothstep((np.abs(D - track_y_m) - 0.3) / 1.5)
        warp_y = 0.8 * F.smooth(2, xs, ys, 3.0)
        near_path = np.exp(-((D - track_y_m + warp_y) / 2.0) ** 2).astype(np.float32)
        XW = S + warp_x  # wheel track itself (|d - track| < 0.3 m) is not warped along the path
        potentials = np.full((len(TERRAIN_NAMES), rows, cols), -np.inf, dtype=np.float32)
        for c in self.present:
            pot = F.fractal(10 + c, xs, ys, (0.6, 1.5, 4.0, 9.0), (0.25, 0.45, 0.7, 1.0))
            if c == SAND:
                pot += 0.6  # beach: sand is the background
            along = np.zeros((rows, cols), dtype=np.float32)
            for xa, xb, cid in self.segments:
                if cid == c:
                    edge = 0.25
                    along = np.maximum(along, smoothstep((XW - xa) / edge + 0.5) * smoothstep((xb - XW) / edge + 0.5))
            potentials[c] = pot + 3.5 * along * near_path
        del warp_x, warp_y, XW
        class_map = np.argmax(potentials, axis=0).astype(np.uint8)
        del potentials

        # --- heights: dunes (base), then terrain layers
        base = F.fractal(20, xs, ys, _DUNE_SCALES, _DUNE_WEIGHTS)
        height = base * np.float32(np.tan(np.radians(self.max_path_slope_deg)) / _dune_gradient_p99(res))
        del base
        # sand ripples (~12 cm wavelength, a few mm) with a wandering phase
        theta = self.theta
        phase = 2.5 * F.smooth(3, xs, ys, 1.0)
        ripple = 0.0015 * np.sin(2 * np.pi * (X * np.cos(theta) + Y * np.sin(theta)) / 0.12 + phase)
        height += ripple.astype(np.float32) * (class_map == SAND)
        del ripple, phase

        dist_path = np.abs(D - track_y_m)  # off-path faces are steep, on-path ramps climbable
        del S, D
        if ROCK in self.present:
            mask = class_map == ROCK
            d_in = ndimage.distance_transform_edt(mask).astype(np.float32) * res
            h_out = 0.22 + 0.3 * (0.5 + 0.5 * np.tanh(F.smooth(4, xs, ys, 4.0)))
            w_on = 1.5 * h_out / np.tan(np.radians(self.rock_ramp_slope_deg))
            w_off = 0.12 + 0.0 * h_out
            blend = smoothstep((dist_path - 0.8) / 1.2)
            w = w_on * (1 - blend) + w_off * blend
            rough = 0.025 * F.fractal(30, xs, ys, (0.08, 0.3, 1.0), (0.5, 1.0, 0.6))
            height += (h_out * smoothstep(d_in / w) + rough * smoothstep(d_in / 0.1)).astype(np.float32)
            del d_in, h_out, w_on, w, rough, mask
        if GRASS in self.present:
            mask = class_map == GRASS
            d_in = ndimage.distance_transform_edt(mask).astype(np.float32) * res
            h_pile = 0.06 + 0.06 * (0.5 + 0.5 * np.tanh(F.smooth(5, xs, ys, 2.0)))
            bumps = 0.02 * F.fractal(40, xs, ys, (0.06, 0.15, 0.4), (0.6, 1.0, 0.5))
            height += (h_pile * smoothstep(d_in / 0.3) + bumps * smoothstep(d_in / 0.1)).astype(np.float32)
            del d_in, h_pile, bumps, mask
        return ndimage.gaussian_filter(height, 0.7).astype(np.float32), class_map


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
    return WorldSpec(length_m, terrains, rng, resolution_m=resolution_m, ahead_m=ahead_m, behind_m=behind_m,
                     half_width_m=half_width_m, wheel_x_m=wheel_x_m, track_y_m=track_y_m,
                     max_path_slope_deg=max_path_slope_deg, rock_ramp_slope_deg=rock_ramp_slope_deg,
                     path=path).build()
