"""The loose 2.5-D range outlier rule of the reference paper (section II.C).

Stereo range is noisy; before geometric features are computed, obviously wrong points are
removed with two sweeps over the range image, each vectorised over the image columns:

1. bottom-up (from the last image row to the first): a point at row ``i`` is rejected if its
   range is more than ``jump_m`` (0.5 m) *smaller* than the smallest range among the points
   still accepted in the ``n_rows`` (5) rows below it **in the same column**, i.e. rows
   ``i+1 .. i+n_rows`` (fewer at the bottom edge);
2. top-down (from the first row to the last), on what survived step 1: a point is rejected if
   its range is more than ``jump_m`` *larger* than the largest range among the points still
   accepted in rows ``i-n_rows .. i-1`` of the same column.

Rows are image rows (row 0 at the top, the far ground usually higher in the image). Because
the sweeps are sequential, a rejected point no longer vouches for the points above (or below)
it. A point with no accepted neighbour in its window is kept. "Range" is whatever distance
image is passed (the pipeline passes the Euclidean distance from the camera centre).
"""

from __future__ import annotations

import numpy as np

__all__ = ["range_outlier_mask", "reject_range_outliers", "accepted_points"]


def range_outlier_mask(range_m: np.ndarray, jump_m: float = 0.5, n_rows: int = 5) -> np.ndarray:
    """(H, W) bool: True where a point has range and survives both sweeps.

    ``range_m`` is (H, W) float; NaN, inf or <= 0 means no range (never accepted).
    """
    r = np.asarray(range_m, dtype=np.float64)
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"range_m must be a non-empty (H, W) array; got shape {r.shape}")
    if not jump_m > 0:
        raise ValueError(f"jump_m must be > 0; got {jump_m}")
    if int(n_rows) != n_rows or n_rows < 1:
        raise ValueError(f"n_rows must be an integer >= 1; got {n_rows}")
    n_rows = int(n_rows)
    height = r.shape[0]
    work = np.where(np.isfinite(r) & (r > 0), r, np.nan)
    # bottom-up: reject points much closer than the closest accepted point below
    for i in range(height - 2, -1, -1):
        closest = np.fmin.reduce(work[i + 1:i + 1 + n_rows], axis=0)  # NaN where none
        row = work[i]
        row[row < closest - jump_m] = np.nan  # comparisons with NaN are False: kept
    # top-down: reject points much farther than the farthest accepted point above
    for i in range(1, height):
        farthest = np.fmax.reduce(work[max(0, i - n_rows):i], axis=0)
        row = work[i]
        row[row > farthest + jump_m] = np.nan
    return ~np.isnan(work)


def reject_range_outliers(range_m: np.ndarray, jump_m: float = 0.5, n_rows: int = 5) -> np.ndarray:
    """A copy of ``range_m`` (float32) with rejected points and missing range set to NaN."""
    keep = range_outlier_mask(range_m, jump_m, n_rows)
    out = np.asarray(range_m, dtype=np.float32).copy()
    out[~keep] = np.nan
    return out


def accepted_points(depth_m: np.ndarray, rays_camera: np.ndarray, T_world_camera=None, jump_m: float = 0.5,
                    n_rows: int = 5) -> np.ndarray:
    """(H, W, 3) float64 points of a z-depth image that pass the outlier rule, NaN elsewhere.

    ``rays_camera`` (H, W, 3) is each pixel's ray for unit z-depth (points = ray * depth, as
    ``CameraModel.rays_camera``); the rule runs on the Euclidean range ``|ray * depth|``;
    ``T_world_camera`` (4x4, optional) maps the accepted points to the world frame. This is
    the per-frame path depth -> outlier rule -> points, without the (H, W, 3) temporaries of
    the naive expression (about 8 ms instead of 16 for 640x480).
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    rays = np.asarray(rays_camera, dtype=np.float64)
    if depth.ndim != 2 or rays.shape != depth.shape + (3,):
        raise ValueError(f"rays_camera must be (H, W, 3) matching depth_m {depth.shape}; got {rays.shape}")
    pts = rays * depth[..., None]
    keep = range_outlier_mask(np.sqrt(np.einsum("ijk,ijk->ij", pts, pts)), jump_m, n_rows)
    np.copyto(pts, np.nan, where=~keep[..., None])
    if T_world_camera is None:
        return pts
    T = np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_camera must be a 4x4 transform; got shape {T.shape}")
    import cv2

    world = cv2.transform(pts.reshape(-1, 1, 3), np.ascontiguousarray(T[:3, :4]))  # R p + t, NaN stays NaN
    return world.reshape(pts.shape)
