"""The rover's true motion along the path, and the proprioceptive sensors that observe it.

The rover drives along the world's planned path (``replay.sim.path``; straight along world +x
by default), its body origin on the centre line and its heading along the tangent. Its body
follows the ground: each wheel rests on the highest point of the heightmap under its contact
patch, the body origin is the mean of the four contact heights, pitch comes from front vs rear
and roll from left vs right contacts. On a curve the yaw rate is the path's curvature times the
speed along it, and each wheel turns at the rate of its own arc (outer wheels faster, as the
differential of a skid-steered or Ackermann rover makes them), so heading rate, encoders and
pose agree.

Slip follows the per-terrain slip-vs-slope laws (``slip``), averaged over the four wheels'
terrains, plus spatially correlated noise. A speed controller holds the commanded 3 cm/s: it
raises the wheel rate to compensate for the slip it estimates (first-order lag, as from visual
odometry), up to 3x the nominal rate; the true speed is v = r omega (1 - s).

Sensors: tilt (pitch, roll) with noise and bias, wheel encoders (rad/s per wheel, quantisation
and noise), heading rate (gyro noise and bias), all at ``telemetry_hz``; position fixes at 1 Hz
with white noise plus a slowly drifting offset, as from visual odometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.rover import RoverGeometry
from replay.sim.slip import MAX_SLIP, SLIP_NOISE_SD, slip_mean
from replay.sim.world import TERRAIN_NAMES, World

__all__ = ["Trajectory", "simulate_motion", "telemetry", "position_fixes", "PROFILE_STEP_M"]

PROFILE_STEP_M = 0.005
MOTION_WINDOW_M = 10.0  # path length per ground window when the world is built window by window


@dataclass
class Trajectory:
    """True state sampled at the telemetry rate (all arrays of length n, world frame)."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    speed_m_s: np.ndarray
    omega_rad_s: np.ndarray  # wheel rate at the body's centre line (each wheel: times wheel_rate_factor)
    wheel_angle_rad: np.ndarray  # integrated wheel rotation (for grouser impacts)
    slip: np.ndarray
    slope_deg: np.ndarray
    terrain: np.ndarray  # class id under the vibration wheel (majority of its contact patch)
    contact_fractions: np.ndarray  # (n, n_classes) fraction of the vibration wheel's patch per class
    vib_wheel_x_m: np.ndarray  # along-track position (arc length) of the vibration wheel's contact
    s_m: np.ndarray | None = None  # arc length of the body origin along the path
    yaw_rate_rad_s: np.ndarray | None = None  # true heading rate (curvature x speed along the path)
    wheel_rate_factor: np.ndarray | None = None  # (n, n_wheels): each wheel's rate / omega_rad_s

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def T_world_body(self, t_s: float) -> np.ndarray:
        from agent.rover import T_world_body_from_pose

        i = lambda a: float(np.interp(t_s, self.t_s, a))  # noqa: E731
        return T_world_body_from_pose(i(self.x_m), i(self.y_m), i(self.z_m), i(self.roll_rad), i(self.pitch_rad), i(self.yaw_rad))


def _contact_heights(world: World, xs, ys, heading, px, py, half_len=0.03, half_wid=0.04):
    """Highest ground under the contact patch of a wheel at body (px, py) of bodies at (xs, ys, heading)."""
    c, s = np.cos(heading), np.sin(heading)
    best = np.full(xs.shape, -np.inf)
    for dx in (-half_len, 0.0, half_len):
        for dy in (-half_wid, half_wid):
            bx, by = px + dx, py + dy
            best = np.maximum(best, world.height_at(xs + c * bx - s * by, ys + s * bx + c * by))
    return best


def _wheel_xy(xs, ys, heading, px, py):
    c, s = np.cos(heading), np.sin(heading)
    return xs + c * px - s * py, ys + s * px + c * py


def _profiles(world: World, rover: RoverGeometry, path, ss) -> dict:
    """Ground under the wheels of a body at arc lengths ``ss``: height, pitch, roll, slip law, contact classes."""
    n_cls = len(TERRAIN_NAMES)
    bx, by, bh, _ = path.at(ss)
    pos = {name: rover.wheel_position(name) for name in rover.wheel_names}
    zc = {name: _contact_heights(world, bx, by, bh, p[0], p[1]) for name, p in pos.items()}
    front = [n for n, p in pos.items() if p[0] > 0]
    rear = [n for n, p in pos.items() if p[0] <= 0]
    left = [n for n, p in pos.items() if p[1] > 0]
    right = [n for n, p in pos.items() if p[1] <= 0]
    mean = lambda names: np.mean([zc[n] for n in names], axis=0)  # noqa: E731
    wheelbase = np.mean([pos[n][0] for n in front]) - np.mean([pos[n][0] for n in rear])
    track = np.mean([pos[n][1] for n in left]) - np.mean([pos[n][1] for n in right])
    pitch = np.arctan((mean(front) - mean(rear)) / wheelbase)
    out = {"z": mean(rover.wheel_names), "pitch": pitch, "roll": np.arctan((mean(left) - mean(right)) / track)}
    # terrain per wheel and slip law averaged over the wheels
    slope = np.degrees(pitch)
    s_prof = np.zeros_like(ss)
    sd_prof = np.zeros_like(ss)
    sds = np.array([SLIP_NOISE_SD[n] for n in TERRAIN_NAMES])
    for name, p in pos.items():
        cls = world.class_at(*_wheel_xy(bx, by, bh, p[0], p[1]))
        s_prof += slip_mean(cls, slope) / len(pos)
        sd_prof += sds[cls] / len(pos)
    out["slip"], out["slip_sd"] = s_prof, sd_prof
    # vibration wheel contact patch: class fractions
    vw = pos[rover.vibration_wheel]
    frac = np.zeros((ss.size, n_cls))
    n_samp = 0
    for dx in np.linspace(-0.03, 0.03, 5):
        for dy in (-0.04, 0.0, 0.04):
            c = world.class_at(*_wheel_xy(bx, by, bh, vw[0] + dx, vw[1] + dy))
            frac[np.arange(ss.size), c] += 1
            n_samp += 1
    out["frac"] = frac / n_samp
    return out


def simulate_motion(world: World, rover: RoverGeometry, length_m: float, speed_m_s: float,
                    rng: np.random.Generator, telemetry_hz: float = 25.0) -> Trajectory:
    """Drive the world's path from s = 0 to s = ``length_m``; return the true state at ``telemetry_hz``.

    ``world``: a ``World``, or a ``WorldSpec`` whose ground under the wheels is then built in
    windows of ``MOTION_WINDOW_M`` of path (memory bounded on any length)."""
    from replay.sim.path import make_path

    path = world.path if world.path is not None else make_path("straight", length_m, None)
    ss = np.arange(0.0, length_m + 0.2, PROFILE_STEP_M)  # arc length of the body origin
    if isinstance(world, World):
        prof = _profiles(world, rover, path, ss)
    else:  # a WorldSpec: the ground under the wheels, window by window (memory bounded on any length)
        parts = []
        for a in np.arange(0.0, ss[-1] + 1e-9, MOTION_WINDOW_M):
            sel = ss[(ss >= a) & (ss < a + MOTION_WINDOW_M)]
            if sel.size:
                ground = world.build(world.strip_box(a - 1.0, a + MOTION_WINDOW_M + 1.0, 1.5))
                parts.append(_profiles(ground, rover, path, sel))
        prof = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    z_prof, pitch_prof, roll_prof = prof["z"], prof["pitch"], prof["roll"]
    slope_prof = np.degrees(pitch_prof)
    s_prof, sd_prof, frac = prof["slip"], prof["slip_sd"], prof["frac"]
    pos = {name: rover.wheel_position(name) for name in rover.wheel_names}
    vw = pos[rover.vibration_wheel]
    # spatially correlated noise (~0.3 m)
    k = int(0.3 / PROFILE_STEP_M)
    raw = rng.standard_normal(ss.size + 2 * k)
    kern = np.hanning(2 * k + 1)
    noise = np.convolve(raw, kern / np.sqrt((kern**2).sum()), mode="same")[k:-k]
    s_prof = np.clip(s_prof + sd_prof * noise, 0.0, MAX_SLIP)

    # speed controller and kinematics at the telemetry rate (x: arc length along the path)
    r = rover.wheel_radius_m
    dt = 1.0 / telemetry_hz
    omega0 = speed_m_s / r
    tau = 6.0
    x, s_est = 0.0, 0.0
    n_max = int(np.ceil(length_m / speed_m_s * 5.0 / dt)) + 10  # room for long stalls on steep rock
    X = np.empty(n_max)
    OM = np.empty(n_max)
    V = np.empty(n_max)
    S = np.empty(n_max)
    inv_step = 1.0 / PROFILE_STEP_M
    n = 0
    s_l = s_prof.tolist()
    cosp = np.cos(pitch_prof).tolist()
    last = ss.size - 1
    while True:
        i = min(int(x * inv_step + 0.5), last)
        s = s_l[i]
        omega = min(omega0 / max(1.0 - s_est, 1e-3), 3.0 * omega0)
        v = r * omega * (1.0 - s)
        X[n], OM[n], V[n], S[n] = x, omega, v, s
        n += 1
        if x >= length_m or n >= n_max:
            break
        x += v * cosp[i] * dt
        s_est += (s - s_est) * dt / tau
    # copies, not views: the buffers have room for 5x the nominal duration (~0.1 GB per km kept otherwise)
    X, OM, V, S = X[:n].copy(), OM[:n].copy(), V[:n].copy(), S[:n].copy()
    t = np.arange(n) * dt
    idx = np.minimum((X * inv_step + 0.5).astype(int), last)
    px, py, heading, kappa = path.at(X)
    # each wheel rolls along its own arc: rate factor 1 - kappa * (lateral offset of the wheel)
    factor = np.column_stack([1.0 - kappa * pos[name][1] for name in rover.wheel_names])
    yaw_rate = kappa * V * np.cos(pitch_prof[idx])
    vib_factor = 1.0 - kappa * vw[1]
    angle = np.concatenate([[0.0], np.cumsum(OM[:-1] * vib_factor[:-1] * dt)])
    return Trajectory(
        t_s=t, x_m=px, y_m=py, z_m=z_prof[idx], roll_rad=roll_prof[idx], pitch_rad=pitch_prof[idx],
        yaw_rad=heading, speed_m_s=V, omega_rad_s=OM, wheel_angle_rad=angle, slip=S,
        slope_deg=slope_prof[idx], terrain=np.argmax(frac[idx], axis=1), contact_fractions=frac[idx],
        vib_wheel_x_m=X + vw[0], s_m=X, yaw_rate_rad_s=yaw_rate, wheel_rate_factor=factor,
    )


def telemetry(traj: Trajectory, n_wheels: int, rng: np.random.Generator) -> dict:
    """Tilt, heading rate and wheel encoder readings at the trajectory's rate."""
    n = traj.t_s.size
    tilt_bias = rng.normal(0.0, 0.003, 2)
    gyro_bias = rng.normal(0.0, 0.0005)
    pitch = traj.pitch_rad + tilt_bias[0] + rng.normal(0.0, 0.002, n)
    roll = traj.roll_rad + tilt_bias[1] + rng.normal(0.0, 0.002, n)
    if traj.yaw_rate_rad_s is not None:
        yaw_true = traj.yaw_rate_rad_s
    else:
        yaw_true = np.gradient(traj.yaw_rad, traj.t_s) if n > 1 else np.zeros(n)
    yaw_rate = yaw_true + gyro_bias + rng.normal(0.0, 0.001, n)
    q = 2 * np.pi / 4096 * 25.0  # encoder quantisation: 4096 ticks/rev counted over one 25 Hz period
    factor = traj.wheel_rate_factor if traj.wheel_rate_factor is not None else np.ones((n, n_wheels))
    omega = traj.omega_rad_s[:, None] * factor + rng.normal(0.0, 0.002, (n, n_wheels))
    omega = np.round(omega / q) * q
    return {"t_s": traj.t_s, "pitch_rad": pitch, "roll_rad": roll, "yaw_rate_rad_s": yaw_rate, "omega_rad_s": omega}


def position_fixes(traj: Trajectory, rng: np.random.Generator, rate_hz: float = 1.0, sigma_m: float = 0.03,
                   drift_m_per_sqrt_s: float = 0.003) -> dict:
    """Noisy fixes of the body origin: white noise plus a random-walk drift (visual odometry)."""
    t = np.arange(0.0, traj.duration_s + 1e-9, 1.0 / rate_hz)
    n = t.size
    steps = rng.normal(0.0, drift_m_per_sqrt_s * np.sqrt(1.0 / rate_hz), (n, 3))
    steps[0] = 0
    drift = np.cumsum(steps, axis=0)
    true = np.column_stack([np.interp(t, traj.t_s, a) for a in (traj.x_m, traj.y_m, traj.z_m)])
    xyz = true + drift + rng.normal(0.0, sigma_m * 0.7, (n, 3))
    return {"t_s": t, "xyz_m": xyz, "sigma_m": np.full(n, sigma_m)}
