"""Planned paths: curved ones really turn, gentle ones wander a little; pose, heading rate and odometry agree."""

from __future__ import annotations

import numpy as np
import pytest

from agent.rover import TORTOISE
from replay.sim.motion import simulate_motion, telemetry
from replay.sim.path import make_path
from replay.sim.world import TERRAIN_NAMES, make_world


def _turn_over(path, window_m, length_m):
    on = (path.s_m >= 0) & (path.s_m <= length_m)
    h = path.heading_rad[on]
    k = int(round(window_m / path.step_m))
    return np.degrees(np.abs(h[k:] - h[:-k]))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_curved_paths_turn_at_least_10_degrees_over_8_m(seed):
    p = make_path("curved", 30.0, np.random.default_rng(seed))
    assert p.heading_rad[np.argmin(np.abs(p.s_m))] == 0.0 and p.x_m[np.argmin(np.abs(p.s_m))] == 0.0
    assert _turn_over(p, 8.0, 30.0).max() >= 10.0
    # gentle enough for a rover: radius >= 25 m, and it turns both ways (S-curves)
    on = (p.s_m >= 0) & (p.s_m <= 30.0)
    assert np.abs(p.curvature_per_m).max() <= 0.041
    assert p.curvature_per_m[on].max() > 0.02 and p.curvature_per_m[on].min() < -0.02
    # arc length is arc length: the centre line's steps are step_m long
    np.testing.assert_allclose(np.hypot(np.diff(p.x_m), np.diff(p.y_m)), p.step_m, rtol=1e-6)


def test_gentle_paths_wander_a_little_and_straight_ones_not_at_all():
    for seed in range(4):
        p = make_path("gentle", 30.0, np.random.default_rng(seed))
        h = np.degrees(p.heading_rad)
        assert 0.3 < np.abs(h).max() < 8.0
    s = make_path("straight", 30.0, None)
    assert not s.heading_rad.any() and not s.y_m.any()
    with pytest.raises(ValueError, match="path must be one of"):
        make_path("zigzag", 5.0, None)


def test_path_coordinates_invert_to_world():
    p = make_path("curved", 12.0, np.random.default_rng(5))
    xs = np.arange(-1.0, 13.0, 0.02, dtype=np.float32)
    ys = np.arange(-4.0, 4.0, 0.02, dtype=np.float32)
    S, D = p.path_coordinates(xs, ys)
    rng = np.random.default_rng(0)
    r, c = rng.integers(0, ys.size, 500), rng.integers(0, xs.size, 500)
    near = np.abs(D[r, c]) < 3.0
    wx, wy = p.to_world(S[r, c][near], D[r, c][near])
    assert np.max(np.hypot(wx - xs[c][near], wy - ys[r][near])) < 0.004


def test_curved_world_and_motion_agree():
    rng = np.random.default_rng(9)
    length = 10.0
    path = make_path("curved", length, np.random.default_rng(4))
    world = make_world(length, ["sand", "rock", "grass"], rng, ahead_m=3.0, half_width_m=4.0, path=path)
    traj = simulate_motion(world, TORTOISE, length, 0.03, rng)
    # the body follows the centre line, heading along it
    x, y, h, _ = path.at(traj.s_m)
    np.testing.assert_allclose(traj.x_m, x)
    np.testing.assert_allclose(traj.yaw_rad, h)
    assert abs(np.degrees(traj.yaw_rad[-1])) > 5.0
    # the heading rate integrates to the heading
    dt = traj.t_s[1] - traj.t_s[0]
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (traj.yaw_rate_rad_s[1:] + traj.yaw_rate_rad_s[:-1]) * dt)])
    assert np.degrees(np.max(np.abs(yaw - traj.yaw_rad))) < 0.2
    # differential odometry: (right - left) wheel rim speed over the track is the yaw rate
    names = TORTOISE.wheel_names
    pos = np.array([TORTOISE.wheel_position(n) for n in names])
    left, right = pos[:, 1] > 0, pos[:, 1] <= 0
    track = pos[left, 1].mean() - pos[right, 1].mean()
    om = traj.omega_rad_s[:, None] * traj.wheel_rate_factor
    v_diff = TORTOISE.wheel_radius_m * (1 - traj.slip) * (om[:, right].mean(1) - om[:, left].mean(1))
    np.testing.assert_allclose(v_diff / track * np.cos(traj.pitch_rad), traj.yaw_rate_rad_s, atol=1e-12)
    tel = telemetry(traj, len(names), np.random.default_rng(0))
    err = tel["yaw_rate_rad_s"] - traj.yaw_rate_rad_s  # the gyro reads the true rate + bias + white noise
    assert np.std(err) < 0.0012 and np.mean(np.abs(traj.yaw_rate_rad_s)) > 0.0005
    # the vibration wheel crosses every terrain, in order, along the curve
    meds = [np.median(traj.s_m[traj.terrain == TERRAIN_NAMES.index(t)]) for t in ("sand", "rock", "grass")]
    assert meds == sorted(meds)
    # and the ground truth's terrain is the map under the wheel
    wx, wy = TORTOISE.wheel_position(TORTOISE.vibration_wheel)[:2]
    c, s = np.cos(traj.yaw_rad), np.sin(traj.yaw_rad)
    under = world.class_at(traj.x_m + c * wx - s * wy, traj.y_m + s * wx + c * wy)
    assert np.mean(under == traj.terrain) > 0.9
