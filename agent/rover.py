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
        for name, value in _camera_values(vars(self), "CameraModel.").items():
            object.__setattr__(self, name, value)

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
    def from_dict(cls, d: dict, where: str = "camera.") -> "CameraModel":
        """From a manifest's ``camera`` object; errors name the field as ``where`` + key."""
        if not isinstance(d, dict):
            raise ValueError(f"{where.rstrip('.')} must be an object; got {d!r:.60}")
        for key in ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "T_body_camera"):
            if key not in d:
                raise ValueError(f"{where}{key} is missing")
        keys = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "T_body_camera", "baseline_m")
        return cls(**_camera_values({k: d.get(k) for k in keys}, where))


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
        for name, value in _rover_values(vars(self), "RoverGeometry.").items():
            object.__setattr__(self, name, value)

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
    def from_dict(cls, d: dict, where: str = "rover.") -> "RoverGeometry":
        """From a manifest's ``rover`` object; errors name the field as ``where`` + key."""
        if not isinstance(d, dict):
            raise ValueError(f"{where.rstrip('.')} must be an object; got {d!r:.60}")
        for key in ("wheel_radius_m", "wheel_names", "wheel_positions_m", "vibration_wheel"):
            if key not in d:
                raise ValueError(f"{where}{key} is missing")
        values = {k: d[k] for k in ("wheel_radius_m", "wheel_names", "wheel_positions_m", "vibration_wheel")}
        for key, default in (("length_m", 0.80), ("width_m", 0.50), ("height_m", 0.90)):
            values[key] = d.get(key, default)
        return cls(**_rover_values(values, where))


# -- validation: one place for both constructors and from_dict ---------------------------------
_MAX_IMAGE_SIDE_PX = 65535  # what a PNG of the log format can hold in practice (and 16-bit sizes)


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _real(value, name: str, positive: bool = False) -> float:
    """A finite real number (not a bool, not a string), as float."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if ok:
        try:
            number = float(value)
        except OverflowError:
            ok = False
        else:
            ok = np.isfinite(number) and (number > 0 or not positive)
    if not ok:
        raise ValueError(f"{name} must be a {'positive ' if positive else ''}finite number; got {_shown(value)}")
    return number


def _camera_values(d: dict, where: str) -> dict:
    out = {}
    for key in ("width_px", "height_px"):
        v = d[key]
        if (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer))
                or not 1 <= v <= _MAX_IMAGE_SIDE_PX):
            raise ValueError(f"{where}{key} must be an integer from 1 to {_MAX_IMAGE_SIDE_PX}; got {_shown(v)}")
        out[key] = int(v)
    out["fx_px"] = _real(d["fx_px"], f"{where}fx_px", positive=True)
    out["fy_px"] = _real(d["fy_px"], f"{where}fy_px", positive=True)
    for key, side in (("cx_px", "width_px"), ("cy_px", "height_px")):
        v = _real(d[key], f"{where}{key}")
        if not 0 < v < out[side]:
            raise ValueError(f"{where}{key} must lie inside the image (0 < {key} < {side} = {out[side]}); got {v:g}")
        out[key] = v
    out["T_body_camera"] = _rigid_transform(d["T_body_camera"], f"{where}T_body_camera")
    b = d.get("baseline_m")
    out["baseline_m"] = None if b is None else _real(b, f"{where}baseline_m", positive=True)
    return out


def _rigid_transform(value, name: str) -> np.ndarray:
    """A 4x4 rigid transform: finite, rotation part orthonormal with det +1, last row 0 0 0 1."""
    if isinstance(value, (list, tuple)) and any(
            isinstance(x, (str, bool)) or not isinstance(x, (int, float, np.number))
            for row in value for x in (row if isinstance(row, (list, tuple)) else [row])):
        raise ValueError(f"{name} must be a 4x4 list of numbers; got {_shown(value)}")
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a 4x4 list of numbers; got {_shown(value)}") from None
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be 4x4; got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must hold finite numbers")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-9):
        raise ValueError(f"{name} must have the last row 0 0 0 1 (a rigid transform); got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), rtol=0.0, atol=1e-6) or np.linalg.det(R) <= 0:
        raise ValueError(f"{name} must be a rigid transform (its 3x3 part a rotation: orthonormal, "
                         f"determinant +1); got singular values {np.round(np.linalg.svd(R, compute_uv=False), 6).tolist()} "
                         f"and determinant {np.linalg.det(R):.6g}")
    T.setflags(write=False)
    return T


def _rover_values(d: dict, where: str) -> dict:
    out = {"wheel_radius_m": _real(d["wheel_radius_m"], f"{where}wheel_radius_m", positive=True)}
    names = d["wheel_names"]
    if (isinstance(names, (str, bytes)) or not isinstance(names, (list, tuple)) or not names
            or not all(isinstance(n, str) and n for n in names)):
        raise ValueError(f"{where}wheel_names must be a non-empty list of non-empty names; got {_shown(names)}")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if list(names).count(n) > 1})
        raise ValueError(f"{where}wheel_names must be distinct; {dup} appear more than once")
    out["wheel_names"] = tuple(names)
    positions = d["wheel_positions_m"]
    if not isinstance(positions, (list, tuple)) or len(positions) != len(names):
        raise ValueError(f"{where}wheel_positions_m must hold one [x, y, z] per wheel name ({len(names)}); "
                         f"got {_shown(positions)}")
    rows = []
    for i, p in enumerate(positions):
        if not isinstance(p, (list, tuple, np.ndarray)) or len(p) != 3:
            raise ValueError(f"{where}wheel_positions_m[{i}] must be [x, y, z] in metres; got {_shown(p)}")
        rows.append(tuple(_real(v, f"{where}wheel_positions_m[{i}]") for v in p))
    out["wheel_positions_m"] = tuple(rows)
    wheel = d["vibration_wheel"]
    if not isinstance(wheel, str) or wheel not in out["wheel_names"]:
        raise ValueError(f"{where}vibration_wheel must be one of {list(out['wheel_names'])}; got {_shown(wheel)}")
    out["vibration_wheel"] = wheel
    for key in ("length_m", "width_m", "height_m"):
        out[key] = _real(d[key], f"{where}{key}", positive=True)
    return out


TORTOISE = RoverGeometry(
    wheel_radius_m=0.10,
    wheel_names=("front_left", "front_right", "rear_left", "rear_right"),
    wheel_positions_m=((0.30, 0.25, 0.0), (0.30, -0.25, 0.0), (-0.30, 0.25, 0.0), (-0.30, -0.25, 0.0)),
    vibration_wheel="front_right",
)
