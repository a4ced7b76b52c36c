"""Slope of the ground from a point cloud: a RANSAC plane, refined by least squares (slip paper Sec. 3.1).

The paper's procedure: draw minimal samples of the cloud at random, fit a plane to each, count
the points that agree with it, keep the best, and fit the least-squares plane to its inliers;
the slope angle is the plane's inclination along the rover's heading (eq. 2). Here:

- Points are (n, 3) in a *level* rover frame: x forward along the heading, y left, z up along
  gravity (the caller removes the body's pitch and roll; ``agent/slip.py`` does this).
- All ``n_iter`` candidate planes are drawn at once (three distinct points each, from
  ``np.random.default_rng(seed)``) and scored against all points in one array operation; a
  candidate's score is its number of points within ``threshold_m`` of the plane (orthogonal
  distance). The winner's inliers get a least-squares plane ``z = a x + b y + c``; its inliers
  are re-selected and the plane refitted once more.
- Slope along the heading (eq. 2, in this frame's axes) ``theta = atan(dz/dx) = atan(a)``, in
  degrees, positive uphill, the same sign convention as the body pitch (nose up). The cross slope
  ``atan(b)`` and the plane's full inclination ``atan(sqrt(a^2 + b^2))`` are returned too.

Pure numpy; nothing here knows about rovers or cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PlaneFit", "fit_plane_ransac", "slope_deg_from_coef", "least_squares_plane", "thin_to_grid",
           "local_plane_slopes"]


@dataclass(frozen=True)
class PlaneFit:
    """A plane ``z = a x + b y + c`` fitted to a cloud and its slopes in degrees.

    ``inliers`` is a boolean mask over the input points; ``rms_m`` the RMS orthogonal distance
    of the inliers to the plane.
    """

    coef: tuple[float, float, float]
    inliers: np.ndarray
    rms_m: float
    slope_deg: float
    cross_slope_deg: float
    inclination_deg: float

    @property
    def n_inliers(self) -> int:
        return int(self.inliers.sum())


def slope_deg_from_coef(a: float, b: float) -> tuple[float, float, float]:
    """(slope along x, slope along y, full inclination) in degrees of the plane z = a x + b y + c."""
    return (math.degrees(math.atan(a)), math.degrees(math.atan(b)), math.degrees(math.atan(math.hypot(a, b))))


def least_squares_plane(points) -> np.ndarray:
    """Coefficients (a, b, c) of the least-squares plane z = a x + b y + c through (n >= 3, 3) points."""
    p = np.asarray(points, dtype=np.float64)
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(p.shape[0])])
    coef, *_ = np.linalg.lstsq(A, p[:, 2], rcond=None)
    return coef


def thin_to_grid(points, cell_m: float) -> np.ndarray:
    """Keep one point (the first) per ``cell_m`` x ``cell_m`` cell of the x-y plane.

    A stereo cloud is far denser near the camera (density falls with range squared), so without
    this RANSAC picks the plane of the nearest ground, not the one covering most of the region.
    Rows keep their order; non-finite rows are dropped.
    """
    p = np.asarray(points, dtype=np.float64)
    p = p[np.all(np.isfinite(p), axis=1)]
    if not cell_m > 0:
        raise ValueError(f"cell_m must be positive; got {cell_m}")
    if p.shape[0] == 0:
        return p
    key = np.floor(p[:, :2] / float(cell_m)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return p[np.sort(first)]


def _orthogonal_distance(points, coef) -> np.ndarray:
    a, b, c = coef
    return np.abs(a * points[:, 0] + b * points[:, 1] - points[:, 2] + c) / math.sqrt(a * a + b * b + 1.0)


def fit_plane_ransac(points, threshold_m: float = 0.03, n_iter: int = 200, seed: int = 0, min_inliers: int = 20,
                     max_points: int = 20000) -> PlaneFit | None:
    """RANSAC plane of an (n, 3) cloud in a level frame; None if fewer than ``min_inliers`` agree.

    ``threshold_m``: largest orthogonal distance of an inlier (about 2-3 range-noise standard
    deviations). ``max_points``: larger clouds are scored on a seeded random subset of this many
    points (the final inliers and least-squares fit use all points). Non-finite rows are ignored.
    The same points and seed give the same plane.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (n, 3) array; got shape {p.shape}")
    if not (threshold_m > 0 and n_iter >= 1 and min_inliers >= 3):
        raise ValueError(f"threshold_m must be > 0, n_iter >= 1 and min_inliers >= 3; got {threshold_m}, {n_iter}, {min_inliers}")
    finite = np.all(np.isfinite(p), axis=1)
    idx_finite = np.flatnonzero(finite)
    pf = p[finite]
    n = pf.shape[0]
    if n < max(3, min_inliers):
        return None
    rng = np.random.default_rng(seed)
    score_pts = pf if n <= max_points else pf[rng.choice(n, max_points, replace=False)]
    # n_iter triples of distinct indices: sort 3 uniform draws from a shrinking range
    i0 = rng.integers(0, n, n_iter)
    i1 = rng.integers(0, n - 1, n_iter)
    i1 += i1 >= i0
    i2 = rng.integers(0, n - 2, n_iter)
    lo, hi = np.minimum(i0, i1), np.maximum(i0, i1)
    i2 += i2 >= lo
    i2 += i2 >= hi
    A, B, C = pf[i0], pf[i1], pf[i2]
    normal = np.cross(B - A, C - A)  # (n_iter, 3)
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-12
    unit = np.zeros_like(normal)
    unit[ok] = normal[ok] / norm[ok, None]
    offset = np.einsum("ij,ij->i", unit, A)
    dist = np.abs(score_pts @ unit.T - offset)  # (n_score, n_iter)
    counts = np.where(ok, (dist <= threshold_m).sum(axis=0), -1)
    best = int(np.argmax(counts))
    if counts[best] < 3:
        return None
    inl = np.abs(pf @ unit[best] - offset[best]) <= threshold_m
    coef = None
    for _ in range(2):
        if inl.sum() < max(3, min_inliers):
            return None
        coef = least_squares_plane(pf[inl])
        inl = _orthogonal_distance(pf, coef) <= threshold_m
    if inl.sum() < min_inliers:
        return None
    mask = np.zeros(p.shape[0], dtype=bool)
    mask[idx_finite[inl]] = True
    rms = float(np.sqrt(np.mean(_orthogonal_distance(pf[inl], coef) ** 2)))
    s, cs, inc = slope_deg_from_coef(coef[0], coef[1])
    return PlaneFit(coef=(float(coef[0]), float(coef[1]), float(coef[2])), inliers=mask, rms_m=rms, slope_deg=s,
                    cross_slope_deg=cs, inclination_deg=inc)


def local_plane_slopes(cells, centroids, heading_rad: float, half_width_cells: int = 2, min_cells: int = 6) -> np.ndarray:
    """Slope along a heading (deg) of the least-squares plane around each grid cell.

    ``cells`` (P, 2) integer cell indices (i along x, j along y, distinct), ``centroids`` (P, 3)
    the mean point of each cell in a level frame (z up). For every cell, the plane is fitted to
    the centroids of the cells within ``half_width_cells`` of it in both directions (a
    (2h+1) x (2h+1) block: 1.0 m^2 for h = 2 and 20 cm cells, about the slip paper's 0.8 m^2 ROI),
    one point per cell so that near, densely seen ground does not outweigh far ground. The slope
    is ``atan(a cos(heading) + b sin(heading))`` of ``z = a x + b y + c``; NaN where fewer than
    ``min_cells`` cells with a finite centroid are in the block. Vectorised: the moments of the
    centroids are box-summed on the cells' bounding grid and all P 3x3 systems solved at once.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    c = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    P = cells.shape[0]
    out = np.full(P, np.nan)
    ok = np.all(np.isfinite(c), axis=1)
    if P == 0 or not ok.any():
        return out
    h = int(half_width_cells)
    lo = cells.min(axis=0)
    size = cells.max(axis=0) - lo + 1
    origin = c[ok].mean(axis=0)
    x, y, z = (c[:, k] - origin[k] for k in range(3))
    moments = np.stack([np.ones(P), x, y, z, x * x, x * y, y * y, x * z, y * z], axis=-1)
    moments[~ok] = 0.0
    grid = np.zeros((size[0] + 2 * h + 1, size[1] + 2 * h + 1, 9))
    ii, jj = cells[:, 0] - lo[0] + h + 1, cells[:, 1] - lo[1] + h + 1
    grid[ii, jj] = moments
    S = grid.cumsum(axis=0).cumsum(axis=1)
    box = S[ii + h, jj + h] - S[ii - h - 1, jj + h] - S[ii + h, jj - h - 1] + S[ii - h - 1, jj - h - 1]
    n, sx, sy, sz, sxx, sxy, syy, sxz, syz = (box[:, k] for k in range(9))
    A = np.stack([np.stack([sxx, sxy, sx], -1), np.stack([sxy, syy, sy], -1), np.stack([sx, sy, n], -1)], axis=-2)
    rhs = np.stack([sxz, syz, sz], axis=-1)
    good = n >= max(int(min_cells), 3)
    det = np.linalg.det(A[good]) if good.any() else np.zeros(0)
    scale = (np.maximum(n[good], 1.0) * (1.0 + sxx[good] / np.maximum(n[good], 1.0) + syy[good] / np.maximum(n[good], 1.0))) ** 3
    solvable = np.zeros(P, dtype=bool)
    solvable[np.flatnonzero(good)] = np.abs(det) > 1e-9 * scale
    if solvable.any():
        coef = np.linalg.solve(A[solvable], rhs[solvable][..., None])[..., 0]
        grad = coef[:, 0] * math.cos(heading_rad) + coef[:, 1] * math.sin(heading_rad)
        out[solvable] = np.degrees(np.arctan(grad))
    return out
