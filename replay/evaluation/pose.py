"""Pose-tracking error against a log's ground truth, and what it does to self-supervised labels.

The agent never reads ground truth; these functions do, to grade the tracker:

- ``track``: run :class:`agent.pose.PoseTracker` over a log's pose events (tilt, wheel encoders,
  heading rate, position fixes) and record the estimate at every telemetry time.
- ``relative_errors``: for every stretch of ``d`` metres of true travel, the error of the
  tracked displacement expressed in the start's heading frame, and of the tracked heading
  change. This is the error that matters to the patch memory: a patch is
  placed from the pose at the frame that saw it and recalled from the pose when the wheel
  reaches it, ``d`` metres later; an offset common to both cancels.
- ``absolute_errors``: horizontal position and heading error at every sample, with the distance
  travelled so far.
- ``mislabel_fractions``: for every vibration window, the 20 cm patch under the vibration
  wheel's contact point by the tracked and by the true pose; the fraction of windows whose
  tracked patch has a different true terrain than the true one (the label would go to the wrong
  ground). ``lookback_m`` also grades the memory's case: the patch's stored observations came
  from a frame ``L`` metres earlier, so they show the ground the tracked patch maps to under that
  frame's pose error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from agent.events import HeadingRate, PositionFix, Tilt, WheelEncoders
from agent.pose import STATE_NAMES, PoseConfig, PoseTracker
from agent.rover import RoverGeometry, rotation_rpy
from replay.evaluation.metrics import save_figure_png

__all__ = [
    "POSE_EVENT_TYPES", "TrackedPath", "pose_events", "track", "time_tracker", "time_updates", "truth_at", "absolute_errors",
    "relative_errors", "mislabel_fractions", "summarise", "pooled_report", "evaluate_log", "plot_pose_errors",
    "DEFAULT_DISTANCES_M",
]

POSE_EVENT_TYPES = (Tilt, WheelEncoders, HeadingRate, PositionFix)
DEFAULT_DISTANCES_M = tuple(float(d) for d in range(1, 11))
_POSE_FIELDS = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad", "speed_m_s", "slip", "x_std_m", "y_std_m",
                "yaw_std_rad")


@dataclass
class TrackedPath:
    """The tracker's estimate at every telemetry time (arrays of equal length)."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    speed_m_s: np.ndarray
    slip: np.ndarray
    x_std_m: np.ndarray
    y_std_m: np.ndarray
    yaw_std_rad: np.ndarray


def pose_events(log) -> list:
    """A log's tilt, wheel-encoder, heading-rate and fix events, in time order.

    The stereo frames and the vibration are left out by the reader itself (``frames=()``,
    ``vibration=False``): the tracker needs neither, and decoding them cost most of the read.
    """
    return [e for e in log.events(frames=(), vibration=False) if isinstance(e, POSE_EVENT_TYPES)]


def track(events, rover: RoverGeometry, config: PoseConfig | None = None) -> TrackedPath:
    """Run a fresh tracker over ``events``; record the pose after the last event of each telemetry time."""
    tracker = PoseTracker(rover, config)
    rows = []
    n = len(events)
    for k, e in enumerate(events):
        tracker.observe(e)
        last_at_t = k + 1 == n or events[k + 1].t > e.t
        if last_at_t and tracker.n_updates["tilt"] + tracker.n_updates["wheel_encoders"] > 0:
            p = tracker.pose()
            rows.append([p.t_s] + [getattr(p, f) for f in _POSE_FIELDS])
    a = np.array(rows, dtype=np.float64).reshape(-1, 1 + len(_POSE_FIELDS))
    return TrackedPath(a[:, 0], *(a[:, i + 1] for i in range(len(_POSE_FIELDS))))


def time_tracker(events, rover: RoverGeometry, config: PoseConfig | None = None, repeats: int = 3) -> dict:
    """Per-event cost of ``PoseTracker.observe`` over ``events`` (median of ``repeats`` passes)."""
    wall, cpu = [], []
    for _ in range(max(int(repeats), 1)):
        tracker = PoseTracker(rover, config)
        c0, w0 = time.process_time(), time.perf_counter()
        for e in events:
            tracker.observe(e)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    n = max(len(events), 1)
    duration = events[-1].t - events[0].t if events else 0.0
    return {
        "n_events": len(events),
        "us_per_event_cpu": float(np.median(cpu)) / n * 1e6,
        "us_per_event_wall": float(np.median(wall)) / n * 1e6,
        "times_real_time_cpu": duration / float(np.median(cpu)) if np.median(cpu) > 0 else math.inf,
    }


def time_updates(rover: RoverGeometry, repeats: int = 7, n: int = 3000) -> dict:
    """One wheel-encoder reading fused by filterpy's general ``ExtendedKalmanFilter.update`` and by
    the tracker's row-by-row ``update_scalar`` (same filter, same reading, interleaved; median us CPU)."""
    from filterpy.kalman import ExtendedKalmanFilter

    tracker = PoseTracker(rover)
    ekf = tracker.ekf
    i = STATE_NAMES.index("wheel_speed_m_s")
    h = 1.0 / rover.wheel_radius_m
    H = np.zeros((1, len(STATE_NAMES)))
    H[0, i] = h
    R = np.array([[0.012**2]])
    z = np.array([0.3])

    def general():
        ExtendedKalmanFilter.update(ekf, z, lambda _x: H, lambda x: H @ x, R=R)

    def rowwise():
        ekf.update_scalar(0.3, (i,), (h,), 0.012**2)

    times = {"filterpy_update": [], "update_scalar": []}
    for _ in range(max(int(repeats), 1)):
        for name, f in (("filterpy_update", general), ("update_scalar", rowwise)):
            c0 = time.process_time()
            for _ in range(n):
                f()
            times[name].append((time.process_time() - c0) / n * 1e6)
    out = {k: float(np.median(v)) for k, v in times.items()}
    out["ratio"] = out["filterpy_update"] / out["update_scalar"] if out["update_scalar"] > 0 else math.inf
    return out


def truth_at(truth: dict, t_s: np.ndarray) -> dict:
    """Ground-truth pose columns interpolated at ``t_s`` (yaw unwrapped first)."""
    out = {}
    for name in ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"):
        a = np.asarray(truth[name], dtype=np.float64)
        if name == "yaw_rad":
            a = np.unwrap(a)
        out[name] = np.interp(t_s, truth["t_s"], a)
    for name in ("speed_m_s", "slip", "terrain"):
        if name in truth:
            out[name] = np.interp(t_s, truth["t_s"], np.asarray(truth[name], dtype=np.float64))
    steps = np.hypot(np.diff(out["x_m"]), np.diff(out["y_m"]))
    out["distance_m"] = np.concatenate([[0.0], np.cumsum(steps)])
    return out


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def absolute_errors(path: TrackedPath, truth: dict) -> dict:
    """Horizontal position error, heading error, speed and slip error at every sample, with distance so far."""
    g = truth_at(truth, path.t_s)
    return {
        "t_s": path.t_s,
        "distance_m": g["distance_m"],
        "position_m": np.hypot(path.x_m - g["x_m"], path.y_m - g["y_m"]),
        "z_m": np.abs(path.z_m - g["z_m"]),
        "heading_rad": np.abs(_wrap(path.yaw_rad - g["yaw_rad"])),
        "speed_m_s": np.abs(path.speed_m_s - g["speed_m_s"]) if "speed_m_s" in g else None,
        "slip": np.abs(path.slip - g["slip"]) if "slip" in g else None,
    }


def relative_errors(path: TrackedPath, truth: dict, distances_m=DEFAULT_DISTANCES_M, step_m: float = 0.05) -> dict:
    """For each distance d: errors over every stretch of d metres of true travel (starts ``step_m`` of
    travel apart, so that a stall does not weigh more than driving).

    Position error: |R(-yaw_est_i) (p_est_j - p_est_i) - R(-yaw_true_i) (p_true_j - p_true_i)| (horizontal);
    heading error: |(yaw_est_j - yaw_est_i) - (yaw_true_j - yaw_true_i)|. Returns {d: {"position_m",
    "heading_rad"}} (arrays, empty when the log is shorter than d).
    """
    g = truth_at(truth, path.t_s)
    dist = g["distance_m"]
    t = path.t_s
    starts = np.unique(np.searchsorted(dist, np.arange(0.0, dist[-1], step_m))) if t.size else np.zeros(0, int)
    out = {}
    for d in distances_m:
        ends = np.searchsorted(dist, dist[starts] + d)
        ok = ends < t.size
        i, j = starts[ok], ends[ok]

        def local(x, y, yaw):
            dx, dy = x[j] - x[i], y[j] - y[i]
            c, s = np.cos(yaw[i]), np.sin(yaw[i])
            return c * dx + s * dy, -s * dx + c * dy

        ex, ey = local(path.x_m, path.y_m, path.yaw_rad)
        tx, ty = local(g["x_m"], g["y_m"], g["yaw_rad"])
        dyaw = _wrap((path.yaw_rad[j] - path.yaw_rad[i]) - (g["yaw_rad"][j] - g["yaw_rad"][i]))
        out[float(d)] = {"position_m": np.hypot(ex - tx, ey - ty), "heading_rad": np.abs(dyaw)}
    return out


class _TerrainPatches:
    """Majority true terrain of square ground regions, from a log's terrain map (cell centres at
    origin + k * resolution, rows = y)."""

    def __init__(self, terrain_map: dict, n_classes: int):
        self.cls = np.asarray(terrain_map["class_map"])
        self.origin = np.asarray(terrain_map["origin_xy_m"], dtype=np.float64)
        self.res = float(terrain_map["resolution_m"])
        self.n_classes = int(n_classes)

    def _range(self, lo, hi, axis):
        n = self.cls.shape[1 - axis]
        a = int(math.ceil((lo - self.origin[axis]) / self.res - 1e-6))
        b = int(math.ceil((hi - self.origin[axis]) / self.res - 1e-6))
        return min(max(a, 0), n), min(max(b, 0), n)

    def majority(self, x_lo, y_lo, size_m) -> int:
        """Majority class of the cells whose centres lie in [x_lo, x_lo + size) x [y_lo, y_lo + size); -1 off the map."""
        c0, c1 = self._range(x_lo, x_lo + size_m, 0)
        r0, r1 = self._range(y_lo, y_lo + size_m, 1)
        block = self.cls[r0:r1, c0:c1]
        if block.size == 0:
            return -1
        return int(np.argmax(np.bincount(block.ravel(), minlength=self.n_classes)))


def _contacts(x, y, z, roll, pitch, yaw, wheel_xyz):
    out = np.empty((len(x), 3))
    for k in range(len(x)):
        out[k] = rotation_rpy(roll[k], pitch[k], yaw[k]) @ wheel_xyz + (x[k], y[k], z[k])
    return out


def mislabel_fractions(path: TrackedPath, truth: dict, terrain_map: dict, rover: RoverGeometry, n_classes: int,
                       window_s: float = 1.0, patch_m: float = 0.2, lookback_m=(2.0, 5.0)) -> dict:
    """Fraction of vibration windows whose label would land on ground of another terrain.

    For each window (``window_s`` long, back to back from the first sample), the vibration wheel's
    contact point at the window's middle by the tracked pose and by the true pose; ``patch_m``
    grid patches (world-aligned, origin at 0). ``absolute``: the tracked patch's true terrain differs from
    the true patch's. ``lookback_m[L]``: the tracked patch's observations came from a frame L
    metres of travel earlier, so they show the ground the patch maps to through that frame's pose
    error (true pose composed with the inverse tracked pose); mislabelled if that ground's terrain
    differs from the true patch's. Windows whose patches fall off the map are left out.
    """
    t = path.t_s
    if t.size == 0:
        raise ValueError("mislabel_fractions: the tracked path is empty")
    centres = np.arange(t[0] + window_s / 2, t[-1], window_s)
    k = np.clip(np.searchsorted(t, centres), 0, t.size - 1)
    g = truth_at(truth, t)
    wheel = rover.wheel_position(rover.vibration_wheel)
    est = _contacts(path.x_m[k], path.y_m[k], path.z_m[k], path.roll_rad[k], path.pitch_rad[k], path.yaw_rad[k], wheel)
    tru = _contacts(g["x_m"][k], g["y_m"][k], g["z_m"][k], g["roll_rad"][k], g["pitch_rad"][k], g["yaw_rad"][k], wheel)
    patches = _TerrainPatches(terrain_map, n_classes)
    pe = np.floor(est[:, :2] / patch_m).astype(int)
    pt = np.floor(tru[:, :2] / patch_m).astype(int)
    true_cls = np.array([patches.majority(a * patch_m, b * patch_m, patch_m) for a, b in pt])
    est_cls = np.array([patches.majority(a * patch_m, b * patch_m, patch_m) for a, b in pe])
    ok = (true_cls >= 0) & (est_cls >= 0)
    out = {
        "n_windows": int(ok.sum()),
        "different_patch": float(np.mean(np.any(pe != pt, axis=1)[ok])) if ok.any() else math.nan,
        "absolute": float(np.mean((est_cls != true_cls)[ok])) if ok.any() else math.nan,
        "lookback_m": {},
    }
    dist = g["distance_m"]
    for L in lookback_m:
        wrong, n = 0, 0
        for w in np.flatnonzero(ok):
            d1 = dist[k[w]] - L
            if d1 < 0:
                continue
            i = min(int(np.searchsorted(dist, d1)), t.size - 1)
            R_est = rotation_rpy(path.roll_rad[i], path.pitch_rad[i], path.yaw_rad[i])
            p_est_i = np.array([path.x_m[i], path.y_m[i], path.z_m[i]])
            R_tru = rotation_rpy(g["roll_rad"][i], g["pitch_rad"][i], g["yaw_rad"][i])
            p_tru_i = np.array([g["x_m"][i], g["y_m"][i], g["z_m"][i]])
            centre = np.array([(pe[w, 0] + 0.5) * patch_m, (pe[w, 1] + 0.5) * patch_m, est[w, 2]])
            q = R_tru @ (R_est.T @ (centre - p_est_i)) + p_tru_i  # where the frame at i saw "the patch centre"
            c = patches.majority(q[0] - patch_m / 2, q[1] - patch_m / 2, patch_m)
            if c < 0:
                continue
            n += 1
            wrong += int(c != true_cls[w])
        out["lookback_m"][float(L)] = {"n_windows": n, "mislabelled": wrong / n if n else math.nan}
    return out


def summarise(values) -> dict:
    """Median, 95th percentile and count of pooled error samples."""
    a = np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in values]) if values else np.zeros(0)
    if a.size == 0:
        return {"n": 0, "median": math.nan, "p95": math.nan}
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95))}


def pooled_report(results: list[dict], distances_m, lookback_m) -> dict:
    """The figures of ``tortoise pose`` pooled over several logs' :func:`evaluate_log` results.

    Per mode (fused, dead reckoning): median/p95 of the relative errors per distance and of the
    absolute errors (:func:`summarise` of every sample), and the mislabel fractions weighted by
    each log's number of windows (None when no log had a terrain map). Keys are the distances
    as text (``f"{d:g}"``), as in the command's JSON.
    """
    out = {}
    for mode in ("fused", "dead_reckoning"):
        rel = {}
        for d in distances_m:
            rel[f"{d:g}"] = {
                "position_m": summarise([r[mode]["relative"][float(d)]["position_m"] for r in results]),
                "heading_rad": summarise([r[mode]["relative"][float(d)]["heading_rad"] for r in results]),
            }
        absolute = {k: summarise([r[mode]["absolute"][k] for r in results]) for k in ("position_m", "heading_rad", "z_m", "speed_m_s", "slip")}
        mis = [r[mode]["mislabel"] for r in results if "mislabel" in r[mode]]
        mislabel = None
        if mis:
            n = sum(m["n_windows"] for m in mis)

            def pooled(key, ms=mis):
                vals = [(m[key], m["n_windows"]) for m in ms if m["n_windows"]]
                return sum(v * w for v, w in vals) / max(sum(w for _, w in vals), 1) if vals else math.nan

            mislabel = {"n_windows": n, "different_patch": pooled("different_patch"), "absolute": pooled("absolute"),
                        "lookback_m": {}}
            for L in lookback_m:
                parts = [m["lookback_m"][float(L)] for m in mis]
                nn = sum(p["n_windows"] for p in parts)
                wrong = sum(p["mislabelled"] * p["n_windows"] for p in parts if p["n_windows"])
                mislabel["lookback_m"][f"{L:g}"] = {"n_windows": nn, "mislabelled": wrong / nn if nn else math.nan}
        out[mode] = {"relative": rel, "absolute": absolute, "mislabel": mislabel}
    return out


def evaluate_log(log, config: PoseConfig | None = None, distances_m=DEFAULT_DISTANCES_M, lookback_m=(2.0, 5.0),
                 window_s: float = 1.0, events=None) -> dict:
    """Track a log with fixes (``config``) and by dead reckoning (the same config, fixes ignored); grade both.

    Returns {"fused": {...}, "dead_reckoning": {...}, "paths": {...}, "truth": ...} where each mode holds
    the raw error arrays (``absolute``, ``relative``) and the mislabel fractions.
    """
    truth = log.ground_truth()
    if truth is None:
        raise ValueError(f"{log.path}: has no ground_truth.csv; pose error needs the simulator's truth")
    tmap = log.terrain_map()
    events = pose_events(log) if events is None else events
    cfg = PoseConfig() if config is None else config
    modes = {"fused": cfg, "dead_reckoning": PoseConfig.from_dict({**cfg.to_dict(), "use_position_fixes": False})}
    out = {"truth": truth, "paths": {}}
    for name, c in modes.items():
        path = track(events, log.rover, c)
        res = {"absolute": absolute_errors(path, truth), "relative": relative_errors(path, truth, distances_m)}
        if tmap is not None:
            res["mislabel"] = mislabel_fractions(path, truth, tmap, log.rover, len(log.terrain_names),
                                                 window_s=window_s, lookback_m=lookback_m)
        out[name] = res
        out["paths"][name] = path
    return out


def plot_pose_errors(results: list[dict], path, distances_m=DEFAULT_DISTANCES_M, title: str | None = None):
    """PNG: tracked vs true path of the first log (fused and dead reckoning), and the relative
    position error (median and 95th percentile over all logs) against distance travelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(15, 4.2))
    first = results[0]
    g = first["truth"]
    ax0.plot(g["x_m"], g["y_m"], "k-", lw=2, label="true")
    for name, style in (("fused", "C0-"), ("dead_reckoning", "C3--")):
        p = first["paths"][name]
        ax0.plot(p.x_m, p.y_m, style, lw=1, label=name.replace("_", " "))
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.set_title("path (first log)")
    ax0.legend(fontsize=8)
    ds = list(distances_m)
    for name, colour in (("fused", "C0"), ("dead_reckoning", "C3")):
        for ax, key, scale, unit in ((ax1, "position_m", 100.0, "cm"), (ax2, "heading_rad", 180 / np.pi, "deg")):
            s = [summarise([r[name]["relative"][float(d)][key] for r in results]) for d in ds]
            ax.plot(ds, [v["median"] * scale for v in s], "-o", color=colour, ms=3, label=f"{name.replace('_', ' ')} median")
            ax.plot(ds, [v["p95"] * scale for v in s], ":", color=colour, label=f"{name.replace('_', ' ')} 95th pct")
            ax.set_xlabel("distance travelled (m)")
            ax.set_ylabel(f"{'position' if key == 'position_m' else 'heading'} error ({unit})")
            ax.set_yscale("log")
            ax.legend(fontsize=8)
    ax1.set_title("relative position error over d metres")
    ax2.set_title("relative heading error over d metres")
    if title:
        fig.suptitle(title)
    return save_figure_png(plt, fig, path)
