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

from classifiers.geometry_kernels import drop_rejected, range_and_world_points, reject_in_place

__all__ = ["range_outlier_mask", "reject_range_outliers", "accepted_points", "check_outlier_rule", "float_array",
           "world_transform"]


def check_outlier_rule(jump_m, n_rows) -> int:
    """``n_rows`` as an int; ValueError unless ``jump_m`` > 0 and ``n_rows`` is an integer >= 1
    (the rule's two parameters, checked the same way by every path that applies it)."""
    if not jump_m > 0:
        raise ValueError(f"jump_m must be > 0; got {jump_m}")
    if int(n_rows) != n_rows or n_rows < 1:
        raise ValueError(f"n_rows must be an integer >= 1; got {n_rows}")
    return int(n_rows)


def float_array(a) -> np.ndarray:
    """``a`` as an array of float32 or float64 (itself if it is one, else a float64 copy): the
    dtypes the compiled passes are specialised for."""
    a = np.asarray(a)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)


def world_transform(T_world_camera) -> np.ndarray:
    """``T_world_camera`` as a C-contiguous float64 4x4 (the identity for None)."""
    T = np.eye(4) if T_world_camera is None else np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_camera must be a 4x4 transform; got shape {T.shape}")
    return np.ascontiguousarray(T)


def range_outlier_mask(range_m: np.ndarray, jump_m: float = 0.5, n_rows: int = 5) -> np.ndarray:
    """(H, W) bool: True where a point has range and survives both sweeps.

    ``range_m`` is (H, W) float; NaN, inf or <= 0 means no range (never accepted).
    """
    r = np.asarray(range_m, dtype=np.float64)
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"range_m must be a non-empty (H, W) array; got shape {r.shape}")
    n_rows = check_outlier_rule(jump_m, n_rows)
    work = np.where(np.isfinite(r) & (r > 0), r, np.nan)
    reject_in_place(work, float(jump_m), n_rows)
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
    the per-frame path depth -> outlier rule -> points in three compiled passes (range and
    points together, the rule, the rejected points dropped), without the (H, W, 3) temporaries
    of the straightforward expression.
    """
    depth = np.asarray(depth_m)
    rays = np.asarray(rays_camera)
    if depth.ndim != 2 or rays.shape != depth.shape + (3,):
        raise ValueError(f"rays_camera must be (H, W, 3) matching depth_m {depth.shape}; got {rays.shape}")
    if depth.size == 0:
        raise ValueError("depth_m must be a non-empty (H, W) array")
    n_rows = check_outlier_rule(jump_m, n_rows)
    T = world_transform(T_world_camera)
    depth, rays = float_array(depth), float_array(rays)
    work = np.empty(depth.shape)
    out = np.empty(depth.shape + (3,))
    range_and_world_points(depth, rays, T, work, out)
    reject_in_place(work, float(jump_m), n_rows)
    drop_rejected(work, out)
    return out
