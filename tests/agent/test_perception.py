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


def test_compiled_patch_centroids_equal_the_numpy_reference_bit_for_bit():
    from agent.perception import patch_centroids, patch_centroids_reference

    rng = np.random.default_rng(3)
    pts = rng.normal(0.0, 50.0, (37, 41, 3)) + 1e4  # far from the origin: rounding shows if the order differs
    idx = rng.integers(-1, 10, (37, 41))
    idx[idx == 4] = -1  # patch 4 has no point: NaN row
    got, ref = patch_centroids(pts, idx, 10), patch_centroids_reference(pts, idx, 10)
    assert got.tobytes() == ref.tobytes()
    assert np.isnan(got[4]).all() and np.isfinite(np.delete(got, 4, axis=0)).all()
    with pytest.raises(ValueError, match="n_patches=5"):
        patch_centroids(pts, idx, 5)


def test_frame_patches_centroids_are_the_mean_world_point_of_each_patch():
    from agent.perception import patch_centroids_reference

    cam = _camera()
    T = T_world_body_from_pose(1.0, -0.5, 0.0, 0.0, 0.0, np.radians(20))
    depth = _flat_depth(cam, T)
    fp = frame_patches(depth, cam, T, 0.2, centroids=True)
    assert frame_patches(depth, cam, T, 0.2).centroid_m is None
    Twc = T @ cam.T_body_camera
    pw = cam.points_camera(depth) @ Twc[:3, :3].T + Twc[:3, 3]  # back-projected from the depth image
    ref = patch_centroids_reference(pw, fp.patch_index, fp.n_patches)
    np.testing.assert_allclose(fp.centroid_m, ref, rtol=0, atol=1e-12)
    inside = (np.floor(fp.centroid_m[:, :2] / 0.2).astype(np.int64) == fp.cells).all(axis=1)
    assert inside.all() and np.allclose(fp.centroid_m[:, 2], 0.0, atol=1e-6)  # flat ground z = 0 (float32 depth)


def test_trajectory_interpolator_gives_trajectory_at_values():
    from agent.perception import TrajectoryInterpolator, trajectory_at

    t = np.linspace(0.0, 10.0, 11)
    traj = {"t_s": t, "x_m": t**2, "yaw_rad": np.angle(np.exp(1j * 0.7 * t))}  # wraps through pi
    f = TrajectoryInterpolator(traj, ("x_m", "yaw_rad"))
    for ts in (0.0, 3.3, 4.5, 10.0):
        assert f(ts) == trajectory_at(traj, ts, ("x_m", "yaw_rad"))
    assert f(4.5)["yaw_rad"] == pytest.approx(0.7 * 4.5)
    with pytest.raises(ValueError, match="outside the trajectory"):
        f(10.5)
