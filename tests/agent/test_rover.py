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


GOOD_CAMERA = dict(width_px=32, height_px=24, fx_px=26.0, fy_px=26.0, cx_px=15.5, cy_px=11.5)


@pytest.mark.parametrize("field, value, message", [
    ("fx_px", float("nan"), "CameraModel.fx_px must be a positive finite number"),
    ("fy_px", float("inf"), "CameraModel.fy_px must be a positive finite number"),
    ("fx_px", 0.0, "CameraModel.fx_px must be a positive finite number; got 0.0"),
    ("fy_px", -3.0, "CameraModel.fy_px must be a positive finite number"),
    ("cx_px", "15.5", "CameraModel.cx_px must be a finite number; got '15.5'"),
    ("cy_px", -1.0, "CameraModel.cy_px must lie inside the image"),
    ("cx_px", 40.0, "CameraModel.cx_px must lie inside the image"),
    ("width_px", 0, "CameraModel.width_px must be an integer from 1 to 65535"),
    ("height_px", 24.5, "CameraModel.height_px must be an integer"),
    ("width_px", True, "CameraModel.width_px must be an integer"),
    ("baseline_m", 0.0, "CameraModel.baseline_m must be a positive finite number"),
])
def test_camera_refuses_impossible_intrinsics(field, value, message):
    with pytest.raises(ValueError, match=message):
        CameraModel(**{**GOOD_CAMERA, field: value})


@pytest.mark.parametrize("T, message", [
    (np.diag([2.0, 2.0, 2.0, 1.0]), "must be a rigid transform"),
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), "last row 0 0 0 1"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "determinant \\+1"),
    (np.eye(3), "must be 4x4"),
    (np.full((4, 4), np.nan), "finite"),
    ([["a"] * 4] * 4, "4x4 list of numbers"),
])
def test_camera_mount_must_be_rigid(T, message):
    with pytest.raises(ValueError, match=message):
        CameraModel(**GOOD_CAMERA, T_body_camera=T)
    from agent.rover import T_body_camera_from_mount

    CameraModel(**GOOD_CAMERA, T_body_camera=T_body_camera_from_mount((0.3, 0, 0.9), 30.0, 10.0, 2.0))  # a real mount


@pytest.mark.parametrize("change, message", [
    (dict(wheel_radius_m=float("nan")), "wheel_radius_m must be a positive finite number"),
    (dict(wheel_radius_m=0.0), "wheel_radius_m must be a positive finite number"),
    (dict(length_m=float("inf")), "length_m must be a positive finite number"),
    (dict(width_m=-0.5), "width_m must be a positive finite number"),
    (dict(height_m="tall"), "height_m must be a positive finite number"),
    (dict(wheel_positions_m=((0.3, 0.25),) * 4), r"wheel_positions_m\[0\] must be \[x, y, z\]"),
    (dict(wheel_positions_m=((0.3, 0.25, 0.0),) * 3), r"wheel_positions_m must hold one \[x, y, z\] per wheel name"),
    (dict(wheel_positions_m=((0.3, float("nan"), 0.0),) * 4), r"wheel_positions_m\[0\] must be a finite number"),
    (dict(wheel_names=("a", "a", "b", "front_right")), "wheel_names must be distinct"),
    (dict(wheel_names="front_right"), "wheel_names must be a non-empty list"),
])
def test_rover_refuses_impossible_geometry(change, message):
    d = {**TORTOISE.to_dict(), **change}
    with pytest.raises(ValueError, match="RoverGeometry." + message):
        RoverGeometry(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    with pytest.raises(ValueError, match="rover." + message):
        RoverGeometry.from_dict({k: list(v) if isinstance(v, tuple) else v for k, v in d.items()})


def test_validation_comes_before_any_arithmetic_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="fx_px"):
            CameraModel(**{**GOOD_CAMERA, "fx_px": 0.0}).rays_camera()
