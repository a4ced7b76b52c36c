"""Evaluating the superpixel GBDT classifier: the slip paper's Fig. 11 and per-pixel/per-patch scores.

- :func:`cross_validate` — stratified K-fold cross-validation (K = 6, Section 4.3.1) of a
  classifier on superpixel feature rows. The paper folds superpixels; with ``groups`` (the image
  of each superpixel) the folds are stratified *and* grouped (``StratifiedGroupKFold``): no
  image has superpixels on both sides, which is the figure that predicts unseen images.
- :func:`normalised_confusion` — Fig. 11(a): rows normalised by the true class (per-class recall
  on the diagonal).
- :func:`learning_curve` — Fig. 11(b): training and cross-validation accuracy (mean and std
  over the folds) against the number of training superpixels.
- :class:`ConfusionCounter` — confusion counts accumulated image by image (pixels, superpixels,
  patches), reduced to accuracy, balanced accuracy and per-class recall.

Plots are PNG through matplotlib (Agg), written atomically.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import clone

from replay.evaluation.metrics import save_figure_png

__all__ = ["cross_validate", "normalised_confusion", "learning_curve", "ConfusionCounter", "save_learning_curve_png",
           "save_normalised_confusion_png", "cv_splits"]


def cv_splits(y, groups=None, n_splits: int = 6, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) index pairs: stratified K-fold, grouped when ``groups`` is given, seeded."""
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    y = np.asarray(y)
    if int(n_splits) != n_splits or n_splits < 2:
        raise ValueError(f"n_splits must be an integer >= 2; got {n_splits!r}")
    if groups is None:
        counts = np.bincount(y.astype(np.int64))
        if counts[counts > 0].min() < n_splits:
            raise ValueError(f"every class needs at least n_splits={n_splits} samples for stratified folds; "
                             f"got class counts {counts.tolist()}")
        cv = StratifiedKFold(n_splits=int(n_splits), shuffle=True, random_state=seed)
        return list(cv.split(np.zeros(y.size), y))
    groups = np.asarray(groups)
    if groups.shape != y.shape:
        raise ValueError(f"groups must have one entry per sample ({y.size}); got shape {groups.shape}")
    if np.unique(groups).size < n_splits:
        raise ValueError(f"grouped folds need at least n_splits={n_splits} groups (images); got {np.unique(groups).size}")
    cv = StratifiedGroupKFold(n_splits=int(n_splits), shuffle=True, random_state=seed)
    return list(cv.split(np.zeros(y.size), y, groups))


def normalised_confusion(y_true, y_pred, n_classes: int) -> np.ndarray:
    """(k, k) confusion with each row divided by its count (NaN rows for classes never true)."""
    y_true = np.asarray(y_true, dtype=np.int64)
    y_pred = np.asarray(y_pred, dtype=np.int64)
    k = int(n_classes)
    c = np.bincount(y_true * k + y_pred, minlength=k * k).reshape(k, k).astype(np.float64)
    rows = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return c / np.where(rows > 0, rows, np.nan)


def cross_validate(model, X, y, groups=None, n_splits: int = 6, seed: int = 0, progress=None) -> dict:
    """Out-of-fold probabilities and per-fold scores of ``model`` (cloned and refitted per fold).

    Returns {"proba": (n, k) out-of-fold, "fold": (n,) fold of each sample, "fold_accuracy",
    "fold_balanced_accuracy": lists, "accuracy", "balanced_accuracy" (pooled), "confusion"
    (counts), "confusion_normalised", "recall" per class, "n_splits", "grouped"}.
    """
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    splits = cv_splits(y, groups, n_splits, seed)
    k = len(model.classes)
    proba = np.full((y.size, k), np.nan)
    fold = np.full(y.size, -1, np.int64)
    acc, bal = [], []
    for f, (tr, te) in enumerate(splits):
        m = clone(model).fit(X[tr], y[tr])
        p = m.predict_proba(X[te])
        proba[te] = p
        fold[te] = f
        counter = ConfusionCounter(k)
        counter.add(y[te], p.argmax(axis=1))
        acc.append(counter.accuracy())
        bal.append(counter.balanced_accuracy())
        if progress is not None:
            progress(f)
    counter = ConfusionCounter(k)
    counter.add(y, proba.argmax(axis=1))
    return {"proba": proba, "fold": fold, "fold_accuracy": acc, "fold_balanced_accuracy": bal,
            "accuracy": counter.accuracy(), "balanced_accuracy": counter.balanced_accuracy(),
            "confusion": counter.counts.tolist(), "confusion_normalised": normalised_confusion(y, proba.argmax(axis=1), k),
            "recall": counter.recall(), "n_splits": len(splits), "grouped": groups is not None}


def learning_curve(model, X, y, groups=None, train_fractions=(0.1, 0.25, 0.5, 0.75, 1.0), n_splits: int = 6,
                   seed: int = 0) -> dict:
    """Fig. 11(b): accuracy on the training superpixels and on the held-out fold, against the
    training-set size (a seeded random subset of each fold's training side; grouped folds when
    ``groups`` is given). Returns {"n_train": sizes (mean over folds), "train_mean", "train_std",
    "cv_mean", "cv_std"} (std over the folds)."""
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    fractions = np.asarray(train_fractions, dtype=np.float64)
    if fractions.ndim != 1 or fractions.size == 0 or np.any(fractions <= 0) or np.any(fractions > 1):
        raise ValueError(f"train_fractions must be numbers in (0, 1]; got {list(train_fractions)}")
    splits = cv_splits(y, groups, n_splits, seed)
    rng = np.random.default_rng(seed)
    train = np.full((fractions.size, len(splits)), np.nan)
    test = np.full_like(train, np.nan)
    sizes = np.zeros_like(train)
    for f, (tr, te) in enumerate(splits):
        order = rng.permutation(tr)
        for i, frac in enumerate(fractions):
            sub = order[:max(2, int(round(frac * tr.size)))]
            if np.unique(y[sub]).size < 2:
                continue
            m = clone(model).fit(X[sub], y[sub])
            train[i, f] = float(np.mean(m.predict_proba(X[sub]).argmax(axis=1) == y[sub]))
            test[i, f] = float(np.mean(m.predict_proba(X[te]).argmax(axis=1) == y[te]))
            sizes[i, f] = sub.size
    return {"train_fractions": fractions.tolist(), "n_train": np.nanmean(sizes, axis=1).tolist(),
            "train_mean": np.nanmean(train, axis=1).tolist(), "train_std": np.nanstd(train, axis=1).tolist(),
            "cv_mean": np.nanmean(test, axis=1).tolist(), "cv_std": np.nanstd(test, axis=1).tolist(),
            "n_splits": len(splits), "grouped": groups is not None}


class ConfusionCounter:
    """Confusion counts over many images; ``add`` ignores true labels outside 0..k-1 (unlabelled)
    and predictions < 0 (no prediction) count as wrong."""

    def __init__(self, n_classes: int):
        self.k = int(n_classes)
        self.counts = np.zeros((self.k, self.k + 1), np.int64)  # last column: no prediction

    def add(self, y_true, y_pred) -> None:
        t = np.asarray(y_true).reshape(-1).astype(np.int64)
        p = np.asarray(y_pred).reshape(-1).astype(np.int64)
        if t.shape != p.shape:
            raise ValueError(f"y_true and y_pred must have the same size; got {t.size} and {p.size}")
        ok = (t >= 0) & (t < self.k)
        if np.any(p[ok] >= self.k):
            raise ValueError(f"y_pred holds class {int(p[ok].max())}; expected 0..{self.k - 1} (class count mismatch)")
        p = np.where(p < 0, self.k, p)
        self.counts += np.bincount(t[ok] * (self.k + 1) + p[ok], minlength=self.k * (self.k + 1)).reshape(self.k, self.k + 1)

    @property
    def n(self) -> int:
        return int(self.counts.sum())

    def accuracy(self) -> float:
        return float(np.trace(self.counts[:, :self.k]) / self.n) if self.n else float("nan")

    def recall(self) -> list:
        rows = self.counts.sum(axis=1)
        return [float(self.counts[i, i] / rows[i]) if rows[i] else None for i in range(self.k)]

    def balanced_accuracy(self) -> float:
        r = [v for v in self.recall() if v is not None]
        return float(np.mean(r)) if r else float("nan")

    def summary(self, classes) -> dict:
        return {"n": self.n, "accuracy": self.accuracy(), "balanced_accuracy": self.balanced_accuracy(),
                "recall": dict(zip(list(classes), self.recall())), "confusion": self.counts[:, :self.k].tolist(),
                "class_counts": dict(zip(list(classes), self.counts.sum(axis=1).tolist()))}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_normalised_confusion_png(confusion_normalised, classes, path, title="Normalised confusion (rows: true)"):
    """Fig. 11(a) as a PNG: row-normalised confusion, fractions in the cells."""
    plt = _plt()
    c = np.asarray(confusion_normalised, dtype=float)
    k = len(classes)
    fig, ax = plt.subplots(figsize=(1.2 * k + 2.5, 1.0 * k + 2.0), dpi=120)
    ax.imshow(np.nan_to_num(c), cmap="Blues", vmin=0, vmax=1)
    for i in range(k):
        for j in range(k):
            ax.text(j, i, "-" if np.isnan(c[i, j]) else f"{c[i, j]:.2f}", ha="center", va="center",
                    color="white" if np.nan_to_num(c[i, j]) > 0.6 else "black", fontsize=9)
    ax.set_xticks(range(k), classes, rotation=30, ha="right")
    ax.set_yticks(range(k), classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    return save_figure_png(plt, fig, path)


def save_learning_curve_png(curve: dict, path, title="Learning curve (superpixel GBDT)"):
    """Fig. 11(b) as a PNG: training (red) and cross-validation (green) accuracy, +-1 std bands."""
    plt = _plt()
    n = np.asarray(curve["n_train"])
    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    for key, colour, label in (("train", "tab:red", "training score"), ("cv", "tab:green", "cross-validation score")):
        m, s = np.asarray(curve[f"{key}_mean"]), np.asarray(curve[f"{key}_std"])
        ax.plot(n, m, "o-", color=colour, label=label)
        ax.fill_between(n, m - s, m + s, color=colour, alpha=0.2)
    ax.set_xlabel("training superpixels")
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return save_figure_png(plt, fig, path)
