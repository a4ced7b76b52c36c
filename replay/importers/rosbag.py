"""Import ROS 1 and ROS 2 bags into the traverse log format, without a ROS installation.

Bags are read with ``rosbags.highlevel.AnyReader``: ROS 1 ``.bag`` files and ROS 2 bags in
sqlite3 or MCAP storage (a bag folder with ``metadata.yaml``, or a bare ``.db3`` / ``.mcap``
file). A topic map (:mod:`replay.importers.topic_map`) says which topic is which sensor. The import is
one streaming pass over the mapped topics: images are decoded and written as they arrive (a
long bag is never held in memory) and audio is appended to the FLAC file chunk by chunk;
telemetry and position fixes (a few numbers per message) are collected and written at the end.
Everything goes through :class:`replay.log.writer.LogWriter`, so a bag that turns out to be
corrupt or truncated half-way leaves no partial log behind.

Conventions (``docs/rosbag.md`` has the full list):

* Time: each message's ``header.stamp`` (or the bag's record time with ``stamps: receive``,
  and always for ``audio_common_msgs/AudioData``, which has no header); the origin t = 0 is the
  first mapped message. Within a topic, stamps must not go backwards.
* Tilt from ``sensor_msgs/Imu`` orientation (REP 103 body frame x forward, y left, z up, or
  rotated by the map's ``imu.R_body_imu``): roll as in ROS, pitch positive nose up (the
  opposite sign of the ROS pitch about +y); heading rate = body ``angular_velocity.z``.
* Telemetry (tilt, heading rate, wheel rates) is resampled onto one clock at ``telemetry_hz``
  (linear interpolation, no extrapolation), because ``telemetry.csv`` holds them row by row.
* Frames: every colour image is paired with the depth (or right) image nearest in time, within
  ``frames.pairing_tolerance_s``; colour images with no partner are skipped and counted.
* Position fixes from ``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``, expressed in the
  world frame of the log (x along the first heading, origin at the first fix) unless
  ``fixes.frame: as_recorded``.
* Calibration: intrinsics from ``sensor_msgs/CameraInfo`` (P, else K), the stereo baseline from
  the right camera's P, the camera's pose on the body from the map or from ``/tf_static``; the
  audio format from the map or an ``audio_common_msgs/AudioInfo`` topic.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from agent.rover import CameraModel
from replay.importers.topic_map import AUDIO_SAMPLE_FORMATS, TopicMap
from replay.log.writer import check_destination

__all__ = [
    "BagImportError",
    "AUDIO_MSG_DEFINITIONS",
    "typestore_for",
    "bag_info",
    "import_rosbag",
    "decode_colour",
    "decode_depth",
    "quaternion_to_roll_pitch",
]


class BagImportError(ValueError):
    """A bag cannot be imported: unreadable, or its content does not fit the topic map."""


AUDIO_MSG_DEFINITIONS = {
    "audio_common_msgs/msg/AudioData": "uint8[] data\n",
    "audio_common_msgs/msg/AudioDataStamped": "std_msgs/Header header\naudio_common_msgs/AudioData audio\n",
    "audio_common_msgs/msg/AudioInfo": (
        "uint8 channels\nuint32 sample_rate\nstring sample_format\nuint32 bitrate\nstring coding_format\n"
    ),
}
"""Message definitions of ``audio_common_msgs`` (not in the rosbags typestores), registered so
that bags without embedded definitions can still be read."""

_TF_DEFINITIONS = {  # missing from the ROS 1 typestore
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms\n",
}

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
ACCEPTED_TYPES = {
    "colour": IMAGE_TYPES,
    "depth": IMAGE_TYPES,
    "right": IMAGE_TYPES,
    "camera_info": ("sensor_msgs/msg/CameraInfo",),
    "right_camera_info": ("sensor_msgs/msg/CameraInfo",),
    "imu": ("sensor_msgs/msg/Imu",),
    "vibration": ("audio_common_msgs/msg/AudioData", "audio_common_msgs/msg/AudioDataStamped", "sensor_msgs/msg/Imu"),
    "odometry": ("nav_msgs/msg/Odometry",),
    "pose": ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped"),
    "joint_states": ("sensor_msgs/msg/JointState",),
    "vibration_info": ("audio_common_msgs/msg/AudioInfo",),
    "camera_tf": ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"),
}

_NOT_STREAMED = ("camera_info", "right_camera_info", "vibration_info", "camera_tf")  # read once, up front
"""Message types accepted for each role of the topic map."""

ROLE_HINTS = {
    "sensor_msgs/msg/Image": "colour / depth / right",
    "sensor_msgs/msg/CompressedImage": "colour / depth / right",
    "sensor_msgs/msg/CameraInfo": "camera_info / right_camera_info",
    "sensor_msgs/msg/Imu": "imu / vibration",
    "audio_common_msgs/msg/AudioData": "vibration",
    "audio_common_msgs/msg/AudioDataStamped": "vibration",
    "nav_msgs/msg/Odometry": "odometry",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose",
    "sensor_msgs/msg/JointState": "joint_states",
}

MAX_DEPTH_M = 65.535  # 16-bit millimetres in the log
IMU_VIBRATION_SCALE = 160.0  # default full scale of IMU vibration channels (m/s^2 or rad/s)


# -- opening bags ---------------------------------------------------------------------------


def typestore_for(name: str = "ros2_humble"):
    """A rosbags typestore (e.g. ``ros2_humble``, ``ros1_noetic``) with ``audio_common_msgs`` added."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores[name.upper()])
    types = {}
    for msgtype, text in AUDIO_MSG_DEFINITIONS.items():
        types.update(get_types_from_msg(text, msgtype))
    for msgtype, text in _TF_DEFINITIONS.items():
        if msgtype not in store.fielddefs:
            types.update(get_types_from_msg(text, msgtype))
    store.register(types)
    return store


def _bag_paths(bag) -> list[Path]:
    """One bag, or several ROS 1 .bag files (a recording split with ``rosbag record --split``)."""
    paths = [Path(b) for b in bag] if isinstance(bag, (list, tuple)) else [Path(bag)]
    if not paths:
        raise BagImportError("no bag given")
    for p in paths:
        if not p.exists():
            raise BagImportError(f"{p}: no such bag (a ROS 1 .bag file, or a ROS 2 bag folder / .db3 / .mcap file)")
    if len(paths) > 1 and any(p.suffix != ".bag" for p in paths):
        raise BagImportError(
            f"{', '.join(map(str, paths))}: several bags can only be ROS 1 .bag files (one recording split in parts); "
            "a ROS 2 bag is one folder"
        )
    return paths


def _storage_name(bag: Path) -> str:
    if bag.suffix == ".bag":
        return "rosbag1"
    if bag.is_dir():
        files = {p.suffix for p in bag.iterdir()}
        return "rosbag2 (mcap)" if ".mcap" in files else "rosbag2 (sqlite3)"
    return "rosbag2 (mcap)" if bag.suffix == ".mcap" else "rosbag2 (sqlite3)"


def _unreadable(bag, exc: BaseException, topic: str | None = None) -> BagImportError:
    where = f" (while reading topic {topic})" if topic else ""
    return BagImportError(
        f"{bag}: cannot read the bag{where}: {exc.__class__.__name__}: {exc} -- is it corrupt or truncated?"
    )


class _Bag:
    """An open AnyReader with the extra types registered and errors turned into BagImportError."""

    def __init__(self, bag, typestore_name: str = "ros2_humble"):
        from rosbags.highlevel import AnyReader

        self.paths = _bag_paths(bag)
        self.label = ", ".join(str(p) for p in self.paths)
        self._store = typestore_for(typestore_name)
        try:
            self.reader = AnyReader(self.paths, default_typestore=self._store)
            self.reader.open()
        except BagImportError:
            raise
        except Exception as exc:  # rosbags raises many kinds on a damaged file
            raise _unreadable(self.label, exc) from None
        # types the bag did not define (e.g. a ROS 2 bag recorded before definitions were stored)
        have = self.reader.typestore.fielddefs
        missing = {k: v for k, v in self._store.fielddefs.items() if k not in have}
        if missing:
            try:
                self.reader.typestore.register(missing)
            except Exception:  # conflicting partial definitions: leave the bag's own
                pass

    def close(self):
        try:
            self.reader.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def topics(self) -> dict:
        return self.reader.topics

    def records(self, connections=(), start_ns: int | None = None, stop_ns: int | None = None):
        """Yield (connection, record_time_ns, raw bytes); reading errors name the bag."""
        it = iter(self.reader.messages(connections=connections, start=start_ns, stop=stop_ns))
        while True:
            try:
                record = next(it)
            except StopIteration:
                return
            except Exception as exc:
                raise _unreadable(self.label, exc) from None
            yield record

    def messages(self, connections, start_ns: int | None = None, stop_ns: int | None = None):
        """Yield (connection, record_time_ns, message); reading errors name the bag and topic."""
        for conn, t_ns, raw in self.records(connections, start_ns, stop_ns):
            try:
                msg = self.reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise _unreadable(self.label, exc, conn.topic) from None
            yield conn, t_ns, msg


def bag_info(bag, scan: bool = False, typestore: str = "ros2_humble") -> dict:
    """Topics, types, counts and time span of a bag (the starting point for a topic map).

    With ``scan`` every message's record time is read, for each topic's exact first/last time
    and mean rate; otherwise only the first message of each topic is read.
    """
    with _Bag(bag, typestore) as b:
        r = b.reader
        start_ns, end_ns = (r.start_time, r.end_time) if r.message_count else (0, 0)
        topics = []
        spans: dict[str, list] = {}
        if scan and r.message_count:
            from tqdm import tqdm

            with tqdm(total=r.message_count, disable=None, file=sys.stderr, unit="msg", desc="scan") as bar:
                for conn, t_ns, _ in b.records():
                    bar.update(1)
                    s = spans.setdefault(conn.topic, [t_ns, t_ns, 0])
                    s[0], s[1], s[2] = min(s[0], t_ns), max(s[1], t_ns), s[2] + 1
        for name, info in sorted(b.topics.items()):
            entry = {"topic": name, "type": info.msgtype, "count": int(info.msgcount),
                     "role": ROLE_HINTS.get(info.msgtype or "", "")}
            if scan:
                s = spans.get(name)
                if s:
                    entry["first_s"] = (s[0] - start_ns) * 1e-9
                    entry["last_s"] = (s[1] - start_ns) * 1e-9
                    span = (s[1] - s[0]) * 1e-9
                    entry["rate_hz"] = (s[2] - 1) / span if span > 0 and s[2] > 1 else None
            elif info.msgcount:
                try:
                    first = next(iter(r.messages(connections=info.connections)))
                except Exception as exc:
                    raise _unreadable(b.label, exc, name) from None
                entry["first_s"] = (first[1] - start_ns) * 1e-9
            topics.append(entry)
        return {
            "bag": b.label,
            "storage": _storage_name(b.paths[0]),
            "start_unix_s": start_ns * 1e-9,
            "end_unix_s": end_ns * 1e-9,
            "duration_s": (end_ns - start_ns) * 1e-9,
            "message_count": int(r.message_count),
            "topics": topics,
        }


# -- message decoding -----------------------------------------------------------------------


def quaternion_to_roll_pitch(x, y, z, w) -> tuple[float, float]:
    """(roll_rad, pitch_rad) of a REP-103 orientation, pitch positive nose up (ROS pitch negated)."""
    return _roll_pitch_from_matrix(_quaternion_matrix(x, y, z, w))


def _quaternion_matrix(x, y, z, w) -> np.ndarray:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _roll_pitch_from_matrix(R: np.ndarray) -> tuple[float, float]:
    """(roll, pitch nose up) of R_world_body = Rz(yaw) Ry(-pitch) Rx(roll)."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, R[2, 0])))  # R[2, 0] = sin(pitch nose up)
    return roll, pitch


def _yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


_RAW_ENCODINGS = {
    # encoding: (dtype, channels)
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "mono8": ("u1", 1), "8uc1": ("u1", 1), "8uc3": ("u1", 3), "8uc4": ("u1", 4),
    "mono16": ("u2", 1), "16uc1": ("u2", 1), "32fc1": ("f4", 1),
}


def _raw_image(msg, topic: str) -> tuple[np.ndarray, str]:
    enc = str(msg.encoding).lower()
    if enc not in _RAW_ENCODINGS:
        raise BagImportError(
            f"topic {topic}: image encoding {msg.encoding!r} is not supported; expected one of {sorted(_RAW_ENCODINGS)}"
        )
    kind, ch = _RAW_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = w * ch * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < row_bytes or data.size < step * h:
        raise BagImportError(
            f"topic {topic}: image data of {data.size} bytes does not hold {h} rows of step {step} "
            f"({w} x {ch} x {dtype.itemsize}-byte pixels)"
        )
    rows = data[: step * h].reshape(h, step)[:, :row_bytes]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w, ch).astype(dtype.newbyteorder("="))
    return img, enc


def _compressed(msg, topic: str, depth: bool) -> np.ndarray:
    fmt = str(msg.format).lower()
    data = np.asarray(msg.data, dtype=np.uint8)
    if "compresseddepth" in fmt:
        if not depth:
            raise BagImportError(f"topic {topic}: compressedDepth images can only be mapped as depth")
        if "32fc1" in fmt:
            raise BagImportError(f"topic {topic}: 32FC1 compressedDepth (quantised inverse depth) is not supported; record 16UC1")
        data = data[12:]  # compressed_depth_image_transport's ConfigHeader
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BagImportError(f"topic {topic}: could not decode a CompressedImage of format {msg.format!r}")
    return img


def decode_colour(msg, topic: str) -> np.ndarray:
    """An Image or CompressedImage message as (H, W, 3) uint8 RGB."""
    if hasattr(msg, "encoding"):
        img, enc = _raw_image(msg, topic)
        if img.dtype != np.uint8:
            raise BagImportError(f"topic {topic}: colour images must be 8-bit; got encoding {msg.encoding!r}")
        if img.shape[2] == 1:
            return np.repeat(img, 3, axis=2)
        if enc.startswith("bgr") or enc in ("8uc3", "8uc4"):
            img = img[..., 2::-1] if img.shape[2] == 4 else img[..., ::-1]
        return np.ascontiguousarray(img[..., :3])
    img = _compressed(msg, topic, depth=False)
    if img.dtype != np.uint8:
        raise BagImportError(f"topic {topic}: colour images must be 8-bit; got {img.dtype} from format {msg.format!r}")
    if img.ndim == 2:
        return np.repeat(img[..., None], 3, axis=2)
    code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return cv2.cvtColor(img, code)


def decode_depth(msg, topic: str, scale_m: float | None = None) -> np.ndarray:
    """A depth Image (16UC1 mm or 32FC1 m) or 16-bit CompressedImage as float32 metres, NaN = none."""
    if hasattr(msg, "encoding"):
        img, enc = _raw_image(msg, topic)
        img = img[..., 0]
        if enc in ("16uc1", "mono16"):
            depth = img.astype(np.float32) * np.float32(scale_m or 0.001)
        elif enc == "32fc1":
            depth = img.astype(np.float32) * np.float32(scale_m or 1.0)
        else:
            raise BagImportError(f"topic {topic}: depth images must be 16UC1 (mm) or 32FC1 (m); got encoding {msg.encoding!r}")
    else:
        img = _compressed(msg, topic, depth=True)
        if img.dtype != np.uint16 or img.ndim != 2:
            raise BagImportError(f"topic {topic}: compressed depth must decode to 16-bit single channel; got {img.dtype} {img.shape}")
        depth = img.astype(np.float32) * np.float32(scale_m or 0.001)
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def _header_stamp_ns(msg):
    h = getattr(msg, "header", None)
    if h is None:
        return None
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def _camera_from_info(msg, topic: str) -> dict:
    """Rectified intrinsics from CameraInfo: the projection matrix P, or K when P is unset."""
    P = np.asarray(getattr(msg, "p", getattr(msg, "P", None)), dtype=float).reshape(-1)
    K = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), dtype=float).reshape(-1)
    D = np.asarray(getattr(msg, "d", getattr(msg, "D", [])), dtype=float).reshape(-1)
    if P.size == 12 and P[0] > 0 and P[5] > 0:
        fx, fy, cx, cy, tx = P[0], P[5], P[2], P[6], P[3]
    elif K.size == 9 and K[0] > 0 and K[4] > 0:
        fx, fy, cx, cy, tx = K[0], K[4], K[2], K[5], 0.0
    else:
        raise BagImportError(f"topic {topic}: CameraInfo has neither a projection matrix P nor a camera matrix K (missing calibration)")
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise BagImportError(f"topic {topic}: CameraInfo has no image size (width x height = {msg.width} x {msg.height})")
    return {"width_px": int(msg.width), "height_px": int(msg.height), "fx_px": float(fx), "fy_px": float(fy),
            "cx_px": float(cx), "cy_px": float(cy), "tx": float(tx), "distortion": D.tolist()}


# -- streaming helpers ----------------------------------------------------------------------


class _Pairing:
    """Pairs each colour image with the nearest partner image in time, streaming.

    Both streams arrive in stamp order; a colour image is decided once a partner at or after its
    stamp has been seen (or the stream ends). Only undecided messages are held.
    """

    def __init__(self, tolerance_ns: int, max_pending: int = 64):
        self.tol = tolerance_ns
        self.max_pending = max_pending
        self.colour: deque = deque()
        self.partner: deque = deque()
        self.unpaired = 0

    def add_colour(self, t_ns, msg):
        self.colour.append((t_ns, msg))
        return self._resolve(False)

    def add_partner(self, t_ns, msg):
        self.partner.append((t_ns, msg))
        if len(self.partner) > self.max_pending and not self.colour:
            # a dense partner stream between sparse colour images: a future colour image is at
            # or after the last one seen, so only the newest partners can still be nearest to it
            self.partner.popleft()
        return self._resolve(False)

    def finish(self):
        return self._resolve(True)

    def _resolve(self, final: bool):
        out = []
        while self.colour:
            tc, cmsg = self.colour[0]
            latest = self.partner[-1][0] if self.partner else None
            if not final and (latest is None or latest < tc) and len(self.colour) <= self.max_pending:
                break
            self.colour.popleft()
            # drop partners that a later one beats for this and every later colour image
            while len(self.partner) >= 2 and abs(self.partner[1][0] - tc) <= abs(self.partner[0][0] - tc):
                self.partner.popleft()
            if self.partner and abs(self.partner[0][0] - tc) <= self.tol:
                out.append((tc, cmsg, self.partner[0][1]))
            else:
                self.unpaired += 1
        return out


class _Resampler:
    """Streams irregularly stamped samples onto a uniform grid t0 + k / fs (linear interpolation)."""

    def __init__(self, t0_s: float, fs_hz: float, topic: str, max_gap_s: float):
        self.t0, self.fs, self.topic, self.max_gap = t0_s, fs_hz, topic, max_gap_s
        self.t: list = []
        self.v: list = []
        self.k = 0  # next grid index

    def add(self, t_s: float, values) -> np.ndarray | None:
        if self.t and t_s - self.t[-1] > self.max_gap:
            raise BagImportError(
                f"topic {self.topic}: {t_s - self.t[-1]:.3f} s without samples before t = {t_s:.3f} s "
                f"(more than vibration.max_gap_s = {self.max_gap} s): dropped messages?"
            )
        self.t.append(t_s)
        self.v.append(values)
        return self._flush() if len(self.t) >= 512 else None

    def _flush(self) -> np.ndarray | None:
        if len(self.t) < 2:
            return None
        t = np.asarray(self.t)
        v = np.asarray(self.v, dtype=float)
        k_last = int(math.floor((t[-1] - self.t0) * self.fs + 1e-9))
        if k_last < self.k:
            return None
        grid = self.t0 + np.arange(self.k, k_last + 1) / self.fs
        out = np.column_stack([np.interp(grid, t, v[:, j]) for j in range(v.shape[1])])
        self.k = k_last + 1
        keep = max(0, int(np.searchsorted(t, self.t0 + self.k / self.fs)) - 1)
        self.t, self.v = self.t[keep:], self.v[keep:]
        return out

    def finish(self) -> np.ndarray | None:
        return self._flush()


@dataclass
class _Series:
    """Collected (t_s, values) of one telemetry source."""

    t: list = field(default_factory=list)
    v: list = field(default_factory=list)

    def arrays(self):
        return np.asarray(self.t, dtype=float), np.asarray(self.v, dtype=float)


# -- the import -----------------------------------------------------------------------------


def _check_topics(bag: _Bag, tmap: TopicMap) -> dict:
    """{role: connections}; errors name the topic when it is absent, empty or of a wrong type."""
    available = bag.topics
    roles = {}
    for role, topic in tmap.topics().items():
        if topic not in available:
            names = ", ".join(sorted(available)) or "none"
            raise BagImportError(f"{tmap.source}: key '{role}': topic {topic} is not in {bag.label} (its topics: {names})")
        info = available[topic]
        accepted = ACCEPTED_TYPES[role]
        if info.msgtype not in accepted:
            raise BagImportError(
                f"topic {topic}: message type {info.msgtype} cannot be used as {role}; expected {' or '.join(accepted)}"
            )
        if info.msgcount == 0:
            what = "missing calibration: " if role.endswith("camera_info") else ""
            raise BagImportError(f"topic {topic}: {what}no messages in {bag.label} (mapped as {role})")
        if info.msgtype not in bag.reader.typestore.fielddefs:
            raise BagImportError(
                f"topic {topic}: unknown message type {info.msgtype} (no definition in the bag or typestore {tmap.typestore})"
            )
        roles[role] = info.connections
    return roles


def _stamp_ns(msg, record_ns: int, tmap: TopicMap, topic: str) -> int:
    if tmap.stamps == "receive":
        return record_ns
    s = _header_stamp_ns(msg)
    if s is None:  # AudioData has no header
        return record_ns
    if s == 0:
        raise BagImportError(
            f"topic {topic}: header.stamp is zero (unset by the publisher); use 'stamps: receive' in the topic map"
        )
    return s


def import_rosbag(bag, tmap: TopicMap, out_dir, *, overwrite: bool = False, progress: bool | None = None,
                  start_s: float | None = None, end_s: float | None = None) -> dict:
    """Import ``bag`` into a traverse log at ``out_dir`` following ``tmap``; return a summary.

    ``start_s`` / ``end_s`` keep only messages recorded in that window, in seconds after the
    bag's first record time (to cut set-up time off a traverse); t = 0 of the log is then the
    first mapped message in the window.

    Raises :class:`BagImportError` (a ``ValueError``) naming the topic for unreadable bags,
    unknown or wrong message types, missing calibration and messages out of order. On any error
    no log is written (and an existing ``out_dir`` is left untouched). ``progress``: None shows
    a progress bar on a terminal, False never.
    """
    out_dir = Path(out_dir)
    check_destination(out_dir, overwrite)
    with _Bag(bag, tmap.typestore) as b:
        window = _window_ns(b, start_s, end_s)
        return _Importer(b, tmap, window).run(out_dir, overwrite=overwrite, progress=progress)


def _window_ns(bag: _Bag, start_s, end_s) -> tuple[int | None, int | None]:
    r = bag.reader
    if start_s is None and end_s is None:
        return None, None
    if not r.message_count:
        return None, None
    for name, v in (("start_s", start_s), ("end_s", end_s)):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise BagImportError(f"{name} must be a time >= 0 s after the bag's start; got {v!r}")
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise BagImportError(f"end_s ({end_s}) must be after start_s ({start_s})")
    t0 = r.start_time
    lo = None if start_s is None else t0 + int(round(start_s * 1e9))
    hi = None if end_s is None else t0 + int(round(end_s * 1e9))
    return lo, hi


class _Importer:
    """One import: the plan (topics, time origin, calibration) and the streaming pass."""

    def __init__(self, bag: _Bag, tmap: TopicMap, window: tuple = (None, None)):
        self.bag, self.tmap, self.window = bag, tmap, window
        self.warnings: list[str] = []
        self.roles = _check_topics(bag, tmap)
        self.role_of_topic: dict[str, list[str]] = {}
        for role, topic in tmap.topics().items():
            self.role_of_topic.setdefault(topic, []).append(role)
        streamed = [c for r, conns in self.roles.items() if r not in _NOT_STREAMED for c in conns]
        self.stream_conns = list({id(c): c for c in streamed}.values())
        self.first = self._first_messages()
        first_stream = {c.topic: self.first[c.topic][0] for c in self.stream_conns}
        self.origin_ns = min(first_stream.values()) if first_stream else 0
        _check_common_clock(bag, first_stream)
        T_body_camera = self._camera_pose_from_tf() if "tf" in tmap.camera else tmap.camera.get("T_body_camera")
        self.camera = _camera_model(tmap, self.first, self.warnings, T_body_camera)
        self._plan_vibration()

    # -- plan --------------------------------------------------------------------------------
    def _first_messages(self) -> dict:
        """{topic: (stamp_ns, message)} of the first message of every mapped topic."""
        first = {}
        for role, conns in self.roles.items():
            topic = conns[0].topic
            if topic in first:
                continue
            # calibration does not change: take it from anywhere in the bag
            window = (None, None) if role in _NOT_STREAMED else self.window
            for _, rec_ns, msg in self.bag.messages(conns, *window):
                first[topic] = (_stamp_ns(msg, rec_ns, self.tmap, topic), msg)
                break
            else:
                raise BagImportError(f"topic {topic}: no messages between the given start and end times (mapped as {role})")
        return first

    def _camera_pose_from_tf(self) -> np.ndarray:
        """T_body_camera from the transform tree of a tf topic (usually /tf_static)."""
        spec = self.tmap.camera["tf"]
        topic, body = spec["topic"], spec["body_frame"]
        cam = spec["camera_frame"]
        if cam is None:
            src = self.tmap.camera_info or self.tmap.colour
            cam = str(self.first[src.topic][1].header.frame_id).strip("/")
            if not cam:
                raise BagImportError(f"topic {src.topic}: header.frame_id is empty; give camera.tf.camera_frame")
        edges: dict[str, tuple[str, np.ndarray]] = {}

        def chain(frame):
            T, seen = np.eye(4), set()
            while frame in edges and frame not in seen:
                seen.add(frame)
                parent, T_pc = edges[frame]
                T, frame = T_pc @ T, parent
            return frame, T  # root, T_root_frame

        for _, _, msg in self.bag.messages(self.roles["camera_tf"], None, None):
            for ts in msg.transforms:
                q, tr = ts.transform.rotation, ts.transform.translation
                T = np.eye(4)
                T[:3, :3] = _quaternion_matrix(q.x, q.y, q.z, q.w)
                T[:3, 3] = (tr.x, tr.y, tr.z)
                edges[str(ts.child_frame_id).strip("/")] = (str(ts.header.frame_id).strip("/"), T)
            (root_b, T_rb), (root_c, T_rc) = chain(body), chain(cam)
            if root_b == root_c:
                return np.linalg.inv(T_rb) @ T_rc
        frames = sorted(set(edges) | {p for p, _ in edges.values()})
        raise BagImportError(
            f"topic {topic}: missing calibration: no chain of transforms joins {body!r} and camera frame {cam!r} "
            f"(frames seen: {frames})"
        )

    def _plan_vibration(self) -> None:
        vib = self.tmap.vibration
        self.vib_kind, self.vib_t0_ns = None, None
        self.vib_channels, self.vib_scale, self.vib_fs = ("mic",), 1.0, 44100.0
        if vib is None:
            return
        self.vib_kind = "imu" if self.roles["vibration"][0].msgtype == "sensor_msgs/msg/Imu" else "audio"
        self.vib_fs = vib.sample_rate_hz
        if self.vib_kind == "imu" and (vib.sample_rate_hz is None or vib.info_topic):
            raise BagImportError(
                f"{self.tmap.source}: topic {vib.topic} is an IMU: key 'vibration.sample_rate_hz' (its nominal rate) is "
                "required and 'vibration.info_topic' does not apply"
            )
        if self.vib_kind == "audio":
            self._audio_format_from_info(vib)
            n_ch = self.audio_channels
            default = ("mic",) if n_ch == 1 else tuple(f"mic{i}" for i in range(n_ch))
        else:
            n_ch = len(vib.axes)
            default = tuple(a.replace("linear_acceleration.", "accel_").replace("angular_velocity.", "gyro_") for a in vib.axes)
        self.vib_channels = vib.channel_names or default
        if len(self.vib_channels) != n_ch:
            raise BagImportError(
                f"{self.tmap.source}: key 'vibration.channel_names' needs {n_ch} names; got {len(self.vib_channels)}"
            )
        self.vib_scale = vib.scale or (1.0 if self.vib_kind == "audio" else IMU_VIBRATION_SCALE)
        self.vib_t0_ns = self.first[vib.topic][0]

    def _audio_format_from_info(self, vib) -> None:
        """Rate, channels and sample format: from the map, else the AudioInfo topic, else defaults."""
        found = {"sample_rate_hz": vib.sample_rate_hz, "channels": vib.channels, "sample_format": vib.sample_format}
        if vib.info_topic:
            info = self.first[vib.info_topic][1]
            coding = str(info.coding_format).lower()
            if coding not in ("", "wave", "wav", "raw", "pcm"):
                raise BagImportError(
                    f"topic {vib.info_topic}: audio coding {info.coding_format!r} is not supported; record raw PCM "
                    "(audio_capture format:=wave)"
                )
            fmt = str(info.sample_format).upper()
            if fmt not in AUDIO_SAMPLE_FORMATS:
                raise BagImportError(
                    f"topic {vib.info_topic}: sample format {info.sample_format!r} is not supported; expected one of "
                    f"{sorted(AUDIO_SAMPLE_FORMATS)}"
                )
            from_info = {"sample_rate_hz": float(info.sample_rate), "channels": int(info.channels), "sample_format": fmt}
            for key, value in from_info.items():
                if found[key] is None:
                    found[key] = value
                elif found[key] != value:
                    raise BagImportError(
                        f"{self.tmap.source}: key 'vibration.{key}' is {found[key]!r} but topic {vib.info_topic} "
                        f"says {value!r}; remove the key or correct it"
                    )
        self.vib_fs = float(found["sample_rate_hz"])
        self.audio_channels = int(found["channels"] or 1)
        self.audio_format = found["sample_format"] or "S16LE"
        if not (self.vib_fs > 0 and self.audio_channels > 0):
            raise BagImportError(f"topic {vib.info_topic}: AudioInfo gives no usable sample rate / channel count")

    def rel(self, t_ns: int) -> float:
        return (t_ns - self.origin_ns) * 1e-9

    def _writer_kwargs(self, overwrite: bool) -> dict:
        tmap = self.tmap
        provenance = {
            "source": "rosbag",
            "bag": ", ".join(str(p.resolve()) for p in self.bag.paths),
            "bag_storage": _storage_name(self.bag.paths[0]),
            "topic_map": str(tmap.source),
            "topics": tmap.topics(),
            "stamps": tmap.stamps,
            "time_origin_unix_ns": int(self.origin_ns),
            "importer": "replay.importers.rosbag",
        }
        if tmap.provenance:
            provenance["user"] = tmap.provenance
        kw = dict(
            rover=tmap.rover, camera=self.camera, terrain_names=tmap.terrain_names, vibration_fs_hz=self.vib_fs,
            vibration_channels=self.vib_channels, vibration_scale=self.vib_scale, telemetry_hz=tmap.telemetry_hz,
            frame_period_s=tmap.frame_period_s or 1.0, provenance=provenance, overwrite=overwrite,
        )
        if tmap.right is not None:
            kw["stereo"] = dict(tmap.stereo or {})  # LogWriter checks them before writing anything
        if self.vib_t0_ns is not None:
            kw["vibration_t0_s"] = self.rel(self.vib_t0_ns)
        return kw

    # -- the streaming pass ------------------------------------------------------------------
    def run(self, out_dir: Path, *, overwrite: bool, progress: bool | None) -> dict:
        from tqdm import tqdm

        from replay.log.writer import LogWriter

        tmap = self.tmap
        self.last_ns: dict[str, int] = {}
        self.msg_index: dict[str, int] = {}
        self.tilt, self.heading, self.wheels = _Series(), _Series(), _Series()
        self.fix_t, self.fix_xyz, self.fix_sigma = [], [], []
        self.fix_ref = None  # (p0, yaw0) of the initial-heading world frame
        self.pairing = _Pairing(int(round(tmap.pairing_tolerance_s * 1e9))) if tmap.colour else None
        self.frame_times: list[float] = []
        self.skipped_by_period = self.far_depth_px = self.vib_samples = 0
        self.audio_first_ns = None
        self.resampler = None
        self.joint_cache: dict = {}
        self.joint_prev = None
        handlers = {"colour": self._on_colour, "depth": self._on_partner, "right": self._on_partner,
                    "imu": self._on_imu, "vibration": self._on_vibration, "odometry": self._on_fix,
                    "pose": self._on_fix, "joint_states": self._on_joints}

        with LogWriter(out_dir, **self._writer_kwargs(overwrite)) as w:
            self.w = w
            bar = tqdm(total=sum(c.msgcount for c in self.stream_conns), disable=True if progress is False else None,
                       file=sys.stderr, unit="msg", desc="import")
            try:
                for conn, rec_ns, msg in self.bag.messages(self.stream_conns, *self.window):
                    bar.update(1)
                    topic = conn.topic
                    t_ns = self._stamp_in_order(msg, rec_ns, topic)
                    for role in self.role_of_topic[topic]:
                        handlers[role](msg, t_ns, topic)
            finally:
                bar.close()
            self._finish()
            summary = self._summary(out_dir)
            if self.camera.baseline_m is not None:
                w.provenance["stereo_baseline_m"] = self.camera.baseline_m
            w.provenance["import_summary"] = {k: v for k, v in summary.items() if k not in ("log", "bag")}
        return summary

    def _stamp_in_order(self, msg, rec_ns: int, topic: str) -> int:
        t_ns = _stamp_ns(msg, rec_ns, self.tmap, topic)
        i = self.msg_index.get(topic, 0)
        self.msg_index[topic] = i + 1
        prev = self.last_ns.get(topic)
        if prev is not None and t_ns < prev:
            raise BagImportError(
                f"topic {topic}: message {i} is stamped {self.rel(t_ns):.6f} s, before the previous one at "
                f"{self.rel(prev):.6f} s (messages out of order; 'stamps: receive' uses the record times instead)"
            )
        self.last_ns[topic] = t_ns
        return t_ns

    # frames
    def _on_colour(self, msg, t_ns, topic):
        self._write_frames(self.pairing.add_colour(t_ns, msg))

    def _on_partner(self, msg, t_ns, topic):
        self._write_frames(self.pairing.add_partner(t_ns, msg))

    def _write_frames(self, pairs) -> None:
        tmap, camera = self.tmap, self.camera
        for t_ns, cmsg, pmsg in pairs:
            t = self.rel(t_ns)
            if tmap.frame_period_s and self.frame_times and t - self.frame_times[-1] < tmap.frame_period_s - 1e-6:
                self.skipped_by_period += 1
                continue
            index = len(self.frame_times)
            colour = decode_colour(cmsg, tmap.colour.topic)
            _check_size(colour, camera, tmap.colour.topic)
            if tmap.depth is not None:
                depth = decode_depth(pmsg, tmap.depth.topic, tmap.depth.options.get("scale_m"))
                _check_size(depth, camera, tmap.depth.topic)
                far = depth > MAX_DEPTH_M
                self.far_depth_px += int(far.sum())
                depth[far] = np.nan
                self.w.write_frame(index, t, colour, depth)
            else:
                right = decode_colour(pmsg, tmap.right.topic)
                _check_size(right, camera, tmap.right.topic)
                self.w.write_stereo_pair(index, t, colour, right)
            self.frame_times.append(t)

    # telemetry
    def _on_imu(self, msg, t_ns, topic):
        t = self.rel(t_ns)
        roles = self.tmap.imu.roles
        R_bi = self.tmap.imu.R_body_imu  # None: the IMU is mounted like the body
        if "tilt" in roles:
            oc = getattr(msg, "orientation_covariance", None)
            if oc is not None and len(oc) and oc[0] == -1:
                raise BagImportError(
                    f"topic {topic}: no orientation (orientation_covariance[0] = -1), so no tilt; "
                    "drop 'tilt' from imu.roles or map another IMU"
                )
            q = msg.orientation
            try:
                R = _quaternion_matrix(q.x, q.y, q.z, q.w)  # R_world_imu
            except ValueError:
                raise BagImportError(
                    f"topic {topic}: message {self.msg_index[topic] - 1} has a zero orientation quaternion"
                ) from None
            if R_bi is not None:  # R_world_body = R_world_imu R_imu_body
                R = R @ R_bi.T
            roll, pitch = _roll_pitch_from_matrix(R)
            self.tilt.t.append(t)
            self.tilt.v.append((pitch, roll))
        if "heading" in roles:
            w_ = msg.angular_velocity
            yaw_rate = w_.z if R_bi is None else float(R_bi[2] @ np.array([w_.x, w_.y, w_.z]))
            self.heading.t.append(t)
            self.heading.v.append((yaw_rate,))

    def _on_joints(self, msg, t_ns, topic):
        t = self.rel(t_ns)
        omega = _wheel_rates(msg, self.tmap, topic, self.joint_cache)
        if omega is not None:
            self.wheels.t.append(t)
            self.wheels.v.append(omega)
            return
        pos = _wheel_positions(msg, self.tmap, topic, self.joint_cache)  # differentiate positions
        if self.joint_prev is not None and t > self.joint_prev[0]:
            t_prev, pos_prev = self.joint_prev
            self.wheels.t.append(0.5 * (t + t_prev))
            self.wheels.v.append(tuple((pos - pos_prev) / (t - t_prev)))
        self.joint_prev = (t, pos)

    # vibration
    def _on_vibration(self, msg, t_ns, topic):
        vib = self.tmap.vibration
        if self.vib_kind == "audio":
            x = _audio_samples(msg, self.audio_format, self.audio_channels, topic)
            if self.audio_first_ns is None:
                self.audio_first_ns = t_ns
            drift = (t_ns - self.audio_first_ns) * 1e-9 - self.vib_samples / self.vib_fs
            if abs(drift) > vib.max_gap_s:
                raise BagImportError(
                    f"topic {topic}: the chunk at t = {self.rel(t_ns):.3f} s starts {drift:+.3f} s away from the end "
                    f"of the audio so far (more than vibration.max_gap_s = {vib.max_gap_s} s): dropped "
                    "chunks, or a wrong vibration.sample_rate_hz?"
                )
            self._write_vibration(x, topic)
            return
        t = self.rel(t_ns)
        if self.resampler is None:
            self.resampler = _Resampler(t, self.vib_fs, topic, vib.max_gap_s)
        self._write_vibration(self.resampler.add(t, [_imu_axis(msg, a) for a in vib.axes]), topic)

    def _write_vibration(self, x, topic) -> None:
        if x is None or not x.size:
            return
        peak = float(np.max(np.abs(x)))
        if not np.isfinite(peak):
            raise BagImportError(f"topic {topic}: vibration samples are not finite")
        if peak > self.vib_scale:
            raise BagImportError(
                f"topic {topic}: a vibration sample of magnitude {peak:.4g} exceeds the full scale {self.vib_scale:g}; "
                "raise vibration.scale in the topic map"
            )
        self.w.write_vibration(x)
        self.vib_samples += x.shape[0]

    # position fixes
    def _on_fix(self, msg, t_ns, topic):
        tmap = self.tmap
        with_cov = hasattr(msg.pose, "pose")  # Odometry / PoseWithCovarianceStamped
        pose = msg.pose.pose if with_cov else msg.pose
        p = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
        sigma = _sigma(msg.pose.covariance if with_cov else None, tmap)
        if tmap.fixes_frame == "initial_heading":
            if self.fix_ref is None:
                self.fix_ref = (p.copy(), _yaw(pose.orientation))
            p0, yaw0 = self.fix_ref
            c, s = math.cos(-yaw0), math.sin(-yaw0)
            d = p - p0
            p = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
        self.fix_t.append(self.rel(t_ns))
        self.fix_xyz.append(p)
        self.fix_sigma.append(sigma)

    # end of the bag
    def _finish(self) -> None:
        if self.pairing is not None:
            self._write_frames(self.pairing.finish())
        if self.resampler is not None:
            self._write_vibration(self.resampler.finish(), self.tmap.vibration.topic)
        if self.vib_samples == 0 and self.tmap.vibration is not None:
            raise BagImportError(
                f"{self.tmap.source}: key 'vibration' names topic {self.tmap.vibration.topic}, which gave no samples"
            )
        self.telemetry_rows = _write_telemetry(self.w, self.tmap, self.tilt, self.heading, self.wheels, self.warnings)
        if self.fix_t:
            self.w.write_fixes(np.asarray(self.fix_t), np.asarray(self.fix_xyz), np.asarray(self.fix_sigma))
        if self.tmap.frame_period_s is None and len(self.frame_times) >= 2:
            self.w.frame_period_s = float(np.median(np.diff(self.frame_times)))

    def _summary(self, out_dir: Path) -> dict:
        return {
            "log": str(out_dir),
            "bag": self.bag.label,
            "storage": _storage_name(self.bag.paths[0]),
            "duration_s": self.rel(max(self.last_ns.values())) if self.last_ns else 0.0,
            "frames": len(self.frame_times),
            "frames_unpaired": self.pairing.unpaired if self.pairing else 0,
            "frames_skipped_by_period": self.skipped_by_period,
            "depth_pixels_beyond_65m": self.far_depth_px,
            "telemetry_rows": self.telemetry_rows,
            "fixes": len(self.fix_t),
            "vibration_samples": self.vib_samples,
            "vibration_s": self.vib_samples / self.vib_fs if self.tmap.vibration is not None else 0.0,
            "vibration_t0_s": self.rel(self.vib_t0_ns) if self.vib_t0_ns is not None else 0.0,
            "messages": dict(sorted(self.msg_index.items())),
            "warnings": list(self.warnings),
        }


def _check_common_clock(bag: _Bag, first_ns: dict) -> None:
    """Refuse topics whose stamps cannot share one clock (e.g. sim time next to wall time)."""
    if len(first_ns) < 2:
        return
    lo = min(first_ns, key=first_ns.get)
    hi = max(first_ns, key=first_ns.get)
    spread_s = (first_ns[hi] - first_ns[lo]) * 1e-9
    r = bag.reader
    limit_s = (r.end_time - r.start_time) * 1e-9 + 60.0
    if spread_s > limit_s:
        raise BagImportError(
            f"topic {hi} starts {spread_s:.1f} s after topic {lo}, more than the bag's record span allows: "
            "their stamps are on different clocks (header stamps unset or in simulated time?); "
            "use 'stamps: receive' in the topic map"
        )


def _camera_model(tmap: TopicMap, first: dict, warnings_: list, T_body_camera=None) -> CameraModel:
    T = np.eye(4) if T_body_camera is None else T_body_camera
    baseline = tmap.camera.get("baseline_m")
    if tmap.colour is None:
        # no images: a placeholder camera (the log format always records one)
        return CameraModel(640, 480, 500.0, 500.0, 319.5, 239.5, T_body_camera=T)
    if "intrinsics" in tmap.camera:
        intr = dict(tmap.camera["intrinsics"])
    else:
        topic = tmap.camera_info.topic
        intr = _camera_from_info(first[topic][1], topic)
        if any(abs(v) > 1e-12 for v in intr.pop("distortion")):
            warnings_.append(
                f"topic {topic}: CameraInfo has non-zero distortion; the images are assumed rectified "
                "(map the image_rect topics)"
            )
        intr.pop("tx")
    if tmap.right is not None and baseline is None:
        topic = tmap.right_camera_info.topic
        rinfo = _camera_from_info(first[topic][1], topic)
        if not rinfo["tx"] < 0:
            raise BagImportError(
                f"topic {topic}: missing calibration: the right CameraInfo's P[3] = {rinfo['tx']} gives no "
                "baseline (expected -fx * baseline < 0); give camera.baseline_m in the topic map"
            )
        baseline = -rinfo["tx"] / rinfo["fx_px"]
    cam = CameraModel(
        width_px=int(intr["width_px"]), height_px=int(intr["height_px"]), fx_px=intr["fx_px"], fy_px=intr["fy_px"],
        cx_px=intr["cx_px"], cy_px=intr["cy_px"], T_body_camera=T,
        baseline_m=baseline if tmap.right is not None else None,
    )
    return cam


def _check_size(img: np.ndarray, camera: CameraModel, topic: str) -> None:
    if img.shape[:2] != (camera.height_px, camera.width_px):
        raise BagImportError(
            f"topic {topic}: image is {img.shape[1]} x {img.shape[0]} px but the calibration says "
            f"{camera.width_px} x {camera.height_px} (depth must be registered to the colour image)"
        )


def _audio_samples(msg, sample_format: str, channels: int, topic: str) -> np.ndarray:
    data = msg.audio.data if hasattr(msg, "audio") else msg.data
    raw = np.asarray(data, dtype=np.uint8).tobytes()
    kind, full = AUDIO_SAMPLE_FORMATS[sample_format]
    dt = np.dtype(kind)
    if len(raw) % (dt.itemsize * channels):
        raise BagImportError(
            f"topic {topic}: an AudioData chunk of {len(raw)} bytes is not a whole number of "
            f"{channels}-channel {sample_format} frames; check vibration.channels and sample_format"
        )
    x = np.frombuffer(raw, dtype=dt).reshape(-1, channels)
    if sample_format == "U8":
        return (x.astype(np.float64) - 128.0) / 128.0
    return x.astype(np.float64) / full


def _imu_axis(msg, axis: str) -> float:
    group, comp = axis.split(".")
    return float(getattr(getattr(msg, group), comp))


def _sigma(cov, tmap: TopicMap) -> float:
    if cov is not None:
        c = np.asarray(cov, dtype=float).reshape(-1)
        if c.size == 36:
            var = c[[0, 7, 14]]
            if np.all(var > 0) and np.all(np.isfinite(var)):
                return float(math.sqrt(var.mean()))
    spec = tmap.fixes
    return float(spec.sigma_m if spec.sigma_m is not None else tmap.fix_sigma_m)


def _joint_index(msg, tmap: TopicMap, topic: str, cache: dict) -> np.ndarray:
    names = tuple(msg.name)
    idx = cache.get(names)
    if idx is None:
        missing = [j for j in tmap.joint_states.joints if j not in names]
        if missing:
            raise BagImportError(
                f"topic {topic}: JointState lacks wheel joint(s) {missing} named in joint_states.joints (it has {list(names)})"
            )
        idx = np.array([names.index(j) for j in tmap.joint_states.joints])
        cache[names] = idx
    return idx


def _wheel_rates(msg, tmap: TopicMap, topic: str, cache: dict):
    spec = tmap.joint_states
    idx = _joint_index(msg, tmap, topic, cache)
    vel = np.asarray(msg.velocity, dtype=float)
    if spec.source == "position" or (spec.source == "auto" and vel.size == 0):
        return None
    if vel.size != len(msg.name):
        raise BagImportError(
            f"topic {topic}: JointState has {vel.size} velocities for {len(msg.name)} joints "
            "(set joint_states.source: position to differentiate positions)"
        )
    return tuple(vel[idx] * np.asarray(spec.signs))


def _wheel_positions(msg, tmap: TopicMap, topic: str, cache: dict) -> np.ndarray:
    idx = _joint_index(msg, tmap, topic, cache)
    pos = np.asarray(msg.position, dtype=float)
    if pos.size != len(msg.name):
        raise BagImportError(f"topic {topic}: JointState has {pos.size} positions for {len(msg.name)} joints")
    return pos[idx] * np.asarray(tmap.joint_states.signs)


def _write_telemetry(w, tmap: TopicMap, tilt: _Series, heading: _Series, wheels: _Series, warnings_: list) -> int:
    """Resample the telemetry sources onto t = k / telemetry_hz over their common span; write.

    Holes in a source (more than 5 telemetry periods and 0.5 s without a message) are bridged by
    the interpolation and reported in ``warnings_``.
    """
    sources = []
    if tmap.imu is not None and "tilt" in tmap.imu.roles:
        sources.append(("tilt", tmap.imu.topic, tilt))
    if tmap.imu is not None and "heading" in tmap.imu.roles:
        sources.append(("heading", tmap.imu.topic, heading))
    if tmap.joint_states is not None:
        sources.append(("wheels", tmap.joint_states.topic, wheels))
    if not sources:
        return 0
    for name, topic, series in sources:
        if len(series.t) < 1:
            raise BagImportError(f"topic {topic}: no usable messages for {name} (after the time origin)")
        gaps = np.diff(np.asarray(series.t))
        limit = max(5.0 / tmap.telemetry_hz, 0.5)
        if gaps.size and gaps.max() > limit:
            k = int(np.argmax(gaps))
            warnings_.append(
                f"topic {topic}: {int((gaps > limit).sum())} hole(s) in {name}, the longest {gaps[k]:.3f} s after "
                f"t = {series.t[k]:.3f} s; telemetry was interpolated across"
            )
    lo = max(s.t[0] for _, _, s in sources)
    hi = min(s.t[-1] for _, _, s in sources)
    hz = tmap.telemetry_hz
    k0, k1 = math.ceil(lo * hz - 1e-6), math.floor(hi * hz + 1e-6)
    if k1 < k0:
        return 0
    grid = np.arange(k0, k1 + 1) / hz
    grid = np.clip(grid, lo, hi)
    n_w = len(tmap.rover.wheel_names)
    fill = tmap.telemetry_fill
    cols = {"pitch": np.full(grid.size, fill.get("pitch_rad", 0.0)), "roll": np.full(grid.size, fill.get("roll_rad", 0.0)),
            "yaw": np.full(grid.size, fill.get("yaw_rate_rad_s", 0.0)),
            "omega": np.full((grid.size, n_w), fill.get("omega_rad_s", 0.0))}
    for name, topic, series in sources:
        t, v = series.arrays()
        interp = [np.interp(grid, t, v[:, j]) for j in range(v.shape[1])]
        if name == "tilt":
            cols["pitch"], cols["roll"] = interp
        elif name == "heading":
            cols["yaw"] = interp[0]
        else:
            cols["omega"] = np.column_stack(interp)
    w.write_telemetry(grid, cols["pitch"], cols["roll"], cols["yaw"], cols["omega"])
    return int(grid.size)
