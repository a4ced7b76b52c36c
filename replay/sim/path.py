"""The planned path: a centre line in the ground plane, by arc length, straight or gently curving.

A real rover driving "straight" across a beach wanders by a few degrees (the operator's aim, the
pose estimate's corrections), and an online trial that should exercise pose tracking and see
patches from the side needs real turns. Three kinds of path (``PATH_KINDS``):

- ``straight``: along world +x at y = 0 (yaw 0), the original simulator's path;
- ``gentle``: small heading changes, as a real rover driving straight makes (a smooth random
  heading with a standard deviation of 1.5 deg over ~6 m; the Wingaersheek preset's paths);
- ``curved``: seeded arcs of 8-14 m, each of constant curvature 0.025-0.04 /m (a radius of
  25-40 m, so every arc turns 11-18 deg over 8 m), alternating left and right, joined by
  clothoid-like transitions (curvature smoothed over 1 m).

The centre line is tabulated every ``step_m`` from ``-behind_m`` (the world behind the start)
to ``length_m + ahead_m`` (what the camera sees past the end), where it continues straight, so
the world can be laid out in path coordinates (arc length ``s``, signed lateral offset ``d``,
left positive) around it. The rover's body origin follows the centre line, heading along it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

__all__ = ["PATH_KINDS", "PlannedPath", "make_path"]

PATH_KINDS = ("straight", "gentle", "curved")


@dataclass
class PlannedPath:
    """Centre line tabulated at arc lengths ``s_m`` (uniform, ``step_m`` apart)."""

    kind: str
    length_m: float
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray  # world yaw of the tangent
    curvature_per_m: np.ndarray  # d heading / d s (positive = turning left)

    @property
    def step_m(self) -> float:
        return float(self.s_m[1] - self.s_m[0])

    def at(self, s_m):
        """(x, y, heading, curvature) at arc lengths ``s_m`` (linear interpolation)."""
        s = np.asarray(s_m, dtype=np.float64)
        return tuple(np.interp(s, self.s_m, a) for a in (self.x_m, self.y_m, self.heading_rad, self.curvature_per_m))

    def to_world(self, s_m, d_m):
        """World (x, y) of points at arc length ``s_m`` and lateral offset ``d_m`` (left positive)."""
        x, y, h, _ = self.at(s_m)
        d = np.asarray(d_m, dtype=np.float64)
        return x - d * np.sin(h), y + d * np.cos(h)

    @property
    def is_straight(self) -> bool:
        return self.kind == "straight"

    def path_coordinates(self, xs_m: np.ndarray, ys_m: np.ndarray, coarse: int = 4):
        """Arc length S and signed lateral offset D of every cell of the grid ``ys_m`` x ``xs_m``.

        (rows, cols) float32 each. For a straight path these are just X and Y. Otherwise the
        nodes of a lattice ``coarse`` cells apart (anchored in world coordinates, so any two grids
        over the same ground agree) are projected onto the nearest centre-line sample (a KD-tree
        over samples 5 cm apart) and then onto that sample's tangent, and the cells in between are
        interpolated bilinearly: with radii of 25 m or more, the point (S, D) maps back to within
        ~1 mm per metre from the path, and S, D are unique within the world's half-width.
        """
        xs = np.asarray(xs_m, dtype=np.float32)
        ys = np.asarray(ys_m, dtype=np.float32)
        if self.is_straight:
            return np.broadcast_to(xs[None, :], (ys.size, xs.size)).copy(), np.broadcast_to(ys[:, None], (ys.size, xs.size)).copy()
        from scipy.spatial import cKDTree

        k = max(int(round(0.05 / self.step_m)), 1)
        cx, cy, ch, cs = self.x_m[::k], self.y_m[::k], self.heading_rad[::k], self.s_m[::k]
        tree = cKDTree(np.column_stack([cx, cy]))
        res = float(xs[1] - xs[0]) if xs.size > 1 else float(ys[1] - ys[0]) if ys.size > 1 else 1.0
        # lattice nodes at multiples of coarse cells in world coordinates, so that two grids over
        # the same ground interpolate the same nodes with the same weights
        kx0 = int(round(float(xs[0]) / res))
        ky0 = int(round(float(ys[0]) / res))
        ox, oy = kx0 % coarse, ky0 % coarse  # cells from the lattice node before the first cell
        nxc, nyc = (xs.size - 1 + ox) // coarse + 2, (ys.size - 1 + oy) // coarse + 2
        gx = (kx0 - ox + coarse * np.arange(nxc)) * res
        gy = (ky0 - oy + coarse * np.arange(nyc)) * res
        px = np.tile(gx, nyc)
        py = np.repeat(gy, nxc)
        _, i = tree.query(np.column_stack([px, py]))
        dx, dy = px - cx[i], py - cy[i]
        c, s = np.cos(ch[i]), np.sin(ch[i])
        Sc = (cs[i] + dx * c + dy * s).reshape(nyc, nxc)
        Dc = (-dx * s + dy * c).reshape(nyc, nxc)
        jc = np.arange(xs.size) + ox
        j0, wj = jc // coarse, ((jc % coarse) / coarse).astype(np.float32)[None, :]
        ic = np.arange(ys.size) + oy
        i0, wi = ic // coarse, ((ic % coarse) / coarse).astype(np.float32)[:, None]
        out = []
        for G in (Sc.astype(np.float32), Dc.astype(np.float32)):
            A = G[:, j0] * (1 - wj) + G[:, j0 + 1] * wj  # (nyc, cols)
            out.append((A[i0] * (1 - wi) + A[i0 + 1] * wi).astype(np.float32))
        return out[0], out[1]

    def to_dict(self) -> dict:
        """What the manifest records: the kind and the centre line every 0.5 m (s, x, y, heading)."""
        k = max(int(round(0.5 / self.step_m)), 1)
        sel = slice(None, None, k)
        return {
            "kind": self.kind,
            "waypoints_s_x_y_heading": [[round(float(a), 4) for a in row] for row in zip(
                self.s_m[sel], self.x_m[sel], self.y_m[sel], self.heading_rad[sel])],
        }


def _integrate(kind, length_m, s, heading, step_m):
    x = np.empty_like(s)
    y = np.empty_like(s)
    i0 = int(np.argmin(np.abs(s)))  # s = 0 sits at the world origin
    # midpoint rule on the heading, outward from s = 0
    h_mid = 0.5 * (heading[1:] + heading[:-1])
    dx = np.cos(h_mid) * step_m
    dy = np.sin(h_mid) * step_m
    cx = np.concatenate([[0.0], np.cumsum(dx)])
    cy = np.concatenate([[0.0], np.cumsum(dy)])
    x[:] = cx - cx[i0]
    y[:] = cy - cy[i0]
    curvature = np.gradient(heading, step_m)
    return PlannedPath(kind, float(length_m), s, x, y, heading, curvature)


def make_path(kind: str, length_m: float, rng: np.random.Generator | None, *, behind_m: float = 3.0,
              ahead_m: float = 20.0, step_m: float = 0.005) -> PlannedPath:
    """A path of ``kind`` (see ``PATH_KINDS``) from s = 0 at the world origin, heading +x at the start.

    ``rng`` is used by ``gentle`` and ``curved`` only (a straight path draws nothing).
    """
    if kind not in PATH_KINDS:
        raise ValueError(f"path must be one of {', '.join(PATH_KINDS)}; got {kind!r}")
    n = int(np.ceil((length_m + behind_m + ahead_m) / step_m)) + 1
    s = -behind_m + step_m * np.arange(n)
    s[np.argmin(np.abs(s))] = 0.0
    heading = np.zeros(n)
    if kind == "straight":
        return _integrate(kind, length_m, s, heading, step_m)
    on = (s >= 0) & (s <= length_m)
    if kind == "gentle":
        # smooth random heading: white noise on a 1 m lattice, Gaussian-smoothed (~6 m), sd 1.5 deg
        lat = rng.standard_normal(int(np.ceil(length_m)) + 14)
        smooth = ndimage.gaussian_filter1d(lat, 3.0, mode="nearest")
        smooth /= max(float(np.std(smooth[7:-7])), 1e-9)
        u = np.clip(s, 0.0, length_m)
        h = np.radians(1.5) * np.interp(u + 7.0, np.arange(lat.size, dtype=float), smooth)
        h -= h[np.argmin(np.abs(s))]
        ramp = np.clip(s / 2.0, 0.0, 1.0)  # leave the start heading +x, as the world's frame says
        heading = h * ramp
    else:
        # alternating arcs of constant curvature, joined by curvature ramps over ~1 m
        kappa = np.zeros(n)
        pos, sign = 0.0, (1.0 if rng.random() < 0.5 else -1.0)
        while pos < length_m:
            arc = rng.uniform(8.0, 14.0)
            k = sign * rng.uniform(0.025, 0.04)
            kappa[(s >= pos) & (s < pos + arc)] = k
            pos += arc
            sign = -sign
        kappa[~on] = 0.0
        kappa = ndimage.gaussian_filter1d(kappa, 0.4 / step_m, mode="constant")
        kappa[s < 0] = 0.0
        heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * step_m)])
        heading -= heading[np.argmin(np.abs(s))]
    heading[s < 0] = heading[np.argmin(np.abs(s))]
    end = np.searchsorted(s, length_m)
    heading[end:] = heading[min(end, n - 1)]  # straight on past the end
    return _integrate(kind, length_m, s, heading, step_m)
