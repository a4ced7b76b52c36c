"""Same seed => byte-identical logs; another seed => different data; logs read back cleanly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from replay.log.reader import TraverseLog


def _files(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_gives_identical_files(tiny_logs):
    a, b, _ = tiny_logs
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys()
    assert {"manifest.json", "vibration.flac", "telemetry.csv", "fixes.csv", "frames.csv", "ground_truth.csv",
            "ground_truth/terrain_map.npz", "frames/000000_colour.png", "frames/000000_depth.png",
            "frames/000000_labels.png"} <= fa.keys()
    different = [k for k in fa if fa[k] != fb[k]]
    assert different == []


def test_different_seed_differs(tiny_logs):
    a, _, c = tiny_logs
    fa, fc = _files(a), _files(c)
    for name in ("vibration.flac", "frames/000000_colour.png", "frames/000000_depth.png", "telemetry.csv",
                 "ground_truth/terrain_map.npz"):
        assert fa[name] != fc[name], name


def test_log_reads_back_with_provenance(tiny_logs):
    a, _, _ = tiny_logs
    log = TraverseLog.open(a)
    prov = log.manifest["provenance"]
    assert prov["seed"] == 7 and prov["simulator_version"]
    params = prov["parameters"]
    assert params["terrains"] == ["sand", "rock"] and params["image_size"] == [96, 72]
    assert params["lighting"]["name"] == "sun"
    assert log.terrain_names == ["sand", "rock", "grass"]
    gt = log.ground_truth()
    assert gt["x_m"][0] == 0.0 and gt["x_m"][-1] >= 1.2
    # every frame has labels, and the label image matches the frame size
    assert all(f.labels for f in log.frames)
    lab = log.labels(log.frames[0].index)
    assert lab.shape == (72, 96)
    frame = log.frame(log.frames[-1].index)
    assert frame.colour_rgb.shape == (72, 96, 3)
    summary = json.loads((a / "manifest.json").read_text())["provenance"]["summary"]
    assert summary["n_frames"] == len(log.frames)
    t0, samples = log.vibration(0.0, 1.0)
    assert samples.shape == (22050, 1) and 0 < float(abs(samples).max()) < 1.0


def test_ground_truth_terrain_is_the_map_under_the_vibration_wheel(tiny_logs):
    a, _, _ = tiny_logs
    log = TraverseLog.open(a)
    gt, tm = log.ground_truth(), log.terrain_map()
    wheel = log.rover.wheel_position(log.rover.vibration_wheel)
    x = gt["x_m"] + wheel[0]
    y = gt["y_m"] + wheel[1]
    res, (x0, y0) = float(tm["resolution_m"]), tm["origin_xy_m"]
    under = tm["class_map"][((y - y0) / res).round().astype(int), ((x - x0) / res).round().astype(int)]
    assert (under == gt["terrain"]).mean() > 0.9
    assert set(gt["terrain"].astype(int)) == {0, 1}  # sand and rock, as asked


def test_curved_stereo_pair_logs_are_reproducible_and_read_back(tiny_pair_logs):
    a, b = tiny_pair_logs
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys() and [k for k in fa if fa[k] != fb[k]] == []
    assert {"frames/000000_left.png", "frames/000000_right.png", "frames/000000_labels.png"} <= fa.keys()
    log = TraverseLog.open(a)
    assert log.is_stereo and log.camera.baseline_m == 0.09
    params = log.manifest["provenance"]["parameters"]
    assert params["stereo"] == "pair" and params["path"]["kind"] == "curved"
    assert params["camera_response"]["mode"] == "auto"
    depth = log.frame(log.frames[-1].index).depth_m  # computed by SGBM from the pair
    assert np.isfinite(depth).mean() > 0.2
