"""Per-patch and per-pixel scores of a run folder against the log's label images.

The paper's "% true positive" per terrain (Table I) at the end point of its ROC curve: of the
test patches of true class c, the share classified as c, every patch classified (no
"unclassified" threshold); a patch without any prediction (no model yet, no feature) counts as
not classified as c. :func:`tp_rates` computes it per terrain and their mean; the ROC curves and
Table I (``replay.evaluation.patch_roc``, ``replay.evaluation.table1``) start from the same
``(truth, proba)`` arrays that :func:`run_patches` reads from a run folder.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tp_rates", "run_patches", "pixel_agreement", "scored_frames"]


def tp_rates(truth, proba, terrain_names) -> dict:
    """{"tp_pct": {terrain: %}, "mean_tp_pct", "accuracy_pct", "n_patches": {terrain: n}, "n_predicted"}
    over patches with a label (``truth`` >= 0); terrains without test patches are left out."""
    y = np.asarray(truth).astype(np.int64).reshape(-1)
    p = np.asarray(proba, dtype=np.float64)
    k = len(terrain_names)
    if p.shape != (y.size, k):
        raise ValueError(f"proba must be ({y.size}, {k}); got shape {p.shape}")
    keep = y >= 0
    y, p = y[keep], p[keep]
    predicted = np.isfinite(p).all(axis=1)
    pred = np.full(y.size, -1, dtype=np.int64)
    pred[predicted] = p[predicted].argmax(axis=1)
    tp, n = {}, {}
    for c, name in enumerate(terrain_names):
        pos = y == c
        if pos.any():
            n[name] = int(pos.sum())
            tp[name] = 100.0 * float((pred[pos] == c).mean())
    return {"tp_pct": tp, "mean_tp_pct": float(np.mean(list(tp.values()))) if tp else None,
            "accuracy_pct": 100.0 * float((pred == y).mean()) if y.size else None,
            "n_patches": n, "n_predicted": int(predicted.sum())}


def scored_frames(run, first_fraction: float = 0.0) -> list[int]:
    """Labelled frames of a run after its first ``first_fraction`` of labelled frames (those a
    hand-trained baseline may train on)."""
    labelled = [r["frame"] for r in run.frames() if r["has_labels"]]
    return labelled[int(round(first_fraction * len(labelled))):]


def run_patches(run, frames=None, min_truth_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """``(truth (n,), proba (n, K))`` of every patch of ``frames`` (default: every labelled frame)
    of a :class:`replay.runs.RunFolder`; patches whose majority label holds less than
    ``min_truth_fraction`` of their labelled pixels get truth -1 (mixed: not scored)."""
    frames = scored_frames(run) if frames is None else list(frames)
    ys, ps = [], []
    for i in frames:
        f = run.frame(i)
        if "truth" not in f:
            raise ValueError(f"{run.path}: frame {i} has no truth column (the log had no label image for it)")
        y = f["truth"].astype(np.int64)
        y[f["truth_fraction"] < min_truth_fraction] = -1
        ys.append(y)
        ps.append(f["proba"].astype(np.float64))
    k = len(run.classes)
    return (np.concatenate(ys) if ys else np.zeros(0, np.int64),
            np.concatenate(ps) if ps else np.zeros((0, k)))


def pixel_agreement(run, log, frames) -> dict:
    """Of the labelled pixels the run's class maps (``--images``) cover with a prediction, the
    share whose predicted class is the label: {"agreement", "pixels", "labelled_pixels"}."""
    agree = covered = labelled = 0
    for i in frames:
        image = run.image(i)
        if image is None:
            raise ValueError(f"{run.path}: no class map for frame {i} (replay with --images)")
        lab = log.labels(i)
        if lab is None:
            continue
        has = lab != 255
        cov = has & (image != 255)
        labelled += int(has.sum())
        covered += int(cov.sum())
        agree += int((image[cov] == lab[cov]).sum())
    return {"agreement": agree / covered if covered else None, "pixels": covered, "labelled_pixels": labelled}
