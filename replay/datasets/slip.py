"""Slip-vs-slope samples on disk: a CSV with columns ``terrain``, ``slope_deg``, ``slip``.

``tortoise slip extract`` writes it, ``tortoise slip fit`` reads it, and a researcher can write
one by hand (from a test bed with an inclinometer and motion capture, as in the slip paper).
Other columns are allowed and ignored (extract adds ``t_start_s``, ``t_end_s``, ``distance_m``).
Every row is checked: the terrain must be a non-empty name, the slope a finite number of degrees,
the slip a finite number in [-1, 1]; the first bad row stops reading with one line naming the
file, the line and the field.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from classifiers.persistence import atomic_path

__all__ = ["SlipSamples", "read_slip_csv", "write_slip_csv", "measure_log_slip", "measure_log_slope_ahead", "roi_truth",
           "write_rows_csv", "LawCurve", "simulate_slip_samples", "write_samples_csv",
           "SLIP_COLUMNS", "EXTRACT_COLUMNS"]

SLIP_COLUMNS = ("terrain", "slope_deg", "slip")
EXTRACT_COLUMNS = ("t_start_s", "t_end_s", "terrain", "slope_deg", "slip", "distance_m")


@dataclass(frozen=True, eq=False)
class SlipSamples:
    """Samples as arrays of equal length: terrain names, slopes (deg) and slip ratios."""

    terrain: np.ndarray
    slope_deg: np.ndarray
    slip: np.ndarray

    def __len__(self) -> int:
        return int(self.terrain.size)

    @property
    def terrains(self) -> list[str]:
        return sorted(set(self.terrain.tolist()))

    def of(self, terrain: str) -> tuple[np.ndarray, np.ndarray]:
        m = self.terrain == terrain
        return self.slope_deg[m], self.slip[m]


def read_slip_csv(path) -> SlipSamples:
    """Read and validate a slip CSV (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise ValueError(f"{path}: empty file; expected a header with columns {','.join(SLIP_COLUMNS)}")
        header = [h.strip() for h in header]
        missing = [c for c in SLIP_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: line 1: header must have columns {','.join(SLIP_COLUMNS)}; "
                             f"missing {','.join(missing)} (got {','.join(header)})")
        col = {c: header.index(c) for c in SLIP_COLUMNS}
        terrain, slope, slip = [], [], []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not v.strip() for v in row):
                continue
            if len(row) != len(header):
                raise ValueError(f"{path}: line {lineno}: expected {len(header)} fields ({','.join(header)}); got {len(row)}")
            name = row[col["terrain"]].strip()
            if not name:
                raise ValueError(f"{path}: line {lineno}: field 'terrain' must be a terrain name; got an empty field")
            values = []
            for field in ("slope_deg", "slip"):
                text = row[col[field]].strip()
                try:
                    v = float(text)
                except ValueError:
                    raise ValueError(f"{path}: line {lineno}: field '{field}' must be a number; got {text!r}") from None
                if not math.isfinite(v):
                    raise ValueError(f"{path}: line {lineno}: field '{field}' must be a finite number; got {text!r}")
                values.append(v)
            if not -90.0 <= values[0] <= 90.0:
                raise ValueError(f"{path}: line {lineno}: field 'slope_deg' must be in [-90, 90] degrees; got {values[0]!r}")
            if not -1.0 <= values[1] <= 1.0:
                raise ValueError(f"{path}: line {lineno}: field 'slip' must be a slip ratio in [-1, 1]; got {values[1]!r}")
            terrain.append(name)
            slope.append(values[0])
            slip.append(values[1])
    if not terrain:
        raise ValueError(f"{path}: no samples (only a header)")
    return SlipSamples(np.array(terrain, dtype=str), np.array(slope), np.array(slip))


def write_slip_csv(path, samples) -> int:
    """Write :class:`agent.slip.SlipSample` objects (``EXTRACT_COLUMNS``) atomically; return the row count."""
    n = 0
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(EXTRACT_COLUMNS)
            for s in samples:
                w.writerow([repr(float(s.t_start_s)), repr(float(s.t_end_s)), s.terrain, repr(float(s.slope_deg)),
                            repr(float(s.slip)), repr(float(s.distance_m))])
                n += 1
    return n


def write_rows_csv(path, rows, columns) -> int:
    """Write dict rows (``columns`` of each) as CSV atomically; floats with repr precision."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(columns)
            for r in rows:
                w.writerow([repr(float(r[c])) if isinstance(r[c], float) else r[c] for c in columns])
    return len(rows)


def _vibration_labeller(clf, log, threshold):
    """Gated supervisor label per vibration chunk (the chunk is one classifier window)."""
    if clf.extra_features:
        raise ValueError("slip extract: the vibration model uses extra (companion) features; give a model "
                         "trained on vibration alone")
    if abs(float(clf.fs_hz) - float(log.vibration_fs_hz)) > 1e-6:
        raise ValueError(f"slip extract: the vibration model is for {clf.fs_hz:g} Hz; {log.path} has {log.vibration_fs_hz:g} Hz")

    def label(chunk):
        if chunk.samples.shape[0] < clf.window_len:
            return None
        out = clf.classify(np.asarray(chunk.samples)[: clf.window_len], threshold=threshold)
        name = str(out["predicted"][0])
        return None if name == "unknown" else name

    return label


def measure_log_slip(log_path, vibration_model=None, window_s: float = 10.0, threshold=None, pose_config=None,
                     progress: bool = False):
    """The (terrain, slope, slip) samples a rover measures on a log; returns ``(samples, info)``.

    Replays the log's sensor events through :class:`agent.pose.PoseTracker` (the tracked speed)
    and :class:`agent.slip.SlipMeter` (eq. 11 over ``window_s`` windows, slope from the tilt
    sensor, wheel rate from the encoders). The terrain under the wheel comes from the vibration
    supervisor when ``vibration_model`` (a :class:`classifiers.vibration.VibrationClassifier`)
    is given, each window's gated label held until the next, else from the log's ground truth
    (``info["terrain_source"]`` says which).
    """
    from agent.events import Tilt, VibrationChunk, WheelEncoders
    from agent.pose import PoseTracker
    from agent.slip import SlipMeter
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(log_path)
    if vibration_model is not None:
        labeller = _vibration_labeller(vibration_model, log, threshold)
        chunk_s = vibration_model.window_len / float(log.vibration_fs_hz)
        source = "vibration supervisor"
    else:
        gt = log.ground_truth()
        if gt is None:
            raise ValueError(f"{log.path}: no ground_truth.csv; give --vibration-model to label terrain with the supervisor")
        gt_t, gt_terrain = np.asarray(gt["t_s"]), np.asarray(gt["terrain"])
        names = log.terrain_names
        labeller = None
        chunk_s = 1.0
        source = "ground truth"
    tracker = PoseTracker(log.rover) if pose_config is None else PoseTracker(log.rover, pose_config)
    meter = SlipMeter(log.rover.wheel_radius_m, window_s=window_s)
    pitch = None
    label = None
    samples = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(log.duration_s, 1), unit="s", desc="slip extract", file=None, leave=False)
    last_t = 0.0
    for event in log.events(vibration_chunk_s=chunk_s):
        if isinstance(event, VibrationChunk):
            if labeller is not None:
                label = labeller(event)
            continue
        tracker.observe(event)
        if isinstance(event, Tilt):
            pitch = event.pitch_rad
        elif isinstance(event, WheelEncoders) and pitch is not None:
            if labeller is None:
                i = int(np.searchsorted(gt_t, event.t, side="right")) - 1
                label = names[int(gt_terrain[max(i, 0)])]
            out = meter.add(event.t, tracker.pose().speed_m_s, pitch, event.omega_rad_s, label)
            if out is not None:
                samples.append(out)
        if bar is not None and event.t - last_t >= 1.0:
            bar.update(round(event.t - last_t, 1))
            last_t = event.t
    if bar is not None:
        bar.close()
    info = {"log": str(log.path), "terrain_source": source, "window_s": float(window_s), "n_samples": len(samples),
            "n_dropped": dict(meter.n_dropped_)}
    return samples, info


def roi_truth(terrain_map: dict, T_world_body, ahead_m: float, width_m: float, area_m2: float):
    """Ground truth in the ROI ahead of a true pose: (slope_deg along the heading, majority class, cells).

    The ROI is the one :func:`agent.slip.slope_ahead` cuts (heading from the pose's yaw, level);
    the true slope is the least-squares plane of the heightmap cells inside it.
    """
    from classifiers.slope import least_squares_plane, slope_deg_from_coef

    T = np.asarray(T_world_body, dtype=np.float64)
    yaw = math.atan2(T[1, 0], T[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    h = terrain_map["height_m"]
    res = float(terrain_map["resolution_m"])
    ox, oy = (float(v) for v in terrain_map["origin_xy_m"])
    length = area_m2 / width_m
    # cells of a bounding box, then the exact rotated rectangle
    corners = [(ahead_m, -width_m / 2), (ahead_m, width_m / 2), (ahead_m + length, -width_m / 2), (ahead_m + length, width_m / 2)]
    wx = [T[0, 3] + c * a - s * b for a, b in corners]
    wy = [T[1, 3] + s * a + c * b for a, b in corners]
    j0, j1 = max(int(math.floor((min(wx) - ox) / res)), 0), min(int(math.ceil((max(wx) - ox) / res)) + 1, h.shape[1])
    i0, i1 = max(int(math.floor((min(wy) - oy) / res)), 0), min(int(math.ceil((max(wy) - oy) / res)) + 1, h.shape[0])
    if j1 <= j0 or i1 <= i0:
        return math.nan, -1, 0
    jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
    x = ox + jj * res - T[0, 3]
    y = oy + ii * res - T[1, 3]
    fwd, left = c * x + s * y, -s * x + c * y
    inside = (fwd >= ahead_m) & (fwd <= ahead_m + length) & (np.abs(left) <= width_m / 2)
    if inside.sum() < 3:
        return math.nan, -1, int(inside.sum())
    pts = np.column_stack([fwd[inside], left[inside], h[i0:i1, j0:j1][inside]])
    slope = slope_deg_from_coef(*least_squares_plane(pts)[:2])[0]
    classes = terrain_map["class_map"][i0:i1, j0:j1][inside]
    return float(slope), int(np.bincount(classes).argmax()), int(inside.sum())


def measure_log_slope_ahead(log_path, ahead_m: float = 1.0, width_m: float = 0.8, area_m2: float = 0.8,
                            threshold_m: float = 0.06, cell_m: float = 0.04, seed: int = 0, progress: bool = False) -> tuple[list[dict], dict]:
    """RANSAC slope of the ROI ahead in every frame of a log, against the truth where the log has it.

    Each frame's ROI is levelled with the tilt sensor's latest pitch and roll (what the rover
    knows); the truth is the heightmap plane in the same ROI placed with the true pose, and the
    terrain the majority class there (``ground_truth.csv`` and ``terrain_map.npz``). Returns
    one dict per frame and a summary with the MAE per terrain (eq. 10).
    """
    from agent.events import StereoFrame, Tilt
    from agent.rover import T_world_body_from_pose
    from agent.slip import slope_ahead
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(log_path)
    gt = log.ground_truth()
    tmap = log.terrain_map() if gt is not None else None
    tilt = None
    rows = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(log.frames), desc="slope ahead", unit="frame", leave=False)
    for event in log.events(vibration_chunk_s=10.0):
        if isinstance(event, Tilt):
            tilt = (event.pitch_rad, event.roll_rad)
            continue
        if not isinstance(event, StereoFrame):
            continue
        if bar is not None:
            bar.update(1)
        if tilt is None:
            continue
        fit = slope_ahead(event.depth_m, log.camera, tilt[0], tilt[1], ahead_m=ahead_m, width_m=width_m, area_m2=area_m2,
                          threshold_m=threshold_m, cell_m=cell_m, seed=seed + event.index)
        row = {"index": event.index, "t_s": event.t, "slope_deg": fit.slope_deg if fit else math.nan,
               "n_inliers": fit.n_inliers if fit else 0, "truth_slope_deg": math.nan, "terrain": ""}
        if tmap is not None:
            T = T_world_body_from_pose(*(float(np.interp(event.t, gt["t_s"], gt[c]))
                                         for c in ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")))
            truth, cls, _ = roi_truth(tmap, T, ahead_m, width_m, area_m2)
            row["truth_slope_deg"] = truth
            row["terrain"] = log.terrain_names[cls] if cls >= 0 else ""
        rows.append(row)
    if bar is not None:
        bar.close()
    summary = {"log": str(log.path), "n_frames": len(rows), "n_fitted": sum(math.isfinite(r["slope_deg"]) for r in rows),
               "roi": {"ahead_m": ahead_m, "width_m": width_m, "area_m2": area_m2}, "mae_deg": {}, "n": {}}
    for name in sorted({r["terrain"] for r in rows if r["terrain"]}):
        err = [abs(r["slope_deg"] - r["truth_slope_deg"]) for r in rows
               if r["terrain"] == name and math.isfinite(r["slope_deg"]) and math.isfinite(r["truth_slope_deg"])]
        if err:
            summary["mae_deg"][name] = float(np.mean(err))
            summary["n"][name] = len(err)
    return rows, summary


class LawCurve:
    """A simulator slip law as a curve (``predict``, ``slope_range_deg_``): the truth for figures."""

    def __init__(self, terrain: str, lo_deg: float = 0.0, hi_deg: float = 22.0):
        from replay.sim.slip import slip_mean

        self.terrain = terrain
        self._law = slip_mean
        self.slope_range_deg_ = (float(lo_deg), float(hi_deg))

    def predict(self, slope_deg):
        x = np.clip(np.asarray(slope_deg, dtype=np.float64), *self.slope_range_deg_)
        return self._law(self.terrain, x)


def simulate_slip_samples(terrains, n_per_terrain: int = 300, max_slope_deg: float = 22.0, seed: int = 0) -> SlipSamples:
    """Samples of the simulator's slip laws at slopes drawn uniformly in [0, max] (the slip paper's test bed).

    Each terrain gets ``n_per_terrain`` samples, in random order: slope ``U(0, max_slope_deg)``,
    slip = the law's mean plus the terrain's white noise (``replay.sim.slip.SLIP_NOISE_SD``),
    clipped to [0, 0.95] as the simulator clips it. The same arguments give the same samples.
    """
    from replay.sim.slip import MAX_SLIP, SLIP_NOISE_SD, slip_mean
    from replay.sim.world import TERRAIN_NAMES

    bad = [t for t in terrains if t not in TERRAIN_NAMES]
    if bad or not terrains:
        raise ValueError(f"terrains must be names from {', '.join(TERRAIN_NAMES)}; got {list(terrains)}")
    if n_per_terrain < 1 or not (0 < max_slope_deg <= 45):
        raise ValueError(f"n_per_terrain must be >= 1 and max_slope_deg in (0, 45]; got {n_per_terrain}, {max_slope_deg}")
    rng = np.random.default_rng(seed)
    names, xs, ts = [], [], []
    for name in terrains:
        x = rng.uniform(0.0, max_slope_deg, n_per_terrain)
        t = np.clip(slip_mean(name, x) + rng.normal(0.0, SLIP_NOISE_SD[name], x.size), 0.0, MAX_SLIP)
        names += [name] * x.size
        xs.append(x)
        ts.append(t)
    order = rng.permutation(len(names))
    return SlipSamples(np.array(names, dtype=str)[order], np.concatenate(xs)[order], np.concatenate(ts)[order])


def write_samples_csv(path, samples: SlipSamples) -> int:
    """Write :class:`SlipSamples` as a ``terrain,slope_deg,slip`` CSV atomically."""
    rows = [{"terrain": a, "slope_deg": float(b), "slip": float(c)}
            for a, b, c in zip(samples.terrain.tolist(), samples.slope_deg, samples.slip)]
    return write_rows_csv(path, rows, SLIP_COLUMNS)
