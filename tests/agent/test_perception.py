"""Perception: frame -> world patches through a given body pose (pure functions)."""

from __future__ import annotations

import numpy as np
import pytest

from agent.perception import T_world_camera, camera_ray_planes, frame_patches, pose_from_trajectory
from agent.rover import CameraModel, T_body_camera_from_mount, T_world_body_from_pose
from classifiers.geometry import frame_patch_geometry


def _camera():
    return CameraModel(64, 48, 50.0, 50.0, 31.5, 23.5, T_body_camera_from_mount((0.25, 0.0, 0.9), pitch_down_deg=27.0))


def _flat_depth(cam, T_world_body):
    """z-depth of flat ground z = 0 seen from the camera."""
    T = T_world_camera(T_world_body, cam)
    d = cam.rays_camera() @ T[:3, :3].T
    with np.errstate(divide="ignore"):
        depth = np.where(d[..., 2] < -1e-3, -T[2, 3] / d[..., 2], np.nan)
    return depth.astype(np.float32)


def test_frame_patches_equals_the_geometry_call_with_the_pose():
    cam = _camera()
    T = T_world_body_from_pose(1.0, -0.5, 0.0, 0.0, 0.0, np.radians(20))
    depth = _flat_depth(cam, T)
    fp = frame_patches(depth, cam, T, 0.2)
    geo = frame_patch_geometry(depth, camera_ray_planes(cam), T @ cam.T_body_camera, 0.2, return_points=False)
    np.testing.assert_array_equal(fp.patch_index, geo.patch_index)
    np.testing.assert_array_equal(fp.cells, geo.cells)
    np.testing.assert_array_equal(fp.geometry, geo.features)
    # centres and ranges: horizontal distance from the camera to the cell centre
    np.testing.assert_allclose(fp.centre_xy_m, (geo.cells + 0.5) * 0.2)
    cam_xy = (T @ cam.T_body_camera)[:2, 3]
    np.testing.assert_allclose(fp.range_m, np.hypot(*(fp.centre_xy_m - cam_xy).T))
    assert fp.range_m.min() > 0.4
    # flat ground: slopes near zero (far patches, seen as a line of points, can be degenerate)
    ok = np.isfinite(fp.geometry).all(axis=1) & (fp.counts >= 10)
    assert np.median(fp.geometry[ok, 0]) < 1.0


def test_a_shifted_pose_shifts_the_patches():
    cam = _camera()
    T0 = T_world_body_from_pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    T1 = T_world_body_from_pose(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # same view, 1 m further along x
    depth = _flat_depth(cam, T0)
    a, b = frame_patches(depth, cam, T0), frame_patches(depth, cam, T1)
    np.testing.assert_array_equal(b.cells[:, 0], a.cells[:, 0] + 5)


def test_pose_from_trajectory_interpolates_and_refuses_extrapolation():
    traj = {"t_s": np.array([0.0, 1.0]), "x_m": np.array([0.0, 1.0]), "y_m": np.zeros(2), "z_m": np.zeros(2),
            "roll_rad": np.zeros(2), "pitch_rad": np.zeros(2), "yaw_rad": np.array([np.pi - 0.1, -np.pi + 0.1])}
    T = pose_from_trajectory(traj, 0.5)
    assert T[0, 3] == pytest.approx(0.5)
    np.testing.assert_allclose(T[:3, 0], [-1.0, 0.0, 0.0], atol=1e-9)  # through pi, not through 0
    with pytest.raises(ValueError, match="outside the trajectory"):
        pose_from_trajectory(traj, 1.5)
