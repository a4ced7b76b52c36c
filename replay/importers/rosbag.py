"""Import ROS 1 and ROS 2 bags into the traverse log format, without a ROS installation.

The import is split by concern: bag access (:mod:`replay.importers.bag`), message decoding
(:mod:`replay.importers.decoding`), pairing and resampling (:mod:`replay.importers.pairing`),
the topic map (:mod:`replay.importers.topic_map`); this module plans the import and writes the
log.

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
from pathlib import Path

import numpy as np

from agent.rover import CameraModel
from replay.importers.bag import AUDIO_MSG_DEFINITIONS, Bag, BagImportError, bag_info, storage_name, typestore_for
from replay.importers.decoding import (
    audio_samples, camera_from_info, decode_colour, decode_depth, fix_sigma_m, header_stamp_ns, imu_axis,
    quaternion_matrix, quaternion_to_roll_pitch, roll_pitch_from_matrix, wheel_positions, wheel_rates,
    yaw_from_quaternion,
)
from replay.importers.pairing import FramePairing, Resampler, Series, resample_telemetry
from replay.importers.topic_map import AUDIO_SAMPLE_FORMATS, TopicMap
from replay.log.writer import check_destination

__all__ = [
    "BagImportError",
    "AUDIO_MSG_DEFINITIONS",
    "ACCEPTED_TYPES",
    "typestore_for",
    "bag_info",
    "import_rosbag",
    "decode_colour",
    "decode_depth",
    "quaternion_to_roll_pitch",
]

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


MAX_DEPTH_M = 65.535  # 16-bit millimetres in the log


IMU_VIBRATION_SCALE = 160.0  # default full scale of IMU vibration channels (m/s^2 or rad/s)


def _check_topics(bag: Bag, tmap: TopicMap) -> dict:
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
    s = header_stamp_ns(msg)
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
    with Bag(bag, tmap.typestore) as b:
        window = _window_ns(b, start_s, end_s)
        return _Importer(b, tmap, window).run(out_dir, overwrite=overwrite, progress=progress)


def _window_ns(bag: Bag, start_s, end_s) -> tuple[int | None, int | None]:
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

    def __init__(self, bag: Bag, tmap: TopicMap, window: tuple = (None, None)):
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
                T[:3, :3] = quaternion_matrix(q.x, q.y, q.z, q.w)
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
            "bag_storage": storage_name(self.bag.paths[0]),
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
        self.tilt, self.heading, self.wheels = Series(), Series(), Series()
        self.fix_t, self.fix_xyz, self.fix_sigma = [], [], []
        self.fix_ref = None  # (p0, yaw0) of the initial-heading world frame
        self.pairing = FramePairing(int(round(tmap.pairing_tolerance_s * 1e9))) if tmap.colour else None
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
                R = quaternion_matrix(q.x, q.y, q.z, q.w)  # R_world_imu
            except ValueError:
                raise BagImportError(
                    f"topic {topic}: message {self.msg_index[topic] - 1} has a zero orientation quaternion"
                ) from None
            if R_bi is not None:  # R_world_body = R_world_imu R_imu_body
                R = R @ R_bi.T
            roll, pitch = roll_pitch_from_matrix(R)
            self.tilt.t.append(t)
            self.tilt.v.append((pitch, roll))
        if "heading" in roles:
            w_ = msg.angular_velocity
            yaw_rate = w_.z if R_bi is None else float(R_bi[2] @ np.array([w_.x, w_.y, w_.z]))
            self.heading.t.append(t)
            self.heading.v.append((yaw_rate,))

    def _on_joints(self, msg, t_ns, topic):
        t = self.rel(t_ns)
        omega = wheel_rates(msg, self.tmap, topic, self.joint_cache)
        if omega is not None:
            self.wheels.t.append(t)
            self.wheels.v.append(omega)
            return
        pos = wheel_positions(msg, self.tmap, topic, self.joint_cache)  # differentiate positions
        if self.joint_prev is not None and t > self.joint_prev[0]:
            t_prev, pos_prev = self.joint_prev
            self.wheels.t.append(0.5 * (t + t_prev))
            self.wheels.v.append(tuple((pos - pos_prev) / (t - t_prev)))
        self.joint_prev = (t, pos)

    # vibration
    def _on_vibration(self, msg, t_ns, topic):
        vib = self.tmap.vibration
        if self.vib_kind == "audio":
            x = audio_samples(msg, self.audio_format, self.audio_channels, topic)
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
            self.resampler = Resampler(t, self.vib_fs, topic, vib.max_gap_s)
        self._write_vibration(self.resampler.add(t, [imu_axis(msg, a) for a in vib.axes]), topic)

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
        sigma = fix_sigma_m(msg.pose.covariance if with_cov else None, tmap)
        if tmap.fixes_frame == "initial_heading":
            if self.fix_ref is None:
                self.fix_ref = (p.copy(), yaw_from_quaternion(pose.orientation))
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
            "storage": storage_name(self.bag.paths[0]),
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


def _check_common_clock(bag: Bag, first_ns: dict) -> None:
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
        intr = camera_from_info(first[topic][1], topic)
        if any(abs(v) > 1e-12 for v in intr.pop("distortion")):
            warnings_.append(
                f"topic {topic}: CameraInfo has non-zero distortion; the images are assumed rectified "
                "(map the image_rect topics)"
            )
        intr.pop("tx")
    if tmap.right is not None and baseline is None:
        topic = tmap.right_camera_info.topic
        rinfo = camera_from_info(first[topic][1], topic)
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


def _write_telemetry(w, tmap: TopicMap, tilt: Series, heading: Series, wheels: Series, warnings_: list) -> int:
    """Resample the telemetry sources onto one clock (:func:`resample_telemetry`) and write them."""
    rows = resample_telemetry(tmap, tilt, heading, wheels, warnings_)
    if rows is None:
        return 0
    w.write_telemetry(*rows)
    return int(rows[0].size)
