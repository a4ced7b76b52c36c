"""``tortoise vibration``: train, evaluate, cross-validate and apply the vibration classifier.

DATA are traverse log folders (with ``manifest.json``; terrain from ``ground_truth.csv`` or
``--labels``) or folders of labelled recordings (``DATA/<class>/<run>.flac|.wav|.csv``); see
``docs/vibration.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from classifiers.persistence import atomic_path
from classifiers.vibration import UNKNOWN, VibrationClassifier, class_index, gate, grouped_folds
from classifiers.vibration_features import PAPER_BAND_HZ
from replay.datasets.vibration import STRADDLE_POLICIES

NAME = "vibration"
HELP = "train, evaluate, cross-validate and apply the vibration terrain classifier"
DESCRIPTION = (
    "Welch log-PSD features of vibration windows and a LIBSVM 2nd-order polynomial SVM with "
    "probability estimates (Sec. II.B of the self-supervised paper). DATA are traverse logs or "
    "folders of labelled recordings (one sub-folder per class, one run per FLAC/WAV/CSV file)."
)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers; got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one number; got {text!r}")
    return values


def _add_data(p):
    p.add_argument("data", nargs="+", metavar="DATA", help="traverse log folder(s) or labelled recording folder(s)")
    p.add_argument("--labels", metavar="CSV", help="labels CSV t_start_s,t_end_s,terrain for a single DATA log (overrides its ground truth)")
    p.add_argument("--straddle", choices=STRADDLE_POLICIES, default="drop",
                   help="windows across a terrain transition: leave unlabelled (drop) or label by majority")


def _add_training(p):
    p.add_argument("--channels", metavar="LIST", help="comma-separated channel names to use; None: all channels of the data")
    p.add_argument("--window-s", type=float, default=None,
                   help=f"window length in seconds; None: {AUDIO_WINDOW_S:g} s (the paper) at >= {AUDIO_MIN_FS_HZ:g} Hz, "
                   f"{IMU_WINDOW_S:g} s below (IMU rates; measured on BorealTC, docs/vibration.md)")
    p.add_argument("--hop-s", type=float, default=None,
                   help=f"spacing of windows in seconds; None: the window length at >= {AUDIO_MIN_FS_HZ:g} Hz, "
                   f"{IMU_HOP_S:g} s (or the window, if shorter) below")
    p.add_argument("--nperseg", type=int, default=None,
                   help="Welch segment length in samples; None: 2048 at 44.1 kHz, the same duration as a power of two (>= 32) elsewhere")
    p.add_argument("--noverlap", type=int, default=None, help="Welch segment overlap in samples; None: half a segment")
    p.add_argument("--kernel", choices=("poly", "rbf", "linear"), default="poly",
                   help="SVM kernel (the paper: 2nd-order polynomial; rbf gives the usual baseline)")
    p.add_argument("--degree", type=int, default=2, help="degree of the polynomial kernel")
    p.add_argument("--band-hz", type=_floats, default=f"{PAPER_BAND_HZ[0]:g},{PAPER_BAND_HZ[1]:g}", metavar="LO,HI",
                   help="frequency band kept, inclusive, capped at Nyquist; DC is always dropped")
    p.add_argument("--normalize", choices=("none", "mean"), default="none",
                   help="'mean': subtract each window's mean dB per channel (spectral shape only)")
    p.add_argument("--companions", choices=("ignore", "features"), default="ignore",
                   help="companion files of a recording folder (e.g. BorealTC pro_NN.csv): ignore, or append their per-window means as features")
    p.add_argument("--C-grid", type=_floats, default="0.1,1,10", metavar="LIST", help="candidate SVM C values")
    p.add_argument("--coef0-grid", type=_floats, default="0.1,1,10", metavar="LIST", help="candidate polynomial-kernel offsets")
    p.add_argument("--search-folds", type=int, default=3, help="folds of the run-grouped hyper-parameter search")
    p.add_argument("--search-max-windows", type=int, default=3000,
                   help="training windows per search fold (class-stratified subsample; keeps the search cheap)")
    p.add_argument("--threshold", type=_probability, default=0.95, help="confidence below which a window is 'unknown'")
    p.add_argument("--seed", type=int, default=0, help="seed for folds, subsamples and LIBSVM's probability cross-validation")


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1; got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1; got {text!r}")
    return value


def add_arguments(parser):
    sub = parser.add_subparsers(dest="vibration_command", metavar="ACTION", required=True)
    fmt = {"formatter_class": argparse.ArgumentDefaultsHelpFormatter}

    p = sub.add_parser("train", **fmt, help="train a classifier on labelled DATA and save it",
                       description="Train on every labelled window of DATA; C and coef0 are chosen by run-grouped cross-validation.")
    _add_data(p)
    _add_training(p)
    p.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    p.add_argument("--json", action="store_true", help="print the training summary as one JSON object")

    p = sub.add_parser("evaluate", **fmt, help="score a saved model on labelled DATA",
                       description="Accuracy, balanced accuracy, confusion matrix and per-class ROC AUC of a saved model.")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'train'")
    _add_data(p)
    p.add_argument("--threshold", type=_probability, default=None, help="confidence gate; None: the model's")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", help="write roc.png and confusion.png into DIR")

    p = sub.add_parser("cv", **fmt, help="cross-validate on labelled DATA with whole runs held out",
                       description="K-fold cross-validation grouped by run (file or log); the hyper-parameter search runs inside each training fold (nested).")
    _add_data(p)
    _add_training(p)
    p.add_argument("--folds", type=int, default=5, help="number of folds (whole runs per fold)")
    p.add_argument("--predictions", metavar="FILE.csv",
                   help="also write the held-out prediction of every window (predict's columns plus 'fold')")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", help="write roc.png and confusion.png into DIR")

    p = sub.add_parser("predict", **fmt, help="classify every window of DATA and write a CSV",
                       description="One row per window: source, t_start_s, t_end_s, true (when labelled), predicted ('unknown' below the threshold), confidence, p_<class>.")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'train'")
    _add_data(p)
    p.add_argument("--threshold", type=_probability, default=None, help="confidence gate; None: the model's")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write (atomically)")


# ---------------------------------------------------------------------------------------------


SWEEP_THRESHOLDS = (0.75, 0.9, 0.95, 0.975, 0.995)
AUDIO_MIN_FS_HZ = 1000.0
AUDIO_WINDOW_S = 1.0
IMU_WINDOW_S = 5.0
IMU_HOP_S = 1.0


def default_window(fs_hz, window_s=None, hop_s=None) -> tuple[float, float | None]:
    """Window and hop (s): the paper's 1 s non-overlapping windows for audio rates; for IMU rates
    (< 1 kHz) 5 s windows every 1 s, which the run-grouped CV on BorealTC favours (a 1 s window
    holds only 100 samples at 100 Hz)."""
    if window_s is None:
        window_s = AUDIO_WINDOW_S if fs_hz >= AUDIO_MIN_FS_HZ else IMU_WINDOW_S
    if hop_s is None and fs_hz < AUDIO_MIN_FS_HZ:
        hop_s = min(IMU_HOP_S, window_s)
    return window_s, hop_s


def _sources(args):
    from replay.datasets.vibration import sources_from_paths

    return sources_from_paths(args.data, args.labels)


def _classifier_from_args(args, sources) -> VibrationClassifier:
    from replay.datasets.vibration import companion_names

    first = sources[0]
    channels = tuple(first.channels) if not args.channels else tuple(c.strip() for c in args.channels.split(",") if c.strip())
    if len(args.band_hz) != 2:
        raise ValueError(f"--band-hz needs two numbers LO,HI; got {args.band_hz}")
    extra = tuple(companion_names(sources)) if args.companions == "features" else ()
    if args.companions == "features" and not extra:
        raise ValueError("--companions features: the DATA have no companion files")
    window_s, hop_s = default_window(first.fs_hz, args.window_s, args.hop_s)
    return VibrationClassifier(
        fs_hz=first.fs_hz, channels=channels, window_s=window_s, hop_s=hop_s, kernel=args.kernel, degree=args.degree,
        nperseg=args.nperseg, noverlap=args.noverlap, band_hz=tuple(args.band_hz), normalize=args.normalize,
        extra_features=extra, C_grid=args.C_grid, coef0_grid=args.coef0_grid, cv_folds=args.search_folds,
        cv_max_windows=args.search_max_windows, threshold=args.threshold, random_state=args.seed,
    )


def _table(clf, sources, args, use_companions):
    from replay.datasets.vibration import window_table

    with tqdm(total=len(sources), desc="features", unit=" sources", disable=None, file=sys.stderr) as bar:
        table = window_table(clf, sources, straddle=args.straddle, use_companions=use_companions, progress=bar)
    return table


def _labelled(table, what):
    mask = table.labelled
    if not mask.any():
        raise ValueError(f"{what}: DATA hold no labelled window (no ground truth, labels CSV or class folders)")
    return table.subset(mask)


def _metrics(model_classes, y, proba, threshold):
    from replay.evaluation.metrics import classification_metrics

    y_idx = class_index(model_classes, y)
    classes = [str(c) for c in model_classes]
    out = classification_metrics(y_idx, proba, classes)
    top, pred = proba.max(axis=1), proba.argmax(axis=1)
    right = pred == y_idx

    def confident_figures(t):
        confident = top >= t
        return {"coverage": float(confident.mean()),
                "accuracy_of_confident": float(right[confident].mean()) if confident.any() else None}

    gated = classification_metrics(y_idx, proba, classes,
                                   predicted_idx=np.where(top >= threshold, pred, -1))
    out["threshold"] = float(threshold)
    out["gated"] = dict(confident_figures(threshold), confusion=gated["confusion"],
                        unknown_per_class=gated["unknown_per_class"])
    # the paper's sweep of the supervisor confidence (DESIGN: 0.75, 0.90, 0.95, 0.975, 0.995)
    out["threshold_sweep"] = [dict(threshold=t, **confident_figures(t)) for t in SWEEP_THRESHOLDS]
    return out, y_idx


def _plots(dirpath, y_idx, proba, metrics, title):
    from replay.evaluation.metrics import save_confusion_png, save_roc_png

    d = Path(dirpath)
    d.mkdir(parents=True, exist_ok=True)
    save_roc_png(y_idx, proba, metrics["classes"], d / "roc.png", title=f"{title}: ROC (one class vs the rest)")
    save_confusion_png(metrics["confusion"], metrics["classes"], d / "confusion.png", title=f"{title}: confusion")
    return [str(d / "roc.png"), str(d / "confusion.png")]


def _print_metrics(m, out=None):
    out = sys.stdout if out is None else out
    print(f"windows: {m['n']}   accuracy: {m['accuracy']:.4f}   balanced accuracy: {m['balanced_accuracy']:.4f}", file=out)
    aucs = ", ".join(f"{c} {a:.3f}" if a is not None else f"{c} n/a" for c, a in m["roc_auc"].items())
    print(f"ROC AUC (one vs rest): {aucs}", file=out)
    g = m["gated"]
    acc = "n/a" if g["accuracy_of_confident"] is None else f"{g['accuracy_of_confident']:.4f}"
    print(f"threshold {m['threshold']:g}: {g['coverage']:.1%} of windows confident, accuracy of those {acc}", file=out)
    sweep = "; ".join(
        f"{r['threshold']:g}: {r['coverage']:.1%} at {r['accuracy_of_confident']:.3f}" if r["accuracy_of_confident"] is not None
        else f"{r['threshold']:g}: none" for r in m["threshold_sweep"])
    print(f"confidence sweep (coverage at accuracy): {sweep}", file=out)
    width = max(len(c) for c in m["classes"])
    print("confusion (rows true, columns predicted):", file=out)
    print(" " * (width + 2) + " ".join(f"{c[:8]:>8s}" for c in m["classes"]), file=out)
    for c, row in zip(m["classes"], m["confusion"]):
        print(f"{c:>{width}s}  " + " ".join(f"{v:8d}" for v in row), file=out)


def _print_notes(notes):
    for note in dict.fromkeys(notes):
        print(f"note: {note}", file=sys.stderr)


def _summary(clf) -> dict:
    return {
        "classes": [str(c) for c in clf.classes_],
        "windows_per_class": clf.n_windows_per_class_,
        "fs_hz": clf.fs_hz,
        "channels": list(clf.channels),
        "window_s": clf.window_s,
        "hop_s": clf.hop_len / clf.fs_hz,
        "kernel": clf.kernel,
        "nperseg": clf._nperseg(),
        "n_frequencies": int(clf.frequencies_hz().size),
        "band_hz": [float(clf.frequencies_hz()[0]), float(clf.frequencies_hz()[-1])],
        "extra_features": list(clf.extra_features),
        "n_features": int(clf.n_features_in_),
        "C": clf.C_,
        "coef0": clf.coef0_,
        "search": clf.cv_results_,
        "n_support_vectors": int(clf.svm_.support_vectors_.shape[0]),
        "threshold": clf.threshold,
    }


def _train(args) -> int:
    sources = _sources(args)
    clf = _classifier_from_args(args, sources)
    table = _labelled(_table(clf, sources, args, args.companions == "features"), "train")
    _print_notes(table.notes)
    print(f"training on {table.y.size} windows from {np.unique(table.groups).size} runs ...", file=sys.stderr)
    clf.fit(table.X, table.y, groups=table.groups)
    clf.save(args.out)
    summary = _summary(clf)
    summary["model"] = str(args.out)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"saved {args.out}: classes {', '.join(summary['classes'])}; {summary['n_features']} features; "
              f"C={clf.C_:g}, coef0={clf.coef0_:g}; {summary['n_support_vectors']} support vectors")
        for r in clf.cv_results_:
            print(f"  search C={r['C']:<8g} coef0={r['coef0']:<8g} run-grouped accuracy {r['accuracy']:.4f}")
    return 0


def _load_model(path) -> VibrationClassifier:
    return VibrationClassifier.load(path)


def _evaluate(args) -> int:
    clf = _load_model(args.model)
    sources = _sources(args)
    table = _labelled(_table(clf, sources, args, bool(clf.extra_features)), "evaluate")
    _print_notes(table.notes)
    proba = clf.predict_proba(table.X)
    threshold = clf.threshold if args.threshold is None else args.threshold
    metrics, y_idx = _metrics(clf.classes_, table.y, proba, threshold)
    metrics["model"] = str(args.model)
    if args.plots:
        metrics["plots"] = _plots(args.plots, y_idx, proba, metrics, "vibration evaluate")
    if args.json:
        print(json.dumps(metrics, sort_keys=True))
    else:
        _print_metrics(metrics)
    return 0


def cross_validate(clf: VibrationClassifier, table, n_folds: int, seed: int, progress=None) -> dict:
    """Run-grouped K-fold CV; the classifier's own search runs inside each training fold."""
    folds = grouped_folds(table.groups, n_folds, seed=seed)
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


def _cv(args) -> int:
    if args.folds < 2:
        raise ValueError(f"--folds must be >= 2; got {args.folds}")
    sources = _sources(args)
    clf = _classifier_from_args(args, sources)
    table = _labelled(_table(clf, sources, args, args.companions == "features"), "cv")
    _print_notes(table.notes)
    n_runs = np.unique(table.groups).size
    if n_runs < args.folds:
        raise ValueError(f"--folds {args.folds} needs at least {args.folds} runs; DATA have {n_runs}")
    with tqdm(total=args.folds, desc="folds", disable=None, file=sys.stderr) as bar:
        res = cross_validate(clf, table, args.folds, args.seed, progress=bar)
    # metrics with the pooled held-out probabilities
    metrics, y_idx = _metrics(res["classes"], table.y, res["proba"], clf.threshold)
    metrics["folds"] = res["folds"]
    metrics["n_runs"] = int(n_runs)
    metrics["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in clf.get_params().items()}
    metrics["n_features"] = int(table.X.shape[1])
    if args.plots:
        metrics["plots"] = _plots(args.plots, y_idx, res["proba"], metrics, f"vibration {args.folds}-fold run-grouped CV")
    if args.predictions:
        write_predictions_csv(args.predictions, table, res["classes"], res["proba"], clf.threshold, fold=res["fold_of_window"])
        metrics["predictions"] = str(args.predictions)
    if args.json:
        print(json.dumps(metrics, sort_keys=True))
    else:
        print(f"{args.folds}-fold cross-validation, whole runs held out ({n_runs} runs, {table.X.shape[1]} features)")
        for f in res["folds"]:
            print(f"  fold {f['fold']}: {f['n_test']} windows, accuracy {f['accuracy']:.4f} (C={f['C']:g}, coef0={f['coef0']:g})")
        _print_metrics(metrics)
    return 0


def write_predictions_csv(path, table, classes, proba, threshold, fold=None) -> np.ndarray:
    """One row per window (see ``predict``); ``fold`` adds a column. Returns the gated names."""
    classes = [str(c) for c in classes]
    conf = proba.max(axis=1)
    predicted = gate(classes, proba, threshold)
    has_truth = bool(table.labelled.any())
    header = ["source", "t_start_s", "t_end_s"] + (["fold"] if fold is not None else [])
    header += (["true"] if has_truth else []) + ["predicted", "confidence"] + [f"p_{c}" for c in classes]
    with atomic_path(path, suffix=".csv") as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for i in range(proba.shape[0]):
                row = [table.source[i], f"{table.t_start_s[i]:.6f}", f"{table.t_end_s[i]:.6f}"]
                if fold is not None:
                    row.append(int(fold[i]))
                if has_truth:
                    row.append(table.y[i])
                row += [predicted[i], f"{conf[i]:.9g}"] + [f"{v:.9g}" for v in proba[i]]
                w.writerow(row)
    return predicted


def _predict(args) -> int:
    clf = _load_model(args.model)
    sources = _sources(args)
    table = _table(clf, sources, args, bool(clf.extra_features))
    _print_notes(table.notes)
    proba = clf.predict_proba(table.X)
    threshold = clf.threshold if args.threshold is None else args.threshold
    predicted = write_predictions_csv(args.out, table, clf.classes_, proba, threshold)
    n_unknown = int((predicted == UNKNOWN).sum())
    print(f"wrote {args.out}: {proba.shape[0]} windows, {n_unknown} below threshold {threshold:g} ('unknown')")
    return 0


def run(args) -> int:
    return {"train": _train, "evaluate": _evaluate, "cv": _cv, "predict": _predict}[args.vibration_command](args)
