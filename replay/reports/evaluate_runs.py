"""Per-patch evaluation of run folders (``tortoise replay`` outputs) on a data set's test frames.

A run folder holds, per stereo frame, the agent's fused and per-mode class probabilities for
every patch in view and, when the log had label images, each patch's majority label (``truth``).
This module picks the test frames (8-25 evenly spaced labelled frames per data set, as in the
paper, after the frames a hand-trained baseline may have been trained on), pools their patches
and scores them: ROC per terrain (fused and per mode), the Table I end points, and the accuracy
on each frame against distance driven (online adaptation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.evaluation.patch_roc import patch_roc, roc_end_point
from replay.runs.folder import RunFolder

__all__ = ["RunRole", "describe_run", "test_frames", "test_frame_indices", "evenly_spaced", "leading_count",
           "pooled_patches", "run_scores", "adaptation_curve", "distance_driven_m"]


@dataclass(frozen=True)
class RunRole:
    """How a run enters the report: its data set (the log it replayed) and its column."""

    dataset: str
    column: str
    threshold: float | None


def describe_run(run: RunFolder) -> RunRole:
    """The data set and column of a run, from its settings: self-supervised runs by threshold,
    fixed classifiers by the model file's name (superpixel GBDT run folders as such)."""
    s = run.settings
    dataset = _log_name(s["log"])
    if s.get("learning", True):
        thr = float(s["config"]["supervisor_threshold"])
        return RunRole(dataset, "self-supervised", thr)
    model = str(s.get("visual_model") or "fixed")
    stem = model.replace("\\", "/").rsplit("/", 1)[-1].rsplit(".", 1)[0]
    if s.get("classifier") == "SuperpixelGBDT":
        return RunRole(dataset, f"superpixel GBDT ({stem})", None)
    return RunRole(dataset, f"hand-trained ({stem})", None)


def _log_name(path: str) -> str:
    return str(path).replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]


def test_frames(run: RunFolder, n_frames: int = 20, skip_fraction: float = 0.3) -> list[int]:
    """``n_frames`` evenly spaced labelled frames after the first ``skip_fraction`` of them.

    The skipped start is where the paper's hand-trained classifier took its training images, so
    every column of the table is scored on the same frames, none of which any classifier saw
    labelled. Fewer frames are returned when fewer exist.
    """
    if not 0.0 <= skip_fraction < 1.0:
        raise ValueError(f"skip_fraction must be in [0, 1); got {skip_fraction}")
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1; got {n_frames}")
    labelled = [int(r["frame"]) for r in run.frames() if int(r["has_labels"])]
    if not labelled:
        raise ValueError(f"{run.path}: no frame has label images; nothing to evaluate")
    return test_frame_indices(labelled, n_frames, skip_fraction)


def leading_count(n_labelled: int, fraction: float) -> int:
    """How many of ``n_labelled`` leading frames a start of ``fraction`` holds: round(fraction * n),
    and at least one when ``fraction`` > 0, so that the hand-training frames drawn from the start
    and the test frames after it never share a frame (round(0.3 * 1) and round(0.1 * 5) are 0)."""
    k = int(round(fraction * n_labelled))
    return max(k, 1) if fraction > 0 and n_labelled else k


def evenly_spaced(frames: list[int], n_frames: int) -> list[int]:
    """``n_frames`` evenly spaced members of ``frames``, first and last included (all if fewer)."""
    if len(frames) <= n_frames:
        return list(frames)
    pick = np.unique(np.round(np.linspace(0, len(frames) - 1, n_frames)).astype(int))
    return [frames[i] for i in pick]


def test_frame_indices(labelled: list[int], n_frames: int, skip_fraction: float) -> list[int]:
    """Evenly spaced frames of ``labelled`` after its first ``skip_fraction`` (:func:`leading_count`)."""
    return evenly_spaced(labelled[leading_count(len(labelled), skip_fraction):], n_frames)


def pooled_patches(run: RunFolder, frames, column: str = "proba") -> tuple[np.ndarray, np.ndarray]:
    """(truth, proba) of every patch of ``frames`` (patches without truth dropped)."""
    ys, ps = [], []
    k = len(run.classes)
    for f in frames:
        table = run.frame(f)
        if "truth" not in table:
            raise ValueError(f"{run.path}: frame {f} has no truth column (its log frame has no label image)")
        truth = table["truth"].astype(np.int64)
        proba = table[column].astype(np.float64) if column in table else np.full((truth.size, k), np.nan)
        keep = truth >= 0
        ys.append(truth[keep])
        ps.append(proba[keep])
    if not ys:
        return np.zeros(0, np.int64), np.zeros((0, k))
    return np.concatenate(ys), np.concatenate(ps)


def _accuracy(truth, proba) -> tuple[float | None, float]:
    """Share of patches classified right (no prediction counts as wrong) and the share predicted."""
    if truth.size == 0:
        return None, 0.0
    ok = np.isfinite(proba).all(axis=1)
    pred = np.where(ok, np.nan_to_num(proba).argmax(axis=1), -1)
    return float(np.mean(pred == truth)), float(ok.mean())


def run_scores(run: RunFolder, frames) -> dict:
    """ROC per terrain, fused and per mode, with end points and accuracy, on the given frames."""
    names = run.classes
    modes = [m for m in run.summary.get("modes", [])]
    out = {"frames": list(frames), "modes": {}}
    for label, column in [("fused", "proba")] + [(m, f"proba_{m}") for m in modes]:
        truth, proba = pooled_patches(run, frames, column)
        curves = patch_roc(truth, proba, names)
        acc, coverage = _accuracy(truth, proba)
        out["modes"][label] = {
            "patches": int(truth.size),
            "accuracy": acc,
            "coverage": coverage,
            "end_points": {t: roc_end_point(c) for t, c in curves.items()},
            "curves": curves,
        }
    return out


def distance_driven_m(run: RunFolder) -> dict[int, float]:
    """Distance along the tracked path at each frame (m), keyed by frame index."""
    tr = run.trajectory()
    x, y = np.asarray(tr["x_m"], float), np.asarray(tr["y_m"], float)
    d = np.r_[0.0, np.cumsum(np.hypot(np.diff(x), np.diff(y)))]
    return {int(f): float(v) for f, v in zip(tr["frame"], d)}


def adaptation_curve(run: RunFolder) -> tuple[np.ndarray, np.ndarray]:
    """Patch accuracy on every labelled frame against distance driven when it was seen."""
    dist = distance_driven_m(run)
    ds, accs = [], []
    for r in run.frames():
        if not int(r["has_labels"]):
            continue
        truth, proba = pooled_patches(run, [int(r["frame"])])
        acc, _ = _accuracy(truth, proba)
        if acc is not None:
            ds.append(dist.get(int(r["frame"]), np.nan))
            accs.append(acc)
    return np.asarray(ds), np.asarray(accs)
