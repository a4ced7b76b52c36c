"""Inverse perspective mapping: known ground points land where the pinhole geometry says."""

import numpy as np
import pytest

from agent.rover import T_body_camera_from_mount, T_world_body_from_pose
from classifiers.top_view import (ground_to_image_homography, level_camera_pose, project_ground_points, top_view,
                                  top_view_grid, top_view_to_image)

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
ROI = (0.5, 2.5, -1.0, 1.0)


def _camera(pitch_down_deg=30.0, height_m=1.0):
    return T_body_camera_from_mount((0.0, 0.0, height_m), pitch_down_deg=pitch_down_deg)


def _hand_projection(x, y, pitch_down_deg=30.0, height_m=1.0):
    """Pixel of ground point (x, y, 0) for a camera at height h pitched down by a, worked by hand:
    optical axes in the body frame z = (cos a, 0, -sin a), x = (0, -1, 0), y = (-sin a, 0, -cos a)."""
    a = np.radians(pitch_down_deg)
    vx, vy, vz = x, y, -height_m
    Xc = -vy
    Yc = -np.sin(a) * vx - np.cos(a) * vz
    Zc = np.cos(a) * vx - np.sin(a) * vz
    return 320.0 + 500.0 * Xc / Zc, 240.0 + 500.0 * Yc / Zc


def test_known_ground_point_projects_to_hand_computed_pixel():
    uv, front = project_ground_points(K, _camera(), [[2.0, 0.3, 0.0]])
    u, v = _hand_projection(2.0, 0.3)
    assert front[0]
    np.testing.assert_allclose(uv[0], (u, v), atol=1e-9)
    assert u == pytest.approx(320 - 500 * 0.3 / (2 * np.cos(np.radians(30)) + 0.5))


def test_top_view_pixel_samples_the_image_where_its_ground_point_projects():
    # an image whose value is its own (u, v): the top view shows which pixel each ground point took
    vv, uu = np.mgrid[0:480, 0:640].astype(np.float32)
    coords = np.dstack([uu, vv, np.zeros_like(uu)])
    view = top_view(coords, K, _camera(), ROI, 0.01)
    assert view.image.shape == (200, 200, 3) and view.valid.shape == (200, 200)
    r, c = 49, 70  # ground point x = 2.5 - 49.5 * 0.01 = 2.005, y = 1 - 70.5 * 0.01 = 0.295
    np.testing.assert_allclose(view.ground_xy_m[r, c], (2.005, 0.295), atol=1e-12)
    u, v = _hand_projection(2.005, 0.295)
    assert view.valid[r, c]
    np.testing.assert_allclose(view.image[r, c, :2], (u, v), atol=0.02)  # bilinear on a ramp: exact to float32


def test_bright_dot_lands_on_its_ground_cell():
    img = np.zeros((480, 640), np.uint8)
    u, v = _hand_projection(1.5, -0.4)
    img[int(round(v)) - 2:int(round(v)) + 3, int(round(u)) - 2:int(round(u)) + 3] = 255
    view = top_view(img, K, _camera(), ROI, 0.01)
    r, c = np.unravel_index(np.argmax(view.image), view.image.shape)
    np.testing.assert_allclose(view.ground_xy_m[r, c], (1.5, -0.4), atol=0.02)


def test_points_outside_the_image_or_behind_are_invalid():
    view = top_view(np.full((480, 640), 7, np.uint8), K, _camera(pitch_down_deg=30.0), (-2.0, 30.0, -1.0, 1.0), 0.05)
    x = view.ground_xy_m[..., 0]
    assert not view.valid[x < 0].any()  # behind the camera
    assert not view.valid[x > 25].any()  # beyond the top row's ray (4.4 deg below the horizon: 13 m ahead)
    assert (view.image[~view.valid] == 0).all() and (view.image[view.valid] == 7).all()


def test_homography_matches_point_projection():
    H = ground_to_image_homography(K, _camera(), ROI, 0.02)
    grid = top_view_grid(ROI, 0.02)
    rr, cc = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    pts = np.column_stack([grid.reshape(-1, 2), np.zeros(grid.shape[0] * grid.shape[1])])
    uv, _ = project_ground_points(K, _camera(), pts)
    h = H @ np.vstack([cc.reshape(-1), rr.reshape(-1), np.ones(cc.size)])
    np.testing.assert_allclose((h[:2] / h[2]).T, uv, atol=1e-8)


def test_tilt_follows_the_rover_pose_convention():
    T = _camera()
    for roll, pitch in ((0.0, 0.1), (0.05, -0.08)):
        expected = T_world_body_from_pose(0, 0, 0, roll, pitch, 0) @ T
        np.testing.assert_allclose(level_camera_pose(T, roll, pitch), expected, atol=1e-12)


def test_sloped_plane_moves_the_projection():
    # a plane rising 0.1 m per metre ahead: z = 0.1 x  ->  -0.1 x + z = 0
    uv_flat, _ = project_ground_points(K, _camera(), [[2.0, 0.0, 0.0]])
    uv_slope, _ = project_ground_points(K, _camera(), [[2.0, 0.0, 0.2]])
    H = ground_to_image_homography(K, _camera(), (1.0, 3.0, -1.0, 1.0), 0.01, ground_plane=(-0.1, 0.0, 1.0, 0.0))
    r, c = 99.5, 99.5  # x = 3 - 100 * 0.01 = 2.0, y = 0
    h = H @ (c, r, 1.0)
    np.testing.assert_allclose(h[:2] / h[2], uv_slope[0], atol=1e-8)
    assert not np.allclose(uv_flat, uv_slope)


def test_back_to_image_gives_each_pixel_its_ground_point_and_nan_above_horizon():
    cam = _camera(pitch_down_deg=10.0)
    view = top_view(np.zeros((480, 640), np.uint8), K, cam, (0.5, 8.0, -3.0, 3.0), 0.01)
    back = top_view_to_image(view.ground_xy_m, view)
    assert back.shape == (480, 640, 2)
    assert np.isnan(back[:200]).all()  # above the horizon (row 240 - 500 tan 10 deg = 152) or beyond 8 m
    u, v = _hand_projection(3.0, 0.5, pitch_down_deg=10.0)
    np.testing.assert_allclose(back[int(round(v)), int(round(u))], (3.0, 0.5), atol=0.06)


@pytest.mark.parametrize("kwargs, message", [
    (dict(K=np.eye(2)), "K must be"),
    (dict(T=np.zeros((4, 4))), "T_ground_camera"),
    (dict(roi=(2.0, 1.0, -1.0, 1.0)), "roi_m"),
    (dict(res=0.0), "resolution_m_px"),
    (dict(plane=(1.0, 0.0, 0.0, 0.0)), "vertical"),
])
def test_bad_geometry_is_one_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        top_view(np.zeros((48, 64), np.uint8), kwargs.get("K", K), kwargs.get("T", _camera()), kwargs.get("roi", ROI),
                 kwargs.get("res", 0.05), ground_plane=kwargs.get("plane", (0, 0, 1, 0)))
