"""Perception: a stereo frame and a body pose -> 20 cm ground patches with their geometry.

Pure functions on arrays: a :class:`~agent.events.StereoFrame` (colour + z-depth), the
:class:`~agent.rover.CameraModel` and a 4x4 ``T_world_body`` (the agent's *tracked* pose; the
log readers use the ground truth for hand-trained baselines only). The 2.5-D outlier rule, the
world points, their cells and the cells' geometry features all come from one call,
:func:`classifiers.geometry.frame_patch_geometry`.

Frames: world (x along the initial heading, y left, z up); body and camera as in
:mod:`agent.rover`. A patch's ``range_m`` is the horizontal distance from the camera to the
centre of its cell: how far ahead the patch was when it was seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.rover import CameraModel, T_world_body_from_pose
from classifiers.geometry import RayPlanes, frame_patch_geometry, ray_planes
from classifiers.jit import jit

__all__ = ["FramePatches", "frame_patches", "T_world_camera", "camera_ray_planes", "pose_from_trajectory",
           "patch_centroids", "patch_centroids_reference", "trajectory_at", "TrajectoryInterpolator"]


@dataclass(frozen=True, eq=False)
class FramePatches:
    """One frame's ground patches.

    ``patch_index`` (H, W) int64 row of ``cells`` per pixel (-1: no accepted range);
    ``cells`` (P, 2) int64 world cells (i, j), sorted; ``geometry`` (P, 4) float64
    [slope_deg, plane_msd_m2, height_var_m2, height_range_m] (NaN rows: under 3 points);
    ``counts`` (P,) points per patch; ``centre_xy_m`` (P, 2) cell centres; ``range_m`` (P,);
    ``centroid_m`` (P, 3) mean world point of each patch's accepted points (the slip stage's
    input, :func:`patch_centroids`), None when not asked for.
    """

    patch_index: np.ndarray
    cells: np.ndarray
    geometry: np.ndarray
    counts: np.ndarray
    centre_xy_m: np.ndarray
    range_m: np.ndarray
    centroid_m: np.ndarray | None = None

    @property
    def n_patches(self) -> int:
        return int(self.cells.shape[0])


def T_world_camera(T_world_body, camera: CameraModel) -> np.ndarray:
    """(4, 4) camera-to-world transform for a body pose."""
    T = np.asarray(T_world_body, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_body must be 4x4; got shape {T.shape}")
    return T @ np.asarray(camera.T_body_camera)


def camera_ray_planes(camera: CameraModel) -> RayPlanes:
    """The camera's pixel rays in the form :func:`frame_patches` reads fastest (compute once)."""
    return ray_planes(camera.rays_camera())


def frame_patches(depth_m, camera: CameraModel, T_world_body, cell_m: float = 0.2, rays=None,
                  jump_m: float = 0.5, n_rows: int = 5, min_points: int = 3, centroids: bool = False) -> FramePatches:
    """The ground patches of one z-depth frame seen from body pose ``T_world_body``.

    ``depth_m`` (H, W) z-depth in metres (NaN = no range), e.g. ``StereoFrame.depth_m``;
    ``rays`` is :func:`camera_ray_planes` of the camera (computed here when None);
    ``jump_m`` / ``n_rows`` the 2.5-D outlier rule (paper: 0.5 m, 5 rows). ``centroids``: also
    each patch's mean world point (``centroid_m``), from the world points this call computes
    anyway, so that the slip stage need not back-project the depth image a second time.
    """
    T = T_world_camera(T_world_body, camera)
    planes = camera_ray_planes(camera) if rays is None else rays
    geo = frame_patch_geometry(depth_m, planes, T, cell_m, jump_m=jump_m, n_rows=n_rows, min_points=min_points,
                               return_points=bool(centroids))
    centre = (geo.cells.astype(np.float64) + 0.5) * float(cell_m)
    range_m = np.hypot(centre[:, 0] - T[0, 3], centre[:, 1] - T[1, 3])
    centroid = patch_centroids(geo.points_m, geo.patch_index, geo.cells.shape[0]) if centroids else None
    return FramePatches(geo.patch_index, geo.cells, geo.features, geo.counts, centre, range_m, centroid)


def patch_centroids_reference(points_m, patch_index, n_patches: int) -> np.ndarray:
    """(P, 3) mean of the points (H, W, 3) of every patch (``patch_index`` (H, W), -1 none;
    NaN rows for a patch without points): the plain numpy definition of :func:`patch_centroids`."""
    idx = np.asarray(patch_index).reshape(-1)
    sel = idx >= 0
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)[sel]
    n = np.bincount(idx[sel], minlength=n_patches).astype(np.float64)
    out = np.full((n_patches, 3), np.nan)
    for k in range(3):
        out[:, k] = np.bincount(idx[sel], weights=pts[:, k], minlength=n_patches) / np.where(n > 0, n, np.nan)
    return out


def patch_centroids(points_m, patch_index, n_patches: int) -> np.ndarray:
    """(P, 3) mean point of every patch, in one compiled pass over the image; the same bits as
    :func:`patch_centroids_reference` (both add each patch's points in pixel order)."""
    pts = np.asarray(points_m, dtype=np.float64)
    idx = np.asarray(patch_index)
    if pts.shape != idx.shape + (3,) or idx.ndim != 2:
        raise ValueError(f"points_m must be (H, W, 3) matching patch_index {idx.shape}; got {pts.shape}")
    if idx.size and int(idx.max()) >= n_patches:
        raise ValueError(f"patch_index must be in [0, n_patches={n_patches}) or -1; got {int(idx.max())}")
    sums = np.zeros((int(n_patches), 3))
    counts = np.zeros(int(n_patches))
    _centroid_sums(idx.astype(np.int64, copy=False), pts[..., 0], pts[..., 1], pts[..., 2], sums, counts)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / np.where(counts > 0, counts, np.nan)[:, None]


@jit
def _centroid_sums(idx, x, y, z, sums, counts):
    height, width = idx.shape
    for i in range(height):
        for j in range(width):
            p = idx[i, j]
            if p >= 0:
                counts[p] += 1.0
                sums[p, 0] += x[i, j]
                sums[p, 1] += y[i, j]
                sums[p, 2] += z[i, j]


_ANGLES = ("roll_rad", "pitch_rad", "yaw_rad")


class TrajectoryInterpolator:
    """Columns ``keys`` of a trajectory table, prepared once (angles unwrapped) and linearly
    interpolated at any time: :func:`trajectory_at` for many times (a replay asks at every
    frame) without unwrapping the whole table each time. Same values as :func:`trajectory_at`."""

    def __init__(self, trajectory: dict, keys):
        # contiguous copies: a log's columns are strided views of one table, which np.interp
        # would copy whole at every call
        self.t = np.ascontiguousarray(trajectory["t_s"], dtype=np.float64)
        self.columns = {k: np.ascontiguousarray(np.unwrap(trajectory[k]) if k in _ANGLES else trajectory[k])
                        for k in keys}

    def __call__(self, t_s: float) -> dict[str, float]:
        """The columns at ``t_s``; a time outside the table is an error (no extrapolation)."""
        t = self.t
        if t.size == 0 or not (t[0] - 1e-9 <= t_s <= t[-1] + 1e-9):
            span = f"{t[0]:.3f}-{t[-1]:.3f} s" if t.size else "empty"
            raise ValueError(f"frame time {t_s:.3f} s is outside the trajectory ({span})")
        return {k: float(np.interp(t_s, t, v)) for k, v in self.columns.items()}


def trajectory_at(trajectory: dict, t_s: float, keys) -> dict[str, float]:
    """Columns ``keys`` of a trajectory table linearly interpolated at ``t_s`` (angles unwrapped
    first). A time outside the table is an error (no extrapolation)."""
    return TrajectoryInterpolator(trajectory, keys)(t_s)


def pose_from_trajectory(trajectory: dict, t_s: float) -> np.ndarray:
    """(4, 4) ``T_world_body`` interpolated at ``t_s`` from a trajectory table.

    ``trajectory`` holds equal-length arrays ``t_s``, ``x_m``, ``y_m``, ``z_m``, ``roll_rad``,
    ``pitch_rad``, ``yaw_rad`` (e.g. a log's ground truth); angles are unwrapped before the
    linear interpolation. A time outside the table is an error (no extrapolation).
    """
    p = trajectory_at(trajectory, t_s, ("x_m", "y_m", "z_m") + _ANGLES)
    return T_world_body_from_pose(*p.values())
