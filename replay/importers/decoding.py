"""ROS message decoding: images (raw and compressed, colour and depth), camera calibration,
orientations, audio chunks, IMU axes, covariances and wheel joints, each with one-line errors
naming the topic (:class:`replay.importers.bag.BagImportError`).

Pure functions of one message: what the import does with the values is in
:mod:`replay.importers.rosbag`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from replay.importers.bag import BagImportError
from replay.importers.topic_map import AUDIO_SAMPLE_FORMATS, TopicMap

__all__ = ["quaternion_to_roll_pitch", "quaternion_matrix", "roll_pitch_from_matrix", "yaw_from_quaternion",
           "decode_colour", "decode_depth", "header_stamp_ns", "camera_from_info", "audio_samples", "imu_axis",
           "fix_sigma_m", "wheel_rates", "wheel_positions"]


def quaternion_to_roll_pitch(x, y, z, w) -> tuple[float, float]:
    """(roll_rad, pitch_rad) of a REP-103 orientation, pitch positive nose up (ROS pitch negated)."""
    return roll_pitch_from_matrix(quaternion_matrix(x, y, z, w))


def quaternion_matrix(x, y, z, w) -> np.ndarray:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def roll_pitch_from_matrix(R: np.ndarray) -> tuple[float, float]:
    """(roll, pitch nose up) of R_world_body = Rz(yaw) Ry(-pitch) Rx(roll)."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, R[2, 0])))  # R[2, 0] = sin(pitch nose up)
    return roll, pitch


def yaw_from_quaternion(q) -> float:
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


def header_stamp_ns(msg):
    h = getattr(msg, "header", None)
    if h is None:
        return None
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def camera_from_info(msg, topic: str) -> dict:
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


def audio_samples(msg, sample_format: str, channels: int, topic: str) -> np.ndarray:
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


def imu_axis(msg, axis: str) -> float:
    group, comp = axis.split(".")
    return float(getattr(getattr(msg, group), comp))


def fix_sigma_m(cov, tmap: TopicMap) -> float:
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


def wheel_rates(msg, tmap: TopicMap, topic: str, cache: dict):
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


def wheel_positions(msg, tmap: TopicMap, topic: str, cache: dict) -> np.ndarray:
    idx = _joint_index(msg, tmap, topic, cache)
    pos = np.asarray(msg.position, dtype=float)
    if pos.size != len(msg.name):
        raise BagImportError(f"topic {topic}: JointState has {pos.size} positions for {len(msg.name)} joints")
    return pos[idx] * np.asarray(tmap.joint_states.signs)
