"""Topic map parsing and validation (replay.importers.topic_map)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from replay.importers.topic_map import TopicMapError, load_topic_map, parse_topic_map

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "topic_map.yaml"

BASE = {
    "terrain_names": ["sand", "rock", "grass"],
    "colour": "/cam/left/image_rect_color",
    "depth": "/cam/depth",
    "camera_info": "/cam/left/camera_info",
    "camera": {"mount": {"xyz_m": [0.3, 0.0, 0.9], "pitch_down_deg": 20}},
    "imu": {"topic": "/imu", "roles": ["tilt", "heading"]},
    "vibration": {"topic": "/audio", "sample_rate_hz": 44100},
    "odometry": "/odom",
    "joint_states": {"topic": "/joint_states", "joints": ["fl", "fr", "rl", "rr"]},
}


def test_example_map_is_valid_and_complete():
    m = load_topic_map(EXAMPLE)
    roles = m.topics()
    assert {"colour", "depth", "camera_info", "imu", "vibration", "odometry", "joint_states"} <= set(roles)
    assert m.terrain_names and len(m.joint_states.joints) == len(m.rover.wheel_names)
    assert m.vibration.sample_rate_hz > 0


def test_short_and_long_entries_are_equivalent():
    a = parse_topic_map(BASE)
    b = parse_topic_map({**BASE, "colour": {"topic": "/cam/left/image_rect_color"}, "odometry": {"topic": "/odom"}})
    assert a.topics() == b.topics()
    assert a.imu.roles == ("tilt", "heading") and a.fixes.kind == "odometry"
    assert a.stamps == "header" and a.telemetry_hz == 25.0 and a.pairing_tolerance_s == 0.02


def test_camera_mount_and_matrix():
    m = parse_topic_map(BASE)
    T = m.camera["T_body_camera"]
    # looking forward and 20 deg down; camera x (right) is body -y
    np.testing.assert_allclose(T[:3, 2], [np.cos(np.radians(20)), 0, -np.sin(np.radians(20))], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)
    m2 = parse_topic_map({**BASE, "camera": {"T_body_camera": T.tolist()}})
    np.testing.assert_allclose(m2.camera["T_body_camera"], T)
    with pytest.raises(TopicMapError, match="'camera.T_body_camera' must hold a rotation"):
        parse_topic_map({**BASE, "camera": {"T_body_camera": (2 * np.eye(4)).tolist()}})


def test_camera_pose_from_tf_is_a_topic():
    m = parse_topic_map({**BASE, "camera": {"tf": {"body_frame": "/base_footprint"}}})
    assert m.camera["tf"] == {"topic": "/tf_static", "body_frame": "base_footprint", "camera_frame": None}
    assert m.topics()["camera_tf"] == "/tf_static"


def test_rover_overrides_and_wheel_count():
    m = parse_topic_map({**BASE, "rover": {"wheel_radius_m": 0.15}})
    assert m.rover.wheel_radius_m == 0.15 and len(m.rover.wheel_names) == 4
    with pytest.raises(TopicMapError, match="'joint_states.joints' lists 3 joints but the rover has 4 wheels"):
        parse_topic_map({**BASE, "joint_states": {"topic": "/js", "joints": ["a", "b", "c"]}})
    six = {"wheel_names": list("abcdef"), "wheel_positions_m": [[0, 0, 0]] * 6, "vibration_wheel": "b"}
    m6 = parse_topic_map({**BASE, "rover": six, "joint_states": {"topic": "/js", "joints": list("ABCDEF")}})
    assert m6.rover.wheel_names == tuple("abcdef")


@pytest.mark.parametrize(
    "change, message",
    [
        ({"terrain_names": None}, "key 'terrain_names' is required"),
        ({"terrain_names": ["sand", "sand"]}, "key 'terrain_names'"),
        ({"colur": "/x"}, "key 'colur' is not known"),
        ({"imu": {"topic": "/imu", "roles": ["tilt", "yaw"]}}, "key 'imu.roles' must be a non-empty list"),
        ({"imu": {"roles": ["tilt"]}}, "key 'imu.topic' is required"),
        ({"imu": 5}, "key 'imu' must be a topic name"),
        ({"vibration": {"topic": "/audio"}}, "key 'vibration.sample_rate_hz' is required"),
        ({"vibration": {"topic": "/audio", "sample_rate_hz": -1}}, "key 'vibration.sample_rate_hz' must be positive"),
        ({"vibration": {"topic": "/audio", "sample_rate_hz": 44100, "sample_format": "MP3"}}, "key 'vibration.sample_format' must be one of"),
        ({"vibration": {"topic": "/imu", "sample_rate_hz": 400, "axes": ["accel.z"]}}, "key 'vibration.axes'"),
        ({"right": "/cam/right"}, "'depth' and 'right' are alternatives"),
        ({"depth": None}, "key 'colour' needs key 'depth'"),
        ({"camera_info": None}, "key 'camera_info' is required with 'colour'"),
        ({"camera": {}}, "'camera.T_body_camera' .* is required"),
        ({"camera": {"mount": {"xyz_m": [0, 0]}}}, "key 'camera.mount.xyz_m'"),
        ({"pose": "/pose"}, "'odometry' and 'pose' are alternatives"),
        ({"joint_states": {"topic": "/js", "joints": ["a", "b", "c", "d"], "signs": [1, 1]}}, "key 'joint_states.signs'"),
        ({"joint_states": None}, "missing: wheel rates"),
        ({"stamps": "bag"}, "key 'stamps' must be 'header'"),
        ({"typestore": "ros3"}, "key 'typestore' must be one of"),
        ({"frames": {"period_s": 0}}, "key 'frames.period_s' must be positive"),
        ({"fixes": {"frame": "map"}}, "key 'fixes.frame'"),
        ({"stereo": {"numDisparities": 64}}, "key 'stereo' .* needs key 'right'"),
        ({"format": "other/2"}, "key 'format'"),
        ({"camera": {"mount": {"xyz_m": [0, 0, 1]}, "tf": {"body_frame": "base_link"}}}, "camera.mount, camera.tf are alternatives"),
        ({"camera": {"tf": {"topic": "/tf_static"}}}, "key 'camera.tf' must be a mapping with body_frame"),
    ],
)
def test_errors_name_the_key(change, message):
    d = {**BASE, **change}
    d = {k: v for k, v in d.items() if v is not None}
    with pytest.raises(TopicMapError, match=message) as err:
        parse_topic_map(d, source="my_map.yaml")
    assert str(err.value).startswith("my_map.yaml: ")


def test_stereo_needs_a_baseline_and_valid_parameters():
    stereo = {**BASE, "right": "/cam/right"}
    del stereo["depth"]
    with pytest.raises(TopicMapError, match="stereo baseline"):
        parse_topic_map(stereo)
    ok = parse_topic_map({**stereo, "right_camera_info": "/cam/right/camera_info", "stereo": {"blockSize": 7}})
    assert ok.stereo == {"blockSize": 7} and ok.topics()["right"] == "/cam/right"
    with pytest.raises(TopicMapError, match="key 'stereo'.*numDisparities"):
        parse_topic_map({**stereo, "camera": {**stereo["camera"], "baseline_m": 0.1}, "stereo": {"numDisparities": 50}})


def test_telemetry_fill_makes_partial_telemetry_explicit():
    d = {k: v for k, v in BASE.items() if k != "joint_states"}
    m = parse_topic_map({**d, "telemetry_fill": {"omega_rad_s": 0.0}})
    assert m.telemetry_fill == {"omega_rad_s": 0.0}
    with pytest.raises(TopicMapError, match="key 'telemetry_fill.speed' is not known"):
        parse_topic_map({**d, "telemetry_fill": {"speed": 0.0}})


def test_imu_vibration_role_reuses_the_imu_topic():
    m = parse_topic_map({**BASE, "imu": {"topic": "/imu", "roles": ["tilt", "heading", "vibration"]},
                         "vibration": {"sample_rate_hz": 400, "axes": ["linear_acceleration.z"]}})
    assert m.vibration.topic == "/imu"
    with pytest.raises(TopicMapError, match="has 'vibration': give key 'vibration'"):
        parse_topic_map({**{k: v for k, v in BASE.items() if k != "vibration"},
                         "imu": {"topic": "/imu", "roles": ["tilt", "heading", "vibration"]}})


def test_file_errors(tmp_path):
    with pytest.raises(TopicMapError, match="no such topic map file"):
        load_topic_map(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("colour: [unclosed\n")
    with pytest.raises(TopicMapError, match=r"bad.yaml: line \d+: not valid YAML"):
        load_topic_map(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- /imu\n")
    with pytest.raises(TopicMapError, match="must hold a YAML mapping"):
        load_topic_map(lst)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(BASE))
    assert load_topic_map(good).source == str(good)
