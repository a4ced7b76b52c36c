"""Measured slip (eq. 11 over windows), slope ahead of the rover, and the per-terrain SlipPredictor."""

import json
import math

import numpy as np
import pytest

from agent.rover import CameraModel, T_body_camera_from_mount, rotation_rpy
from agent.slip import SlipMeter, SlipPredictor, level_points, slope_ahead
from classifiers.persistence import decode_state, encode_state


# -- SlipMeter ----------------------------------------------------------------------------------

def drive(meter, slip, seconds, t0=0.0, terrain="sand", pitch_deg=5.0, omega=0.3, rate_hz=25.0, noise=None, rng=None):
    out = []
    r = meter.wheel_radius_m
    for k in range(int(seconds * rate_hz)):
        t = t0 + k / rate_hz
        v = r * omega * (1.0 - slip)
        w = omega
        if noise:
            v += rng.normal(0, noise)
            w = round((omega + rng.normal(0, 0.002)) / 0.038) * 0.038  # encoder quantisation
        s = meter.add(t, v, math.radians(pitch_deg), (w, w, w, w), terrain)
        if s is not None:
            out.append(s)
    return out


def test_meter_recovers_slip_and_slope_through_noise():
    rng = np.random.default_rng(0)
    meter = SlipMeter(0.1, window_s=10.0)
    samples = drive(meter, 0.35, 60.0, pitch_deg=8.0, noise=0.004, rng=rng)
    assert len(samples) == 5  # the 6th window is still open
    slips = np.array([s.slip for s in samples])
    assert np.all(np.abs(slips - 0.35) < 0.05)
    # eq. 11 per reading would scatter far more than the windowed ratio
    assert np.std(slips) < 0.02
    assert all(s.slope_deg == pytest.approx(8.0) and s.terrain == "sand" for s in samples)
    assert samples[0].t_start_s == 0.0 and samples[0].t_end_s == pytest.approx(10.0)
    assert samples[0].distance_m == pytest.approx(10.0 * 0.03 * 0.65, rel=0.05)


def test_meter_needs_one_confident_terrain_and_motion():
    meter = SlipMeter(0.1, window_s=4.0)
    out = drive(meter, 0.2, 2.0, terrain="sand")
    out += drive(meter, 0.2, 2.0, t0=2.0, terrain="rock")  # half and half: no sample
    out += drive(meter, 0.2, 4.0, t0=4.0, terrain="unknown")  # supervisor not confident
    out += drive(meter, 0.2, 4.0, t0=8.0, omega=0.0)  # standing still
    out += drive(meter, 0.2, 4.04, t0=12.0, terrain="rock")
    assert [s.terrain for s in out] == ["rock"]
    assert meter.n_dropped_ == {"label": 2, "stopped": 1, "range": 0}
    with pytest.raises(ValueError, match="backwards"):
        meter.add(1.0, 0.0, 0.0, (0.3,), "sand")


# -- slope ahead ----------------------------------------------------------------------------------

def plane_depth(camera, slope_deg, pitch_deg, roll_deg=0.0):
    """z-depth image of the ground z = tan(slope) x (level frame, body origin on it) for a tilted body."""
    a = math.tan(math.radians(slope_deg))
    R = rotation_rpy(math.radians(roll_deg), math.radians(pitch_deg), 0.0)
    T = camera.T_body_camera
    d = camera.rays_camera().reshape(-1, 3) @ (R @ T[:3, :3]).T
    o = R @ T[:3, 3]
    lam = (a * o[0] - o[2]) / (d[:, 2] - a * d[:, 0])
    lam[~(lam > 0)] = np.nan
    return lam.reshape(camera.height_px, camera.width_px)


CAM = CameraModel(160, 120, 130.0, 130.0, 79.5, 59.5, T_body_camera_from_mount((0.25, 0, 0.9), pitch_down_deg=27.0))


@pytest.mark.parametrize("slope", [0.0, 6.0, 15.0, -8.0])
def test_slope_ahead_of_a_known_plane_with_the_body_on_it(slope):
    # the rover stands on the plane: its pitch equals the slope, and the level frame undoes it
    depth = plane_depth(CAM, slope, pitch_deg=slope)
    depth += np.random.default_rng(1).normal(0, 0.005, depth.shape)
    fit = slope_ahead(depth, CAM, math.radians(slope), 0.0)
    assert fit.slope_deg == pytest.approx(slope, abs=0.3)
    assert fit.cross_slope_deg == pytest.approx(0.0, abs=0.5)


def test_slope_ahead_corrects_the_tilt_and_rejects_outliers():
    # level rover looking at a ramp ahead: tilt the body by 4 deg of roll, corrupt 10 % of ranges
    depth = plane_depth(CAM, 10.0, pitch_deg=0.0, roll_deg=4.0)
    rng = np.random.default_rng(2)
    bad = rng.random(depth.shape) < 0.1
    depth[bad] *= rng.uniform(0.4, 2.0, bad.sum())
    fit = slope_ahead(depth, CAM, 0.0, math.radians(4.0))
    assert fit.slope_deg == pytest.approx(10.0, abs=0.5)
    uncorrected = slope_ahead(depth, CAM, 0.0, 0.0)
    assert abs(uncorrected.cross_slope_deg) > 3.0 > abs(fit.cross_slope_deg)
    assert slope_ahead(np.full(depth.shape, np.nan, np.float32), CAM, 0.0, 0.0) is None


def test_level_points_is_the_attitude_rotation():
    p = np.array([[1.0, 0.0, 0.0]])
    q = level_points(p, math.radians(30.0), 0.0)  # nose up: the body's forward axis points up
    assert q[0, 2] == pytest.approx(0.5) and q[0, 0] == pytest.approx(math.sqrt(3) / 2)


# -- SlipPredictor ----------------------------------------------------------------------------------

def law(terrain, x):
    return {"sand": 0.03 + 0.052 * x, "rock": 0.03 + 0.005 * x + 0.85 / (1 + np.exp(-(x - 17) / 1.5))}[terrain]


SMALL = {"n_basis_grid": (3, 5), "sigma_grid_deg": (3.0, 6.0)}


@pytest.fixture(scope="module")
def predictor():
    rng = np.random.default_rng(3)
    p = SlipPredictor(mae_deg={"sand": 0.75, "rock": 1.15}, curve_params=SMALL)
    for k in range(400):
        terrain = ("sand", "rock")[k % 2]
        x = float(rng.uniform(0, 20 if terrain == "rock" else 12))
        p.update(terrain, x, float(law(terrain, x) + rng.normal(0, 0.03)))
    return p


def test_online_curves_predict_each_terrain_and_its_risk(predictor):
    assert predictor.terrains_ == ["rock", "sand"]
    x = np.array([2.0, 8.0, 11.5])
    pr = predictor.predict("sand", x)
    assert np.allclose(pr.mean, law("sand", x), atol=0.05)
    assert pr.risk.tolist() == ["low", "medium", "high"]
    assert np.all(np.diff(pr.p_high) > 0) and pr.p_high[0] < 0.01 and pr.p_high[2] > 0.5
    assert np.allclose(pr.proba.sum(axis=1), 1.0)
    # the same slope is low risk on rock, whose slip rises only near 17 deg
    assert predictor.predict("rock", np.array([8.0])).risk.tolist() == ["low"]
    th = predictor.thresholds("rock")
    assert th.mae_deg == 1.15 and th.slope_deg[1] < 17.5


def test_terrain_distribution_mixes_curves(predictor):
    x = np.array([8.0, 8.0, 8.0, np.nan])
    P = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.5, 0.0]])
    pr = predictor.predict(P, x, classes=["sand", "rock", "grass"])  # grass has no curve
    sand, rock = predictor.predict("sand", x[:1]), predictor.predict("rock", x[:1])
    assert pr.mean[0] == pytest.approx(sand.mean[0]) and pr.mean[1] == pytest.approx(rock.mean[0])
    assert pr.mean[2] == pytest.approx(0.5 * (sand.mean[0] + rock.mean[0]))
    assert pr.std[2] > max(sand.std[0], rock.std[0])  # the terrain doubt widens the slip doubt
    assert pr.p_high[2] == pytest.approx(0.5 * (sand.p_high[0] + rock.p_high[0]))
    assert pr.risk[3] == "unknown" and np.isnan(pr.mean[3])
    only_grass = predictor.predict(np.array([[0.0, 0.0, 1.0]]), np.array([5.0]), classes=["sand", "rock", "grass"])
    assert only_grass.risk.tolist() == ["unknown"]


def test_state_is_arrays_and_json_and_resumes_exactly(predictor):
    header, arrays = encode_state(predictor.get_state())
    json.dumps(header) if not isinstance(header, str) else json.loads(header)
    back = SlipPredictor.from_state(decode_state(header, arrays))
    x = np.linspace(0, 20, 11)
    for t in ("sand", "rock"):
        a, b = predictor.predict(t, x), back.predict(t, x)
        assert np.array_equal(a.mean, b.mean) and np.array_equal(a.std, b.std) and np.array_equal(a.risk, b.risk)
    with pytest.raises(ValueError, match="slip_predictor"):
        SlipPredictor.from_state({"kind": "x"})
    with pytest.raises(ValueError, match="unknown parameter"):
        SlipPredictor(curve_params={"bogus": 1}).update("sand", 1.0, 0.1)


def test_agent_slip_measures_labels_refits_and_resumes():
    from agent.events import Tilt, WheelEncoders
    from agent.slip import AgentSlip

    speed_m_s = 0.1 * 0.3 * (1 - 0.4)  # the tracked speed: wheel rim speed with 40 % slip

    def run(agent, t0, t1):
        for k in range(int(t0 * 25), int(t1 * 25)):
            t = k / 25.0
            agent.observe(Tilt(t, math.radians(6.0), 0.0), None)
            agent.observe(WheelEncoders(t, (0.3, 0.3)), speed_m_s)

    a = AgentSlip(0.1, threshold=0.9)
    a.set_label(np.array([0.05, 0.95]), ["sand", "rock"])
    run(a, 0, 45)
    a.set_label(np.array([0.5, 0.5]), ["sand", "rock"])  # not confident: no sample
    run(a, 45, 60)
    assert [s.terrain for s in a.samples_] == ["rock"] * 4
    assert all(s.slip == pytest.approx(0.4) and s.slope_deg == pytest.approx(6.0) for s in a.samples_)
    assert a.predictor.curve("rock").n_seen_ == 4
    header, arrays = encode_state(a.get_state())
    b = AgentSlip.from_state(decode_state(header, arrays))
    a.set_label(np.array([0.0, 1.0]), ["sand", "rock"])
    b.set_label(np.array([0.0, 1.0]), ["sand", "rock"])
    run(a, 60, 150)
    run(b, 60, 150)
    assert [(s.t_end_s, s.slip) for s in a.samples_] == [(s.t_end_s, s.slip) for s in b.samples_]
    assert a.predictor.curve("rock").is_fitted
    np.testing.assert_array_equal(a.predictor.predict("rock", [6.0]).mean, b.predictor.predict("rock", [6.0]).mean)


def test_predict_patches_gives_slope_slip_and_risk_per_patch(predictor):
    from agent.slip import AgentSlip

    a = AgentSlip(0.1, threshold=0.9, predictor=predictor)
    depth = plane_depth(CAM, 8.0, pitch_deg=0.0)
    T = np.eye(4)
    pc = CAM.points_camera(depth).reshape(-1, 3)
    pw = pc @ CAM.T_body_camera[:3, :3].T + CAM.T_body_camera[:3, 3]
    ok = np.isfinite(pw).all(axis=1)
    cells_px = np.full(pw.shape[0], -1)
    keys = np.floor(pw[ok, :2] / 0.2).astype(np.int64)
    cells, inv = np.unique(keys, axis=0, return_inverse=True)
    cells_px[np.flatnonzero(ok)] = inv.ravel()
    proba = np.tile([[1.0, 0.0]], (len(cells), 1))
    from agent.perception import patch_centroids_reference

    # the patches' mean world points, as perception computes them (here from every pixel)
    cent = patch_centroids_reference(pw.reshape(depth.shape + (3,)), cells_px.reshape(depth.shape), len(cells))
    out = a.predict_patch_centroids(cells, cent, T, proba, ["sand", "rock"])
    inner = np.isfinite(out.slope_deg)
    assert inner.mean() > 0.5 and np.allclose(out.slope_deg[inner], 8.0, atol=0.5)
    assert set(out.risk_names()[inner]) <= {"medium"}  # sand at 8 deg: between 4.4 and 10.2 deg
    assert np.all(out.risk[~inner] == -1) and np.allclose(out.p_high[inner], out.proba[inner, 2])


def test_the_meter_mean_wheel_rate_is_numpys_mean():
    from agent.slip import _mean_rate

    rng = np.random.default_rng(7)
    for n in (1, 4, 6, 9):
        for _ in range(200):
            w = tuple(float(v) for v in rng.normal(3.0, 2.0, n) * 10.0 ** rng.integers(-4, 4, n))
            assert _mean_rate(w) == float(np.mean(w))
