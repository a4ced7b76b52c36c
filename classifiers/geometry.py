"""Geometric features per ground patch (section II.C of the reference paper).

For every patch (a 20 cm x 20 cm ground cell in the pipeline) the points that fall in it give

* ``slope_deg``: angle between the least-squares plane and the horizontal, in degrees. The
  plane is the total-least-squares fit (it minimises the squared distances *along its normal*,
  which is the deviation the paper measures): it passes through the centroid and its normal is
  the eigenvector of the points' 3x3 covariance with the smallest eigenvalue, so the slope is
  ``arccos(|n_z|)``;
* ``plane_msd_m2``: mean-squared deviation from that plane along its normal = the smallest
  eigenvalue of the (population, 1/n) covariance;
* ``height_var_m2``: population variance of the points' heights z;
* ``height_range_m``: highest minus lowest z.

Points are in a frame with z up (the world frame). Everything is computed for all patches at
once: per-patch moments in compiled passes over the points (sums and products of the offsets
from each patch's first point, which keeps full precision far from the origin, and the z
extremes) and a compiled Jacobi eigen-decomposition of every 3x3 covariance. A patch with fewer
than ``min_points`` points gets NaN features (its plane is undefined).

:func:`frame_patch_geometry` is the per-frame path from a depth image: outlier rule, world
points, ground cells and these features in two compiled passes over the image, with the same
result as :func:`classifiers.range_outliers.accepted_points`,
:func:`classifiers.patches.cell_patch_index` and :func:`patch_geometry_features` one after the
other.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from classifiers.geometry_kernels import LOW63, N_ACC, cells_hit, frame_cells, frame_ranges, moment_features, patch_moments
from classifiers.patches import cell_patch_index
from classifiers.range_outliers import accepted_points, check_outlier_rule, float_array, world_transform

__all__ = ["GEOMETRY_FEATURE_NAMES", "patch_geometry_features", "frame_patch_geometry", "FrameGeometry", "ray_planes",
           "RayPlanes", "coordinate_major"]

GEOMETRY_FEATURE_NAMES = ("slope_deg", "plane_msd_m2", "height_var_m2", "height_range_m")


def patch_geometry_features(points_m, patch_index, n_patches: int | None = None, min_points: int = 3):
    """Per-patch [slope_deg, plane_msd_m2, height_var_m2, height_range_m] and point counts.

    ``points_m`` is (N, 3) (x, y, z up); ``patch_index`` (N,) integer patch of each point, in
    ``[0, n_patches)`` (negative = not in any patch, ignored). Returns ``(features, counts)``:
    (n_patches, 4) float64 with NaN rows where a patch has fewer than ``min_points`` points,
    and (n_patches,) int64.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    idx = np.asarray(patch_index)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must be (N, 3); got shape {pts.shape}")
    if idx.shape != (pts.shape[0],) or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"patch_index must be (N,) = ({pts.shape[0]},) integers; got shape {idx.shape} dtype {idx.dtype}")
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 (a plane needs three points); got {min_points}")
    idx = idx.astype(np.int64, copy=False)
    if n_patches is None:  # the patches of the points that count
        used = idx[(idx >= 0) & np.isfinite(pts).all(axis=1)]
        n_patches = int(used.max()) + 1 if used.size else 0
    if idx.size and idx.max() >= n_patches:
        raise ValueError(f"patch_index must be in [0, n_patches={n_patches}) or negative; got {int(idx.max())}")
    if n_patches == 0:
        return np.full((0, 4), np.nan), np.zeros(0, dtype=np.int64)
    counts, acc = patch_moments(pts, idx, int(n_patches))
    return _features_from_moments(counts, acc, min_points), counts


def _features_from_moments(counts, acc, min_points):
    """(P, 4) features from per-patch counts and accumulators; NaN rows under ``min_points``."""
    features = np.full((counts.shape[0], 4), np.nan)
    moment_features(counts, acc, min_points, features)
    return features


def coordinate_major(array):
    """(..., 3) ``array`` as a view of a C-contiguous (3, ...) array (``array`` itself if it is
    one already): each coordinate contiguous, which the per-frame path reads several times
    faster than interleaved coordinates. Convert a camera's rays once, not every frame."""
    a = np.asarray(array)
    base = np.moveaxis(a, -1, 0)
    if base.flags.c_contiguous:
        return a
    return np.moveaxis(np.ascontiguousarray(base), 0, -1)


class RayPlanes(NamedTuple):
    """Each pixel's ray for unit z-depth as three planes (x, y, z), each (H, W), or (1, W) for
    the same row everywhere, (H, 1) for the same column everywhere, (1, 1) for one value; see
    :func:`ray_planes`."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def ray_planes(rays_camera) -> RayPlanes:
    """(H, W, 3) rays as the (H, W) planes :func:`frame_patch_geometry` reads; compute once per
    camera.

    Rays of a pinhole camera (``CameraModel.rays_camera``: x the same down every column, y the
    same along every row, z = 1, checked exactly) become one row of x, one column of y and a
    1, so that a frame reads hardly more than its depth image (the rays were 7.4 of the 8.6 MB
    a 640 x 480 frame read, twice); any other rays become contiguous copies of their three
    coordinates.
    """
    rays = float_array(rays_camera)
    if rays.ndim != 3 or rays.shape[2] != 3:
        raise ValueError(f"rays_camera must be (H, W, 3); got shape {rays.shape}")
    height, width = rays.shape[:2]
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    if (x == x[:1]).all() and (y == y[:, :1]).all() and (z == 1.0).all():
        return RayPlanes(x[:1].copy(), y[:, :1].copy(), np.ones((1, 1), dtype=rays.dtype))
    return RayPlanes(np.ascontiguousarray(x), np.ascontiguousarray(y), np.ascontiguousarray(z))


class FrameGeometry(NamedTuple):
    """One frame's ground cells and their geometry (see :func:`frame_patch_geometry`)."""

    points_m: np.ndarray | None  # (H, W, 3) float64 accepted world points, NaN elsewhere
    patch_index: np.ndarray  # (H, W) int64 index into ``cells``, -1 for no accepted point
    cells: np.ndarray  # (P, 2) int64 ground cells (i, j) hit, sorted
    features: np.ndarray  # (P, 4) float64 [slope_deg, plane_msd_m2, height_var_m2, height_range_m]
    counts: np.ndarray  # (P,) int64 points per cell


def frame_patch_geometry(depth_m, rays_camera, T_world_camera=None, cell_m: float = 0.2, origin_xy_m=(0.0, 0.0),
                         jump_m: float = 0.5, n_rows: int = 5, min_points: int = 3,
                         return_points: bool = True) -> FrameGeometry:
    """A z-depth frame's ground cells and their geometric features, in two compiled passes.

    The same result as the three steps it replaces::

        points = accepted_points(depth_m, rays_camera, T_world_camera, jump_m, n_rows)
        patch_index, cells = cell_patch_index(points, cell_m, origin_xy_m)
        features, counts = patch_geometry_features(points.reshape(-1, 3), patch_index.ravel(), len(cells), min_points)

    (bit-identical), with two passes over the image instead of a dozen: from the last row up,
    the range image, the world points, their cells and the bottom-up sweep; from the first row
    down, the top-down sweep, the rejected points dropped and the per-cell moments, row by row
    while the row is in cache. Frames whose cells are too spread for a dense table (or with a
    non-finite transform) go through the three steps themselves.

    ``rays_camera``: (H, W, 3) rays in any layout, or, read fastest, their :func:`ray_planes`
    (computed once per camera: for a pinhole camera a row, a column and a 1 instead of 7 MB
    read twice per frame; measured in the Speed section of docs/visual.md). (H, W, 3) rays are
    copied plane by plane unless :func:`coordinate_major`. ``points_m`` is a
    view of a (3, H, W) array (each coordinate contiguous; ``np.ascontiguousarray`` makes the
    (H, W, 3) layout), or None without ``return_points``.
    """
    depth = np.asarray(depth_m)
    if isinstance(rays_camera, RayPlanes):
        planes = RayPlanes(*(np.ascontiguousarray(float_array(p)) for p in rays_camera))
        if depth.ndim != 2 or any(p.ndim != 2 or p.shape[0] not in (1, depth.shape[0]) or p.shape[1] not in (1, depth.shape[1])
                                  for p in planes):
            raise ValueError(f"rays_camera planes must be (H, W), (1, W), (H, 1) or (1, 1) for depth_m {depth.shape}; "
                             f"got {[p.shape for p in planes]}")
        rays = None  # the (H, W, 3) rays only if the three steps need them
    else:
        rays = np.asarray(rays_camera)
        if depth.ndim != 2 or rays.shape != depth.shape + (3,):
            raise ValueError(f"rays_camera must be (H, W, 3) matching depth_m {depth.shape}; got {rays.shape}")
        rays = float_array(rays)
        # each plane contiguous: views of coordinate-major rays, else copies (use ray_planes once
        # per camera instead)
        planes = RayPlanes(*(np.ascontiguousarray(rays[..., k]) for k in range(3)))
    if depth.size == 0:
        raise ValueError("depth_m must be a non-empty (H, W) array")
    n_rows = check_outlier_rule(jump_m, n_rows)
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0; got {cell_m}")
    if min_points < 3:
        raise ValueError(f"min_points must be >= 3 (a plane needs three points); got {min_points}")
    T = world_transform(T_world_camera)
    depth = np.ascontiguousarray(float_array(depth))
    height, width = depth.shape
    n_rows = min(n_rows, height)  # a window taller than the image holds the same rows (and state stays small)
    ox, oy = (float(v) for v in origin_xy_m)
    cell_m = float(cell_m)

    if not (np.isfinite(T).all() and np.abs(T).max() < 1e100):  # a point with range may map to inf or NaN
        return _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, (ox, oy), jump_m, n_rows, min_points,
                                           return_points)

    work = np.empty((height, width))
    pts = np.empty((3, height, width)) if return_points else np.empty((3, 1, 1))  # unused without
    box = np.empty(4, dtype=np.int64)
    rx, ry, rz = planes
    n_range = frame_ranges(depth, rx, ry, rz, T, float(jump_m), n_rows, work, pts, bool(return_points), box)
    span_i = span_j = 0
    if n_range:
        # back from ordered bits to the extreme world x / y of the points with range; floor((x - ox)
        # / cell_m) grows with x, so these bound the cells of the accepted points
        x_lo, x_hi, y_lo, y_hi = (np.int64(v if v >= 0 else v ^ LOW63).view(np.float64) for v in box)
        i0, i1 = np.floor((x_lo - ox) / cell_m), np.floor((x_hi - ox) / cell_m)
        j0, j1 = np.floor((y_lo - oy) / cell_m), np.floor((y_hi - oy) / cell_m)
        if np.isfinite([i0, i1, j0, j1]).all() and max(abs(i0), abs(i1), abs(j0), abs(j1)) < 2.0**52:
            i0, i1, j0, j1 = int(i0), int(i1), int(j0), int(j1)
            span_i, span_j = i1 - i0 + 1, j1 - j0 + 1
    if not span_i or span_i * span_j > n_range + 4096:
        # no point, or too sparse for a dense table of accumulators (112 bytes a cell;
        # cell_patch_index numbers cells through a dense table up to four times sparser, then
        # sorts): the three steps
        return _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, (ox, oy), jump_m, n_rows, min_points,
                                           return_points)
    span = span_i * span_j
    keys = np.empty((height, width), dtype=np.int64)
    counts = np.zeros(span, dtype=np.int64)
    acc = np.zeros((span, N_ACC))
    frame_cells(depth, rx, ry, rz, T, work, pts, bool(return_points), float(jump_m), n_rows, cell_m, ox, oy, i0, j0, span_j,
                 keys, counts, acc)
    cells, counts, acc = cells_hit(keys.reshape(-1), counts, acc, int(i0), int(j0), span_j)
    features = _features_from_moments(counts, acc, min_points)
    points = pts.transpose(1, 2, 0) if return_points else None
    return FrameGeometry(points, keys, cells, features, counts)


def _frame_patch_geometry_steps(depth, rays, planes, T, cell_m, origin_xy_m, jump_m, n_rows, min_points, return_points):
    """The three public steps one after the other (frames whose cells need the sparse numbering)."""
    if rays is None:
        rays = np.stack([np.broadcast_to(p, depth.shape) for p in planes], axis=-1)
    points = accepted_points(depth, rays, T, jump_m, n_rows)
    patch_index, cells = cell_patch_index(points, cell_m, origin_xy_m)
    features, counts = patch_geometry_features(points.reshape(-1, 3), patch_index.ravel(), len(cells), min_points)
    return FrameGeometry(points if return_points else None, patch_index, cells, features, counts)
