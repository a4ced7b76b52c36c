"""Rover and camera geometry: the fixed facts a log's manifest records.

Frames: world (x along the initial heading, y left, z up); body (x forward, y left, z up,
origin at the centre of the wheel contact rectangle at ground level); camera (OpenCV: x right,
y down, z along the optical axis). ``T_body_camera`` maps camera coordinates to body ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CameraModel", "RoverGeometry", "R_BODY_OPTICAL", "T_body_camera_from_mount", "rotation_rpy",
           "T_world_body_from_pose"]


def rotation_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Rotation matrix R = Rz(yaw) Ry(-pitch) Rx(roll) for a body with pitch positive nose up.

    With z up and x forward, a nose-up pitch is a negative rotation about +y.
    """
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(-pitch_rad), np.sin(-pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx



R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""Rotation from an OpenCV optical frame (x right, y down, z forward) to the body frame (x
forward, y left, z up) for a camera looking straight ahead."""


def T_body_camera_from_mount(xyz_m, pitch_down_deg: float = 0.0, yaw_left_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """Camera-to-body transform for a forward camera at ``xyz_m`` pitched down / yawed left."""
    T = np.eye(4)
    T[:3, :3] = rotation_rpy(np.radians(roll_deg), -np.radians(pitch_down_deg), np.radians(yaw_left_deg)) @ R_BODY_OPTICAL
    T[:3, 3] = np.asarray(xyz_m, dtype=float)
    return T


def T_world_body_from_pose(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """4x4 homogeneous transform from body to world coordinates."""
    T = np.eye(4)
    T[:3, :3] = rotation_rpy(roll_rad, pitch_rad, yaw_rad)
    T[:3, 3] = (x_m, y_m, z_m)
    return T


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole camera (rectified, no distortion) mounted on the body."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    T_body_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    baseline_m: float | None = None  # stereo baseline, when the log carries raw pairs

    def __post_init__(self):
        T = np.array(self.T_body_camera, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"CameraModel.T_body_camera must be 4x4; got shape {T.shape}")
        T.setflags(write=False)
        object.__setattr__(self, "T_body_camera", T)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx_px, 0, self.cx_px], [0, self.fy_px, self.cy_px], [0, 0, 1.0]])

    def rays_camera(self) -> np.ndarray:
        """(H, W, 3) direction of every pixel's ray in the camera frame, with z = 1."""
        u = np.arange(self.width_px, dtype=np.float64)
        v = np.arange(self.height_px, dtype=np.float64)
        uu, vv = np.meshgrid(u, v)
        x = (uu - self.cx_px) / self.fx_px
        y = (vv - self.cy_px) / self.fy_px
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def points_camera(self, depth_m: np.ndarray) -> np.ndarray:
        """Back-project a z-depth image to (H, W, 3) camera-frame points (NaN where no range)."""
        depth_m = np.asarray(depth_m, dtype=np.float64)
        if depth_m.shape != (self.height_px, self.width_px):
            raise ValueError(
                f"depth image must be {(self.height_px, self.width_px)} for this camera; got {depth_m.shape}"
            )
        return self.rays_camera() * depth_m[..., None]

    def to_dict(self) -> dict:
        d = {
            "width_px": self.width_px,
            "height_px": self.height_px,
            "fx_px": self.fx_px,
            "fy_px": self.fy_px,
            "cx_px": self.cx_px,
            "cy_px": self.cy_px,
            "T_body_camera": np.asarray(self.T_body_camera).tolist(),
        }
        if self.baseline_m is not None:
            d["baseline_m"] = self.baseline_m
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        return cls(
            width_px=int(d["width_px"]),
            height_px=int(d["height_px"]),
            fx_px=float(d["fx_px"]),
            fy_px=float(d["fy_px"]),
            cx_px=float(d["cx_px"]),
            cy_px=float(d["cy_px"]),
            T_body_camera=np.array(d["T_body_camera"], dtype=float),
            baseline_m=None if d.get("baseline_m") is None else float(d["baseline_m"]),
        )


@dataclass(frozen=True)
class RoverGeometry:
    """Wheel layout of the rover; positions are wheel contact points in the body frame (m)."""

    wheel_radius_m: float
    wheel_names: tuple[str, ...]
    wheel_positions_m: tuple[tuple[float, float, float], ...]
    vibration_wheel: str
    length_m: float = 0.80
    width_m: float = 0.50
    height_m: float = 0.90

    def __post_init__(self):
        if len(self.wheel_names) != len(self.wheel_positions_m):
            raise ValueError("RoverGeometry: one position per wheel name is required")
        if self.vibration_wheel not in self.wheel_names:
            raise ValueError(
                f"RoverGeometry.vibration_wheel {self.vibration_wheel!r} is not one of {self.wheel_names}"
            )

    def wheel_position(self, name: str) -> np.ndarray:
        return np.array(self.wheel_positions_m[self.wheel_names.index(name)], dtype=float)

    def to_dict(self) -> dict:
        return {
            "wheel_radius_m": self.wheel_radius_m,
            "wheel_names": list(self.wheel_names),
            "wheel_positions_m": [list(p) for p in self.wheel_positions_m],
            "vibration_wheel": self.vibration_wheel,
            "length_m": self.length_m,
            "width_m": self.width_m,
            "height_m": self.height_m,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "RoverGeometry":
        return cls(
            wheel_radius_m=float(d["wheel_radius_m"]),
            wheel_names=tuple(d["wheel_names"]),
            wheel_positions_m=tuple(tuple(float(v) for v in p) for p in d["wheel_positions_m"]),
            vibration_wheel=str(d["vibration_wheel"]),
            length_m=float(d.get("length_m", 0.8)),
            width_m=float(d.get("width_m", 0.5)),
            height_m=float(d.get("height_m", 0.9)),
        )


TORTOISE = RoverGeometry(
    wheel_radius_m=0.10,
    wheel_names=("front_left", "front_right", "rear_left", "rear_right"),
    wheel_positions_m=((0.30, 0.25, 0.0), (0.30, -0.25, 0.0), (-0.30, 0.25, 0.0), (-0.30, -0.25, 0.0)),
    vibration_wheel="front_right",
)
