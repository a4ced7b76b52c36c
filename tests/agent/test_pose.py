"""PoseTracker: convergence, drift correction by fixes, slip, checkpoints, bad input."""

import json
import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from agent.pose import STATE_NAMES, Pose, PoseConfig, PoseTracker
from agent.rover import TORTOISE, T_world_body_from_pose

R_WHEEL = TORTOISE.wheel_radius_m


def drive(duration_s, *, speed_m_s=0.03, slip=0.0, yaw_rate_rad_s=0.0, gyro_bias_rad_s=0.0, pitch_rad=0.0,
          fixes=True, seed=0, telemetry_hz=25.0, fix_sigma_m=0.03):
    """Constructed motion and its sensor events: true speed ``speed_m_s`` with the wheels turning
    at speed / (1 - slip) / r; returns (events in time order, truth at each telemetry time)."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / telemetry_hz
    n = int(round(duration_s * telemetry_hz)) + 1
    x = y = z = yaw = 0.0
    events, truth = [], []
    for k in range(n):
        t = k * dt
        if k:
            x += speed_m_s * math.cos(pitch_rad) * math.cos(yaw) * dt
            y += speed_m_s * math.cos(pitch_rad) * math.sin(yaw) * dt
            z += speed_m_s * math.sin(pitch_rad) * dt
            yaw += yaw_rate_rad_s * dt
        truth.append((t, x, y, z, yaw))
        omega = speed_m_s / (1.0 - slip) / R_WHEEL
        events.append(Tilt(t, pitch_rad + rng.normal(0, 0.002), rng.normal(0, 0.002)))
        events.append(HeadingRate(t, yaw_rate_rad_s + gyro_bias_rad_s + rng.normal(0, 0.001)))
        events.append(WheelEncoders(t, tuple(omega + rng.normal(0, 0.005, 4))))
        if fixes and k % int(telemetry_hz) == 0:
            ex, ey, ez = rng.normal(0, fix_sigma_m * 0.7, 3)
            events.append(PositionFix(t, x + ex, y + ey, z + ez, fix_sigma_m))
    return events, np.array(truth)


def run(events, config=None):
    tracker = PoseTracker(TORTOISE, config)
    for e in events:
        tracker.observe(e)
    return tracker


@pytest.mark.parametrize("yaw_rate", [0.0, 0.01])
def test_converges_on_straight_and_curved_motion(yaw_rate):
    events, truth = drive(120.0, slip=0.1, yaw_rate_rad_s=yaw_rate)
    p = run(events).pose()
    t, x, y, z, yaw = truth[-1]
    assert p.t_s == t
    assert math.hypot(p.x_m - x, p.y_m - y) < 0.05
    assert abs(p.yaw_rad - yaw) < 0.02
    assert p.speed_m_s == pytest.approx(0.03, abs=0.003)
    assert p.slip == pytest.approx(0.1, abs=0.08)
    assert p.yaw_rate_rad_s == pytest.approx(yaw_rate, abs=0.002)
    assert p.x_std_m < 0.05 and p.speed_std_m_s < 0.005


def test_fixes_correct_dead_reckoning_drift():
    """Gyro bias and unmodelled slip make dead reckoning drift; the fixes remove the drift."""
    events, truth = drive(200.0, slip=0.25, gyro_bias_rad_s=0.001)
    _, x, y, _, _ = truth[-1]
    dead = run(events, PoseConfig(use_position_fixes=False)).pose()
    fused = run(events).pose()
    assert math.hypot(dead.x_m - x, dead.y_m - y) > 0.5  # 25 % too far and curving off
    assert math.hypot(fused.x_m - x, fused.y_m - y) < 0.06
    assert fused.x_std_m < dead.x_std_m


def test_a_slipping_wheel_does_not_fool_the_speed_estimate():
    """r * omega = 0.05 m/s while the body moves at 0.03 m/s (slip 0.4): the fixes decide."""
    events, _ = drive(150.0, slip=0.4)
    p = run(events).pose()
    assert p.wheel_speed_m_s == pytest.approx(0.05, rel=0.03)
    assert p.speed_m_s == pytest.approx(0.03, rel=0.1)
    assert p.slip == pytest.approx(0.4, abs=0.06)
    # without fixes nothing observes the slip: the prior (no slip) is kept, with growing doubt
    dead = run(events, PoseConfig(use_position_fixes=False)).pose()
    assert dead.speed_m_s == pytest.approx(0.05, rel=0.03)
    assert dead.slip_std > 0.2 > 0.1 > p.slip_std


def test_pitch_and_climb():
    events, truth = drive(100.0, pitch_rad=0.2, fixes=False)
    p = run(events).pose()
    assert p.pitch_rad == pytest.approx(0.2, abs=0.005)
    assert p.z_m == pytest.approx(truth[-1, 3], abs=0.02)
    assert p.x_m == pytest.approx(truth[-1, 1], abs=0.03)
    np.testing.assert_allclose(p.T_world_body(), T_world_body_from_pose(p.x_m, p.y_m, p.z_m, p.roll_rad,
                                                                        p.pitch_rad, p.yaw_rad))


def test_state_round_trip_gives_identical_estimates():
    events, _ = drive(40.0, slip=0.2, yaw_rate_rad_s=0.01)
    half = len(events) // 2 + 1  # stop between two sensors of one telemetry time
    a = run(events[:half])
    state = a.get_state()
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    meta = json.loads(json.dumps({k: v for k, v in state.items() if k not in arrays}))
    b = PoseTracker.from_state({**meta, **arrays})
    for e in events[half:]:
        a.observe(e)
        b.observe(e)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)
    assert a.pose() == b.pose() and a.t_s == b.t_s
    with pytest.raises(ValueError, match="version"):
        PoseTracker.from_state({**state, "version": 99})
    with pytest.raises(ValueError, match="'x' and 'P'"):
        PoseTracker.from_state({**state, "x": np.zeros(3)})
    with pytest.raises(ValueError, match=r"^pose tracker state: field 'x' is malformed \(could not convert"):
        PoseTracker.from_state({**state, "x": ["a"] * 13})
    with pytest.raises(ValueError, match="^pose tracker state: field 'n_updates' is malformed"):
        PoseTracker.from_state({**state, "n_updates": {"tilt": 1}})
    with pytest.raises(ValueError, match="^pose tracker state: field 'n_fixes_rejected' is missing$"):
        PoseTracker.from_state({k: v for k, v in state.items() if k != "n_fixes_rejected"})


def test_bad_events_and_time_order_give_one_clear_error():
    tracker = PoseTracker(TORTOISE)
    tracker.observe(Tilt(1.0, 0.0, 0.0))
    tracker.observe(HeadingRate(1.0, 0.0))  # another sensor at the same time is fine
    with pytest.raises(ValueError, match=r"time goes backwards: t_s=0.5 is before the filter time 1.0"):
        tracker.observe(Tilt(0.5, 0.0, 0.0))
    with pytest.raises(ValueError, match="Tilt at t=1.0 repeats or precedes"):
        tracker.observe(Tilt(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="must hold 4 rates"):
        tracker.observe(WheelEncoders(2.0, (1.0, 1.0)))
    with pytest.raises(ValueError, match=r"Tilt.pitch_rad at t=3.0 must be finite; got nan"):
        tracker.observe(Tilt(3.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="sigma_m at t=4.0 must be positive"):
        tracker.observe(PositionFix(4.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="call predict"):
        tracker.update(Tilt(9.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="not a sensor event"):
        tracker.observe("tilt")
    before = tracker.get_state()
    tracker.observe(VibrationChunk(5.0, 1000.0, np.zeros(10)))  # ignored: no pose information
    tracker.observe(StereoFrame(5.0, 0, np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2), np.float32)))
    assert tracker.t_s == before["t_s"] and np.array_equal(tracker.x, before["x"])


def test_scalar_updates_match_filterpys_general_update():
    """The fast row-by-row update gives filterpy's ExtendedKalmanFilter.update posterior."""
    rng = np.random.default_rng(3)
    n = len(STATE_NAMES)
    A = rng.normal(size=(n, n))
    P0 = A @ A.T + np.eye(n)
    x0 = rng.normal(size=n)
    tracker = PoseTracker(TORTOISE)
    tracker.ekf.x, tracker.ekf.P = x0.copy(), P0.copy()
    tracker.update(HeadingRate(0.0, 0.2))
    ref = ExtendedKalmanFilter(dim_x=n, dim_z=1)
    ref.x, ref.P = x0.copy(), P0.copy()
    H = np.zeros((1, n))
    H[0, STATE_NAMES.index("yaw_rate_rad_s")] = H[0, STATE_NAMES.index("gyro_bias_rad_s")] = 1.0
    ref.update(np.array([0.2]), lambda _x: H, lambda x: H @ x, R=np.array([[0.001**2]]))
    np.testing.assert_allclose(tracker.x, ref.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tracker.P, ref.P, rtol=1e-7, atol=1e-12)
    assert np.array_equal(tracker.P, tracker.P.T)


def test_single_entry_rows_match_filterpys_general_update():
    """Tilt fuses pitch and roll as two one-entry rows (the other path of update_scalar): the same
    posterior as filterpy's update of both at once with independent noise."""
    rng = np.random.default_rng(4)
    n = len(STATE_NAMES)
    A = rng.normal(size=(n, n))
    P0 = A @ A.T + np.eye(n)
    x0 = rng.normal(size=n)
    config = PoseConfig()
    tracker = PoseTracker(TORTOISE, config)
    tracker.ekf.x, tracker.ekf.P = x0.copy(), P0.copy()
    tracker.update(Tilt(0.0, 0.1, -0.05))
    ref = ExtendedKalmanFilter(dim_x=n, dim_z=2)
    ref.x, ref.P = x0.copy(), P0.copy()
    H = np.zeros((2, n))
    H[0, STATE_NAMES.index("pitch_rad")] = H[1, STATE_NAMES.index("roll_rad")] = 1.0
    ref.update(np.array([0.1, -0.05]), lambda _x: H, lambda x: H @ x, R=np.eye(2) * config.tilt_sigma_rad**2)
    np.testing.assert_allclose(tracker.x, ref.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tracker.P, ref.P, rtol=1e-7, atol=1e-12)


def test_config_round_trip_and_validation():
    c = PoseConfig(slip_noise=0.05, initial_position_m=(1, 2, 3), use_position_fixes=False)
    again = PoseConfig.from_dict(json.loads(json.dumps(c.to_dict())))
    assert again == c and again.initial_position_m == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="PoseConfig.tilt_sigma_rad must be positive; got 0"):
        PoseConfig(tilt_sigma_rad=0)
    with pytest.raises(ValueError, match="slip_noise must be >= 0"):
        PoseConfig(slip_noise=-1)
    with pytest.raises(ValueError, match="unknown setting"):
        PoseConfig.from_dict({"slip_nosie": 0.1})
    p = run([Tilt(0.0, 0.0, 0.0)], c).pose()
    assert isinstance(p, Pose) and (p.x_m, p.y_m, p.z_m) == (1.0, 2.0, 3.0)


def test_the_fix_gate_rejects_a_wild_fix():
    events, truth = drive(30.0)
    wild = PositionFix(30.5, 10.0, 0.0, 0.0, 0.03)  # 9 m off
    gated = run(events, PoseConfig(fix_gate_chi2=16.0))
    gated.observe(wild)
    assert gated.n_fixes_rejected == 1 and gated.n_updates["position_fix"] == 31
    assert gated.pose().x_m == pytest.approx(truth[-1, 1], abs=0.05)
    trusting = run(events)
    trusting.observe(wild)
    assert trusting.n_fixes_rejected == 0 and trusting.pose().x_m > 1.0  # dragged metres off


def test_the_cheap_speed_and_position_equal_the_full_pose():
    events, _ = drive(20.0, slip=0.2)
    tracker = PoseTracker(TORTOISE)
    for e in events:  # at every step, not only the end: the slip meter asks after each reading
        tracker.observe(e)
        p = tracker.pose()
        assert tracker.speed_m_s() == p.speed_m_s
        assert tracker.position_xy_m() == (p.x_m, p.y_m)


def test_compiled_row_updates_give_the_numpy_reference_bits():
    """update_scalar's compiled path (one-entry rows, rows of two ones; tilt's two rows in one
    call, in place) against its numpy definition, on a whole drive with fixes: the same x, P and
    last gain, bit for bit."""
    events, _ = drive(30.0, slip=0.1, yaw_rate_rad_s=0.01)
    fast, ref = PoseTracker(TORTOISE), PoseTracker(TORTOISE)
    ref.ekf.update_scalar = ref.ekf.update_scalar_reference
    ref.ekf.update_two_scalars = lambda z0, i0, z1, i1, r: (ref.ekf.update_scalar_reference(z0, (i0,), (1.0,), r),
                                                          ref.ekf.update_scalar_reference(z1, (i1,), (1.0,), r))
    for e in events:
        fast.observe(e)
        ref.observe(e)
        assert fast.x.tobytes() == ref.x.tobytes() and fast.P.tobytes() == ref.P.tobytes()
        if fast.ekf.K is not None and ref.ekf.K is not None and np.ndim(ref.ekf.K) == 1:
            assert fast.ekf.K.tobytes() == ref.ekf.K.tobytes() and fast.ekf.y == ref.ekf.y
    assert fast.n_updates["position_fix"] > 20 and fast.n_updates["tilt"] > 100
    # a row the compiled path does not take (two entries, not ones) still goes through numpy
    rng = np.random.default_rng(5)
    A = rng.normal(size=(len(STATE_NAMES), len(STATE_NAMES)))
    for t in (fast, ref):
        t.ekf.P = A @ A.T + np.eye(len(STATE_NAMES))
    fast.ekf.update_scalar(0.3, [6, 8], (2.0, -0.5), 1e-4)
    ref.ekf.update_scalar_reference(0.3, [6, 8], (2.0, -0.5), 1e-4)
    assert fast.x.tobytes() == ref.x.tobytes() and fast.P.tobytes() == ref.P.tobytes()
