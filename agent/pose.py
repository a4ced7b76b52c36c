"""Pose tracking: an extended Kalman filter (filterpy) over the rover's proprioceptive sensors.

``PoseTracker`` fuses tilt (pitch, roll), wheel encoders, the heading-rate gyro and noisy
position fixes (visual odometry) into the body pose in the world frame, the true speed, the
wheel slip and their covariance. The ``predict`` -> ``update`` cycle is filterpy's; ``observe``
does both for one sensor event.

State (``x``, indices in ``STATE_NAMES``)::

    x_m, y_m, z_m       body origin in the world frame
    yaw_rad             heading (world z), pitch_rad (nose up) and roll_rad
    wheel_speed_m_s     u = r * omega, the speed the wheels' rims turn at (what encoders see)
    slip                s; the true speed along the body x axis is v = u (1 - s)
    yaw_rate_rad_s      true yaw rate
    gyro_bias_rad_s     heading-rate sensor bias

Why the wheel speed and the slip are separate states: if the encoders measured the speed
directly, the filter would pull the tracked speed towards r * omega and measured slip
(s = 1 - v / (r omega), eq. 11 of the slip paper) would collapse to about 0. Here the encoders
observe u only, the position fixes observe where the body went (so v = u (1 - s)), and the slip
is what reconciles the two. Without fixes the slip is unobservable: it stays at its prior
(``PoseConfig.initial_slip``) and its variance grows, as it should.

Motion model (body x along the slope): x' = v cos(pitch) cos(yaw), y' = v cos(pitch) sin(yaw),
z' = v sin(pitch), yaw' = yaw_rate; pitch, roll, u, s, yaw rate and gyro bias are random walks.
Everything is deterministic (no random draws); see ``docs/pose.md`` for the noise settings,
the choice of an EKF and the measured error.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from agent.events import HeadingRate, PositionFix, StereoFrame, Tilt, VibrationChunk, WheelEncoders
from agent.rover import RoverGeometry, T_world_body_from_pose
from classifiers.jit import jit

__all__ = ["PoseConfig", "PoseTracker", "Pose", "STATE_NAMES", "POSE_STATE_VERSION"]

STATE_NAMES = (
    "x_m", "y_m", "z_m", "yaw_rad", "pitch_rad", "roll_rad",
    "wheel_speed_m_s", "slip", "yaw_rate_rad_s", "gyro_bias_rad_s",
    "fix_offset_x_m", "fix_offset_y_m", "fix_offset_z_m",
)
"""Names of the entries of ``PoseTracker.x`` (and of the rows/columns of ``P``), in order."""

POSE_STATE_VERSION = 1
"""Version of the dict ``PoseTracker.get_state`` returns; ``from_state`` refuses other versions."""

_IX, _IY, _IZ, _IYAW, _IPITCH, _IROLL, _IU, _IS, _IWZ, _IBG, _IOX, _IOY, _IOZ = range(len(STATE_NAMES))
_N = len(STATE_NAMES)
_SENSORS = ("tilt", "wheel_encoders", "heading_rate", "position_fix")
_SIGNED = ("initial_yaw_rad", "initial_slip")
_NON_NEGATIVE = ("position_noise_m", "yaw_noise_rad", "tilt_noise_rad", "wheel_speed_noise_m_s", "slip_noise",
                 "yaw_rate_noise_rad_s", "gyro_bias_noise_rad_s", "fix_drift_noise_m", "fix_gate_chi2",
                 "initial_fix_offset_std_m")


def _setting(default, doc: str):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class PoseConfig:
    """Every noise setting of the pose filter (SI units; ``to_dict``/``from_dict`` for config files;
    each field's description is in its ``metadata["doc"]``).

    Process noise is given as random-walk densities: a state with density q gains variance
    q^2 * dt over dt seconds. Measurement noise is one standard deviation per reading.
    The defaults fit the simulator's sensors (``replay/sim/motion.py``) and a slow rover
    (cm/s); ``docs/pose.md`` gives the reasoning and the measured error they give.
    """

    # -- process noise (per sqrt(second)) ---------------------------------------------------
    position_noise_m: float = _setting(0.003, "model error of the position integration, e.g. sideways skid (m/sqrt(s))")
    yaw_noise_rad: float = _setting(0.0005, "model error of the heading integration (rad/sqrt(s))")
    tilt_noise_rad: float = _setting(
        0.05, "how fast pitch and roll may change (rad/sqrt(s)); crossing a rock changes them within seconds")
    wheel_speed_noise_m_s: float = _setting(
        0.002, "how fast the wheel rim speed u = r omega may change (m/s/sqrt(s)); the speed controller's doing")
    slip_noise: float = _setting(0.04, "how fast the slip ratio may change (1/sqrt(s)); slip varies over tens of cm")
    yaw_rate_noise_rad_s: float = _setting(0.002, "how fast the true yaw rate may change (rad/s/sqrt(s)); steering")
    gyro_bias_noise_rad_s: float = _setting(1e-5, "drift of the heading-rate gyro's bias (rad/s/sqrt(s))")
    fix_drift_noise_m: float = _setting(
        0.003, "drift of the position fixes' offset from the true position (m/sqrt(s)); visual odometry "
               "drifts like a random walk (0: fixes have white noise only)")
    # -- measurement noise (one standard deviation) -----------------------------------------
    tilt_sigma_rad: float = _setting(0.003, "tilt sensor pitch and roll noise (rad)")
    heading_rate_sigma_rad_s: float = _setting(0.001, "heading-rate gyro noise (rad/s)")
    wheel_rate_sigma_rad_s: float = _setting(
        0.012, "noise of the mean wheel angular rate (rad/s); the simulator's encoders are quantised to "
               "2 pi / 4096 * 25 = 0.038 rad/s, a uniform error of std 0.011 rad/s")
    fix_sigma_scale: float = _setting(1.0, "position fixes are trusted with std fix_sigma_scale * PositionFix.sigma_m per axis")
    fix_gate_chi2: float = _setting(
        0.0, "reject a fix whose squared Mahalanobis distance exceeds this (3 degrees of freedom; 0: keep every fix)")
    use_position_fixes: bool = _setting(True, "false: ignore position fixes (dead reckoning from wheels, gyro and tilt)")
    # -- initial state ----------------------------------------------------------------------
    initial_position_m: tuple[float, float, float] = _setting(
        (0.0, 0.0, 0.0), "start position (m); the world frame is the rover's start pose (agent/rover.py)")
    initial_yaw_rad: float = _setting(0.0, "start heading (rad)")
    initial_slip: float = _setting(0.0, "slip assumed until fixes say otherwise (dead reckoning keeps it)")
    initial_position_std_m: float = _setting(0.05, "std of the start position, per axis (m)")
    initial_yaw_std_rad: float = _setting(0.005, "std of the start heading (rad)")
    initial_tilt_std_rad: float = _setting(0.1, "std of the start pitch and roll (rad)")
    initial_wheel_speed_std_m_s: float = _setting(0.1, "std of the start wheel rim speed (m/s)")
    initial_slip_std: float = _setting(0.1, "std of the start slip")
    initial_yaw_rate_std_rad_s: float = _setting(0.01, "std of the start yaw rate (rad/s)")
    initial_gyro_bias_std_rad_s: float = _setting(0.001, "std of the gyro bias at the start (rad/s)")
    initial_fix_offset_std_m: float = _setting(
        0.0, "std of the fixes' offset at the start, per axis (m); 0: fixes start in the world frame", )
    # -- integration ------------------------------------------------------------------------
    max_predict_step_s: float = _setting(0.25, "a longer prediction is integrated in steps of at most this (s)")

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "use_position_fixes":
                if not isinstance(v, bool):
                    raise ValueError(f"PoseConfig.use_position_fixes must be true or false; got {v!r}")
                continue
            if f.name == "initial_position_m":
                try:
                    p = tuple(float(c) for c in v)
                except (TypeError, ValueError):
                    p = ()
                if len(p) != 3 or not all(math.isfinite(c) for c in p):
                    raise ValueError(f"PoseConfig.initial_position_m must be 3 finite numbers; got {v!r}")
                object.__setattr__(self, f.name, p)
                continue
            try:
                fv = float(v)
            except (TypeError, ValueError):
                fv = math.nan
            if isinstance(v, bool) or not math.isfinite(fv):
                raise ValueError(f"PoseConfig.{f.name} must be a finite number; got {v!r}")
            if f.name in _NON_NEGATIVE and fv < 0.0:
                raise ValueError(f"PoseConfig.{f.name} must be >= 0; got {v!r}")
            if f.name not in _NON_NEGATIVE and f.name not in _SIGNED and fv <= 0.0:
                raise ValueError(f"PoseConfig.{f.name} must be positive; got {v!r}")
            object.__setattr__(self, f.name, fv)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["initial_position_m"] = list(self.initial_position_m)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PoseConfig":
        """Settings from a dict (e.g. a config file's ``pose`` section); unknown keys are an error."""
        if not isinstance(d, dict):
            raise ValueError(f"pose config must be a mapping of setting names to values; got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"pose config: unknown setting(s) {', '.join(unknown)}; expected some of {', '.join(sorted(known))}")
        return cls(**d)


@dataclass(frozen=True)
class Pose:
    """The tracked pose at ``t_s``: position, attitude, speeds, slip and their standard deviations."""

    t_s: float
    x_m: float
    y_m: float
    z_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    speed_m_s: float
    """True speed along the body x axis, v = u (1 - s)."""
    yaw_rate_rad_s: float
    wheel_speed_m_s: float
    """Wheel rim speed u = r omega (from the encoders)."""
    slip: float
    x_std_m: float
    y_std_m: float
    z_std_m: float
    roll_std_rad: float
    pitch_std_rad: float
    yaw_std_rad: float
    speed_std_m_s: float
    slip_std: float

    def T_world_body(self) -> np.ndarray:
        """(4, 4) body-to-world transform of this pose."""
        return T_world_body_from_pose(self.x_m, self.y_m, self.z_m, self.roll_rad, self.pitch_rad, self.yaw_rad)

    def to_dict(self) -> dict:
        return asdict(self)


class _RoverEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the rover's motion as ``predict_x`` and a fast update for sparse rows.

    ``predict`` is filterpy's (``F`` and ``Q`` set by the caller). Every measurement here is
    linear with independent noise, so ``update_scalar`` fuses it one row at a time: a row of H
    with one or two non-zero entries costs a few vector operations instead of filterpy's general
    ``update`` (matrix inverse, Joseph form, deep copies: about 5x the time per reading at 25 Hz x 3
    sensors). Both give the same posterior (tested against ``ExtendedKalmanFilter.update``).
    """

    dt_s = 0.0

    def predict_x(self, u=0):
        self.x = _propagate(self.x, self.dt_s)

    def update_scalar(self, z: float, idx, h: tuple[float, ...], r: float) -> None:
        """Fuse z = sum_k h[k] x[idx[k]] + noise of variance r (filterpy names: y, S, K).

        One-entry rows and two-entry rows of ones (the gyro, the fixes) go through one compiled
        call (:func:`_row_update`, the same operations in the same order, so the same bits as
        :meth:`update_scalar_reference`; tested); any other row through the reference."""
        if len(idx) == 1:
            i0, i1, h0 = int(idx[0]), -1, float(h[0])
        elif len(idx) == 2 and h[0] == 1.0 and h[1] == 1.0:
            i0, i1, h0 = int(idx[0]), int(idx[1]), 1.0
        else:
            self.update_scalar_reference(z, idx, h, r)
            return
        self._row(float(z), i0, i1, h0, float(r))

    def update_two_scalars(self, z0: float, i0: int, z1: float, i1: int, r: float) -> None:
        """Two one-entry rows of coefficient 1 and variance r (tilt's pitch, then roll): the same
        as two :meth:`update_scalar` calls, in one compiled call."""
        K = self._gain()
        self.y, self.S = _two_rows_update(self.x, self.P, float(z0), int(i0), float(z1), int(i1), float(r), K)
        self.K = K
        self.x_post, self.P_post = self.x, self.P

    def _row(self, z: float, i0: int, i1: int, h0: float, r: float) -> None:
        K = self._gain()
        self.y, self.S = _row_update(self.x, self.P, z, i0, i1, h0, r, K)
        self.K = K
        self.x_post, self.P_post = self.x, self.P

    def _gain(self) -> np.ndarray:
        """The gain's array, reused (the compiled updates write x, P and K in place: no new
        arrays per reading; ``predict`` makes fresh x and P, which the updates then change)."""
        K = getattr(self, "_K_buf", None)
        if K is None or K.shape[0] != self.x.shape[0]:
            K = self._K_buf = np.empty(self.x.shape[0])
        return K

    def update_scalar_reference(self, z: float, idx, h: tuple[float, ...], r: float) -> None:
        """:meth:`update_scalar` in numpy operations (any row; the definition)."""
        P, x = self.P, self.x
        if len(idx) == 1:
            i, hi = idx[0], h[0]
            PHT = P[:, i] * hi
            y = z - hi * float(x[i])
            S = hi * float(PHT[i]) + r
        else:
            hv = np.asarray(h)
            PHT = P[:, idx] @ hv
            y = z - float(x[idx] @ hv)
            S = float(PHT[idx] @ hv) + r
        K = PHT * (1.0 / S)
        self.x = x + K * y
        # P - K S K^T written as P - g g^T with g = PHT / sqrt(S): exactly symmetric (a * b == b * a)
        g = PHT * (1.0 / math.sqrt(S))
        self.P = P - g[:, None] * g[None, :]
        self.y, self.S, self.K = y, S, K
        self.x_post, self.P_post = self.x, self.P


@jit
def _row_update(x, P, z, i0, i1, h0, r, K):
    """One scalar update in place (x, P; the gain into K), ``update_scalar_reference``'s
    operations element by element: row h0 e_i0 (i1 < 0) or e_i0 + e_i1 (h = 1 exactly, so
    h x = x: the dot products are sums). Returns (y, S)."""
    n = x.shape[0]
    pht = np.empty(n)
    if i1 < 0:
        for k in range(n):
            pht[k] = P[k, i0] * h0
        y = z - h0 * x[i0]
        S = h0 * pht[i0] + r
    else:
        for k in range(n):
            pht[k] = P[k, i0] + P[k, i1]
        y = z - (x[i0] + x[i1])
        S = (pht[i0] + pht[i1]) + r
    inv_s = 1.0 / S
    inv_sqrt_s = 1.0 / np.sqrt(S)
    g = np.empty(n)
    for k in range(n):
        K[k] = pht[k] * inv_s
        x[k] = x[k] + K[k] * y
        g[k] = pht[k] * inv_sqrt_s
    for a in range(n):
        for b in range(n):
            P[a, b] = P[a, b] - g[a] * g[b]
    return y, S


@jit
def _two_rows_update(x, P, z0, i0, z1, i1, r, K):
    """:func:`_row_update` of the row e_i0 (measurement z0), then of e_i1 (z1), both variance r."""
    _row_update(x, P, z0, i0, -1, 1.0, r, K)
    return _row_update(x, P, z1, i1, -1, 1.0, r, K)


def _propagate(x: np.ndarray, dt: float) -> np.ndarray:
    yaw, pitch, u, s = float(x[_IYAW]), float(x[_IPITCH]), float(x[_IU]), float(x[_IS])
    v_dt = u * (1.0 - s) * dt
    cp = math.cos(pitch)
    out = x.copy()
    out[_IX] += v_dt * cp * math.cos(yaw)
    out[_IY] += v_dt * cp * math.sin(yaw)
    out[_IZ] += v_dt * math.sin(pitch)
    out[_IYAW] += float(x[_IWZ]) * dt
    return out


def _jacobian(x: np.ndarray, dt: float) -> np.ndarray:
    """d(_propagate)/dx at x."""
    yaw, pitch, u, s = float(x[_IYAW]), float(x[_IPITCH]), float(x[_IU]), float(x[_IS])
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    k = 1.0 - s
    v_dt = u * k * dt
    F = np.eye(_N)
    F[_IX, _IYAW] = -v_dt * cp * sy
    F[_IX, _IPITCH] = -v_dt * sp * cy
    F[_IX, _IU] = k * dt * cp * cy
    F[_IX, _IS] = -u * dt * cp * cy
    F[_IY, _IYAW] = v_dt * cp * cy
    F[_IY, _IPITCH] = -v_dt * sp * sy
    F[_IY, _IU] = k * dt * cp * sy
    F[_IY, _IS] = -u * dt * cp * sy
    F[_IZ, _IPITCH] = v_dt * cp
    F[_IZ, _IU] = k * dt * sp
    F[_IZ, _IS] = -u * dt * sp
    F[_IYAW, _IWZ] = dt
    return F


def _finite(name: str, value, t=None) -> float:
    v = float(value)
    if not math.isfinite(v):
        at = "" if t is None else f" at t={t}"
        raise ValueError(f"PoseTracker: {name}{at} must be finite; got {value}")
    return v


class PoseTracker:
    """Tracks the rover's pose from tilt, wheel encoders, heading rate and position fixes (EKF).

    ``observe(event)`` = ``predict(event.t)`` then ``update(event)``; events that carry no pose
    information (vibration, stereo frames) are ignored. Events must come in time order: a time
    that goes backwards, or the same sensor twice at one time, raises ``ValueError``. ``t_s`` is
    None until the first event (the filter starts at that time from the initial state).
    """

    def __init__(self, rover: RoverGeometry, config: PoseConfig | None = None):
        if not isinstance(rover, RoverGeometry):
            raise TypeError(f"PoseTracker: rover must be a RoverGeometry; got {type(rover).__name__}")
        self.rover = rover
        self._wheel_xyz: dict[str, np.ndarray] = {}
        self.config = PoseConfig() if config is None else config
        if not isinstance(self.config, PoseConfig):
            raise TypeError(f"PoseTracker: config must be a PoseConfig; got {type(self.config).__name__}")
        c = self.config
        self._r = float(rover.wheel_radius_m)
        self._n_wheels = len(rover.wheel_names)
        mean_y = float(np.mean([p[1] for p in rover.wheel_positions_m]))
        # measurement rows (all linear in the state): (state indices, coefficients, variance)
        self._tilt_var = c.tilt_sigma_rad**2
        self._gyro_row = ([_IWZ, _IBG], (1.0, 1.0), c.heading_rate_sigma_rad_s**2)
        if mean_y == 0.0:  # mean wheel rate = (u - yaw_rate * mean wheel y) / r (skid steer)
            self._wheel_row = ((_IU,), (1.0 / self._r,), c.wheel_rate_sigma_rad_s**2)
        else:
            self._wheel_row = ([_IU, _IWZ], (1.0 / self._r, -mean_y / self._r), c.wheel_rate_sigma_rad_s**2)
        self._H_fix = np.zeros((3, _N))
        for i in range(3):
            self._H_fix[i, i] = self._H_fix[i, _IOX + i] = 1.0
        q = np.zeros(_N)
        q[[_IX, _IY, _IZ]] = c.position_noise_m**2
        q[_IYAW] = c.yaw_noise_rad**2
        q[[_IPITCH, _IROLL]] = c.tilt_noise_rad**2
        q[_IU] = c.wheel_speed_noise_m_s**2
        q[_IS] = c.slip_noise**2
        q[_IWZ] = c.yaw_rate_noise_rad_s**2
        q[_IBG] = c.gyro_bias_noise_rad_s**2
        q[[_IOX, _IOY, _IOZ]] = c.fix_drift_noise_m**2
        self._q_density = q
        self._q_dt, self._Q = None, None

        self.ekf = _RoverEKF(dim_x=_N, dim_z=1)
        x0 = np.zeros(_N)
        x0[[_IX, _IY, _IZ]] = c.initial_position_m
        x0[_IYAW] = c.initial_yaw_rad
        x0[_IS] = c.initial_slip
        sd = np.zeros(_N)
        sd[[_IX, _IY, _IZ]] = c.initial_position_std_m
        sd[_IYAW] = c.initial_yaw_std_rad
        sd[[_IPITCH, _IROLL]] = c.initial_tilt_std_rad
        sd[_IU] = c.initial_wheel_speed_std_m_s
        sd[_IS] = c.initial_slip_std
        sd[_IWZ] = c.initial_yaw_rate_std_rad_s
        sd[_IBG] = c.initial_gyro_bias_std_rad_s
        sd[[_IOX, _IOY, _IOZ]] = c.initial_fix_offset_std_m
        self.ekf.x = x0
        self.ekf.P = np.diag(sd**2)
        self.t_s: float | None = None
        self._last_t = {k: -math.inf for k in _SENSORS}
        self.n_updates = {k: 0 for k in _SENSORS}
        self.n_fixes_rejected = 0

    # -- filterpy names --------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """State vector (``STATE_NAMES`` order)."""
        return self.ekf.x

    @property
    def P(self) -> np.ndarray:
        """State covariance."""
        return self.ekf.P

    # -- the cycle -------------------------------------------------------------------------
    def predict(self, t_s: float) -> None:
        """Propagate the state and covariance to time ``t_s`` (seconds; never backwards)."""
        t = _finite("predict time t_s", t_s)
        if self.t_s is None:
            self.t_s = t
            return
        if t < self.t_s:
            raise ValueError(f"PoseTracker: time goes backwards: t_s={t!r} is before the filter time {self.t_s!r}")
        total = t - self.t_s
        if total == 0.0:
            return
        n = max(1, int(math.ceil(total / self.config.max_predict_step_s - 1e-9)))
        dt = total / n
        ekf = self.ekf
        ekf.dt_s = dt
        dt_q = round(dt, 9)  # Q from dt rounded to 1 ns: cached across steps, a pure function of dt
        if dt_q != self._q_dt:
            self._q_dt, self._Q = dt_q, np.diag(self._q_density * dt_q)
        ekf.Q = self._Q
        for _ in range(n):
            ekf.F = _jacobian(ekf.x, dt)
            ekf.predict()
        self.t_s = t

    def update(self, event) -> None:
        """Fuse one measurement taken at the filter's current time (call ``predict(event.t)`` first)."""
        kind = _kind(event)
        if kind is None:
            raise TypeError(
                f"PoseTracker.update: expected a Tilt, WheelEncoders, HeadingRate or PositionFix event; got {type(event).__name__}"
            )
        self._update(event, kind)

    def _update(self, event, kind: str) -> None:
        t = _finite(f"{type(event).__name__}.t", event.t)
        if self.t_s is None:
            self.t_s = t
        if t != self.t_s:
            raise ValueError(
                f"PoseTracker: {type(event).__name__} at t={t!r} but the filter is at t={self.t_s!r}; "
                "call predict(event.t) first (observe does both)"
            )
        if t <= self._last_t[kind]:
            raise ValueError(
                f"PoseTracker: {type(event).__name__} at t={t!r} repeats or precedes the previous one at t={self._last_t[kind]!r}"
            )
        ekf = self.ekf
        if kind == "tilt":
            pitch = _finite("Tilt.pitch_rad", event.pitch_rad, t)
            roll = _finite("Tilt.roll_rad", event.roll_rad, t)
            ekf.update_two_scalars(pitch, _IPITCH, roll, _IROLL, self._tilt_var)
        elif kind == "heading_rate":
            ekf.update_scalar(_finite("HeadingRate.yaw_rate_rad_s", event.yaw_rate_rad_s, t), *self._gyro_row)
        elif kind == "wheel_encoders":
            omega = event.omega_rad_s
            if len(omega) != self._n_wheels:
                raise ValueError(
                    f"PoseTracker: WheelEncoders at t={t!r} must hold {self._n_wheels} rates "
                    f"({', '.join(self.rover.wheel_names)}); got {len(omega)}"
                )
            mean = sum(_finite("WheelEncoders.omega_rad_s", w, t) for w in omega) / self._n_wheels
            ekf.update_scalar(mean, *self._wheel_row)
        else:
            xyz = [_finite(f"PositionFix.{n}", getattr(event, n), t) for n in ("x_m", "y_m", "z_m")]
            sigma = _finite("PositionFix.sigma_m", event.sigma_m, t)
            if sigma <= 0:
                raise ValueError(f"PoseTracker: PositionFix.sigma_m at t={t!r} must be positive; got {event.sigma_m}")
            self._last_t[kind] = t
            if not self.config.use_position_fixes:
                return
            var = (self.config.fix_sigma_scale * sigma) ** 2
            gate = self.config.fix_gate_chi2
            if gate > 0:
                H = self._H_fix
                y = np.array(xyz) - H @ ekf.x
                S = H @ ekf.P @ H.T + np.eye(3) * var
                if float(y @ np.linalg.solve(S, y)) > gate:
                    self.n_fixes_rejected += 1
                    return
            for i, zi in enumerate(xyz):  # a fix sees position + its drifting offset; axes independent:
                ekf.update_scalar(zi, [i, _IOX + i], (1.0, 1.0), var)  # three scalar updates = one 3-D update
        self._last_t[kind] = t
        self.n_updates[kind] += 1

    def observe(self, event) -> None:
        """``predict(event.t)`` then ``update(event)``; vibration chunks and stereo frames are ignored."""
        if isinstance(event, (VibrationChunk, StereoFrame)):
            return
        kind = _kind(event)
        if kind is None:
            raise TypeError(f"PoseTracker.observe: not a sensor event: {type(event).__name__}")
        self.predict(event.t)
        self._update(event, kind)


    # -- results ---------------------------------------------------------------------------
    def pose(self) -> Pose:
        """The current estimate with standard deviations."""
        P = self.ekf.P
        x = self.ekf.x.tolist()
        var = P.diagonal().tolist()
        sd = [math.sqrt(v) if v > 0.0 else 0.0 for v in var]
        u, s = x[_IU], x[_IS]
        # v = u (1 - s): var(v) = (1 - s)^2 var(u) - 2 (1 - s) u cov(u, s) + u^2 var(s)
        var_v = (1.0 - s) ** 2 * var[_IU] - 2.0 * (1.0 - s) * u * float(P[_IU, _IS]) + u * u * var[_IS]
        return Pose(
            t_s=math.nan if self.t_s is None else float(self.t_s),
            x_m=x[_IX], y_m=x[_IY], z_m=x[_IZ], roll_rad=x[_IROLL], pitch_rad=x[_IPITCH], yaw_rad=x[_IYAW],
            speed_m_s=u * (1.0 - s), yaw_rate_rad_s=x[_IWZ], wheel_speed_m_s=u, slip=s,
            x_std_m=sd[_IX], y_std_m=sd[_IY], z_std_m=sd[_IZ],
            roll_std_rad=sd[_IROLL], pitch_std_rad=sd[_IPITCH], yaw_std_rad=sd[_IYAW],
            speed_std_m_s=math.sqrt(max(var_v, 0.0)), slip_std=sd[_IS],
        )

    def speed_m_s(self) -> float:
        """The tracked speed along the body x axis, v = u (1 - s): ``pose().speed_m_s`` without
        the standard deviations (the slip meter asks at every encoder reading)."""
        u, s = float(self.ekf.x[_IU]), float(self.ekf.x[_IS])
        return u * (1.0 - s)

    def position_xy_m(self) -> tuple[float, float]:
        """The tracked body origin's world (x, y): ``pose().x_m, pose().y_m``."""
        x = self.ekf.x
        return float(x[_IX]), float(x[_IY])

    def T_world_body(self) -> np.ndarray:
        """(4, 4) body-to-world transform of the current estimate."""
        x = self.ekf.x.tolist()
        return T_world_body_from_pose(x[_IX], x[_IY], x[_IZ], x[_IROLL], x[_IPITCH], x[_IYAW])

    def wheel_contact_world(self, wheel: str | None = None) -> np.ndarray:
        """World (x, y, z) of a wheel's contact point (default: the vibration wheel's)."""
        return self._contact(self.pose_tuple(), wheel)

    def pose_tuple(self) -> tuple[float, float, float, float, float, float]:
        """The current (x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad), for :meth:`contact_of_pose`."""
        x = self.ekf.x.tolist()
        return x[_IX], x[_IY], x[_IZ], x[_IROLL], x[_IPITCH], x[_IYAW]

    def contact_of_pose(self, pose: tuple, wheel: str | None = None) -> tuple[float, float]:
        """World (x, y) of a wheel's contact point for a :meth:`pose_tuple` recorded earlier:
        exactly what :meth:`wheel_contact_world` gave then."""
        p = self._contact(pose, wheel)
        return float(p[0]), float(p[1])

    def _contact(self, pose: tuple, wheel: str | None) -> np.ndarray:
        name = self.rover.vibration_wheel if wheel is None else wheel
        p = self._wheel_xyz.get(name)  # the positions are fixed
        if p is None:
            if name not in self.rover.wheel_names:
                raise ValueError(f"PoseTracker: wheel must be one of {', '.join(self.rover.wheel_names)}; got {name!r}")
            p = self._wheel_xyz[name] = self.rover.wheel_position(name)
        T = T_world_body_from_pose(*pose)
        return T[:3, :3] @ p + T[:3, 3]

    # -- checkpoints -----------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue exactly: JSON-able values plus the arrays ``x`` and ``P``."""
        return {
            "kind": "tortoise.pose_tracker",
            "version": POSE_STATE_VERSION,
            "rover": self.rover.to_dict(),
            "config": self.config.to_dict(),
            "t_s": self.t_s,
            "x": self.ekf.x.copy(),
            "P": self.ekf.P.copy(),
            "last_event_t_s": {k: (None if v == -math.inf else v) for k, v in self._last_t.items()},
            "n_updates": dict(self.n_updates),
            "n_fixes_rejected": self.n_fixes_rejected,
        }

    @classmethod
    def from_state(cls, state: dict) -> "PoseTracker":
        """A tracker that continues exactly where the one that wrote ``state`` stopped."""
        if not isinstance(state, dict) or state.get("kind") != "tortoise.pose_tracker":
            raise ValueError("pose tracker state: field 'kind' must be 'tortoise.pose_tracker'")
        if state.get("version") != POSE_STATE_VERSION:
            raise ValueError(f"pose tracker state: field 'version' must be {POSE_STATE_VERSION}; got {state.get('version')!r}")

        def field(name, convert):
            """``convert(state[name])``; one ValueError naming the field when it is missing or malformed."""
            if name not in state:
                raise ValueError(f"pose tracker state: field {name!r} is missing")
            try:
                return convert(state[name])
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"pose tracker state: field {name!r} is malformed ({exc})") from None

        tracker = cls(field("rover", RoverGeometry.from_dict), field("config", lambda d: PoseConfig.from_dict(dict(d))))
        x = field("x", lambda v: np.array(v, dtype=np.float64).reshape(-1))
        P = field("P", lambda v: np.array(v, dtype=np.float64))
        last = field("last_event_t_s", lambda d: {k: (None if d[k] is None else float(d[k])) for k in _SENSORS})
        n_updates = field("n_updates", lambda d: {k: int(d[k]) for k in _SENSORS})
        n_rejected = field("n_fixes_rejected", int)
        t_s = field("t_s", lambda v: None if v is None else float(v))
        if x.shape != (_N,) or P.shape != (_N, _N) or not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ValueError(f"pose tracker state: fields 'x' and 'P' must be finite, shapes ({_N},) and ({_N}, {_N}); "
                             f"got {x.shape} and {P.shape}")
        tracker.ekf.x = x
        tracker.ekf.P = P
        tracker.t_s = None if t_s is None else float(t_s)
        tracker._last_t = {k: (-math.inf if v is None else float(v)) for k, v in last.items()}
        tracker.n_updates = n_updates
        tracker.n_fixes_rejected = n_rejected
        return tracker


def _kind(event) -> str | None:
    if isinstance(event, Tilt):
        return "tilt"
    if isinstance(event, WheelEncoders):
        return "wheel_encoders"
    if isinstance(event, HeadingRate):
        return "heading_rate"
    if isinstance(event, PositionFix):
        return "position_fix"
    return None
