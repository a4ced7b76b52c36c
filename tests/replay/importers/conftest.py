"""Builders of synthetic ROS bags shared by the importer tests: a 2 s traverse (IMU, joints,
odometry, colour + depth images with CameraInfo, audio) written with rosbags itself, and its
topic map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from replay.importers.rosbag import typestore_for

BASE_NS = 1_700_000_000 * 1_000_000_000
W, H = 32, 24
FX = 40.0
AUDIO_FS = 8000
AUDIO_CHUNK = 400  # 50 ms
DURATION_S = 2.0
JOINTS = ["wheel_fl_joint", "wheel_fr_joint", "wheel_rl_joint", "wheel_rr_joint"]

MAP = {
    "terrain_names": ["sand", "rock", "grass"],
    "colour": "/cam/left/image_rect_color",
    "depth": "/cam/depth/image_rect",
    "camera_info": "/cam/left/camera_info",
    "camera": {"mount": {"xyz_m": [0.3, 0.0, 0.9], "pitch_down_deg": 20}},
    "frames": {"pairing_tolerance_s": 0.02},
    "imu": {"topic": "/imu", "roles": ["tilt", "heading"]},
    "vibration": {"topic": "/audio", "sample_rate_hz": AUDIO_FS, "sample_format": "S16LE", "max_gap_s": 0.1},
    "odometry": "/odom",
    "joint_states": {"topic": "/joint_states", "joints": JOINTS, "signs": [1, -1, 1, -1]},
}


# -- truth of the synthetic traverse ----------------------------------------------------------


def roll_pitch(t):
    return 0.02 + 0.01 * t, -0.05 + 0.03 * t  # (roll, pitch nose up), linear in t


def yaw_rate(t):
    return 0.1 * t - 0.05


def wheel_rates(t):
    return np.array([1.0, 1.1, 1.2, 1.3]) * (0.5 + 0.25 * t)


YAW0 = math.radians(30.0)


def odom_xyz(t):
    """Position in the odometry frame: straight along YAW0 at 3 cm/s from (5, -2, 0.1)."""
    s = 0.03 * t
    return np.array([5.0 + s * math.cos(YAW0), -2.0 + s * math.sin(YAW0), 0.1 + 0.001 * t])


def audio_signal(n0, n):
    k = np.arange(n0, n0 + n)
    return np.round(8000 * np.sin(2 * np.pi * 440 * k / AUDIO_FS)).astype(np.int16)


def colour_image(i):
    rng = np.random.default_rng(i)
    return rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)


def depth_mm(i):
    rng = np.random.default_rng(100 + i)
    d = rng.integers(500, 9000, size=(H, W)).astype(np.uint16)
    d[0, :4] = 0  # no range
    return d


# -- building messages for either typestore -----------------------------------------------


def header_msg(store, t_ns, frame="base_link"):
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    if "seq" in Header.__dataclass_fields__:
        return Header(seq=0, stamp=stamp, frame_id=frame)
    return Header(stamp=stamp, frame_id=frame)


def make_msg(store, msgtype, **fields):
    """Construct a message, accepting lower-case names for ROS 1's D/K/R/P fields."""
    cls = store.types[msgtype]
    names = {n.lower(): n for n in cls.__dataclass_fields__}
    return cls(**{names[k.lower()]: v for k, v in fields.items()})


def quaternion_msg(store, roll, pitch_up, yaw=0.0):
    # ROS pitch about +y (y left) is nose down: negate
    r, p, y = roll, -pitch_up, yaw
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2),
                              math.cos(y / 2), math.sin(y / 2))
    Q = store.types["geometry_msgs/msg/Quaternion"]
    return Q(x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy,
             z=cr * cp * sy - sr * sp * cy, w=cr * cp * cy + sr * sp * sy)


def vector3_msg(store, x=0.0, y=0.0, z=0.0):
    return store.types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def imu_msg(store, t_ns, t, orientation=True):
    roll, pitch = roll_pitch(t)
    oc = np.zeros(9) if orientation else np.array([-1.0] + [0.0] * 8)
    return make_msg(store, "sensor_msgs/msg/Imu", header=header_msg(store, t_ns), orientation=quaternion_msg(store, roll, pitch),
                orientation_covariance=oc, angular_velocity=vector3_msg(store, 0.0, 0.0, yaw_rate(t)),
                angular_velocity_covariance=np.zeros(9), linear_acceleration=vector3_msg(store, 0.1 * t, 0.0, 9.81),
                linear_acceleration_covariance=np.zeros(9))


def joint_msg(store, t_ns, t, with_velocity=True, positions=None):
    omega = wheel_rates(t) * np.array([1, -1, 1, -1])  # right-side joints turn the other way
    order = [2, 0, 3, 1]  # not the manifest order
    pos = np.zeros(4) if positions is None else positions
    return make_msg(store, "sensor_msgs/msg/JointState", header=header_msg(store, t_ns),
                name=["steer"] + [JOINTS[i] for i in order],
                position=np.array([0.0] + [pos[i] for i in order]),
                velocity=np.array([0.0] + [omega[i] for i in order]) if with_velocity else np.zeros(0),
                effort=np.zeros(0))


def odom_msg(store, t_ns, t):
    P = store.types["geometry_msgs/msg/Point"]
    Pose = store.types["geometry_msgs/msg/Pose"]
    x, y, z = odom_xyz(t)
    cov = np.zeros(36)
    cov[[0, 7, 14]] = 0.02**2
    pwc = store.types["geometry_msgs/msg/PoseWithCovariance"](
        pose=Pose(position=P(x=x, y=y, z=z), orientation=quaternion_msg(store, 0.0, 0.0, YAW0)), covariance=cov)
    tw = store.types["geometry_msgs/msg/TwistWithCovariance"](
        twist=store.types["geometry_msgs/msg/Twist"](linear=vector3_msg(store), angular=vector3_msg(store)), covariance=np.zeros(36))
    return make_msg(store, "nav_msgs/msg/Odometry", header=header_msg(store, t_ns, "odom"), child_frame_id="base_link",
                pose=pwc, twist=tw)


def image_msg(store, t_ns, array, encoding):
    a = np.ascontiguousarray(array)
    h, w = a.shape[:2]
    return make_msg(store, "sensor_msgs/msg/Image", header=header_msg(store, t_ns, "cam"), height=h, width=w,
                encoding=encoding, is_bigendian=0, step=a.nbytes // h, data=a.view(np.uint8).reshape(-1))


def camera_info_msg(store, t_ns, tx=0.0):
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    K = np.array([FX, 0, W / 2 - 0.5, 0, FX, H / 2 - 0.5, 0, 0, 1.0])
    P = np.array([FX, 0, W / 2 - 0.5, tx, 0, FX, H / 2 - 0.5, 0, 0, 0, 1, 0.0])
    return make_msg(store, "sensor_msgs/msg/CameraInfo", header=header_msg(store, t_ns, "cam"), height=H, width=W,
                distortion_model="plumb_bob", d=np.zeros(5), k=K, r=np.eye(3).reshape(-1), p=P,
                binning_x=0, binning_y=0, roi=roi)


def audio_msg(store, n0):
    return store.types["audio_common_msgs/msg/AudioData"](data=audio_signal(n0, AUDIO_CHUNK).view(np.uint8).copy())


def traverse_messages(store, *, imu_hz=50, latency_ns=2_000_000):
    """[(topic, msgtype, record_ns, msg)] of a 2 s synthetic traverse, in record-time order."""
    out = []

    def add(topic, msgtype, stamp_ns, msg, latency=latency_ns):
        out.append((topic, msgtype, stamp_ns + latency, msg))

    for k in range(int(DURATION_S * imu_hz) + 1):
        t = k / imu_hz
        add("/imu", "sensor_msgs/msg/Imu", BASE_NS + round(t * 1e9), imu_msg(store, BASE_NS + round(t * 1e9), t))
    for k in range(int(DURATION_S * 25) + 1):
        t = k / 25
        add("/joint_states", "sensor_msgs/msg/JointState", BASE_NS + round(t * 1e9), joint_msg(store, BASE_NS + round(t * 1e9), t))
    for k in range(int(DURATION_S * 10) + 1):
        t = k / 10
        add("/odom", "nav_msgs/msg/Odometry", BASE_NS + round(t * 1e9), odom_msg(store, BASE_NS + round(t * 1e9), t))
    for i in range(5):
        t = 0.1 + 0.4 * i
        s = BASE_NS + round(t * 1e9)
        add("/cam/left/image_rect_color", "sensor_msgs/msg/Image", s, image_msg(store, s, colour_image(i), "rgb8"))
        add("/cam/depth/image_rect", "sensor_msgs/msg/Image", s + 3_000_000, image_msg(store, s + 3_000_000, depth_mm(i), "16UC1"))
        add("/cam/left/camera_info", "sensor_msgs/msg/CameraInfo", s, camera_info_msg(store, s))
    n_chunks = int(DURATION_S * AUDIO_FS / AUDIO_CHUNK)
    for c in range(n_chunks):
        # audio has no header: its record time is its only stamp (no latency: starts at the origin)
        out.append(("/audio", "audio_common_msgs/msg/AudioData", BASE_NS + c * AUDIO_CHUNK * 10**9 // AUDIO_FS,
                    audio_msg(store, c * AUDIO_CHUNK)))
    out.sort(key=lambda m: m[2])
    return out


def write_bag(path: Path, kind: str, messages, store_name=None) -> Path:
    """Write messages with rosbags: kind 'ros1', 'sqlite3' or 'mcap'."""
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        store = typestore_for(store_name or "ros1_noetic")
        writer = Writer(path)
        serialize = store.serialize_ros1
        add = lambda topic, msgtype: writer.add_connection(topic, msgtype, typestore=store)  # noqa: E731
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        store = typestore_for(store_name or "ros2_humble")
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        serialize = store.serialize_cdr
        add = lambda topic, msgtype: writer.add_connection(topic, msgtype, typestore=store)  # noqa: E731
    conns = {}
    with writer:
        for topic, msgtype, t_ns, msg in messages:
            if topic not in conns:
                conns[topic] = add(topic, msgtype)
            writer.write(conns[topic], t_ns, serialize(msg, msgtype))
    return path


def store_for(kind):
    return typestore_for("ros1_noetic" if kind == "ros1" else "ros2_humble")


def bag_path(tmp_path, kind):
    return tmp_path / ("traverse.bag" if kind == "ros1" else f"traverse_{kind}")
