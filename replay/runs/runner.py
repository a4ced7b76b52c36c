"""Replaying a traverse log through the agent and writing the run folder (``docs/replay.md``).

:func:`replay_log` drives ``TraverseLog.events()`` through a :class:`agent.TerrainAgent` and
records everything into a run folder: ``settings.json``, ``frames.csv`` + ``frames/NNNNNN.npz``
(one per stereo frame), optionally ``images/NNNNNN.png`` and ``risk/NNNNNN.png``, ``labels.csv``,
``trajectory.csv``, ``true_trajectory.csv``, ``track.csv`` (body at encoder rate), ``slip_samples.csv``,
``summary.json``, ``timing.json`` and ``checkpoints/``. The folder is
built in ``OUT.partial`` beside ``OUT`` and renamed onto ``OUT`` when the replay is complete;
an interrupted replay leaves ``OUT.partial`` with its checkpoints, from which
``--resume`` continues.

Everything but ``timing.json`` and the checkpoint files (zip timestamps) is reproducible: the
same log, models, settings and seed give the same bytes, whether or not the replay was stopped
and resumed in between.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from agent.checkpoint import load_checkpoint, save_checkpoint
from agent.config import AgentConfig
from agent.events import StereoFrame, VibrationChunk, WheelEncoders
from agent.perception import TrajectoryInterpolator
from agent.slip import SlipSample
from agent.terrain_agent import FramePrediction, TerrainAgent
from classifiers.jit import jit
from classifiers.patches import paint_patches
from classifiers.persistence import library_version
from replay.runs.files import file_sha256, log_fingerprint, write_csv, write_json, write_model_npz, write_npz

__all__ = ["ReplaySettings", "replay_log", "check_inputs", "RUN_FORMAT", "RUN_FORMAT_VERSION", "partial_path",
           "patch_truth", "patch_truth_reference", "patch_pixel_counts"]

RUN_FORMAT = "tortoise-run"
RUN_FORMAT_VERSION = 1
TRAJECTORY_COLUMNS = ("frame", "t_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad", "speed_m_s")
SLIP_SAMPLE_COLUMNS = tuple(f.name for f in fields(SlipSample))  # slip_samples.csv: every field of a sample
TRACK_COLUMNS = ("t_s", "x_m", "y_m")  # track.csv: the tracked body origin at every wheel-encoder reading


@dataclass
class ReplaySettings:
    """What a replay was run with: everything that determines its outputs (``settings.json``)."""

    log: str
    vibration_model: str | None
    config: AgentConfig = field(default_factory=AgentConfig)
    visual_model: str | None = None
    learning: bool = True
    images: bool = False
    vibration_chunk_s: float = 1.0
    frames: list | None = None  # without learning: only these frames are processed (None: all)

    def to_dict(self, log_id: str, models: dict) -> dict:
        return {"format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "library_version": library_version(),
                "log": self.log, "log_fingerprint": log_id, "vibration_model": self.vibration_model,
                "visual_model": self.visual_model, "model_sha256": models, "learning": self.learning,
                "images": self.images, "vibration_chunk_s": self.vibration_chunk_s,
                "frames": None if self.frames is None else [int(i) for i in self.frames],
                "config": self.config.to_dict()}


def partial_path(out) -> Path:
    """Where a replay into ``out`` is built (and left, with its checkpoints, if interrupted)."""
    out = Path(out)
    return out.with_name(out.name + ".partial")


def patch_truth(labels, patch_index, n_patches: int, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Per patch the majority label of its labelled pixels (-1: none labelled) and the fraction
    of its labelled pixels that hold it."""
    _, counts = patch_pixel_counts(patch_index, n_patches, labels, n_classes)
    return _truth_from_counts(counts, n_patches)


def patch_truth_reference(labels, patch_index, n_patches: int, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`patch_truth` in plain numpy (one bincount), the definition the compiled count is tested against."""
    idx = np.asarray(patch_index).reshape(-1)
    lab = np.asarray(labels).reshape(-1)
    use = (idx >= 0) & (lab < n_classes)
    counts = np.bincount(idx[use] * n_classes + lab[use].astype(np.int64),
                         minlength=n_patches * n_classes).reshape(n_patches, n_classes)
    return _truth_from_counts(counts, n_patches)


def _truth_from_counts(counts, n_patches):
    total = counts.sum(axis=1)
    best = counts.argmax(axis=1) if n_patches else np.zeros(0, np.int64)
    frac = np.where(total > 0, counts.max(axis=1, initial=0) / np.maximum(total, 1), 0.0)
    return np.where(total > 0, best, -1).astype(np.int16), frac.astype(np.float32)


def patch_pixel_counts(patch_index, n_patches: int, labels=None, n_classes: int = 0):
    """In one compiled pass over a frame: pixels per patch (P,) int64 and, with ``labels`` (the
    log's label image, 255 = unlabelled), labelled pixels per patch and class (P, n_classes)
    (None without labels)."""
    idx = np.ascontiguousarray(patch_index, dtype=np.int64).reshape(-1)
    n_pixels = np.zeros(int(n_patches), dtype=np.int64)
    counts = np.zeros((int(n_patches), max(int(n_classes), 1)), dtype=np.int64)
    lab = np.zeros(1, np.uint8) if labels is None else np.ascontiguousarray(labels, dtype=np.uint8).reshape(-1)
    if labels is not None and lab.shape != idx.shape:
        raise ValueError(f"labels must match patch_index's {np.shape(patch_index)}; got {np.shape(labels)}")
    if idx.size and int(idx.max()) >= n_patches:
        raise ValueError(f"patch_index must be in [0, n_patches={n_patches}) or -1; got {int(idx.max())}")
    _count_patch_pixels(idx, lab, labels is not None, int(n_classes), n_pixels, counts)
    return n_pixels, (None if labels is None else counts[:, :int(n_classes)])


@jit
def _count_patch_pixels(idx, lab, has_labels, n_classes, n_pixels, counts):
    for i in range(idx.shape[0]):
        p = idx[i]
        if p >= 0:
            n_pixels[p] += 1
            if has_labels:
                c = lab[i]
                if c < n_classes:
                    counts[p, c] += 1


def check_inputs(log, supervisor, visual_model, learning: bool) -> None:
    """One-line errors for inputs that cannot be replayed (before anything is written)."""
    if not log.frames:
        raise ValueError(f"{log.path}: has no stereo frames; the visual classifier needs frames.csv rows")
    names = list(log.terrain_names)
    if learning:
        if log.n_vibration_samples == 0:
            raise ValueError(f"{log.path}: has no vibration (manifest vibration.n_samples is 0); the supervisor "
                             "needs it (apply a fixed classifier with --visual-model and --no-learning instead)")
        classes = [str(c) for c in supervisor.classes_]
        unknown = [c for c in classes if c not in names]
        if unknown:
            raise ValueError(f"the vibration model was trained on terrains {classes}; the log {log.path} names "
                             f"{names} (unknown: {', '.join(unknown)})")
        if abs(float(supervisor.fs_hz) - log.vibration_fs_hz) > 1e-6 * log.vibration_fs_hz:
            raise ValueError(f"the vibration model expects {supervisor.fs_hz:g} Hz; the log {log.path} is "
                             f"{log.vibration_fs_hz:g} Hz")
        if tuple(supervisor.channels) != tuple(log.vibration_channels):
            raise ValueError(f"the vibration model expects channels {list(supervisor.channels)}; the log "
                             f"{log.path} has {list(log.vibration_channels)}")
        if tuple(getattr(supervisor, "extra_features", ())):
            raise ValueError("the vibration model uses extra (companion) features, which the online agent does "
                             "not have; train it without --companions")
    if visual_model is not None and [str(c) for c in visual_model.classes_] != names:
        raise ValueError(f"the visual model's classes {[str(c) for c in visual_model.classes_]} differ from the log's "
                         f"terrain names {names} (same names, same order)")


class _Recorder:
    """What the run folder accumulates besides the per-frame files (kept in checkpoints)."""

    def __init__(self, classes, modes):
        self.classes = list(classes)
        self.modes = list(modes)
        self.frames = []  # frames.csv rows
        self.trajectory = []
        self.true_trajectory = []
        self.labels = []
        self.track = []  # (t_s, x_m, y_m) at every encoder reading: the cells crossed per slip sample
        self.series = {"frame": [], "t_s": [], "labelled_patches": [], "training_samples": {m: [] for m in modes},
                       "retrained": [], "has_model": []}

    def get_state(self) -> dict:
        return {"frames": self.frames, "trajectory": self.trajectory, "true_trajectory": self.true_trajectory,
                "labels": self.labels, "series": self.series,
                "track": np.array(self.track, dtype=np.float64).reshape(-1, len(TRACK_COLUMNS))}

    def set_state(self, state: dict) -> None:
        self.frames = [list(r) for r in state["frames"]]
        self.trajectory = [list(r) for r in state["trajectory"]]
        self.true_trajectory = [list(r) for r in state["true_trajectory"]]
        self.labels = [list(r) for r in state["labels"]]
        self.series = state["series"]
        self.track = np.asarray(state.get("track", np.zeros((0, len(TRACK_COLUMNS)))),
                                dtype=np.float64).reshape(-1, len(TRACK_COLUMNS)).tolist()


def _truth_pose(truth, t_s):
    """The true pose at ``t_s`` in TRAJECTORY_COLUMNS order (after frame, t_s); None outside the
    truth. ``truth``: a TrajectoryInterpolator of the ground truth (angles unwrapped once)."""
    try:
        return list(truth(t_s).values())
    except ValueError:
        return None


def _frame_files(pred: FramePrediction, labels, k: int):
    n_pixels, label_counts = patch_pixel_counts(pred.patch_index, pred.n_patches, labels, k)
    arrays = {
        "patch_id": pred.patch_id, "cell_i": pred.cells[:, 0], "cell_j": pred.cells[:, 1],
        "x_m": pred.x_m, "y_m": pred.y_m, "range_m": pred.range_m,
        "n_pixels": n_pixels.astype(np.int32),
        "proba": pred.proba.astype(np.float32),
    }
    if pred.slip is not None:  # slope ahead, predicted slip and risk per patch (docs/slip.md)
        arrays.update({"slope_deg": pred.slip.slope_deg.astype(np.float32), "slip_mean": pred.slip.mean.astype(np.float32),
                       "slip_std": pred.slip.std.astype(np.float32), "slip_risk": pred.slip.risk.astype(np.int8),
                       "slip_p_high": pred.slip.p_high.astype(np.float32)})
    for m, p in sorted(pred.mode_proba.items()):
        arrays[f"proba_{m}"] = p.astype(np.float32)
    if labels is not None:
        arrays["truth"], arrays["truth_fraction"] = _truth_from_counts(label_counts, pred.n_patches)
    return arrays


def _risk_map(pred: FramePrediction) -> np.ndarray:
    """Per pixel its patch's slip risk (0 low, 1 medium, 2 high), 255 where unknown or no patch."""
    risk = pred.slip.risk if pred.slip is not None else np.zeros(0, np.int8)
    if risk.shape[0] != pred.n_patches:
        return paint_patches(pred.patch_index, ())
    return paint_patches(pred.patch_index, risk)


def _class_map(pred: FramePrediction) -> np.ndarray:
    return paint_patches(pred.patch_index, pred.predicted_class())


def _summary(agent: TerrainAgent, rec: _Recorder, log) -> dict:
    frames = rec.frames
    with_model = [r for r in frames if r[5]]
    out = {
        "frames": len(frames),
        "frames_with_model": len(with_model),
        "first_model_frame": with_model[0][0] if with_model else None,
        "retrains": agent.n_retrains,
        "classes": rec.classes,
        "modes": rec.modes,
        "vibration_windows": agent.n_windows,
        "patch_verdicts": len(rec.labels),
        "labelled_patches": {c: int(n) for c, n in zip(rec.classes, agent.n_labelled)},
        "unconfident_patches": agent.n_rejected,
        "training_samples": {m: {c: int(n) for c, n in zip(rec.classes, v)} for m, v in agent.buffer.counts().items()},
        "series": rec.series,
    }
    accepted = [r for r in rec.labels if r[8] and r[-2] >= 0]
    if accepted:
        # the supervisor against the terrain under the wheel (where it really was), and the label
        # against the terrain of the patch it went to (where the tracked pose put the wheel)
        out["labelling_accuracy"] = {"accepted_patches_with_truth": len(accepted),
                                     "correct": int(sum(r[5] == r[-2] for r in accepted)),
                                     "fraction_correct": float(np.mean([r[5] == r[-2] for r in accepted]))}
        placed = [r for r in accepted if r[-1] >= 0]
        if placed:
            out["labelling_accuracy"].update({
                "patch_correct": int(sum(r[5] == r[-1] for r in placed)),
                "patch_fraction_correct": float(np.mean([r[5] == r[-1] for r in placed])),
                "right_under_wheel_wrong_patch": int(sum(r[5] == r[-2] and r[5] != r[-1] for r in placed))})
    if rec.true_trajectory:
        tr = np.array([r[2:8] for r in rec.trajectory], dtype=np.float64)
        tt = np.array([r[2:8] for r in rec.true_trajectory], dtype=np.float64)
        err_xy = np.hypot(tr[:, 0] - tt[:, 0], tr[:, 1] - tt[:, 1])
        yaw = np.degrees(np.angle(np.exp(1j * (tr[:, 5] - tt[:, 5]))))
        out["pose_error"] = {"frames": int(err_xy.size), "xy_rms_m": float(np.sqrt(np.mean(err_xy**2))),
                             "xy_max_m": float(err_xy.max()), "xy_final_m": float(err_xy[-1]),
                             "yaw_rms_deg": float(np.sqrt(np.mean(yaw**2))), "series_xy_m": err_xy.tolist()}
    return out


class _StageClock:
    """CPU seconds per stage of the run loop, the clock read only where the stage changes:
    reading it at each of ~80 pose events a second cost more than a percent of a replay."""

    def __init__(self, names):
        self.cpu_s = {name: 0.0 for name in names}
        self.stage = None
        self._t0 = 0.0

    def enter(self, stage: str | None) -> None:
        """Charge the time since the last change to the current stage; ``stage`` (None: none) runs from now."""
        if stage != self.stage:
            t = time.process_time()
            if self.stage is not None:
                self.cpu_s[self.stage] += t - self._t0
            self.stage, self._t0 = stage, t

    def rename(self, stage: str) -> None:
        """Charge what the current stage has run so far, and what follows, to ``stage`` instead."""
        self.stage = stage

    def stop(self) -> None:
        self.enter(None)


def _blocks(events, stages: _StageClock):
    """The events in blocks up to and including each frame, each block read as stage
    ``reading`` (the log is read a frame's events at a time)."""
    it = iter(events)
    while True:
        stages.enter("reading")
        block = []
        for event in it:
            block.append(event)
            if isinstance(event, StereoFrame):
                break
        if not block:
            return
        yield block


def replay_log(log, supervisor, settings: ReplaySettings, out, *, visual_model=None, overwrite: bool = False,
               checkpoint_every: int = 0, resume=None, progress: bool = False, stop_after_frames: int | None = None,
               log_stem: str | None = None) -> dict:
    """Replay ``log`` (an open :class:`~replay.log.reader.TraverseLog`) into the run folder ``out``.

    ``supervisor``: the trained VibrationClassifier (None without learning); ``visual_model`` a
    fixed VisualClassifier (with ``settings.learning`` False). ``checkpoint_every`` N > 0 writes
    ``checkpoints/frame_NNNNNN.npz`` after every N-th frame; ``resume`` a checkpoint to continue
    from. ``stop_after_frames`` stops (leaving ``OUT.partial``, as an interruption would) once
    that many frames are done (tests). Returns the summary. Errors are one-line ValueError /
    OSError, raised before anything is written.
    """
    out = Path(out)
    work = partial_path(out)
    check_inputs(log, supervisor, visual_model, settings.learning)
    if settings.frames is not None and settings.learning:
        raise ValueError("--frames selects frames for a fixed classifier (--no-learning); learning needs every frame")
    selected = None if settings.frames is None else {int(i) for i in settings.frames}
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out}: already exists (pass --overwrite to replace it)")
    if out.exists() and not (out / "settings.json").is_file():
        raise FileExistsError(f"{out}: exists and is not a run folder (no settings.json); refusing to replace it")
    if checkpoint_every < 0:
        raise ValueError(f"--checkpoint-every must be >= 0 frames (0: none); got {checkpoint_every}")
    log_id = log_fingerprint(log.path)
    models = {}
    for key, path in (("vibration_model", settings.vibration_model), ("visual_model", settings.visual_model)):
        if path is not None:
            models[key] = file_sha256(path)
    settings_dict = settings.to_dict(log_id, models)
    identity = {"log": log_id, "settings": json.dumps({k: v for k, v in settings_dict.items() if k not in ("log", "vibration_model", "visual_model")}, sort_keys=True)}
    k = len(log.terrain_names)
    gt = log.ground_truth()
    truth = None if gt is None else TrajectoryInterpolator(gt, TRAJECTORY_COLUMNS[2:])
    terrain_map = log.terrain_map()

    if resume is not None:
        resume = Path(resume)
        agent, extra, _ = load_checkpoint(resume, identity)
        source = resume.parent.parent
        done_frame = int(extra["last_frame"])
        done_t = float(extra["last_t_s"])
        if source.resolve() != work.resolve():
            if work.exists():
                if not overwrite:
                    raise FileExistsError(f"{work}: a partial replay is there (resume from one of its checkpoints, or "
                                          "pass --overwrite to discard it)")
                shutil.rmtree(work)
            for sub in ("frames", "images", "risk", "checkpoints"):
                (work / sub).mkdir(parents=True, exist_ok=True)
            for sub in ("frames", "images", "risk", "checkpoints"):
                if (source / sub).is_dir():
                    for f in sorted((source / sub).iterdir()):
                        n = _frame_number(f)
                        if n is not None and n <= done_frame:
                            shutil.copy2(f, work / sub / f.name)
        else:  # continue in the partial folder itself: drop what came after the checkpoint
            for sub in ("frames", "images", "risk", "checkpoints"):
                for f in sorted((work / sub).iterdir()) if (work / sub).is_dir() else []:
                    n = _frame_number(f)
                    if n is not None and n > done_frame:
                        f.unlink()
        rec = _Recorder(agent.classes, agent.config.modes)
        rec.set_state(extra["recorder"])
        events = _resumed_events(log, settings.vibration_chunk_s, agent, done_frame, done_t,
                                 **_streams(settings))
    else:
        agent = TerrainAgent(log.rover, log.camera, log.terrain_names, supervisor if settings.learning else None,
                             settings.config, visual_model=visual_model, learning=settings.learning)
        if work.exists():
            if not overwrite:
                raise FileExistsError(f"{work}: a partial replay is there (resume from one of its checkpoints with "
                                      "--resume, or pass --overwrite to discard it)")
            shutil.rmtree(work)
        for sub in ("frames", "checkpoints") + (("images", "risk") if settings.images else ()):
            (work / sub).mkdir(parents=True, exist_ok=True)
        rec = _Recorder(agent.classes, agent.config.modes)
        events = log.events(vibration_chunk_s=settings.vibration_chunk_s, **_streams(settings))
    write_json(work / "settings.json", settings_dict)

    n_total = len(log.frames) if selected is None else len(selected)
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=n_total, initial=len(rec.frames), desc="frames", unit="frame", file=sys.stderr, disable=None)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    stages = _StageClock(("reading", "pose", "vibration", "frames", "writing"))
    timing = stages.cpu_s
    stopped = False
    n_this_run = 0
    for block in _blocks(events, stages):
        for event in block:
            is_frame = isinstance(event, StereoFrame)
            stages.enter("frames" if is_frame else "vibration" if isinstance(event, VibrationChunk) else "pose")
            pred = agent.observe(event)
            if pred is None:
                if is_frame:  # a frame the agent made nothing of: the run loop's own work, as pose
                    stages.rename("pose")
                if isinstance(event, WheelEncoders):
                    x_m, y_m = agent.pose.position_xy_m()
                    rec.track.append([float(event.t), x_m, y_m])
                if agent.learning:
                    for lab in agent.pop_labels():
                        rec.labels.append(_label_row(lab, gt, rec.modes, terrain_map, agent.config.cell_m))
                continue
            stages.enter("writing")
            for lab in agent.pop_labels():
                rec.labels.append(_label_row(lab, gt, rec.modes, terrain_map, agent.config.cell_m))
            _record_frame(work, pred, log, rec, agent, settings, truth, k)
            n_this_run += 1
            if bar is not None:
                bar.update(1)
            done = len(rec.frames)
            if checkpoint_every and done % checkpoint_every == 0:
                _checkpoint(work, agent, rec, pred, identity)
            if stop_after_frames is not None and n_this_run >= stop_after_frames:
                stopped = True
                break
        if stopped:
            break
    stages.stop()
    if bar is not None:
        bar.close()
    if stopped:
        return {"stopped": True, "frames": len(rec.frames)}
    summary = _summary(agent, rec, log)
    _write_tables(work, rec, log)
    write_csv(work / "slip_samples.csv", SLIP_SAMPLE_COLUMNS,  # the slip the agent measured (docs/slip.md)
              [[v if isinstance(v, str) else float(v) for v in (getattr(s, c) for c in SLIP_SAMPLE_COLUMNS)]
               for s in agent.slip.samples_])
    write_csv(work / "track.csv", TRACK_COLUMNS, rec.track)
    if agent.learning and agent.model is not None:  # the classifier as it stands at the end of the traverse
        write_model_npz(work / "visual_model.npz", "VisualClassifier", agent.model.get_state())
    write_json(work / "summary.json", summary)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    write_json(work / "timing.json", {
        "note": "timings of this process only (not reproducible; a resumed run counts its own part)",
        "frames_this_process": n_this_run, "wall_s": wall, "cpu_s": cpu,
        "log_duration_s": log.duration_s,
        "real_time_factor_cpu": (log.duration_s * n_this_run / max(n_total, 1)) / cpu if cpu > 0 else None,
        "stage_cpu_s": timing, "agent_frame_stage_cpu_s": dict(agent.stage_cpu_s),
        "retrain_cpu_s": agent.retrain_cpu_s, "retrains_this_process": agent.n_retrains,
        "resumed_from": None if resume is None else str(resume),
    })
    if out.exists():
        shutil.rmtree(out)
    work.rename(out)
    return summary


def _frame_number(path: Path):
    stem = path.name.split(".")[0]
    digits = stem.rsplit("_", 1)[-1]
    return int(digits) if digits.isdigit() else None


def _cell_true_class(terrain_map, cell, cell_m: float, k: int) -> int:
    """Majority ground-truth terrain of a world cell in the log's terrain map (-1 without one)."""
    if terrain_map is None:
        return -1
    cm, (ox, oy), res = terrain_map["class_map"], terrain_map["origin_xy_m"], float(terrain_map["resolution_m"])
    n = max(1, int(round(cell_m / res)))
    u = (np.arange(n) + 0.5) / n * cell_m
    xs, ys = np.meshgrid(cell[0] * cell_m + u, cell[1] * cell_m + u)
    c = np.rint((xs - ox) / res).astype(np.int64)
    r = np.rint((ys - oy) / res).astype(np.int64)
    inside = (c >= 0) & (c < cm.shape[1]) & (r >= 0) & (r < cm.shape[0])
    if not inside.any():
        return -1
    values = cm[r[inside], c[inside]].astype(np.int64)
    values = values[values < k]
    return int(np.bincount(values, minlength=k).argmax()) if values.size else -1


def _label_row(lab, gt, modes, terrain_map=None, cell_m: float = 0.2):
    true_cls = -1
    if gt is not None and gt["t_s"].size:
        i = int(np.clip(np.searchsorted(gt["t_s"], lab.t_s), 0, gt["t_s"].size - 1))
        true_cls = int(gt["terrain"][i])
    return ([lab.t_s, lab.patch_id, lab.cell[0], lab.cell[1], lab.n_windows, lab.class_index, lab.confidence,
             lab.remembered, lab.accepted] + [int(lab.n_samples.get(m, 0)) for m in modes]
            + [float(p) for p in lab.proba] + [true_cls, _cell_true_class(terrain_map, lab.cell, cell_m, len(lab.proba))])


def _record_frame(work, pred, log, rec, agent, settings, truth, k):
    labels = log.labels(pred.frame_index)
    name = f"{pred.frame_index:06d}"
    write_npz(work / "frames" / f"{name}.npz", **_frame_files(pred, labels, k))
    image = ""
    if settings.images:
        import cv2

        image = f"images/{name}.png"
        if not cv2.imwrite(str(work / image), _class_map(pred)):
            raise OSError(f"{work / image}: could not write")
        if not cv2.imwrite(str(work / "risk" / f"{name}.png"), _risk_map(pred)):
            raise OSError(f"{work / 'risk' / name}.png: could not write")
    rec.frames.append([pred.frame_index, pred.t_s, f"frames/{name}.npz", image, pred.n_patches, pred.has_model,
                       pred.retrained, labels is not None])
    p = agent.pose.pose()
    rec.trajectory.append([pred.frame_index, pred.t_s, p.x_m, p.y_m, p.z_m, p.roll_rad, p.pitch_rad, p.yaw_rad,
                           p.speed_m_s])
    if truth is not None:
        true_pose = _truth_pose(truth, pred.t_s)
        if true_pose is not None:
            rec.true_trajectory.append([pred.frame_index, pred.t_s] + true_pose)
    s = rec.series
    s["frame"].append(pred.frame_index)
    s["t_s"].append(pred.t_s)
    s["labelled_patches"].append([int(v) for v in agent.n_labelled])
    counts = agent.buffer.counts()
    for m in rec.modes:
        s["training_samples"][m].append([int(v) for v in counts[m]])
    s["retrained"].append(bool(pred.retrained))
    s["has_model"].append(bool(pred.has_model))


def _write_tables(work, rec: _Recorder, log) -> None:
    write_csv(work / "frames.csv", ("frame", "t_s", "file", "image", "n_patches", "has_model", "retrained",
                                    "has_labels"), rec.frames)
    write_csv(work / "trajectory.csv", TRAJECTORY_COLUMNS, rec.trajectory)
    if rec.true_trajectory:
        write_csv(work / "true_trajectory.csv", TRAJECTORY_COLUMNS, rec.true_trajectory)
    write_csv(work / "labels.csv", ("t_s", "patch_id", "cell_i", "cell_j", "n_windows", "class", "confidence",
                                    "remembered", "accepted") + tuple(f"n_samples_{m}" for m in rec.modes)
              + tuple(f"p_{c}" for c in rec.classes) + ("true_class", "patch_true_class"), rec.labels)


def _checkpoint(work, agent, rec, pred, identity) -> None:
    extra = {"recorder": rec.get_state(), "last_frame": int(pred.frame_index), "last_t_s": float(pred.t_s)}
    save_checkpoint(work / "checkpoints" / f"frame_{pred.frame_index:06d}.npz", agent, identity, extra)


def _streams(settings: ReplaySettings) -> dict:
    """What to read of the log: a fixed classifier (no learning) needs neither the sound nor the
    frames it is not applied to, only the pose sensors between them; they are not decoded."""
    return {"frames": settings.frames, "vibration": settings.learning}


def _resumed_events(log, chunk_s: float, agent: TerrainAgent, done_frame: int, done_t: float, *, frames=None,
                    vibration: bool = True):
    """The events after frame ``done_frame``: from its time on, minus those consumed before it
    (telemetry and fixes at its time, vibration samples the agent already holds)."""
    t_next = agent.vibration_next_t_s  # None: the agent holds no vibration
    joined = False
    for event in log.events(vibration_chunk_s=chunk_s, start_s=done_t, frames=frames, vibration=vibration):
        if isinstance(event, StereoFrame):
            if event.index <= done_frame:
                continue
        elif isinstance(event, VibrationChunk):
            if not joined:
                if t_next is None:
                    if event.t <= done_t:
                        continue
                else:
                    fs = event.fs_hz
                    skip = int(round((t_next - event.t) * fs))
                    if skip >= event.samples.shape[0]:
                        continue
                    if skip > 0:
                        event = VibrationChunk(t=event.t + skip / fs, fs_hz=fs, samples=event.samples[skip:],
                                               channels=event.channels)
                joined = True  # continuous from here on
        elif event.t <= done_t:
            continue
        yield event
