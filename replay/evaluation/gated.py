"""Metrics of the vibration supervisor: its decisions, and what its confidence gate passes on.

The supervisor answers two questions per window: which terrain is most probable (the decision
``tortoise vibration predict`` writes in ``predicted``), and whether it is confident enough
(top probability >= threshold) for the label to train the visual classifiers (``gated``,
``unknown`` below it). A report gives both, never one for the other: the accuracy of the
decisions over all labelled windows; per-class recall; and for the gate its coverage, the
accuracy of the confident windows and the share of all windows that come out confident and
right (``gated.share_right``: the figure a reader of the gated column would count).
"""

from __future__ import annotations

import numpy as np

from classifiers.vibration import class_index
from replay.evaluation.metrics import classification_metrics

__all__ = ["SWEEP_THRESHOLDS", "gated_metrics", "per_class_recall"]

# the paper's sweep of the supervisor confidence (DESIGN: 0.75, 0.90, 0.95, 0.975, 0.995)
SWEEP_THRESHOLDS = (0.75, 0.9, 0.95, 0.975, 0.995)


def per_class_recall(confusion, classes) -> dict:
    """{class: share of its samples predicted as it} from a confusion matrix (rows true);
    None for a class with no samples."""
    conf = np.asarray(confusion, dtype=np.float64)
    out = {}
    for i, c in enumerate(classes):
        n = conf[i].sum()
        out[str(c)] = float(conf[i, i] / n) if n > 0 else None
    return out


def gated_metrics(model_classes, y, proba, threshold) -> dict:
    """Metrics of probabilities ``proba`` (n, k; columns ``model_classes``) against names ``y``.

    :func:`replay.evaluation.metrics.classification_metrics` of the argmax (accuracy, balanced
    accuracy, confusion, ROC AUC), ``recall`` per class, and ``gated`` at ``threshold``:
    ``coverage``, ``accuracy_of_confident``, ``share_right`` (confident and right, over all
    windows), ``confusion`` and ``unknown_per_class`` of the gated names, ``recall`` per class
    of the gated names (``unknown`` counts as missed) and their mean ``balanced_share_right``;
    ``threshold_sweep`` the coverage figures at SWEEP_THRESHOLDS. A name in ``y`` that is not
    a class raises :class:`classifiers.vibration.UnknownClassError`.
    """
    y_idx = class_index(model_classes, y)
    classes = [str(c) for c in model_classes]
    out = classification_metrics(y_idx, proba, classes)
    out["recall"] = per_class_recall(out["confusion"], classes)
    proba = np.asarray(proba)
    top, pred = proba.max(axis=1), proba.argmax(axis=1)
    right = pred == y_idx

    def confident_figures(t):
        confident = top >= t
        return {"coverage": float(confident.mean()),
                "accuracy_of_confident": float(right[confident].mean()) if confident.any() else None,
                "share_right": float((right & confident).mean())}

    gated = classification_metrics(y_idx, proba, classes, predicted_idx=np.where(top >= threshold, pred, -1))
    out["threshold"] = float(threshold)
    out["gated"] = dict(confident_figures(threshold), confusion=gated["confusion"],
                        unknown_per_class=gated["unknown_per_class"],
                        recall=per_class_recall(np.column_stack([gated["confusion"], gated["unknown_per_class"]]),
                                                classes),
                        balanced_share_right=gated["balanced_accuracy"])
    out["threshold_sweep"] = [dict(threshold=t, **confident_figures(t)) for t in SWEEP_THRESHOLDS]
    return out
