"""Sensor events: the agent's inputs.

Each event is a small frozen dataclass stamped with ``t`` in seconds since the start of the
traverse. A log reader, a ROS bag importer or a live rover produce the same events, so the
agent never knows where its data came from. Array fields are read-only views so that an event
cannot be changed after it was made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "VibrationChunk",
    "Tilt",
    "WheelEncoders",
    "HeadingRate",
    "PositionFix",
    "StereoFrame",
    "SensorEvent",
]


def _frozen_array(a: np.ndarray, dtype=None) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class VibrationChunk:
    """A contiguous block of vibration samples starting at ``t``.

    ``samples`` has shape (n_samples, n_channels), float32 in sensor units (a contact
    microphone's normalised amplitude, or an IMU's m/s^2 and rad/s).
    """

    t: float
    fs_hz: float
    samples: np.ndarray
    channels: tuple[str, ...] = ()

    def __post_init__(self):
        s = np.asarray(self.samples)
        if s.ndim == 1:
            s = s[:, None]
        if s.ndim != 2:
            raise ValueError(f"VibrationChunk.samples must be (n_samples, n_channels); got shape {s.shape}")
        object.__setattr__(self, "samples", _frozen_array(s, np.float32))

    @property
    def duration_s(self) -> float:
        return self.samples.shape[0] / self.fs_hz


@dataclass(frozen=True)
class Tilt:
    """Body pitch and roll from the tilt sensor (radians; pitch positive nose up)."""

    t: float
    pitch_rad: float
    roll_rad: float


@dataclass(frozen=True)
class WheelEncoders:
    """Wheel angular rates in rad/s, one per wheel, in the order of the manifest's wheel names."""

    t: float
    omega_rad_s: tuple[float, ...]


@dataclass(frozen=True)
class HeadingRate:
    """Yaw rate about the body z axis (rad/s, counter-clockwise positive)."""

    t: float
    yaw_rate_rad_s: float


@dataclass(frozen=True)
class PositionFix:
    """A noisy position fix of the body origin in the world frame (as from visual odometry)."""

    t: float
    x_m: float
    y_m: float
    z_m: float
    sigma_m: float


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """A forward stereo frame: colour image and z-depth registered to it.

    ``colour_rgb`` is (H, W, 3) uint8; ``depth_m`` is (H, W) float32 z-depth along the optical
    axis in metres, NaN where there is no range. ``index`` is the frame's index in its log.
    """

    t: float
    index: int
    colour_rgb: np.ndarray
    depth_m: np.ndarray

    def __post_init__(self):
        c = np.asarray(self.colour_rgb)
        d = np.asarray(self.depth_m)
        if c.ndim != 3 or c.shape[2] != 3:
            raise ValueError(f"StereoFrame.colour_rgb must be (H, W, 3); got shape {c.shape}")
        if d.shape != c.shape[:2]:
            raise ValueError(
                f"StereoFrame.depth_m must match the colour image size {c.shape[:2]}; got {d.shape}"
            )
        object.__setattr__(self, "colour_rgb", _frozen_array(c, np.uint8))
        object.__setattr__(self, "depth_m", _frozen_array(d, np.float32))


SensorEvent = VibrationChunk | Tilt | WheelEncoders | HeadingRate | PositionFix | StereoFrame
