"""Run-grouped cross-validation of the vibration classifier that predicts new runs.

Why a protocol and not one K-fold run: windows of one run are alike (same day, same tyre
pressure, same speed), so a figure pooled over the windows of a few held-out runs moves by
several points with the split (which runs land together), and the runs differ more among
themselves than windows do. The protocol here

- holds out whole runs, dealt so that every fold holds runs of every class it can
  (:func:`replay.datasets.splits.stratified_run_folds`): each training side sees every class;
- keeps every choice inside the training side: the classifier's own run-grouped search of
  C and coef0 runs on the training runs of each fold (nested); settings compared with this
  protocol were fixed before the comparison (the candidate list in ``docs/vibration.md``);
- repeats the K-fold split with several seeds and reports the mean and the spread (sample
  standard deviation over repeats, and the per-fold range): a choice that wins by less than
  the spread is not a win, and the simpler setting is kept;
- scores what a user of ``tortoise vibration predict`` gets: the share of labelled windows
  whose most probable class is right (``accuracy``), its per-class recall and balanced
  accuracy, and separately the supervisor's gated figures (coverage at the threshold and the
  accuracy of the confident windows); plus a run bootstrap (runs resampled with replacement)
  of the pooled accuracy, the uncertainty of the figure for a new set of runs drawn like these.

Everything random takes a seed; the same table, parameters and seeds give the same figures.
"""

from __future__ import annotations

import numpy as np

from classifiers.vibration import VibrationClassifier
from replay.datasets.splits import stratified_run_folds
from replay.evaluation.gated import gated_metrics

__all__ = [
    "cross_validate",
    "repeated_cross_validate",
    "run_bootstrap_interval",
    "per_run_accuracy",
]


def cross_validate(clf: VibrationClassifier, table, n_folds: int, seed: int, progress=None,
                   folds=None) -> dict:
    """Held-out class probabilities of every window of ``table`` by run-grouped K-fold CV.

    A fresh classifier with ``clf``'s parameters is trained on the training runs of each fold,
    its own C/coef0 search inside them (nested). ``folds`` (a list of test index arrays)
    overrides the default class-stratified run folds. Returns ``classes``, ``proba``
    (n, k; in ``classes`` order, 0 for a class a fold did not train on), ``folds`` (per fold:
    test runs, windows, accuracy, chosen C and coef0) and ``fold_of_window``.
    """
    if folds is None:
        folds = stratified_run_folds(table.groups, table.y, n_folds, seed=seed)
    classes = np.array(sorted(set(table.y.tolist())))
    proba = np.zeros((table.y.size, classes.size))
    per_fold = []
    fold_of = np.empty(table.y.size, dtype=np.int64)
    for f, test in enumerate(folds):
        fold_of[test] = f
        train = np.setdiff1d(np.arange(table.y.size), test)
        model = VibrationClassifier(**clf.get_params()).fit(table.X[train], table.y[train], groups=table.groups[train])
        p = model.predict_proba(table.X[test])
        cols = np.searchsorted(classes, model.classes_)
        proba[np.ix_(test, cols)] = p
        pred = classes[proba[test].argmax(axis=1)]
        per_fold.append({
            "fold": f, "n_test": int(test.size), "test_runs": sorted(set(table.groups[test].tolist())),
            "accuracy": float((pred == table.y[test]).mean()), "C": model.C_, "coef0": model.coef0_,
            "classes_trained": model.classes_.tolist(),
        })
        if progress is not None:
            progress.update(1)
    return {"classes": classes, "proba": proba, "folds": per_fold, "fold_of_window": fold_of}


def per_run_accuracy(groups, y, predicted) -> dict:
    """{run: share of its labelled windows predicted right}."""
    groups, y, predicted = np.asarray(groups), np.asarray(y), np.asarray(predicted)
    return {str(g): float((predicted[groups == g] == y[groups == g]).mean()) for g in np.unique(groups)}


def run_bootstrap_interval(groups, right, n_boot: int = 2000, level: float = 0.9, seed: int = 0) -> tuple[float, float]:
    """Interval of the pooled share right when the runs are resampled with replacement.

    ``right`` is one bool per window. Each bootstrap sample draws as many runs as there are,
    with replacement, and pools their windows; the interval is the central ``level`` of the
    pooled shares: how much the figure moves with *which* runs are evaluated.
    """
    groups = np.asarray(groups)
    right = np.asarray(right, dtype=np.float64)
    uniq, inverse = np.unique(groups, return_inverse=True)
    n_right = np.bincount(inverse, weights=right, minlength=uniq.size)
    n_all = np.bincount(inverse, minlength=uniq.size).astype(np.float64)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, uniq.size, size=(n_boot, uniq.size))
    shares = n_right[picks].sum(axis=1) / n_all[picks].sum(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(shares, [a, 1.0 - a])
    return float(lo), float(hi)


def _spread(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max())}


def repeated_cross_validate(clf: VibrationClassifier, table, n_folds: int = 5, seeds=(0, 1, 2), progress=None) -> dict:
    """:func:`cross_validate` once per seed (other run folds each time), summarised.

    Returns ``repeats`` (per seed: the pooled metrics of :func:`gated_metrics` and the per-fold
    accuracies) and ``summary``: for accuracy, balanced accuracy, the gated coverage and
    share right, and each class's recall, the mean, sample std, min and max over the repeats;
    ``fold_accuracy`` (the same over every fold of every repeat); ``run_bootstrap_90``
    (the 90 % run-bootstrap interval of the first repeat's accuracy) and ``per_run_accuracy``
    (first repeat). The first repeat's :func:`cross_validate` result is kept in ``first``.
    """
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    repeats, fold_acc = [], []
    first = None
    for s in seeds:
        res = cross_validate(clf, table, n_folds, s, progress=progress)
        m = gated_metrics(res["classes"], table.y, res["proba"], clf.threshold)
        fold_acc += [f["accuracy"] for f in res["folds"]]
        repeats.append({"seed": s, "metrics": m, "fold_accuracy": [f["accuracy"] for f in res["folds"]],
                        "C": [f["C"] for f in res["folds"]], "coef0": [f["coef0"] for f in res["folds"]]})
        if first is None:
            first = res
    classes = [str(c) for c in repeats[0]["metrics"]["classes"]]
    first_pred = first["classes"][first["proba"].argmax(axis=1)]
    summary = {
        "accuracy": _spread([r["metrics"]["accuracy"] for r in repeats]),
        "balanced_accuracy": _spread([r["metrics"]["balanced_accuracy"] for r in repeats]),
        "gated_coverage": _spread([r["metrics"]["gated"]["coverage"] for r in repeats]),
        "gated_share_right": _spread([r["metrics"]["gated"]["share_right"] for r in repeats]),
        "recall": {c: _spread([r["metrics"]["recall"][c] for r in repeats]) for c in classes},
        "fold_accuracy": _spread(fold_acc),
        "run_bootstrap_90": run_bootstrap_interval(table.groups, first_pred == table.y),
        "per_run_accuracy": per_run_accuracy(table.groups, table.y, first_pred),
        "n_folds": int(n_folds),
        "seeds": list(seeds),
        "n_runs": int(np.unique(table.groups).size),
        "n_windows": int(table.y.size),
    }
    return {"repeats": repeats, "summary": summary, "first": first}
