"""Slip laws: the shapes of the slip paper's Fig. 12 / Table III, and v = r omega (1 - s) in motion."""

from __future__ import annotations

import numpy as np
import pytest

from agent.rover import TORTOISE
from replay.sim.motion import simulate_motion
from replay.sim.slip import MAX_SLIP, slip_mean
from replay.sim.world import make_world

SLOPES = np.linspace(0.0, 25.0, 251)


def test_sand_is_nearly_linear_and_matches_table_iii():
    s = slip_mean("sand", SLOPES)
    m = SLOPES <= 10
    fit = np.polyfit(SLOPES[m], s[m], 1)
    resid = s[m] - np.polyval(fit, SLOPES[m])
    assert np.max(np.abs(resid)) < 0.01
    # Table III (sand): s = 0.26 near 4.2 deg, 0.55 near 9.3 deg (thresholds shifted by MAE 0.75 deg)
    assert slip_mean("sand", 4.2 + 0.75) == pytest.approx(0.26, abs=0.04)
    assert slip_mean("sand", 9.3 + 0.75) == pytest.approx(0.55, abs=0.05)


def test_rock_is_low_then_rises_sharply():
    s = slip_mean("rock", SLOPES)
    assert np.all(s[SLOPES <= 12] < 0.15)
    assert slip_mean("rock", 20.0) - slip_mean("rock", 14.0) > 0.5
    steepest = SLOPES[np.argmax(np.gradient(s, SLOPES))]
    assert 14.0 <= steepest <= 19.0


def test_grass_lies_between_sand_and_rock_and_all_are_monotone():
    mid = (SLOPES >= 3) & (SLOPES <= 12)
    sand, rock, grass = (slip_mean(t, SLOPES) for t in ("sand", "rock", "grass"))
    assert np.all(rock[mid] < grass[mid]) and np.all(grass[mid] < sand[mid])
    for s in (sand, rock, grass):
        assert np.all(np.diff(s) >= 0) and s.max() <= MAX_SLIP and s.min() >= 0
    # downhill slips less than level ground; class ids work like names
    assert np.all(slip_mean([0, 1, 2], -5.0) < slip_mean([0, 1, 2], 0.0))
    assert np.array_equal(slip_mean(["sand", "rock"], 7.0), slip_mean([0, 1], 7.0))


def test_bad_terrain_raises():
    with pytest.raises(ValueError):
        slip_mean("mud", 3.0)
    with pytest.raises(ValueError):
        slip_mean(7, 3.0)


def test_motion_follows_the_laws_and_the_kinematics():
    rng = np.random.default_rng(5)
    world = make_world(12.0, ["sand", "grass"], rng, ahead_m=3.0, half_width_m=5.0)
    traj = simulate_motion(world, TORTOISE, 12.0, 0.03, rng)
    r = TORTOISE.wheel_radius_m
    np.testing.assert_allclose(traj.speed_m_s, r * traj.omega_rad_s * (1 - traj.slip), rtol=1e-12)
    assert traj.x_m[-1] >= 12.0 and np.all(np.diff(traj.x_m) >= 0)
    # mean slip tracks the law of the terrain under the wheels (noise averages out)
    law = slip_mean(traj.terrain, traj.slope_deg)  # the vibration wheel's terrain stands for all four
    assert np.ptp(law) > 0.1
    assert abs(float(np.mean(traj.slip - law))) < 0.03
    gain = np.polyfit(law, traj.slip, 1)[0]  # slip rises with the law one for one (within noise)
    assert 0.6 < gain < 1.4
    # the speed controller holds the commanded speed on average
    assert np.mean(traj.speed_m_s) == pytest.approx(0.03, rel=0.1)
    # pose follows the ground: z near the terrain height under the body, pitch from the slope
    h = world.height_at(traj.x_m, traj.y_m)
    assert np.median(np.abs(traj.z_m - h)) < 0.03
    np.testing.assert_allclose(np.degrees(traj.pitch_rad), traj.slope_deg)
