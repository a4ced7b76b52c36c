"""Rover and camera geometry: frames, back-projection and serialisation."""

import numpy as np
import pytest

from agent.events import StereoFrame, VibrationChunk
from agent.rover import TORTOISE, CameraModel, RoverGeometry, T_world_body_from_pose, rotation_rpy


def test_pitch_nose_up_raises_the_forward_axis():
    R = rotation_rpy(0.0, np.deg2rad(10), 0.0)
    forward = R @ [1, 0, 0]
    assert forward[2] == pytest.approx(np.sin(np.deg2rad(10)))
    left = rotation_rpy(0.0, 0.0, np.pi / 2) @ [1, 0, 0]
    np.testing.assert_allclose(left, [0, 1, 0], atol=1e-12)
    R = rotation_rpy(0.3, -0.2, 1.1)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    T = T_world_body_from_pose(1, 2, 3, 0, 0, 0)
    np.testing.assert_allclose(T @ [0, 0, 0, 1], [1, 2, 3, 1])


def test_back_projection_of_a_z_depth_image():
    cam = CameraModel(width_px=4, height_px=3, fx_px=2.0, fy_px=2.0, cx_px=1.5, cy_px=1.0)
    pts = cam.points_camera(np.full((3, 4), 5.0))
    assert pts.shape == (3, 4, 3)
    np.testing.assert_allclose(pts[..., 2], 5.0)
    np.testing.assert_allclose(pts[1, 0], [(0 - 1.5) / 2 * 5, 0, 5])
    with pytest.raises(ValueError, match=r"depth image must be \(3, 4\)"):
        cam.points_camera(np.ones((2, 2)))


def test_serialisation_round_trips():
    cam = CameraModel(640, 480, 550.0, 550.0, 320.0, 240.0, np.eye(4), baseline_m=0.12)
    again = CameraModel.from_dict(cam.to_dict())
    assert again.to_dict() == cam.to_dict()
    assert RoverGeometry.from_dict(TORTOISE.to_dict()) == TORTOISE
    with pytest.raises(ValueError, match="vibration_wheel"):
        RoverGeometry(0.1, ("a",), ((0, 0, 0),), "b")


def test_events_validate_shapes():
    with pytest.raises(ValueError, match="must match the colour image size"):
        StereoFrame(t=0.0, index=0, colour_rgb=np.zeros((4, 4, 3)), depth_m=np.zeros((3, 4)))
    chunk = VibrationChunk(t=1.0, fs_hz=100.0, samples=np.zeros(50))
    assert chunk.samples.shape == (50, 1) and chunk.duration_s == 0.5
    with pytest.raises(ValueError):
        chunk.samples[0, 0] = 1.0


def test_camera_mount_transform_points_the_optical_axis_forward_and_down():
    import numpy as np

    from agent.rover import T_body_camera_from_mount

    T = T_body_camera_from_mount((0.3, 0.0, 0.9), pitch_down_deg=30.0)
    z_optical_in_body = T[:3, :3] @ [0.0, 0.0, 1.0]
    np.testing.assert_allclose(z_optical_in_body, [np.cos(np.radians(30)), 0.0, -np.sin(np.radians(30))], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-12)  # image x = body right
    np.testing.assert_allclose(T[:3, 3], [0.3, 0.0, 0.9])
