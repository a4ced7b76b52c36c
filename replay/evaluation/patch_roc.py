"""Per-patch ROC curves as the self-supervised paper draws them (Figs. 6-10).

A patch is classified as the argmax of its class probabilities when that probability reaches a
confidence threshold, and "unclassified" otherwise; a patch without any prediction (no visual
model yet, or no features) is unclassified at every threshold. For terrain ``c``:

- %TP(c) = patches of true class c classified as c / patches of true class c,
- %FP(c) = patches of another true class classified as c / patches of another true class,

and the curve is traced as the threshold falls from 1 to 0. Its end point (threshold 0: nothing
left unclassified) gives Table I's "% true positive" and the ratio %TP / (%TP + %FP).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RocCurve", "patch_roc", "roc_end_point", "check_patch_predictions"]


@dataclass(frozen=True)
class RocCurve:
    """One terrain's ROC: ``tp_pct`` and ``fp_pct`` (percent) at decreasing ``threshold``.

    The first point is (0, 0) at a threshold above every probability; the last is the end point
    at threshold 0. ``n_positive``/``n_negative`` are the patch counts behind the percentages.
    """

    terrain: str
    threshold: np.ndarray
    tp_pct: np.ndarray
    fp_pct: np.ndarray
    n_positive: int
    n_negative: int

    @property
    def end_tp_pct(self) -> float:
        return float(self.tp_pct[-1])

    @property
    def end_fp_pct(self) -> float:
        return float(self.fp_pct[-1])

    def to_dict(self) -> dict:
        return {"terrain": self.terrain, "n_positive": self.n_positive, "n_negative": self.n_negative,
                "threshold": self.threshold.tolist(), "tp_pct": self.tp_pct.tolist(),
                "fp_pct": self.fp_pct.tolist()}


def check_patch_predictions(truth, proba, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate and return (truth int64 (n,), proba float64 (n, K)); NaN rows mean "no prediction".

    ``truth`` holds class indices, -1 for a patch without a majority label (ignored).
    """
    y = np.asarray(truth)
    p = np.asarray(proba, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != n_classes:
        raise ValueError(f"proba must be (n, {n_classes}); got shape {p.shape}")
    if y.shape != (p.shape[0],):
        raise ValueError(f"truth must have one entry per row of proba ({p.shape[0]}); got shape {y.shape}")
    if y.size and not np.issubdtype(y.dtype, np.integer):
        raise ValueError(f"truth must hold integer class indices; got dtype {y.dtype}")
    y = y.astype(np.int64)
    if y.size and (y.min() < -1 or y.max() >= n_classes):
        raise ValueError(f"truth must hold class indices 0..{n_classes - 1} or -1; got {int(y.min())}..{int(y.max())}")
    rows_nan = np.isnan(p).any(axis=1)
    finite = p[~rows_nan]
    if finite.size and (not np.isfinite(finite).all() or finite.min() < 0 or finite.max() > 1 + 1e-9):
        raise ValueError("proba must hold probabilities in [0, 1] (or NaN rows for no prediction); "
                         f"got values {finite.min()}..{finite.max()}")
    return y, p


def patch_roc(truth, proba, terrain_names) -> dict[str, RocCurve]:
    """ROC curve per terrain present in ``truth`` (and with patches of other terrains)."""
    names = list(terrain_names)
    y, p = check_patch_predictions(truth, proba, len(names))
    keep = y >= 0
    y, p = y[keep], p[keep]
    predicted = np.isfinite(p).all(axis=1)
    pred = np.full(y.shape, -1, np.int64)
    conf = np.full(y.shape, -np.inf)
    if predicted.any():
        pred[predicted] = p[predicted].argmax(axis=1)
        conf[predicted] = p[predicted].max(axis=1)
    curves = {}
    for c, name in enumerate(names):
        pos = y == c
        n_pos, n_neg = int(pos.sum()), int((~pos).sum())
        if n_pos == 0:
            continue
        called = pred == c
        scores = conf[called]
        is_pos = pos[called]
        order = np.argsort(-scores, kind="stable")
        scores, is_pos = scores[order], is_pos[order]
        # one point per distinct threshold: the cumulative counts at the last patch of each value
        last = np.r_[np.flatnonzero(np.diff(scores) != 0), scores.size - 1] if scores.size else np.zeros(0, int)
        tp = np.cumsum(is_pos)[last] if scores.size else np.zeros(0)
        fp = np.cumsum(~is_pos)[last] if scores.size else np.zeros(0)
        thr = np.r_[np.inf, scores[last], 0.0]
        tp = np.r_[0, tp, tp[-1] if tp.size else 0]
        fp = np.r_[0, fp, fp[-1] if fp.size else 0]
        curves[name] = RocCurve(
            terrain=name, threshold=thr,
            tp_pct=100.0 * tp / n_pos,
            fp_pct=100.0 * fp / n_neg if n_neg else np.zeros(tp.shape),
            n_positive=n_pos, n_negative=n_neg,
        )
    return curves


def roc_end_point(curve: RocCurve) -> dict:
    """Table I's per-terrain figures at the curve's end: %TP, %FP and %TP / (%TP + %FP).

    The ratio is None when the terrain was never predicted (%TP + %FP = 0).
    """
    tp, fp = curve.end_tp_pct, curve.end_fp_pct
    return {"tp_pct": tp, "fp_pct": fp, "precision_ratio": (tp / (tp + fp)) if tp + fp > 0 else None,
            "n_positive": curve.n_positive, "n_negative": curve.n_negative}
