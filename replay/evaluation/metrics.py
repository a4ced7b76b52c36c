"""Classification metrics and plots shared by every evaluation command.

Metrics are computed from class indices and probability rows, so the same report describes a
vibration SVM, a visual classifier or the fused agent. ROC curves are one-vs-rest per class, the
way Fig. 6-10 of the self-supervised paper sweep the "unclassified" threshold.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from sklearn.metrics import confusion_matrix, roc_auc_score, roc_curve

from classifiers.persistence import atomic_path

__all__ = ["classification_metrics", "roc_curves", "save_roc_png", "save_confusion_png", "save_figure_png"]


def _check(y_true_idx, proba, classes):
    y = np.asarray(y_true_idx)
    p = np.asarray(proba, dtype=float)
    k = len(classes)
    if p.ndim != 2 or p.shape[1] != k:
        raise ValueError(f"proba must be (n, {k}) for classes {list(classes)}; got shape {p.shape}")
    if y.shape != (p.shape[0],):
        raise ValueError(f"y_true must have one class index per row of proba ({p.shape[0]}); got shape {y.shape}")
    if y.size == 0:
        raise ValueError("nothing to evaluate: no labelled samples")
    if not np.issubdtype(y.dtype, np.integer) or y.min() < 0 or y.max() >= k:
        raise ValueError(f"y_true must hold class indices 0..{k - 1}")
    if not np.all(np.isfinite(p)):
        raise ValueError("proba holds NaN or infinite values")
    return y.astype(int), p


def classification_metrics(y_true_idx, proba, classes, predicted_idx=None) -> dict:
    """Accuracy, balanced accuracy, confusion matrix and per-class one-vs-rest ROC AUC.

    ``predicted_idx`` defaults to the argmax of ``proba``; pass it when a gate (for example a
    confidence threshold) decides otherwise, with -1 for "unknown" (counted as wrong and shown in
    the per-class ``unknown_per_class`` counts, beside ``confusion``). A class absent from ``y_true``
    has ``roc_auc`` None: an AUC needs positives and negatives.
    """
    classes = list(classes)
    y, p = _check(y_true_idx, proba, classes)
    pred = p.argmax(axis=1) if predicted_idx is None else np.asarray(predicted_idx, dtype=int)
    k = len(classes)
    known = pred >= 0
    conf = confusion_matrix(y, np.where(known, pred, k), labels=list(range(k + 1)))
    present = np.unique(y)
    auc = {}
    for i, name in enumerate(classes):
        positives = y == i
        if positives.all() or not positives.any():
            auc[name] = None
        else:
            auc[name] = float(roc_auc_score(positives, p[:, i]))
    aucs = [a for a in auc.values() if a is not None]
    return {
        "n": int(y.size),
        "classes": classes,
        "accuracy": float(np.mean(pred == y)),
        "balanced_accuracy": float(np.mean([conf[i, i] / conf[i].sum() for i in present])),
        "confusion": conf[:k, :k].tolist(),
        "unknown_per_class": conf[:k, k].tolist(),
        "coverage": float(known.mean()),
        "roc_auc": auc,
        "macro_roc_auc": float(np.mean(aucs)) if aucs else None,
    }


def roc_curves(y_true_idx, proba, classes) -> dict:
    """One-vs-rest ROC curve per class: {class: (fpr, tpr, thresholds)} (classes with both kinds)."""
    classes = list(classes)
    y, p = _check(y_true_idx, proba, classes)
    out = {}
    for i, name in enumerate(classes):
        positives = y == i
        if positives.all() or not positives.any():
            continue
        out[name] = roc_curve(positives, p[:, i])
    return out


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure_png(plt, fig, path, tight: bool = True) -> Path:
    """Write a matplotlib figure as PNG atomically and close it (no software stamp, so equal plots
    give equal files)."""
    if tight:
        fig.tight_layout()
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def save_roc_png(y_true_idx, proba, classes, path, title="ROC (one class vs the rest)", fpr_max=1.0) -> Path:
    """Plot per-class ROC curves (%FP horizontal, %TP vertical) to a PNG, atomically."""
    plt = _figure()
    curves = roc_curves(y_true_idx, proba, classes)
    fig, ax = plt.subplots(figsize=(5.5, 4.5), dpi=120)
    for name, (fpr, tpr, _) in curves.items():
        auc = np.trapezoid(tpr, fpr)
        ax.plot(100 * fpr, 100 * tpr, label=f"{name} (AUC {auc:.3f})")
    ax.plot([0, 100 * fpr_max], [0, 100 * fpr_max], color="0.7", lw=0.8, ls="--")
    ax.set_xlim(0, 100 * fpr_max)
    ax.set_ylim(0, 100)
    ax.set_xlabel("false positives (%)")
    ax.set_ylabel("true positives (%)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return save_figure_png(plt, fig, path)


def save_confusion_png(confusion, classes, path, title="Confusion (rows: true, columns: predicted)") -> Path:
    """Plot a confusion matrix with counts and row-normalised colours to a PNG, atomically."""
    plt = _figure()
    c = np.asarray(confusion, dtype=float)
    rows = c.sum(axis=1, keepdims=True)
    frac = np.divide(c, rows, out=np.zeros_like(c), where=rows > 0)
    k = len(classes)
    fig, ax = plt.subplots(figsize=(1.2 * k + 2.5, 1.0 * k + 2.0), dpi=120)
    ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    for i in range(k):
        for j in range(k):
            ax.text(j, i, f"{int(c[i, j])}\n{frac[i, j]:.0%}", ha="center", va="center",
                    color="white" if frac[i, j] > 0.6 else "black", fontsize=8)
    ax.set_xticks(range(k), classes, rotation=30, ha="right")
    ax.set_yticks(range(k), classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=10)
    return save_figure_png(plt, fig, path)
