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

__all__ = ["SlipSamples", "read_slip_csv", "write_slip_csv", "measure_log_slip", "SLIP_COLUMNS", "EXTRACT_COLUMNS"]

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


def measure_log_slip(log_path, vibration_model=None, window_s: float = 20.0, threshold=None, pose_config=None,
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
