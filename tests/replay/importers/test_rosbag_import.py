"""ROS 1 / ROS 2 bag import: bags written here with rosbags itself, imported, read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from replay.log.reader import TraverseLog
from replay.importers.rosbag import BagImportError, bag_info, import_rosbag, quaternion_to_roll_pitch, typestore_for
from replay.importers.topic_map import parse_topic_map
from tests.replay.importers.conftest import (  # noqa: F401 -- the bag builders
    BASE_NS, W, H, FX, AUDIO_FS, AUDIO_CHUNK, DURATION_S, JOINTS, MAP, roll_pitch, yaw_rate, wheel_rates,
    YAW0, odom_xyz, audio_signal, colour_image, depth_mm, header_msg, make_msg, quaternion_msg, vector3_msg,
    imu_msg, joint_msg, odom_msg, image_msg, camera_info_msg, audio_msg, traverse_messages, write_bag,
    store_for, bag_path,
)


@pytest.fixture(scope="module", params=["ros1", "sqlite3", "mcap"])
def imported(request, tmp_path_factory):
    kind = request.param
    tmp = tmp_path_factory.mktemp(kind)
    bag = write_bag(bag_path(tmp, kind), kind, traverse_messages(store_for(kind)))
    out = tmp / "log"
    summary = import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), out, progress=False)
    return kind, bag, out, summary


# -- round trip: the same sensor events come back --------------------------------------------


def _events(out):
    log = TraverseLog.open(out)
    return log, list(log.events(vibration_chunk_s=0.5))


def test_telemetry_round_trip(imported):
    kind, bag, out, summary = imported
    log, events = _events(out)
    tilts = [e for e in events if isinstance(e, Tilt)]
    heads = [e for e in events if isinstance(e, HeadingRate)]
    wheels = [e for e in events if isinstance(e, WheelEncoders)]
    # telemetry on t = k / 25 over the common span of IMU and joint states (header stamps)
    t_expected = np.arange(51) / 25.0
    for series in (tilts, heads, wheels):
        np.testing.assert_allclose([e.t for e in series], t_expected, atol=1e-6)
    truth = np.array([roll_pitch(t) for t in t_expected])
    np.testing.assert_allclose([e.roll_rad for e in tilts], truth[:, 0], atol=1e-7)
    np.testing.assert_allclose([e.pitch_rad for e in tilts], truth[:, 1], atol=1e-7)
    np.testing.assert_allclose([e.yaw_rate_rad_s for e in heads], yaw_rate(t_expected), atol=1e-7)
    # wheel rates in the rover's wheel order, mirrored right-side joints un-mirrored by the signs
    np.testing.assert_allclose([e.omega_rad_s for e in wheels], [wheel_rates(t) for t in t_expected], atol=1e-7)
    assert summary["telemetry_rows"] == 51


def test_fixes_in_initial_heading_world_frame(imported):
    _, _, out, _ = imported
    _, events = _events(out)
    fixes = [e for e in events if isinstance(e, PositionFix)]
    t = np.arange(21) / 10.0
    np.testing.assert_allclose([f.t for f in fixes], t, atol=1e-6)
    # odometry drove along 30 deg from (5, -2): in the log's world frame that is +x from the origin
    np.testing.assert_allclose([f.x_m for f in fixes], 0.03 * t, atol=1e-7)
    np.testing.assert_allclose([f.y_m for f in fixes], 0.0, atol=1e-7)
    np.testing.assert_allclose([f.z_m for f in fixes], 0.001 * t, atol=1e-7)
    np.testing.assert_allclose([f.sigma_m for f in fixes], 0.02, rtol=1e-6)  # from the covariance


def test_frames_round_trip(imported):
    _, _, out, summary = imported
    log, events = _events(out)
    frames = [e for e in events if isinstance(e, StereoFrame)]
    assert [f.index for f in frames] == list(range(5))
    # header stamp of the colour image, not its record time (2 ms later)
    np.testing.assert_allclose([f.t for f in frames], [0.1 + 0.4 * i for i in range(5)], atol=1e-6)
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(f.colour_rgb, colour_image(i))
        mm = depth_mm(i)
        expected = np.where(mm > 0, mm / 1000.0, np.nan)
        np.testing.assert_allclose(f.depth_m, expected, atol=1e-6)
        assert np.isnan(f.depth_m[0, :4]).all()
    cam = log.camera
    assert (cam.width_px, cam.height_px, cam.fx_px, cam.cx_px) == (W, H, FX, W / 2 - 0.5)
    # optical axis of the mount (pitched 20 deg down) in the body frame
    np.testing.assert_allclose(cam.T_body_camera[:3, 2], [math.cos(math.radians(20)), 0, -math.sin(math.radians(20))], atol=1e-9)
    np.testing.assert_allclose(cam.T_body_camera[:3, 3], [0.3, 0.0, 0.9])
    assert summary["frames"] == 5 and summary["frames_unpaired"] == 0


def test_vibration_round_trip(imported):
    _, _, out, _ = imported
    log, events = _events(out)
    chunks = [e for e in events if isinstance(e, VibrationChunk)]
    assert chunks and chunks[0].t == pytest.approx(0.0, abs=1e-9)
    assert all(c.fs_hz == AUDIO_FS for c in chunks)
    np.testing.assert_allclose([c.t for c in chunks], np.arange(len(chunks)) * 0.5, atol=1e-9)
    samples = np.concatenate([c.samples[:, 0] for c in chunks])
    n = int(DURATION_S * AUDIO_FS)
    assert samples.size == n
    np.testing.assert_allclose(samples, audio_signal(0, n) / 32768.0, atol=2.0**-22)


def test_events_are_time_ordered_and_manifest_records_the_source(imported):
    kind, bag, out, _ = imported
    log, events = _events(out)
    ts = [e.t for e in events]
    assert ts == sorted(ts)
    assert log.terrain_names == ["sand", "rock", "grass"]
    prov = log.manifest["provenance"]
    assert prov["source"] == "rosbag"
    assert prov["bag_storage"] == {"ros1": "rosbag1", "sqlite3": "rosbag2 (sqlite3)", "mcap": "rosbag2 (mcap)"}[kind]
    assert prov["time_origin_unix_ns"] == BASE_NS
    assert prov["topics"]["imu"] == "/imu"


def test_same_bag_gives_identical_logs(imported, tmp_path):
    kind, bag, out, _ = imported
    again = tmp_path / "again"
    import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), again, progress=False)
    for name in ("telemetry.csv", "fixes.csv", "frames.csv", "frames/000003_depth.png"):
        assert (out / name).read_bytes() == (again / name).read_bytes()


def test_bag_listing(imported):
    kind, bag, _, _ = imported
    info = bag_info(bag, scan=True)
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/imu"]["type"] == "sensor_msgs/msg/Imu" and topics["/imu"]["count"] == 101
    assert topics["/imu"]["rate_hz"] == pytest.approx(50.0)
    assert topics["/audio"]["type"] == "audio_common_msgs/msg/AudioData"
    assert topics["/joint_states"]["role"] == "joint_states"
    assert info["message_count"] == sum(t["count"] for t in info["topics"])
    assert info["duration_s"] == pytest.approx(2.002, abs=1e-6)


# -- variants ---------------------------------------------------------------------------------


def _import(tmp_path, messages, kind="sqlite3", **overrides):
    bag = write_bag(bag_path(tmp_path, kind), kind, messages)
    m = {**MAP, **overrides}
    m = {k: v for k, v in m.items() if v is not None}
    out = tmp_path / "log"
    summary = import_rosbag(bag, parse_topic_map(m, "map.yaml"), out, progress=False)
    return out, summary


def test_frame_period_and_pairing_tolerance(tmp_path):
    store = store_for("sqlite3")
    out, summary = _import(tmp_path, traverse_messages(store), frames={"period_s": 0.8})
    log = TraverseLog.open(out)
    np.testing.assert_allclose([r.t_s for r in log.frames], [0.1, 0.9, 1.7], atol=1e-6)
    assert summary["frames_skipped_by_period"] == 2
    assert log.manifest["frame_period_s"] == 0.8
    np.testing.assert_array_equal(log.frame(log.frames[1].index).colour_rgb, colour_image(2))
    # depth is 3 ms after its colour image: a 1 ms tolerance pairs nothing
    out2, summary2 = _import(tmp_path / "b", traverse_messages(store), frames={"pairing_tolerance_s": 0.001})
    assert summary2["frames"] == 0 and summary2["frames_unpaired"] == 5
    assert TraverseLog.open(out2).frames == []


def test_receive_stamps_option(tmp_path):
    out, _ = _import(tmp_path, traverse_messages(store_for("sqlite3")), stamps="receive")
    log = TraverseLog.open(out)
    # record times are 2 ms after the header stamps; the origin is the first record (audio at 0)
    np.testing.assert_allclose([r.t_s for r in log.frames], [0.102 + 0.4 * i for i in range(5)], atol=1e-6)


def test_vibration_from_high_rate_imu(tmp_path):
    store = store_for("mcap")
    fs = 400
    msgs = []
    for k in range(int(1.0 * fs) + 1):
        t = k / fs
        s = BASE_NS + round(t * 1e9)
        m = imu_msg(store, s, t)
        m.linear_acceleration.z = 9.81 + 0.5 * math.sin(2 * math.pi * 37 * t)
        msgs.append(("/imu", "sensor_msgs/msg/Imu", s, m))
    m = {"terrain_names": ["sand"], "imu": {"topic": "/imu", "roles": ["tilt", "heading", "vibration"]},
         "vibration": {"sample_rate_hz": fs, "axes": ["linear_acceleration.z", "linear_acceleration.x"]},
         "telemetry_fill": {"omega_rad_s": 0.0}}
    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", msgs)
    summary = import_rosbag(bag, parse_topic_map(m, "map.yaml"), tmp_path / "log", progress=False)
    log = TraverseLog.open(tmp_path / "log")
    assert log.vibration_channels == ("accel_z", "accel_x")
    t0, x = log.vibration(0.0, 1.0 + 1.0 / fs)
    t = np.arange(x.shape[0]) / fs
    assert x.shape[0] == fs + 1 == summary["vibration_samples"]
    np.testing.assert_allclose(x[:, 0], 9.81 + 0.5 * np.sin(2 * np.pi * 37 * t), atol=1e-4)
    np.testing.assert_allclose(x[:, 1], 0.1 * t, atol=1e-4)
    assert log.manifest["vibration"]["scale"] == 160.0


def test_resampler_handles_jittered_stamps():
    from replay.importers.pairing import Resampler

    rng = np.random.default_rng(0)
    fs = 200.0
    t = np.sort(np.arange(2000) / fs + rng.uniform(-1e-3, 1e-3, 2000))
    r = Resampler(float(t[0]), fs, "/imu", max_gap_s=0.1)
    parts = [p for p in (r.add(ti, [3.0 * ti - 1.0]) for ti in t) if p is not None]
    parts.append(r.finish())
    y = np.concatenate(parts)[:, 0]
    grid = t[0] + np.arange(y.size) / fs
    assert grid[-1] <= t[-1] and grid[-1] + 1 / fs > t[-1]
    np.testing.assert_allclose(y, 3.0 * grid - 1.0, atol=1e-9)  # linear signal: exact


def test_wheel_rates_from_positions(tmp_path):
    store = store_for("ros1")
    msgs = []
    rates = np.array([1.0, 2.0, 3.0, 4.0])
    for k in range(26):
        t = k / 25
        s = BASE_NS + round(t * 1e9)
        msgs.append(("/joint_states", "sensor_msgs/msg/JointState", s,
                     joint_msg(store, s, t, with_velocity=False, positions=rates * t * np.array([1, -1, 1, -1]))))
    msgs += [m for m in traverse_messages(store) if m[0] == "/audio"]
    msgs.sort(key=lambda m: m[2])
    m = {"terrain_names": ["sand"], "joint_states": {**MAP["joint_states"], "source": "auto"},
         "vibration": MAP["vibration"], "telemetry_fill": {"pitch_rad": 0.0, "roll_rad": 0.0, "yaw_rate_rad_s": 0.0}}
    bag = write_bag(bag_path(tmp_path, "ros1"), "ros1", msgs)
    import_rosbag(bag, parse_topic_map(m, "map.yaml"), tmp_path / "log", progress=False)
    wheels = [e for e in TraverseLog.open(tmp_path / "log").events() if isinstance(e, WheelEncoders)]
    assert len(wheels) >= 23
    np.testing.assert_allclose([e.omega_rad_s for e in wheels], np.tile(rates, (len(wheels), 1)), atol=1e-6)


def test_late_audio_stays_aligned_with_telemetry(tmp_path):
    """Audio that starts after the other topics keeps its place on the common clock."""
    store = store_for("sqlite3")
    late_ns = 200_000_000
    msgs = [m for m in traverse_messages(store) if m[0] != "/audio"]
    for c in range(int(1.6 * AUDIO_FS / AUDIO_CHUNK)):
        msgs.append(("/audio", "audio_common_msgs/msg/AudioData",
                     BASE_NS + late_ns + c * AUDIO_CHUNK * 10**9 // AUDIO_FS, audio_msg(store, c * AUDIO_CHUNK)))
    msgs.sort(key=lambda m: m[2])
    out, summary = _import(tmp_path, msgs)
    log = TraverseLog.open(out)
    events = list(log.events())
    first_vib = next(e for e in events if isinstance(e, VibrationChunk))
    # the tilt at the audio's start (absolute 0.2 s) must carry the same log time as the audio
    tilt = next(e for e in events if isinstance(e, Tilt) and abs(e.roll_rad - roll_pitch(0.2)[0]) < 1e-7)
    assert first_vib.t == pytest.approx(tilt.t, abs=1e-6)


def test_stereo_pair_bag_gives_depth_through_the_reader(tmp_path):
    """A bag with rectified left/right images writes a stereo log; the reader computes depth."""
    import cv2

    store = store_for("mcap")
    w, h, fx, baseline, disp = 160, 96, 80.0, 0.2, 16
    rng = np.random.default_rng(5)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + 32, 3)).astype(np.float32), (0, 0), 1.2)
    base = ((base - base.min()) / np.ptp(base) * 255).astype(np.uint8)
    left, right = base[:, :w].copy(), base[:, disp:disp + w].copy()
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)

    def info(s, tx):
        P = np.array([fx, 0, w / 2, tx, 0, fx, h / 2, 0, 0, 0, 1, 0.0])
        return make_msg(store, "sensor_msgs/msg/CameraInfo", header=header_msg(store, s), height=h, width=w,
                    distortion_model="plumb_bob", d=np.zeros(5), k=np.array([fx, 0, w / 2, 0, fx, h / 2, 0, 0, 1.0]),
                    r=np.eye(3).reshape(-1), p=P, binning_x=0, binning_y=0, roi=roi)

    msgs = []
    for i in range(2):
        s = BASE_NS + i * 500_000_000
        msgs += [("/left", "sensor_msgs/msg/Image", s, image_msg(store, s, left, "rgb8")),
                 ("/right", "sensor_msgs/msg/Image", s, image_msg(store, s, right[..., ::-1], "bgr8")),
                 ("/left/info", "sensor_msgs/msg/CameraInfo", s, info(s, 0.0)),
                 ("/right/info", "sensor_msgs/msg/CameraInfo", s, info(s, -fx * baseline))]
    msgs += [m for m in traverse_messages(store) if m[0] == "/audio"]
    msgs.sort(key=lambda m: m[2])
    m = {"terrain_names": ["sand"], "colour": "/left", "right": "/right", "camera_info": "/left/info",
         "right_camera_info": "/right/info", "camera": MAP["camera"], "stereo": {"numDisparities": 32},
         "vibration": MAP["vibration"]}
    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", msgs)
    import_rosbag(bag, parse_topic_map(m, "map.yaml"), tmp_path / "log", progress=False)
    log = TraverseLog.open(tmp_path / "log")
    assert log.camera.baseline_m == pytest.approx(baseline)
    assert log.manifest["stereo"] == {"numDisparities": 32}
    header = (tmp_path / "log" / "frames.csv").read_text().splitlines()[0]
    assert header == "index,t_s,left,right,labels"
    frame = log.frame(1)
    np.testing.assert_array_equal(frame.colour_rgb, left)
    valid = np.isfinite(frame.depth_m[:, 40:])
    assert valid.mean() > 0.8
    assert np.median(frame.depth_m[:, 40:][valid]) == pytest.approx(fx * baseline / disp, rel=0.02)


# -- decoding ---------------------------------------------------------------------------------


def test_decode_image_encodings_and_compressed():
    import cv2

    from replay.importers.rosbag import decode_colour, decode_depth

    store = store_for("sqlite3")
    rgb = colour_image(7)
    assert np.array_equal(decode_colour(image_msg(store, BASE_NS, rgb[..., ::-1], "bgr8"), "/c"), rgb)
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 9, np.uint8)])
    assert np.array_equal(decode_colour(image_msg(store, BASE_NS, rgba, "rgba8"), "/c"), rgb)
    grey = rgb[..., 0].copy()
    assert np.array_equal(decode_colour(image_msg(store, BASE_NS, grey, "mono8"), "/c"), np.dstack([grey] * 3))
    # rows padded to a step wider than the pixels
    padded = np.zeros((H, W * 3 + 8), np.uint8)
    padded[:, : W * 3] = rgb.reshape(H, -1)
    msg = image_msg(store, BASE_NS, padded, "rgb8")
    msg.width = W
    assert np.array_equal(decode_colour(msg, "/c"), rgb)
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    cmsg = make_msg(store, "sensor_msgs/msg/CompressedImage", header=header_msg(store, BASE_NS), format="png", data=png.reshape(-1))
    assert np.array_equal(decode_colour(cmsg, "/c"), rgb)
    # 32FC1 metres, NaN / 0 / negative = no range
    d = np.array([[1.5, np.nan], [0.0, -1.0]], np.float32)
    out = decode_depth(image_msg(store, BASE_NS, d, "32FC1"), "/d")
    assert out[0, 0] == pytest.approx(1.5) and np.isnan(out[0, 1]) and np.isnan(out[1]).all()
    with pytest.raises(BagImportError, match="topic /c: image encoding 'bayer_rggb8' is not supported"):
        decode_colour(image_msg(store, BASE_NS, grey, "bayer_rggb8"), "/c")
    with pytest.raises(BagImportError, match="topic /d: depth images must be 16UC1"):
        decode_depth(image_msg(store, BASE_NS, rgb, "rgb8"), "/d")


def test_quaternion_convention_matches_body_frame():
    from agent.rover import rotation_rpy

    store = store_for("sqlite3")
    roll, pitch, yaw = 0.1, 0.25, -0.7
    q = quaternion_msg(store, roll, pitch, yaw)
    r, p = quaternion_to_roll_pitch(q.x, q.y, q.z, q.w)
    assert (r, p) == pytest.approx((roll, pitch))
    # the quaternion's rotation matrix is rotation_rpy(roll, pitch nose-up, yaw)
    x, y, z, w_ = q.x, q.y, q.z, q.w
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w_), 2 * (x * z + y * w_)],
                  [2 * (x * y + z * w_), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w_)],
                  [2 * (x * z - y * w_), 2 * (y * z + x * w_), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(R, rotation_rpy(roll, pitch, yaw), atol=1e-12)
    # nose up: the body x axis points upward
    assert R[2, 0] > 0


# -- errors: clear, naming the topic, no partial log ---------------------------------------------


def _no_log_left(out: Path):
    assert not out.exists()
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    assert leftovers == []


def _truncate(bag: Path, kind: str, keep: float):
    target = bag if kind == "ros1" else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    data = target.read_bytes()
    target.write_bytes(data[: int(len(data) * keep)])


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
@pytest.mark.parametrize("keep", [0.5, 0.97])
def test_truncated_bag_clear_error_and_no_partial_log(tmp_path, kind, keep):
    bag = write_bag(bag_path(tmp_path, kind), kind, traverse_messages(store_for(kind)))
    _truncate(bag, kind, keep)
    out = tmp_path / "log"
    with pytest.raises(ValueError, match="corrupt or truncated"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), out, progress=False)
    _no_log_left(out)


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_corrupt_bag_clear_error_and_no_partial_log(tmp_path, kind):
    bag = write_bag(bag_path(tmp_path, kind), kind, traverse_messages(store_for(kind)))
    target = bag if kind == "ros1" else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    data = bytearray(target.read_bytes())
    rng = np.random.default_rng(1)
    lo = len(data) // 3
    data[lo: lo + 4096] = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    target.write_bytes(bytes(data))
    out = tmp_path / "log"
    with pytest.raises(ValueError) as err:
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), out, progress=False)
    assert str(bag) in str(err.value) or "topic /" in str(err.value)
    _no_log_left(out)


def test_failed_import_leaves_existing_log_untouched(tmp_path):
    good, _ = _import(tmp_path, traverse_messages(store_for("sqlite3")))
    before = (good / "telemetry.csv").read_bytes()
    msgs = traverse_messages(store_for("ros1"))
    i = next(k for k, m in enumerate(msgs) if m[0] == "/imu" and m[2] > BASE_NS + 1_500_000_000)
    topic, msgtype, t_ns, msg = msgs[i]
    msg.header.stamp.sec -= 1  # out of order
    bag = write_bag(tmp_path / "bad.bag", "ros1", msgs)
    with pytest.raises(BagImportError, match="topic /imu: message .* out of order"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), good, overwrite=True, progress=False)
    assert (good / "telemetry.csv").read_bytes() == before
    with pytest.raises(FileExistsError):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), good, progress=False)


def test_unknown_or_wrong_type_names_the_topic(tmp_path):
    from rosbags.typesys import get_types_from_msg

    store = store_for("sqlite3")
    store.register(get_types_from_msg("float64 rate\n", "my_msgs/msg/WheelTick"))
    tick = store.types["my_msgs/msg/WheelTick"](rate=1.0)
    msgs = traverse_messages(store_for("sqlite3")) + [("/ticks", "my_msgs/msg/WheelTick", BASE_NS + 5, tick)]
    msgs.sort(key=lambda m: m[2])
    from rosbags.rosbag2 import Writer

    bag = tmp_path / "bag"
    with Writer(bag, version=9) as wr:
        conns = {}
        for topic, msgtype, t_ns, msg in msgs:
            if topic not in conns:
                conns[topic] = wr.add_connection(topic, msgtype, typestore=store)
            wr.write(conns[topic], t_ns, store.serialize_cdr(msg, msgtype))
    bad = {**MAP, "joint_states": {**MAP["joint_states"], "topic": "/ticks"}}
    with pytest.raises(BagImportError, match="topic /ticks: message type my_msgs/msg/WheelTick cannot be used as joint_states"):
        import_rosbag(bag, parse_topic_map(bad, "map.yaml"), tmp_path / "log", progress=False)
    bad = {**MAP, "colour": "/odom"}
    with pytest.raises(BagImportError, match="topic /odom: message type nav_msgs/msg/Odometry cannot be used as colour"):
        import_rosbag(bag, parse_topic_map(bad, "map.yaml"), tmp_path / "log", progress=False)
    bad = {**MAP, "imu": "/imu_typo"}
    with pytest.raises(BagImportError, match="topic /imu_typo is not in"):
        import_rosbag(bag, parse_topic_map(bad, "map.yaml"), tmp_path / "log", progress=False)
    _no_log_left(tmp_path / "log")


def test_missing_calibration_names_the_topic(tmp_path):
    msgs = [m for m in traverse_messages(store_for("mcap")) if m[0] != "/cam/left/camera_info"]
    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", msgs)
    with pytest.raises(BagImportError, match="topic /cam/left/camera_info is not in"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    # the topic exists but holds no message
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = store_for("mcap")
    bag2 = tmp_path / "bag2"
    with Writer(bag2, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        conns = {"/cam/left/camera_info": wr.add_connection("/cam/left/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store)}
        for topic, msgtype, t_ns, msg in msgs:
            if topic not in conns:
                conns[topic] = wr.add_connection(topic, msgtype, typestore=store)
            wr.write(conns[topic], t_ns, store.serialize_cdr(msg, msgtype))
    with pytest.raises(BagImportError, match="topic /cam/left/camera_info: missing calibration"):
        import_rosbag(bag2, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    _no_log_left(tmp_path / "log")


def test_imu_without_orientation_and_audio_gaps_are_errors(tmp_path):
    store = store_for("sqlite3")
    msgs = [m if m[0] != "/imu" else (m[0], m[1], m[2], imu_msg(store, m[2] - 2_000_000, (m[2] - BASE_NS - 2e6) / 1e9, orientation=False))
            for m in traverse_messages(store)]
    bag = write_bag(bag_path(tmp_path, "sqlite3"), "sqlite3", msgs)
    with pytest.raises(BagImportError, match="topic /imu: no orientation"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    # drop 4 audio chunks (0.2 s) in the middle
    msgs = traverse_messages(store)
    audio = [k for k, m in enumerate(msgs) if m[0] == "/audio"]
    for k in sorted(audio[10:14], reverse=True):
        del msgs[k]
    bag = write_bag(tmp_path / "gap_bag", "sqlite3", msgs)
    with pytest.raises(BagImportError, match="topic /audio: the chunk at t = 0.700 s .* dropped chunks"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    _no_log_left(tmp_path / "log")


def test_missing_bag_is_a_clear_error(tmp_path):
    with pytest.raises(BagImportError, match="no such bag"):
        import_rosbag(tmp_path / "nope.bag", parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)


# -- command line -------------------------------------------------------------------------------


def test_cli_list_and_import(tmp_path, capsys):
    import yaml

    from replay.cli import main

    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", traverse_messages(store_for("mcap")))
    assert main(["import", "rosbag", str(bag), "--list", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {t["topic"] for t in info["topics"]} >= {"/imu", "/audio", "/odom"}
    assert main(["import", "rosbag", str(bag), "--list"]) == 0
    text = capsys.readouterr().out
    assert "/joint_states" in text and "sensor_msgs/msg/JointState" in text
    map_path = tmp_path / "map.yaml"
    map_path.write_text(yaml.safe_dump(MAP))
    out = tmp_path / "log"
    assert main(["import", "rosbag", str(bag), "--topics", str(map_path), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 5 and TraverseLog.open(out).frames
    # a second run refuses to overwrite; errors are one line, exit status 1
    assert main(["import", "rosbag", str(bag), "--topics", str(map_path), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("tortoise: error:") and "already exists" in err and err.count("\n") == 1
    map_path.write_text(yaml.safe_dump({**MAP, "imu": {"topic": "/imu", "roles": ["tilt", "yaw"]}}))
    assert main(["import", "rosbag", str(bag), "--topics", str(map_path), "--out", str(tmp_path / "x")]) == 1
    assert "imu.roles" in capsys.readouterr().err


@pytest.mark.slow
def test_import_streams_instead_of_loading_the_bag(tmp_path):
    """Peak memory does not grow with the number of images in the bag."""
    import tracemalloc

    store = store_for("sqlite3")
    w, h = 320, 240
    rng = np.random.default_rng(0)
    col = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    dep = rng.integers(500, 9000, (h, w)).astype(np.uint16)
    base = [m for m in traverse_messages(store) if m[0] in ("/audio", "/imu", "/joint_states", "/odom")]

    def peak_for(n_frames, sub):
        msgs = list(base)
        for i in range(n_frames):
            s = BASE_NS + i * (2_000_000_000 // n_frames)
            info = camera_info_msg(store, s)
            info.width, info.height = w, h
            msgs += [("/cam/left/image_rect_color", "sensor_msgs/msg/Image", s, image_msg(store, s, col, "rgb8")),
                     ("/cam/depth/image_rect", "sensor_msgs/msg/Image", s, image_msg(store, s, dep, "16UC1")),
                     ("/cam/left/camera_info", "sensor_msgs/msg/CameraInfo", s, info)]
        msgs.sort(key=lambda m: m[2])
        (tmp_path / sub).mkdir()
        bag = write_bag(tmp_path / sub / "bag", "sqlite3", msgs)
        del msgs
        tracemalloc.start()
        try:
            summary = import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / sub / "log", progress=False)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert summary["frames"] == n_frames
        return peak

    short, long_ = peak_for(10, "short"), peak_for(40, "long")
    image_bytes_long = 40 * (col.nbytes + dep.nbytes)
    assert long_ < 0.5 * image_bytes_long
    assert long_ < 1.2 * short + 1_000_000


def test_topics_on_different_clocks_are_refused(tmp_path):
    store = store_for("sqlite3")
    msgs = traverse_messages(store)
    for topic, _, _, msg in msgs:
        if topic == "/odom":  # header stamps in simulated time, starting near zero
            msg.header.stamp.sec -= 1_699_999_000
    bag = write_bag(bag_path(tmp_path, "sqlite3"), "sqlite3", msgs)
    with pytest.raises(BagImportError, match="different clocks.*stamps: receive"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    # record times are one clock: the same bag imports with stamps: receive
    import_rosbag(bag, parse_topic_map({**MAP, "stamps": "receive"}, "map.yaml"), tmp_path / "log", progress=False)
    assert len(TraverseLog.open(tmp_path / "log").frames) == 5


@pytest.mark.parametrize("compression", ["BZ2", "LZ4"])
def test_ros1_compressed_bag_stamped_audio_pose_and_compressed_images(tmp_path, compression):
    """bz2- / lz4-compressed ROS 1 bag; AudioDataStamped (header time); PoseStamped; JPEG colour and
    compressedDepth PNG depth."""
    import cv2
    from rosbags.rosbag1 import Writer

    store = store_for("ros1")
    msgs = []
    for topic, msgtype, t_ns, msg in traverse_messages(store):
        if topic == "/audio":
            stamped = store.types["audio_common_msgs/msg/AudioDataStamped"](
                header=header_msg(store, t_ns), audio=msg)
            msgs.append(("/audio", "audio_common_msgs/msg/AudioDataStamped", t_ns + 7_000_000, stamped))
        elif topic == "/odom":
            ps = store.types["geometry_msgs/msg/PoseStamped"](header=msg.header, pose=msg.pose.pose)
            msgs.append(("/pose", "geometry_msgs/msg/PoseStamped", t_ns, ps))
        elif topic == "/cam/left/image_rect_color":
            ok, jpg = cv2.imencode(".jpg", np.full((H, W, 3), (30, 120, 200), np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 95])
            msgs.append((topic, "sensor_msgs/msg/CompressedImage", t_ns, make_msg(
                store, "sensor_msgs/msg/CompressedImage", header=msg.header, format="bgr8; jpeg compressed bgr8",
                data=jpg.reshape(-1))))
        elif topic == "/cam/depth/image_rect":
            mm = np.full((H, W), 1234, np.uint16)
            ok, png = cv2.imencode(".png", mm)
            data = np.concatenate([np.zeros(12, np.uint8), png.reshape(-1)])
            msgs.append((topic, "sensor_msgs/msg/CompressedImage", t_ns, make_msg(
                store, "sensor_msgs/msg/CompressedImage", header=msg.header, format="16UC1; compressedDepth png",
                data=data)))
        else:
            msgs.append((topic, msgtype, t_ns, msg))
    msgs.sort(key=lambda m: m[2])
    bag = tmp_path / "c.bag"
    writer = Writer(bag)
    writer.set_compression(Writer.CompressionFormat[compression])
    conns = {}
    with writer:
        for topic, msgtype, t_ns, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_ros1(msg, msgtype))
    m = {**{k: v for k, v in MAP.items() if k != "odometry"}, "pose": {"topic": "/pose", "sigma_m": 0.07}}
    import_rosbag(bag, parse_topic_map(m, "map.yaml"), tmp_path / "log", progress=False)
    log = TraverseLog.open(tmp_path / "log")
    events = list(log.events())
    # AudioDataStamped uses its header stamp (0), not its record time (7 ms later)
    first_vib = next(e for e in events if isinstance(e, VibrationChunk))
    assert first_vib.t == pytest.approx(0.0, abs=1e-9)
    fixes = [e for e in events if isinstance(e, PositionFix)]
    assert len(fixes) == 21 and all(f.sigma_m == pytest.approx(0.07) for f in fixes)
    np.testing.assert_allclose([f.x_m for f in fixes], 0.03 * np.arange(21) / 10, atol=1e-7)
    frame = log.frame(0)
    assert np.abs(frame.colour_rgb.astype(int) - (200, 120, 30)).max() <= 3  # JPEG, BGR on the wire
    np.testing.assert_allclose(frame.depth_m, 1.234, atol=1e-6)


def test_manifest_records_the_import_summary(imported):
    _, _, out, summary = imported
    prov = TraverseLog.open(out).manifest["provenance"]
    assert prov["import_summary"]["frames"] == summary["frames"] == 5
    assert prov["import_summary"]["messages"]["/imu"] == 101


def test_time_window_cuts_the_bag(tmp_path):
    from replay.cli import main

    bag = write_bag(bag_path(tmp_path, "sqlite3"), "sqlite3", traverse_messages(store_for("sqlite3")))
    tmap = parse_topic_map(MAP, "map.yaml")
    summary = import_rosbag(bag, tmap, tmp_path / "log", progress=False, start_s=0.45, end_s=1.5)
    log = TraverseLog.open(tmp_path / "log")
    origin = log.manifest["provenance"]["time_origin_unix_ns"]
    assert origin == BASE_NS + 450_000_000  # first audio chunk recorded in the window
    # frames at absolute 0.5, 0.9, 1.3 s (their depth partner recorded in the window too)
    np.testing.assert_allclose([origin * 1e-9 - BASE_NS * 1e-9 + r.t_s for r in log.frames], [0.5, 0.9, 1.3], atol=1e-6)
    tilts = [e for e in log.events() if isinstance(e, Tilt)]
    t_abs = np.array([e.t for e in tilts]) + 0.45
    np.testing.assert_allclose([e.roll_rad for e in tilts], [roll_pitch(t)[0] for t in t_abs], atol=1e-7)
    assert summary["frames"] == 3
    with pytest.raises(BagImportError, match="end_s .* must be after start_s"):
        import_rosbag(bag, tmap, tmp_path / "log2", progress=False, start_s=1.0, end_s=0.5)
    assert main(["import", "rosbag", str(bag), "--topics", str(_write_map(tmp_path)), "--out", str(tmp_path / "log3"),
                 "--start", "1.0"]) == 0
    assert len(TraverseLog.open(tmp_path / "log3").frames) == 2


def _write_map(tmp_path):
    import yaml

    p = tmp_path / "map.yaml"
    p.write_text(yaml.safe_dump(MAP))
    return p


def test_split_ros1_recording_imports_as_one(tmp_path):
    msgs = traverse_messages(store_for("ros1"))
    whole = write_bag(tmp_path / "whole.bag", "ros1", msgs)
    import_rosbag(whole, parse_topic_map(MAP, "map.yaml"), tmp_path / "whole_log", progress=False)
    cut = BASE_NS + 1_000_000_000
    part1 = write_bag(tmp_path / "run_0.bag", "ros1", [m for m in msgs if m[2] < cut])
    part2 = write_bag(tmp_path / "run_1.bag", "ros1", [m for m in msgs if m[2] >= cut])
    import_rosbag([part1, part2], parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    for name in ("telemetry.csv", "fixes.csv", "frames.csv", "frames/000004_colour.png", "vibration.flac"):
        assert (tmp_path / "log" / name).read_bytes() == (tmp_path / "whole_log" / name).read_bytes()
    (tmp_path / "x_mcap").mkdir()
    with pytest.raises(BagImportError, match="several bags can only be ROS 1"):
        import_rosbag([part1, tmp_path / "x_mcap"], parse_topic_map(MAP, "map.yaml"), tmp_path / "l2", progress=False)


def test_pairing_picks_the_nearest_partner_and_holds_little():
    from replay.importers.pairing import FramePairing

    ms = 1_000_000
    p = FramePairing(tolerance_ns=17 * ms, max_pending=8)
    out = []
    # partner at 30 Hz, colour at 2 Hz, interleaved in record order
    colour_t = [500 * ms * k + 7 * ms for k in range(6)]
    events = [("p", 33 * ms * k) for k in range(100)] + [("c", t) for t in colour_t]
    for kind, t in sorted(events, key=lambda e: e[1] + (2 * ms if e[0] == "c" else 0)):
        out += p.add_colour(t, f"c{t}") if kind == "c" else p.add_partner(t, f"p{t}")
        assert len(p.partner) <= 9 and len(p.colour) <= 8
    out += p.finish()
    assert [o[0] for o in out] == colour_t
    for tc, _, partner in out:
        tp = int(partner[1:])
        assert abs(tp - tc) == min(abs(33 * ms * k - tc) for k in range(100))
    assert p.unpaired == 0


def test_imu_mounted_rotated(tmp_path):
    """An IMU mounted yawed 90 deg and upside down: R_body_imu recovers body tilt and yaw rate."""
    from scipy.spatial.transform import Rotation

    from agent.rover import rotation_rpy

    store = store_for("mcap")
    R_bi = Rotation.from_euler("ZX", [90, 180], degrees=True).as_matrix()
    msgs = []
    for m in traverse_messages(store):
        if m[0] == "/imu":
            t = (m[2] - 2_000_000 - BASE_NS) / 1e9
            roll, pitch = roll_pitch(t)
            R_wi = rotation_rpy(roll, pitch, 0.4) @ R_bi
            x, y, z, w_ = Rotation.from_matrix(R_wi).as_quat()
            m[3].orientation.x, m[3].orientation.y, m[3].orientation.z, m[3].orientation.w = x, y, z, w_
            w_imu = R_bi.T @ np.array([0.0, 0.0, yaw_rate(t)])
            m[3].angular_velocity.x, m[3].angular_velocity.y, m[3].angular_velocity.z = w_imu
        msgs.append(m)
    imu = {"topic": "/imu", "roles": ["tilt", "heading"], "R_body_imu": R_bi.tolist()}
    out, _ = _import(tmp_path, msgs, kind="mcap", imu=imu)
    events = list(TraverseLog.open(out).events())
    tilts = [e for e in events if isinstance(e, Tilt)]
    heads = [e for e in events if isinstance(e, HeadingRate)]
    t = np.array([e.t for e in tilts])
    truth = np.array([roll_pitch(ti) for ti in t])
    np.testing.assert_allclose([e.roll_rad for e in tilts], truth[:, 0], atol=1e-6)
    np.testing.assert_allclose([e.pitch_rad for e in tilts], truth[:, 1], atol=1e-6)
    np.testing.assert_allclose([e.yaw_rate_rad_s for e in heads], yaw_rate(t), atol=1e-6)
    with pytest.raises(ValueError, match="key 'imu.R_body_imu' must be a 3x3 rotation"):
        parse_topic_map({**MAP, "imu": {**imu, "R_body_imu": np.eye(3)[:2].tolist()}})


def _audio_info(store, rate=AUDIO_FS, fmt="S16LE", coding="wave", channels=1):
    return store.types["audio_common_msgs/msg/AudioInfo"](channels=channels, sample_rate=rate, sample_format=fmt,
                                                          bitrate=0, coding_format=coding)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_audio_format_from_audio_info_topic(tmp_path, kind):
    store = store_for(kind)
    msgs = traverse_messages(store) + [("/audio_info", "audio_common_msgs/msg/AudioInfo", BASE_NS + 1, _audio_info(store))]
    msgs.sort(key=lambda m: m[2])
    vib = {"topic": "/audio", "info_topic": "/audio_info"}
    out, summary = _import(tmp_path, msgs, kind=kind, vibration=vib)
    log = TraverseLog.open(out)
    assert log.vibration_fs_hz == AUDIO_FS and summary["vibration_s"] == pytest.approx(DURATION_S)
    # the map and the AudioInfo topic disagree: an error naming both
    (tmp_path / "b").mkdir()
    with pytest.raises(BagImportError, match="'vibration.sample_rate_hz' is 16000.0 but topic /audio_info says 8000.0"):
        _import(tmp_path / "b", msgs, kind=kind, vibration={**vib, "sample_rate_hz": 16000})
    mp3 = [m if m[0] != "/audio_info" else (m[0], m[1], m[2], _audio_info(store, coding="mp3")) for m in msgs]
    (tmp_path / "c").mkdir()
    with pytest.raises(BagImportError, match="topic /audio_info: audio coding 'mp3' is not supported"):
        _import(tmp_path / "c", mp3, kind=kind, vibration=vib)


def test_multichannel_float_audio(tmp_path):
    store = store_for("sqlite3")
    msgs = [m for m in traverse_messages(store) if m[0] != "/audio"]
    rng = np.random.default_rng(3)
    truth = rng.uniform(-0.9, 0.9, size=(int(DURATION_S * AUDIO_FS), 2)).astype("<f4")
    for c in range(truth.shape[0] // AUDIO_CHUNK):
        chunk = truth[c * AUDIO_CHUNK:(c + 1) * AUDIO_CHUNK]
        msgs.append(("/audio", "audio_common_msgs/msg/AudioData", BASE_NS + c * AUDIO_CHUNK * 10**9 // AUDIO_FS,
                     store.types["audio_common_msgs/msg/AudioData"](data=chunk.reshape(-1).view(np.uint8).copy())))
    msgs.sort(key=lambda m: m[2])
    vib = {"topic": "/audio", "sample_rate_hz": AUDIO_FS, "channels": 2, "sample_format": "F32LE",
           "channel_names": ["mic_wheel", "mic_body"]}
    out, _ = _import(tmp_path, msgs, vibration=vib)
    log = TraverseLog.open(out)
    assert log.vibration_channels == ("mic_wheel", "mic_body")
    _, x = log.vibration(0.0, DURATION_S)
    np.testing.assert_allclose(x, truth, atol=2.0**-22)
    (tmp_path / "b").mkdir()
    with pytest.raises(BagImportError, match="not a whole number of 3-channel F32LE frames"):
        _import(tmp_path / "b", msgs, vibration={**vib, "channels": 3, "channel_names": ["a", "b", "c"]})


def _tf(store, parent, child, xyz, quat_xyzw, t_ns=BASE_NS):
    TS = store.types["geometry_msgs/msg/TransformStamped"]
    Tr = store.types["geometry_msgs/msg/Transform"]
    Q = store.types["geometry_msgs/msg/Quaternion"]
    x, y, z, w_ = quat_xyzw
    return TS(header=header_msg(store, t_ns, parent), child_frame_id=child,
              transform=Tr(translation=vector3_msg(store, *xyz), rotation=Q(x=x, y=y, z=z, w=w_)))


@pytest.mark.parametrize("kind", ["ros1", "sqlite3"])
def test_camera_pose_from_tf_static(tmp_path, kind):
    """base_footprint -> base_link -> camera_link (pitched 20 deg down) -> optical frame 'cam'."""
    from scipy.spatial.transform import Rotation

    store = store_for(kind)
    # ROS: positive pitch about +y (left) is nose down
    down = Rotation.from_euler("y", 20, degrees=True).as_quat()
    optical = Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_quat()  # REP 103 camera_link -> optical
    tfs = [_tf(store, "base_footprint", "base_link", (0, 0, 0.1), (0, 0, 0, 1)),
           _tf(store, "base_link", "camera_link", (0.3, 0, 0.8), down)]
    TFM = store.types["tf2_msgs/msg/TFMessage"]
    msgs = traverse_messages(store) + [
        ("/tf_static", "tf2_msgs/msg/TFMessage", BASE_NS - 10, TFM(transforms=tfs)),
        ("/tf_static", "tf2_msgs/msg/TFMessage", BASE_NS - 5, TFM(transforms=[_tf(store, "camera_link", "cam", (0, 0, 0), optical)])),
    ]
    msgs.sort(key=lambda m: m[2])
    camera = {"tf": {"body_frame": "base_footprint"}}
    out, _ = _import(tmp_path, msgs, kind=kind, camera=camera)
    T = TraverseLog.open(out).camera.T_body_camera
    expected = parse_topic_map(MAP).camera["T_body_camera"]  # mount xyz (0.3, 0, 0.9), 20 deg down
    np.testing.assert_allclose(T, expected, atol=1e-9)
    (tmp_path / "b").mkdir()
    with pytest.raises(BagImportError, match="topic /tf_static: missing calibration: no chain .* 'odom' and camera frame 'cam'"):
        _import(tmp_path / "b", msgs, kind=kind, camera={"tf": {"body_frame": "odom"}})


@pytest.mark.parametrize("mode, plugin", [("FILE", "SQLITE3"), ("MESSAGE", "MCAP")])
def test_zstd_compressed_ros2_bags(tmp_path, mode, plugin):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    store = store_for("sqlite3")
    writer = Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin[plugin])
    writer.set_compression(CompressionMode[mode], CompressionFormat.ZSTD)
    conns = {}
    with writer:
        for topic, msgtype, t_ns, msg in traverse_messages(store):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_cdr(msg, msgtype))
    import_rosbag(tmp_path / "bag", parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    frames = [e for e in TraverseLog.open(tmp_path / "log").events() if isinstance(e, StereoFrame)]
    assert len(frames) == 5
    np.testing.assert_array_equal(frames[2].colour_rgb, colour_image(2))


def test_uncalibrated_camera_info_is_missing_calibration(tmp_path):
    store = store_for("ros1")
    msgs = []
    for m in traverse_messages(store):
        if m[0] == "/cam/left/camera_info":
            info = m[3]
            info.K[:] = 0.0
            info.P[:] = 0.0
        msgs.append(m)
    bag = write_bag(tmp_path / "u.bag", "ros1", msgs)
    with pytest.raises(BagImportError, match="topic /cam/left/camera_info: CameraInfo has neither .*missing calibration"):
        import_rosbag(bag, parse_topic_map(MAP, "map.yaml"), tmp_path / "log", progress=False)
    # a right camera whose P carries no baseline
    stereo = {k: v for k, v in MAP.items() if k != "depth"}
    stereo.update({"right": "/cam/depth/image_rect", "right_camera_info": "/cam/left/camera_info"})
    good = write_bag(tmp_path / "g.bag", "ros1", traverse_messages(store))
    with pytest.raises(BagImportError, match="topic /cam/left/camera_info: missing calibration: the right CameraInfo's P"):
        import_rosbag(good, parse_topic_map(stereo, "map.yaml"), tmp_path / "log", progress=False)
    _no_log_left(tmp_path / "log")


def test_hole_in_telemetry_is_reported(tmp_path):
    msgs = [m for m in traverse_messages(store_for("mcap"))
            if not (m[0] == "/joint_states" and BASE_NS + 0.6e9 < m[2] < BASE_NS + 1.4e9)]
    _, summary = _import(tmp_path, msgs, kind="mcap")
    assert any(w.startswith("topic /joint_states: 1 hole(s) in wheels") for w in summary["warnings"])


def test_vision_only_bag_imports_without_vibration(tmp_path):
    store = store_for("sqlite3")
    msgs = [m for m in traverse_messages(store) if m[0] != "/audio"]
    out, _ = _import(tmp_path, msgs, vibration=None)
    log = TraverseLog.open(out)
    assert log.n_vibration_samples == 0
    events = list(log.events())
    assert not any(isinstance(e, VibrationChunk) for e in events)
    assert sum(isinstance(e, Tilt) for e in events) > 0 and len(log.frames) == 5
