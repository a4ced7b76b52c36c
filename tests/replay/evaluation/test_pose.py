"""Pose error figures on a tiny simulated log, and the ``tortoise pose`` command."""

import json

import numpy as np
import pytest

from agent.pose import PoseConfig
from replay.cli import main
from replay.evaluation.pose import (
    TrackedPath, absolute_errors, evaluate_log, mislabel_fractions, pose_events, relative_errors, track,
)
from replay.log.reader import TraverseLog
from replay.sim import simulate_traverse


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = simulate_traverse(tmp_path_factory.mktemp("pose") / "log", length_m=1.6, terrains=["sand", "rock"], seed=4,
                             image_size=(32, 24), frame_period_s=60.0, vibration_fs_hz=1000.0)
    return TraverseLog.open(path)


def _truth_as_path(truth) -> TrackedPath:
    z = np.zeros_like(truth["t_s"])
    return TrackedPath(truth["t_s"], truth["x_m"], truth["y_m"], truth["z_m"], truth["roll_rad"], truth["pitch_rad"],
                       truth["yaw_rad"], truth["speed_m_s"], truth["slip"], z, z, z)


def test_the_truth_itself_has_no_error(log):
    truth = log.ground_truth()
    perfect = _truth_as_path(truth)
    assert np.all(absolute_errors(perfect, truth)["position_m"] == 0)
    rel = relative_errors(perfect, truth, (1.0, 2.0))
    assert rel[1.0]["position_m"].size > 10 and np.max(rel[1.0]["position_m"]) < 1e-9
    m = mislabel_fractions(perfect, truth, log.terrain_map(), log.rover, len(log.terrain_names), lookback_m=(1.0,))
    assert m["n_windows"] > 40 and m["absolute"] == 0 and m["different_patch"] == 0
    assert m["lookback_m"][1.0]["mislabelled"] == 0


def test_a_shifted_path_mislabels_across_the_terrain_boundary(log):
    truth = log.ground_truth()
    shifted = _truth_as_path(truth)
    shifted.x_m = shifted.x_m + 0.6  # 60 cm ahead: every window near the sand/rock boundary goes wrong
    m = mislabel_fractions(shifted, truth, log.terrain_map(), log.rover, len(log.terrain_names), lookback_m=(1.0,))
    assert m["different_patch"] == 1.0 and 0 < m["absolute"] < 1
    assert m["lookback_m"][1.0]["mislabelled"] == 0  # the same offset at the observing frame cancels
    assert np.max(relative_errors(shifted, truth, (1.0,))[1.0]["position_m"]) < 1e-9


def test_fixes_beat_dead_reckoning_on_a_simulated_log(log):
    r = evaluate_log(log, distances_m=(1.0,))
    fused, dead = r["fused"], r["dead_reckoning"]
    assert np.median(fused["absolute"]["position_m"]) < 0.08
    assert np.median(fused["absolute"]["position_m"]) < np.median(dead["absolute"]["position_m"])
    assert np.median(fused["relative"][1.0]["position_m"]) < 0.1
    # tracked at every telemetry time, deterministic
    events = pose_events(log)
    a, b = track(events, log.rover), track(events, log.rover, PoseConfig())
    assert a.t_s.size == log.ground_truth()["t_s"].size
    assert np.array_equal(a.x_m, b.x_m) and np.array_equal(a.slip, b.slip)


def test_pose_events_are_the_logs_pose_events_without_decoding_the_rest(log, monkeypatch):
    from replay.evaluation.pose import POSE_EVENT_TYPES

    everything = [(type(e).__name__, e.t) for e in log.events() if isinstance(e, POSE_EVENT_TYPES)]

    def no_decoding(*args, **kwargs):
        raise AssertionError("pose_events decoded a stereo frame")

    monkeypatch.setattr(log, "frame", no_decoding)
    assert [(type(e).__name__, e.t) for e in pose_events(log)] == everything


def test_pooled_report_weights_each_log_by_its_windows():
    def result(n_windows, wrong, position_m):
        errors = {"position_m": np.array(position_m), "heading_rad": np.zeros(len(position_m))}
        mode = {"relative": {1.0: errors}, "absolute": {**errors, "z_m": errors["heading_rad"],
                                                        "speed_m_s": errors["heading_rad"], "slip": errors["heading_rad"]},
                "mislabel": {"n_windows": n_windows, "different_patch": wrong, "absolute": wrong,
                             "lookback_m": {2.0: {"n_windows": n_windows, "mislabelled": wrong}}}}
        return {"fused": mode, "dead_reckoning": mode}

    from replay.evaluation.pose import pooled_report

    r = pooled_report([result(10, 0.0, [0.1, 0.2]), result(30, 1.0, [0.3])], (1.0,), (2.0,))["fused"]
    assert r["mislabel"]["n_windows"] == 40 and r["mislabel"]["absolute"] == pytest.approx(0.75)
    assert r["mislabel"]["lookback_m"]["2"] == {"n_windows": 40, "mislabelled": pytest.approx(0.75)}
    assert r["relative"]["1"]["position_m"]["n"] == 3 and r["relative"]["1"]["position_m"]["median"] == pytest.approx(0.2)


def test_pose_command_json_and_plot(log, tmp_path, capsys):
    png = tmp_path / "pose.png"
    assert main(["pose", str(log.path), "--distances", "0.5,1", "--lookback", "1", "--timing-repeats", "1", "--json",
                 "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["fused"]["relative"]) == {"0.5", "1"}
    assert out["fused"]["relative"]["1"]["position_m"]["median"] < 0.1
    assert out["dead_reckoning"]["mislabel"]["n_windows"] > 40
    assert out["timing"]["n_events"] > 1000 and out["config"]["use_position_fixes"] is True
    assert png.stat().st_size > 1000
    assert main(["pose", str(tmp_path / "missing")]) == 1
    assert "tortoise: error:" in capsys.readouterr().err
