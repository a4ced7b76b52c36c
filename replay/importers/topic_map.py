"""The topic map: which topic of a ROS bag is which Tortoise sensor (a small YAML file).

A bag knows topics and message types; a traverse log needs sensors with meanings. The map says,
for example, that ``/cam/left/image_rect_color`` is the colour camera, ``/imu`` gives tilt and
heading rate, ``/audio`` is the contact microphone on the vibration wheel and which joints of
``/joint_states`` are the wheels, in the rover's wheel order. ``examples/topic_map.yaml`` is a
complete, commented example; ``docs/rosbag.md`` documents every key.

A topic entry is either the topic name or a mapping with ``topic:`` and options::

    colour: /cam/left/image_rect_color
    imu: {topic: /imu, roles: [tilt, heading]}

Validation happens here, once: every error names the map file, the key and what was expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from agent.rover import R_BODY_OPTICAL, TORTOISE, RoverGeometry, T_body_camera_from_mount  # noqa: F401 (re-exported)

__all__ = [
    "TopicMapError",
    "TopicMap",
    "TopicSpec",
    "ImuSpec",
    "VibrationSpec",
    "FixSpec",
    "JointStateSpec",
    "load_topic_map",
    "parse_topic_map",
    "AUDIO_SAMPLE_FORMATS",
    "IMU_AXES",
    "R_BODY_OPTICAL",
]

FORMAT = "tortoise-topic-map/1"

AUDIO_SAMPLE_FORMATS = {
    # name: (numpy dtype, full-scale value that maps to 1.0)
    "U8": ("u1", None),  # unsigned 8-bit, 128 = silence
    "S16LE": ("<i2", 2.0**15),
    "S32LE": ("<i4", 2.0**31),
    "F32LE": ("<f4", 1.0),
    "F64LE": ("<f8", 1.0),
}
"""Raw PCM sample formats accepted for ``audio_common_msgs/AudioData`` (interleaved channels)."""

IMU_AXES = tuple(f"{q}.{a}" for q in ("linear_acceleration", "angular_velocity") for a in "xyz")
"""Fields of ``sensor_msgs/Imu`` usable as vibration channels."""

IMU_ROLES = ("tilt", "heading", "vibration")

_TOP_KEYS = {
    "format", "terrain_names", "stamps", "typestore", "telemetry_hz", "telemetry_fill",
    "colour", "depth", "right", "camera_info", "right_camera_info", "frames", "camera", "stereo",
    "imu", "vibration", "odometry", "pose", "fixes", "joint_states", "rover", "provenance",
}


class TopicMapError(ValueError):
    """A topic map is malformed; the message names the file, the key and the expectation."""


@dataclass(frozen=True)
class TopicSpec:
    topic: str
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ImuSpec:
    topic: str
    roles: tuple[str, ...] = ("tilt", "heading")
    R_body_imu: np.ndarray | None = None  # IMU axes in the body frame; None = aligned


@dataclass(frozen=True)
class VibrationSpec:
    """Vibration from an audio topic (AudioData) or a high-rate IMU topic (resampled)."""

    topic: str
    sample_rate_hz: float | None = None  # None: from info_topic
    channels: int | None = None  # None: from info_topic, else 1
    sample_format: str | None = None  # None: from info_topic, else S16LE
    channel_names: tuple[str, ...] | None = None
    axes: tuple[str, ...] = ("linear_acceleration.z",)
    scale: float | None = None  # full-scale physical value; None = 1.0 for audio, 160 for IMU
    max_gap_s: float = 0.25  # a larger hole in the vibration stream is an error
    info_topic: str | None = None  # audio_common_msgs/AudioInfo giving rate, channels, format


@dataclass(frozen=True)
class FixSpec:
    topic: str
    kind: str  # "odometry" or "pose"
    sigma_m: float | None = None  # used when the message carries no covariance


@dataclass(frozen=True)
class JointStateSpec:
    topic: str
    joints: tuple[str, ...]
    signs: tuple[float, ...]
    source: str = "auto"  # "velocity", "position" (differentiated) or "auto"


@dataclass(frozen=True, eq=False)
class TopicMap:
    """A validated topic map. ``source`` is the file it came from (for error messages)."""

    source: str
    terrain_names: tuple[str, ...]
    stamps: str = "header"
    typestore: str = "ros2_humble"
    telemetry_hz: float = 25.0
    telemetry_fill: dict = field(default_factory=dict)
    colour: TopicSpec | None = None
    depth: TopicSpec | None = None
    right: TopicSpec | None = None
    camera_info: TopicSpec | None = None
    right_camera_info: TopicSpec | None = None
    pairing_tolerance_s: float = 0.02
    frame_period_s: float | None = None
    camera: dict = field(default_factory=dict)
    stereo: dict | None = None
    imu: ImuSpec | None = None
    vibration: VibrationSpec | None = None
    fixes: FixSpec | None = None
    fixes_frame: str = "initial_heading"
    fix_sigma_m: float = 0.05
    joint_states: JointStateSpec | None = None
    rover: RoverGeometry = TORTOISE
    provenance: dict = field(default_factory=dict)

    def topics(self) -> dict[str, str]:
        """{role: topic} for every mapped topic (roles: colour, depth, right, camera_info, ...)."""
        out = {}
        for role in ("colour", "depth", "right", "camera_info", "right_camera_info"):
            spec = getattr(self, role)
            if spec is not None:
                out[role] = spec.topic
        if self.imu is not None:
            out["imu"] = self.imu.topic
        if self.vibration is not None:
            out["vibration"] = self.vibration.topic
            if self.vibration.info_topic:
                out["vibration_info"] = self.vibration.info_topic
        if "tf" in self.camera:
            out["camera_tf"] = self.camera["tf"]["topic"]
        if self.fixes is not None:
            out[self.fixes.kind] = self.fixes.topic
        if self.joint_states is not None:
            out["joint_states"] = self.joint_states.topic
        return out

    @property
    def has_telemetry(self) -> bool:
        return self.imu is not None or self.joint_states is not None


# -- helpers -------------------------------------------------------------------------------


def _err(src: str, key: str, expected: str, got=None, show_got: bool = True) -> TopicMapError:
    tail = f"; got {got!r}" if show_got else ""
    return TopicMapError(f"{src}: key '{key}' {expected}{tail}")


def _check_keys(src: str, where: str, d: dict, allowed: set) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        key = f"{where}.{unknown[0]}" if where else unknown[0]
        raise TopicMapError(f"{src}: key '{key}' is not known; expected one of {sorted(allowed)}")


def _number(src, key, value, *, positive=False, allow_none=False, minimum=None):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(src, key, "must be a finite number", value)
    if positive and value <= 0:
        raise _err(src, key, "must be positive", value)
    if minimum is not None and value < minimum:
        raise _err(src, key, f"must be >= {minimum}", value)
    return float(value)


def _topic_name(src, key, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _err(src, key, "must be a topic name such as /imu", value)
    return value.strip()


def _entry(src: str, key: str, value, allowed_options: set) -> tuple[str, dict]:
    """A topic entry: a topic name, or a mapping with 'topic' and options."""
    if isinstance(value, str):
        return _topic_name(src, key, value), {}
    if isinstance(value, dict):
        if "topic" not in value:
            raise _err(src, f"{key}.topic", "is required (the topic name)", show_got=False)
        _check_keys(src, key, value, allowed_options | {"topic"})
        opts = {k: v for k, v in value.items() if k != "topic"}
        return _topic_name(src, f"{key}.topic", value["topic"]), opts
    raise _err(src, key, "must be a topic name or a mapping with 'topic:'", value)


def _is_rotation(R: np.ndarray) -> bool:
    """Orthonormal with determinant +1, to the precision of hand-written matrices."""
    return bool(np.allclose(R @ R.T, np.eye(3), atol=1e-4) and np.isclose(np.linalg.det(R), 1.0, atol=1e-4))


def _matrix4(src, key, value) -> np.ndarray:
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _err(src, key, "must be a 4x4 list of numbers", value) from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise _err(src, key, "must be a 4x4 list of finite numbers (row-major)", value)
    R = T[:3, :3]
    if not _is_rotation(R):
        raise _err(src, key, "must hold a rotation (orthonormal, det +1) in its top-left 3x3", show_got=False)
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise _err(src, key, "must have a last row of [0, 0, 0, 1]", show_got=False)
    return T


def _parse_camera(src: str, d) -> dict:
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise _err(src, "camera", "must be a mapping", d)
    allowed = {"T_body_camera", "mount", "tf", "baseline_m", "intrinsics"}
    _check_keys(src, "camera", d, allowed)
    out: dict = {}
    given = [k for k in ("T_body_camera", "mount", "tf") if k in d]
    if len(given) > 1:
        raise TopicMapError(f"{src}: keys {', '.join(f'camera.{k}' for k in given)} are alternatives; give one")
    if "tf" in d:
        t = d["tf"]
        if not isinstance(t, dict) or "body_frame" not in t:
            raise _err(src, "camera.tf", "must be a mapping with body_frame (and optionally topic, camera_frame)", t)
        _check_keys(src, "camera.tf", t, {"topic", "body_frame", "camera_frame"})
        tf = {"topic": _topic_name(src, "camera.tf.topic", t.get("topic", "/tf_static")),
              "body_frame": _topic_name(src, "camera.tf.body_frame", t["body_frame"]).strip("/"),
              "camera_frame": None}
        if t.get("camera_frame") is not None:
            tf["camera_frame"] = _topic_name(src, "camera.tf.camera_frame", t["camera_frame"]).strip("/")
        out["tf"] = tf
    if "T_body_camera" in d:
        out["T_body_camera"] = _matrix4(src, "camera.T_body_camera", d["T_body_camera"])
    if "mount" in d:
        m = d["mount"]
        if not isinstance(m, dict) or "xyz_m" not in m:
            raise _err(src, "camera.mount", "must be a mapping with xyz_m (and optionally pitch_down_deg, yaw_left_deg, roll_deg)", m)
        _check_keys(src, "camera.mount", m, {"xyz_m", "pitch_down_deg", "yaw_left_deg", "roll_deg"})
        xyz = m["xyz_m"]
        if not (isinstance(xyz, list) and len(xyz) == 3):
            raise _err(src, "camera.mount.xyz_m", "must be [x, y, z] in metres in the body frame", xyz)
        xyz = [_number(src, "camera.mount.xyz_m", v) for v in xyz]
        angles = {k: _number(src, f"camera.mount.{k}", m.get(k, 0.0)) for k in ("pitch_down_deg", "yaw_left_deg", "roll_deg")}
        out["T_body_camera"] = T_body_camera_from_mount(xyz, **angles)
    if "baseline_m" in d:
        out["baseline_m"] = _number(src, "camera.baseline_m", d["baseline_m"], positive=True)
    if "intrinsics" in d:
        k = d["intrinsics"]
        need = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")
        if not isinstance(k, dict) or any(n not in k for n in need):
            raise _err(src, "camera.intrinsics", f"must be a mapping with {list(need)}", k)
        _check_keys(src, "camera.intrinsics", k, set(need))
        intr = {n: _number(src, f"camera.intrinsics.{n}", k[n], positive=True) for n in need}
        intr["width_px"], intr["height_px"] = int(intr["width_px"]), int(intr["height_px"])
        out["intrinsics"] = intr
    return out


def _parse_rover(src: str, d, n_joints: int | None) -> RoverGeometry:
    base = TORTOISE.to_dict()
    if d is not None:
        if not isinstance(d, dict):
            raise _err(src, "rover", "must be a mapping of RoverGeometry fields", d)
        _check_keys(src, "rover", d, set(base))
        base.update(d)
    try:
        rover = RoverGeometry.from_dict(base)
    except (KeyError, TypeError, ValueError) as exc:
        raise TopicMapError(f"{src}: key 'rover' is invalid ({exc})") from exc
    if not (rover.wheel_radius_m > 0):
        raise _err(src, "rover.wheel_radius_m", "must be positive", rover.wheel_radius_m)
    if n_joints is not None and n_joints != len(rover.wheel_names):
        raise TopicMapError(
            f"{src}: key 'joint_states.joints' lists {n_joints} joints but the rover has "
            f"{len(rover.wheel_names)} wheels {list(rover.wheel_names)}; give one joint per wheel, in that order"
        )
    return rover


# -- parsing -------------------------------------------------------------------------------


def parse_topic_map(d, source: str = "<topic map>") -> TopicMap:
    """Validate a topic map given as a dict (as loaded from YAML), one section at a time."""
    src = source
    if not isinstance(d, dict):
        raise TopicMapError(f"{src}: must hold a YAML mapping of keys (colour, imu, ...); got {type(d).__name__}")
    _check_keys(src, "", d, _TOP_KEYS)
    if "format" in d and d["format"] != FORMAT:
        raise _err(src, "format", f"must be {FORMAT!r} when given", d["format"])
    kw: dict = {"source": src, **_parse_general(src, d)}
    kw.update(_parse_camera_section(src, d))
    kw.update(_parse_imu(src, d))
    kw.update(_parse_vibration(src, d, kw.get("imu")))
    kw.update(_parse_fixes(src, d))
    kw.update(_parse_joint_states(src, d))
    kw["rover"] = _parse_rover(src, d.get("rover"), len(kw["joint_states"].joints) if kw.get("joint_states") else None)
    _check_telemetry_columns(src, kw)
    kw["provenance"] = _parse_provenance(src, d)
    if kw.get("imu") is None and kw.get("joint_states") is None and kw.get("vibration") is None and kw.get("colour") is None \
            and kw.get("fixes") is None:
        raise TopicMapError(f"{src}: maps no topic; give at least one of colour, imu, vibration, odometry/pose, joint_states")
    return TopicMap(**kw)


def _parse_general(src: str, d: dict) -> dict:
    """terrain_names, stamps, typestore, telemetry_hz and telemetry_fill."""
    names = d.get("terrain_names")
    if (not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names)
            or len(set(names)) != len(names)):
        raise _err(src, "terrain_names", "is required: a non-empty list of distinct class names (index = class id), e.g. [sand, rock, grass]", names)
    if len(names) > 255:
        raise _err(src, "terrain_names", "may hold at most 255 names", len(names))

    stamps = d.get("stamps", "header")
    if stamps not in ("header", "receive"):
        raise _err(src, "stamps", "must be 'header' (message header stamps) or 'receive' (bag record times)", stamps)
    typestore = d.get("typestore", "ros2_humble")
    from rosbags.typesys import Stores

    store_names = sorted(s.name.lower() for s in Stores if s.name != "EMPTY")
    if not isinstance(typestore, str) or typestore.lower() not in store_names:
        raise _err(src, "typestore", f"must be one of {store_names}", typestore)
    telemetry_hz = _number(src, "telemetry_hz", d.get("telemetry_hz", 25.0), positive=True)
    fill = d.get("telemetry_fill") or {}
    fill_keys = {"pitch_rad", "roll_rad", "yaw_rate_rad_s", "omega_rad_s"}
    if not isinstance(fill, dict):
        raise _err(src, "telemetry_fill", f"must be a mapping with some of {sorted(fill_keys)}", fill)
    _check_keys(src, "telemetry_fill", fill, fill_keys)
    fill = {k: _number(src, f"telemetry_fill.{k}", v) for k, v in fill.items()}

    return dict(terrain_names=tuple(names), stamps=stamps, typestore=typestore.lower(), telemetry_hz=telemetry_hz,
                telemetry_fill=fill)


def _parse_camera_section(src: str, d: dict) -> dict:
    """The image topics (colour, depth or right, camera infos), frames, camera and stereo."""
    kw: dict = {}
    for role, opts in (("colour", set()), ("depth", {"scale_m"}), ("right", set()),
                       ("camera_info", set()), ("right_camera_info", set())):
        if d.get(role) is not None:
            topic, o = _entry(src, role, d[role], opts)
            if "scale_m" in o:
                o["scale_m"] = _number(src, f"{role}.scale_m", o["scale_m"], positive=True)
            kw[role] = TopicSpec(topic, o)
    if kw.get("depth") and kw.get("right"):
        raise TopicMapError(f"{src}: keys 'depth' and 'right' are alternatives (a log holds depth frames or stereo pairs); give one")
    for role in ("depth", "right", "camera_info", "right_camera_info"):
        if kw.get(role) and not kw.get("colour"):
            raise TopicMapError(f"{src}: key '{role}' needs key 'colour' (the left / colour image topic)")
    if kw.get("colour") and not (kw.get("depth") or kw.get("right")):
        raise TopicMapError(f"{src}: key 'colour' needs key 'depth' (registered depth image) or 'right' (rectified right image)")
    if kw.get("right_camera_info") and not kw.get("right"):
        raise TopicMapError(f"{src}: key 'right_camera_info' needs key 'right'")
    frames = d.get("frames") or {}
    if not isinstance(frames, dict):
        raise _err(src, "frames", "must be a mapping with pairing_tolerance_s and/or period_s", frames)
    _check_keys(src, "frames", frames, {"pairing_tolerance_s", "period_s"})
    kw["pairing_tolerance_s"] = _number(src, "frames.pairing_tolerance_s", frames.get("pairing_tolerance_s", 0.02), minimum=0.0)
    kw["frame_period_s"] = _number(src, "frames.period_s", frames.get("period_s"), positive=True, allow_none=True)
    kw["camera"] = _parse_camera(src, d.get("camera"))
    if kw.get("colour") and not kw.get("camera_info") and "intrinsics" not in kw["camera"]:
        raise TopicMapError(f"{src}: key 'camera_info' is required with 'colour' (or give 'camera.intrinsics'): the camera calibration")
    if kw.get("right") and not kw.get("right_camera_info") and "baseline_m" not in kw["camera"]:
        raise TopicMapError(f"{src}: key 'right' needs the stereo baseline: give 'right_camera_info' or 'camera.baseline_m'")
    if kw.get("colour") and "T_body_camera" not in kw["camera"] and "tf" not in kw["camera"]:
        raise TopicMapError(
            f"{src}: key 'camera.T_body_camera' (4x4), 'camera.mount' (xyz_m, pitch_down_deg) or 'camera.tf' is required "
            "with 'colour': where the camera sits on the rover body"
        )
    if d.get("stereo") is not None:
        if not kw.get("right"):
            raise TopicMapError(f"{src}: key 'stereo' (matcher parameters) needs key 'right'")
        from agent.stereo import sgbm_params

        try:
            sgbm_params(d["stereo"] if isinstance(d["stereo"], dict) else {"?": d["stereo"]})
        except ValueError as exc:
            raise TopicMapError(f"{src}: key 'stereo': {exc}") from None
        kw["stereo"] = dict(d["stereo"])

    return kw


def _parse_imu(src: str, d: dict) -> dict:
    """The IMU topic, its roles and mounting."""
    if d.get("imu") is not None:
        topic, o = _entry(src, "imu", d["imu"], {"roles", "R_body_imu"})
        roles = o.get("roles", ["tilt", "heading"])
        R = None
        if o.get("R_body_imu") is not None:
            try:
                R = np.array(o["R_body_imu"], dtype=float)
            except (TypeError, ValueError):
                R = np.zeros(0)
            if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not _is_rotation(R):
                raise _err(src, "imu.R_body_imu", "must be a 3x3 rotation matrix (columns: the IMU's x, y, z axes in the body frame)", o["R_body_imu"])
        if (not isinstance(roles, list) or not roles or any(r not in IMU_ROLES for r in roles)
                or len(set(roles)) != len(roles)):
            raise _err(src, "imu.roles", f"must be a non-empty list of distinct roles from {list(IMU_ROLES)}", roles)
        return {"imu": ImuSpec(topic, tuple(roles), R)}

    return {}


def _parse_vibration(src: str, d: dict, imu: ImuSpec | None) -> dict:
    """The vibration topic (audio or IMU axes) and its format."""
    vib = d.get("vibration")
    if vib is None and imu and "vibration" in imu.roles:
        raise TopicMapError(f"{src}: key 'imu.roles' has 'vibration': give key 'vibration' with its sample_rate_hz and axes")
    if isinstance(vib, dict) and "topic" not in vib and imu and "vibration" in imu.roles:
        vib = {**vib, "topic": imu.topic}
    if vib is not None:
        topic, o = _entry(src, "vibration", vib, {"sample_rate_hz", "channels", "sample_format", "channel_names", "axes",
                                                   "scale", "max_gap_s", "info_topic"})
        info_topic = _topic_name(src, "vibration.info_topic", o["info_topic"]) if o.get("info_topic") is not None else None
        if "sample_rate_hz" not in o and info_topic is None:
            raise _err(src, "vibration.sample_rate_hz", "is required (the audio sample rate, or the IMU's nominal rate), "
                       "unless vibration.info_topic names an AudioInfo topic", show_got=False)
        fs = _number(src, "vibration.sample_rate_hz", o.get("sample_rate_hz"), positive=True, allow_none=True)
        channels = o.get("channels")
        if channels is not None and (isinstance(channels, bool) or not isinstance(channels, int) or channels < 1):
            raise _err(src, "vibration.channels", "must be a positive integer (interleaved audio channels)", channels)
        fmt = o.get("sample_format")
        if fmt is not None and fmt not in AUDIO_SAMPLE_FORMATS:
            raise _err(src, "vibration.sample_format", f"must be one of {sorted(AUDIO_SAMPLE_FORMATS)}", fmt)
        axes = o.get("axes", ["linear_acceleration.z"])
        if (not isinstance(axes, list) or not axes or any(a not in IMU_AXES for a in axes)
                or len(set(axes)) != len(axes)):
            raise _err(src, "vibration.axes", f"must be a non-empty list from {list(IMU_AXES)}", axes)
        names_v = o.get("channel_names")
        if names_v is not None and (not isinstance(names_v, list) or not all(isinstance(n, str) and n for n in names_v)
                                    or len(set(names_v)) != len(names_v)):
            raise _err(src, "vibration.channel_names", "must be a list of distinct names", names_v)
        scale = _number(src, "vibration.scale", o.get("scale"), positive=True, allow_none=True)
        gap = _number(src, "vibration.max_gap_s", o.get("max_gap_s", 0.25), positive=True)
        return {"vibration": VibrationSpec(topic, fs, channels, fmt, tuple(names_v) if names_v else None,
                                           tuple(axes), scale, gap, info_topic)}
    return {}


def _parse_fixes(src: str, d: dict) -> dict:
    """The position-fix topic (odometry or pose) and the fixes' frame and default sigma."""
    kw: dict = {}
    if d.get("odometry") is not None and d.get("pose") is not None:
        raise TopicMapError(f"{src}: keys 'odometry' and 'pose' are alternatives (one source of position fixes); give one")
    for kind in ("odometry", "pose"):
        if d.get(kind) is not None:
            topic, o = _entry(src, kind, d[kind], {"sigma_m"})
            sigma = _number(src, f"{kind}.sigma_m", o.get("sigma_m"), positive=True, allow_none=True)
            kw["fixes"] = FixSpec(topic, kind, sigma)
    fx = d.get("fixes") or {}
    if not isinstance(fx, dict):
        raise _err(src, "fixes", "must be a mapping with frame and/or sigma_m", fx)
    _check_keys(src, "fixes", fx, {"frame", "sigma_m"})
    frame = fx.get("frame", "initial_heading")
    if frame not in ("initial_heading", "as_recorded"):
        raise _err(src, "fixes.frame", "must be 'initial_heading' (world x along the first heading, origin at the first fix) or 'as_recorded'", frame)
    kw["fixes_frame"] = frame
    kw["fix_sigma_m"] = _number(src, "fixes.sigma_m", fx.get("sigma_m", 0.05), positive=True)

    return kw


def _parse_joint_states(src: str, d: dict) -> dict:
    """The wheel-encoder topic: joint names in wheel order, signs, velocity or position."""
    if d.get("joint_states") is not None:
        js = d["joint_states"]
        if not isinstance(js, dict):
            raise _err(src, "joint_states", "must be a mapping with topic and joints (wheel joint names in the rover's wheel order)", js)
        topic, o = _entry(src, "joint_states", js, {"joints", "signs", "source"})
        joints = o.get("joints")
        if not isinstance(joints, list) or not joints or not all(isinstance(j, str) and j for j in joints) or len(set(joints)) != len(joints):
            raise _err(src, "joint_states.joints", "must list the wheel joint names, one per rover wheel in manifest order", joints)
        signs = o.get("signs", [1.0] * len(joints))
        if not isinstance(signs, list) or len(signs) != len(joints):
            raise _err(src, "joint_states.signs", f"must be a list of {len(joints)} numbers (+1 or -1 per joint)", signs)
        signs = [_number(src, "joint_states.signs", s) for s in signs]
        source = o.get("source", "auto")
        if source not in ("auto", "velocity", "position"):
            raise _err(src, "joint_states.source", "must be 'auto', 'velocity' or 'position'", source)
        return {"joint_states": JointStateSpec(topic, tuple(joints), tuple(signs), source)}
    return {}


def _check_telemetry_columns(src: str, kw: dict) -> None:
    """telemetry.csv has every column: each must come from a topic or an explicit fill value."""
    fill = kw["telemetry_fill"]
    imu_roles = kw["imu"].roles if kw.get("imu") else ()
    if "tilt" in imu_roles or "heading" in imu_roles or kw.get("joint_states"):
        missing = []
        if "tilt" not in imu_roles and not {"pitch_rad", "roll_rad"} <= set(fill):
            missing.append("tilt (imu role 'tilt', or telemetry_fill.pitch_rad and .roll_rad)")
        if "heading" not in imu_roles and "yaw_rate_rad_s" not in fill:
            missing.append("heading rate (imu role 'heading', or telemetry_fill.yaw_rate_rad_s)")
        if not kw.get("joint_states") and "omega_rad_s" not in fill:
            missing.append("wheel rates (joint_states, or telemetry_fill.omega_rad_s)")
        if missing:
            raise TopicMapError(
                f"{src}: telemetry needs every column of telemetry.csv; missing: " + "; ".join(missing)
            )


def _parse_provenance(src: str, d: dict) -> dict:
    """Free notes copied into the log's manifest."""
    prov = d.get("provenance") or {}
    if not isinstance(prov, dict):
        raise _err(src, "provenance", "must be a mapping (free notes copied into the log's manifest)", prov)
    return dict(prov)


def load_topic_map(path) -> TopicMap:
    """Read and validate a YAML topic map file."""
    path = Path(path)
    if not path.is_file():
        raise TopicMapError(f"{path}: no such topic map file")
    try:
        d = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise TopicMapError(f"{path}: {where}not valid YAML ({getattr(exc, 'problem', exc)})") from None
    return parse_topic_map(d, source=str(path))
