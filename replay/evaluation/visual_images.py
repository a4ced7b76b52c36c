"""Scores of a visual classifier on labelled images: per patch, per pixel, per class.

A user of ``tortoise visual predict`` gets a class for every pixel (its patch's class) or none
(255, where no mode saw the patch). The figures that matter to them are per pixel, over the
labelled pixels: the share that get a prediction (``pixel_coverage``), the share of those that
are right (``pixel_accuracy``), and, because the classes are far from balanced (on AI4Mars big
rock is under 1 % of the pixels), each class's recall and their mean (``pixel_balanced_accuracy``).
The per-patch figures (the labelled tiles or cells, the paper's unit) are kept beside them.

:func:`choose_class_offsets` picks the class-balanced decision: per-class offsets added to the
fused log-probabilities (a prior ``exp(offset)``), chosen on validation images to maximise the
balanced pixel accuracy.
"""

from __future__ import annotations

import numpy as np

from replay.evaluation.gated import per_class_recall
from replay.evaluation.metrics import classification_metrics

__all__ = ["ImageScores", "evaluate_images", "choose_class_offsets", "balanced_pixel_accuracy"]


class ImageScores:
    """Accumulates per-patch probabilities and per-pixel outcomes image by image."""

    def __init__(self, classes, modes=()):
        self.classes = [str(c) for c in classes]
        self.k = len(self.classes)
        self.y, self.fused = [], []
        self.per_mode = {m: [] for m in modes}
        # pixel confusion: rows true class, columns predicted class, last column "no prediction"
        self.pixel_confusion = np.zeros((self.k, self.k + 1), dtype=np.int64)
        self.patch_log_proba, self.patch_pixel_counts = [], []
        self.n_images = 0

    def add(self, ps, proba, modes=None) -> None:
        """One image: ``ps`` an ImagePatches (labels, patch_index, patch_label), ``proba`` the
        fused (n_patches, k) probabilities (NaN rows: no prediction), ``modes`` per-mode ones."""
        k = self.k
        self.n_images += 1
        seen = np.isfinite(proba).all(axis=1)
        ok = (ps.patch_label >= 0) & seen
        self.y.append(ps.patch_label[ok])
        self.fused.append(proba[ok])
        for m in self.per_mode:
            have = modes is not None and m in modes
            self.per_mode[m].append(modes[m][ok] if have else np.full((int(ok.sum()), k), np.nan))
        lab = ps.labels.reshape(-1).astype(np.int64)
        idx = ps.patch_index.reshape(-1)
        use = (lab < k) & (idx >= 0)
        counts = np.zeros((ps.n_patches, k), dtype=np.int64)
        np.add.at(counts, (idx[use], lab[use]), 1)
        outside = np.bincount(lab[(lab < k) & (idx < 0)], minlength=k)
        pred = np.where(seen, np.nan_to_num(proba).argmax(axis=1), k)
        np.add.at(self.pixel_confusion.T, pred, counts)
        self.pixel_confusion[:, k] += outside
        has = counts.sum(axis=1) > 0
        with np.errstate(divide="ignore"):
            self.patch_log_proba.append(np.log(proba[has & seen]))
        self.patch_pixel_counts.append(counts[has & seen])

    def result(self) -> dict:
        k = self.k
        y = np.concatenate(self.y) if self.y else np.zeros(0, np.int64)
        if y.size == 0:
            raise ValueError("no labelled patches to evaluate (check --labels, --min-labelled, --min-purity)")
        P = np.concatenate(self.fused)
        m = classification_metrics(y, P, self.classes)
        conf = self.pixel_confusion
        n_lab = conf.sum()
        predicted = conf[:, :k].sum()
        recall = per_class_recall(conf, self.classes)  # no prediction counts as missed
        present = [r for r in recall.values() if r is not None]
        mode_auc, mode_acc = {}, {}
        for mode, v in self.per_mode.items():
            pm = np.concatenate(v)
            seen = np.isfinite(pm).all(axis=1)  # geometry is missing for cells with too few points
            if seen.any():
                mode_auc[mode] = classification_metrics(y[seen], pm[seen], self.classes)["roc_auc"]
                mode_acc[mode] = float((pm[seen].argmax(axis=1) == y[seen]).mean())
        return {
            "n_images": self.n_images, "n_patches": int(y.size), "classes": self.classes,
            "patch_accuracy": m["accuracy"], "balanced_accuracy": m["balanced_accuracy"],
            "patch_recall": per_class_recall(m["confusion"], self.classes),
            "roc_auc": m["roc_auc"], "confusion": m["confusion"],
            "class_counts": {c: int((y == i).sum()) for i, c in enumerate(self.classes)},
            "n_labelled_pixels": int(n_lab),
            "pixel_coverage": float(predicted / n_lab) if n_lab else None,
            "pixel_accuracy": float(np.trace(conf[:, :k]) / predicted) if predicted else None,
            "pixel_balanced_accuracy": float(np.mean(present)) if present else None,
            "pixel_recall": recall,
            "pixel_confusion": conf.tolist(),
            "mode_patch_accuracy": mode_acc, "mode_roc_auc": mode_auc,
        }

    def patch_arrays(self) -> tuple[np.ndarray, np.ndarray, dict]:
        """(true class per labelled patch, fused probabilities, {mode: probabilities (NaN: unseen)})."""
        k = self.k
        y = np.concatenate(self.y) if self.y else np.zeros(0, np.int64)
        fused = np.concatenate(self.fused) if self.fused else np.zeros((0, k))
        return y, fused, {m: (np.concatenate(v) if v else np.zeros((0, k))) for m, v in self.per_mode.items()}

    def validation_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(log-probabilities (n, k), labelled pixels per class (n, k)) of every predicted patch
        holding labelled pixels: what :func:`choose_class_offsets` needs."""
        k = self.k
        if not self.patch_log_proba:
            return np.zeros((0, k)), np.zeros((0, k), np.int64)
        return np.concatenate(self.patch_log_proba), np.concatenate(self.patch_pixel_counts)


def evaluate_images(model, sources, colour_check=True, progress=None, return_scores=False, predict=None):
    """Score ``model`` (a fitted VisualClassifier) on ``sources``: (name, loader) pairs, each
    loader returning an ImagePatches with labels. Returns :meth:`ImageScores.result` plus
    ``modes`` (and the :class:`ImageScores` with ``return_scores``); ``progress`` (a tqdm bar)
    is advanced once per image. ``predict(ps)`` gives (fused, per-mode) probabilities of an
    ImagePatches' patches (default: ``model.predict_image``; the cells of shifted tile grids:
    :func:`replay.datasets.visual_tiles.predict_patches`)."""
    scores = ImageScores(model.classes_, model.trained_modes_)
    for name, load in sources:
        ps = load()
        if ps.n_patches == 0:  # e.g. a log frame whose depth is all "no range": no ground cell to score
            if progress is not None:
                progress.update(1)
            continue
        if colour_check and "colour" in model.trained_modes_ and ps.grayscale:
            raise ValueError(f"{name}: grayscale image, but the model uses the colour mode")
        if predict is None:
            proba, modes = model.predict_image(ps.image_rgb, ps.patch_index, ps.n_patches, return_modes=True,
                                               geometry_features=ps.geometry_features)
        else:
            proba, modes = predict(ps)
        scores.add(ps, proba, modes)
        if progress is not None:
            progress.update(1)
    out = scores.result()
    out["modes"] = list(model.trained_modes_)
    return (out, scores) if return_scores else out


def balanced_pixel_accuracy(log_proba, pixel_counts, offsets) -> float:
    """Mean over classes of the share of each class's labelled pixels whose patch's decision
    ``argmax(log_proba + offsets)`` is that class."""
    pred = np.argmax(np.asarray(log_proba) + np.asarray(offsets)[None, :], axis=1)
    counts = np.asarray(pixel_counts, dtype=np.float64)
    total = counts.sum(axis=0)
    k = counts.shape[1]
    right = np.array([counts[pred == c, c].sum() for c in range(k)])
    present = total > 0
    return float(np.mean(right[present] / total[present]))


def choose_class_offsets(log_proba, pixel_counts, grid=None, rounds: int = 4) -> np.ndarray:
    """Per-class offsets (class 0 fixed at 0) to the log-probabilities that maximise
    :func:`balanced_pixel_accuracy` on validation patches, by coordinate ascent over ``grid``
    (default -8 .. 8 in steps of 0.25), ``rounds`` sweeps over the classes. Ties keep the
    offset nearest 0 (the unadjusted decision). Deterministic."""
    log_proba = np.maximum(np.asarray(log_proba, dtype=np.float64), np.log(1e-300))
    counts = np.asarray(pixel_counts)
    if log_proba.ndim != 2 or log_proba.shape != counts.shape:
        raise ValueError(f"log_proba and pixel_counts must be (n, k) alike; got {log_proba.shape} and {counts.shape}")
    k = log_proba.shape[1]
    if log_proba.shape[0] == 0:
        raise ValueError("no validation patches with labelled pixels to choose the class offsets on")
    grid = np.arange(-8.0, 8.0 + 1e-9, 0.25) if grid is None else np.asarray(grid, dtype=np.float64)
    grid = grid[np.argsort(np.abs(grid), kind="stable")]  # ties: nearest 0 first
    offsets = np.zeros(k)
    best = balanced_pixel_accuracy(log_proba, counts, offsets)
    for _ in range(int(rounds)):
        changed = False
        for c in range(1, k):
            for v in grid:
                trial = offsets.copy()
                trial[c] = v
                score = balanced_pixel_accuracy(log_proba, counts, trial)
                if score > best + 1e-12:
                    best, offsets, changed = score, trial, True
        if not changed:
            break
    return offsets
