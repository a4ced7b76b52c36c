"""``tortoise vibration``: train, evaluate, cross-validate and apply the vibration classifier.

DATA are traverse log folders (with ``manifest.json``; terrain from ``ground_truth.csv`` or
``--labels``) or folders of labelled recordings (``DATA/<class>/<run>.flac|.wav|.csv``); see
``docs/vibration.md``. Training settings come from a named preset (``--preset``; the plain
command picks the one for the data's sample rate), each option overriding it. This module only
parses, calls library functions and prints: the repeated run-grouped cross-validation is
:mod:`replay.evaluation.cross_validation`, the metrics :mod:`replay.evaluation.gated`, the data
and the predictions CSV :mod:`replay.datasets.vibration`, the presets :mod:`replay.datasets.presets`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from classifiers.vibration import UNKNOWN, VibrationClassifier
from replay.datasets.presets import VIBRATION_PRESETS, preset_help, vibration_preset
from replay.datasets.vibration import STRADDLE_POLICIES

NAME = "vibration"
HELP = "train, evaluate, cross-validate and apply the vibration terrain classifier"
DESCRIPTION = (
    "Welch log-PSD features of vibration windows and a LIBSVM 2nd-order polynomial SVM with "
    "probability estimates (Sec. II.B of the self-supervised paper). DATA are traverse logs or "
    "folders of labelled recordings (one sub-folder per class, one run per FLAC/WAV/CSV file)."
)

_P = " (default: the preset's)"


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers; got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one number; got {text!r}")
    return values


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1; got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1; got {text!r}")
    return value


def _add_data(p):
    p.add_argument("data", nargs="+", metavar="DATA", help="traverse log folder(s) or labelled recording folder(s)")
    p.add_argument("--labels", metavar="CSV", help="labels CSV t_start_s,t_end_s,terrain for a single DATA log (overrides its ground truth)")
    p.add_argument("--straddle", choices=STRADDLE_POLICIES, default="drop",
                   help="windows across a terrain transition: leave unlabelled (drop) or label by majority")


def _add_training(p):
    p.add_argument("--preset", default="auto", choices=("auto",) + tuple(VIBRATION_PRESETS), metavar="NAME",
                   help=preset_help(VIBRATION_PRESETS, "contact-mic-44k at >= 1 kHz, imu-100hz below"))
    p.add_argument("--channels", metavar="LIST", help="comma-separated channel names to use; None: all channels of the data")
    p.add_argument("--window-s", type=float, default=None, help="window length in seconds" + _P)
    p.add_argument("--hop-s", type=float, default=None, help="spacing of windows in seconds (preset None: the window length)" + _P)
    p.add_argument("--nperseg", type=int, default=None,
                   help="Welch segment length in samples; None: 2048 at 44.1 kHz, the same duration as a power of two (>= 32) elsewhere")
    p.add_argument("--noverlap", type=int, default=None, help="Welch segment overlap in samples; None: half a segment")
    p.add_argument("--kernel", choices=("poly", "rbf", "linear"), default=None,
                   help="SVM kernel (the paper: 2nd-order polynomial; rbf gives the usual baseline)" + _P)
    p.add_argument("--degree", type=int, default=None, help="degree of the polynomial kernel" + _P)
    p.add_argument("--band-hz", type=_floats, default=None, metavar="LO,HI",
                   help="frequency band kept, inclusive, capped at Nyquist; DC is always dropped" + _P)
    p.add_argument("--normalize", choices=("none", "mean"), default=None,
                   help="'mean': subtract each window's mean dB per channel (spectral shape only)" + _P)
    p.add_argument("--companions", choices=("ignore", "features"), default=None,
                   help="companion files of a recording folder (e.g. BorealTC pro_NN.csv): ignore, or append their per-window means as features" + _P)
    p.add_argument("--C-grid", type=_floats, default=None, metavar="LIST", help="candidate SVM C values" + _P)
    p.add_argument("--coef0-grid", type=_floats, default=None, metavar="LIST", help="candidate polynomial-kernel offsets" + _P)
    p.add_argument("--search-folds", type=int, default=None, help="folds of the run-grouped hyper-parameter search" + _P)
    p.add_argument("--search-max-windows", type=int, default=None,
                   help="training windows per search fold (class-stratified subsample; keeps the search cheap)" + _P)
    p.add_argument("--threshold", type=_probability, default=None,
                   help="supervisor confidence gate: below it a window's 'gated' label is 'unknown'" + _P)
    p.add_argument("--seed", type=int, default=0, help="seed for folds, subsamples and LIBSVM's probability cross-validation")


def add_arguments(parser):
    sub = parser.add_subparsers(dest="vibration_command", metavar="ACTION", required=True)
    fmt = {"formatter_class": argparse.ArgumentDefaultsHelpFormatter}

    p = sub.add_parser("train", **fmt, help="train a classifier on labelled DATA and save it",
                       description="Train on every labelled window of DATA with the settings of --preset (auto: by the "
                                   "data's sample rate); C and coef0 are chosen by run-grouped cross-validation.")
    _add_data(p)
    _add_training(p)
    p.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    p.add_argument("--json", action="store_true", help="print the training summary as one JSON object")

    p = sub.add_parser("evaluate", **fmt, help="score a saved model on labelled DATA",
                       description="Accuracy, balanced accuracy, per-class recall, confusion matrix, per-class ROC AUC "
                                   "and the gate's coverage of a saved model.")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'train'")
    _add_data(p)
    p.add_argument("--threshold", type=_probability, default=None, help="confidence gate; None: the model's")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", help="write roc.png and confusion.png into DIR")

    p = sub.add_parser("cv", **fmt, help="repeated cross-validation on labelled DATA with whole runs held out",
                       description="K-fold cross-validation by run (file or log), runs dealt class by class so every "
                                   "fold holds every class it can, repeated with --repeats seeds; the hyper-parameter "
                                   "search runs inside each training fold (nested). Reports the mean and spread.")
    _add_data(p)
    _add_training(p)
    p.add_argument("--folds", type=int, default=5, help="number of folds (whole runs per fold)")
    p.add_argument("--repeats", type=int, default=3, help="repetitions with other fold assignments (seeds seed, seed+1, ...)")
    p.add_argument("--predictions", metavar="FILE.csv",
                   help="also write the held-out prediction of every window of the first repeat (predict's columns plus 'fold')")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", help="write roc.png and confusion.png (first repeat) into DIR")

    p = sub.add_parser("predict", **fmt, help="classify every window of DATA and write a CSV",
                       description="One row per window: source, t_start_s, t_end_s, true (when labelled), predicted "
                                   "(the most probable class), confidence, gated (predicted, or 'unknown' below the "
                                   "threshold: the supervisor's label), p_<class>.")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file written by 'train'")
    _add_data(p)
    p.add_argument("--threshold", type=_probability, default=None, help="confidence gate of the 'gated' column; None: the model's")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write (atomically)")


# ---------------------------------------------------------------------------------------------

_OPTION_KEYS = ("window_s", "hop_s", "nperseg", "noverlap", "kernel", "degree", "band_hz", "normalize", "companions",
                "C_grid", "coef0_grid", "search_folds", "search_max_windows", "threshold")


def _sources(args):
    from replay.datasets.vibration import sources_from_paths

    return sources_from_paths(args.data, args.labels)


def _classifier_from_args(args, sources) -> tuple[str, VibrationClassifier]:
    from replay.datasets.vibration import classifier_for_sources

    name, options = vibration_preset(args.preset, sources[0].fs_hz)
    for key in _OPTION_KEYS:
        value = getattr(args, key)
        if value is not None:
            options[key] = value
    options["channels"] = args.channels
    return name, classifier_for_sources(sources, options, seed=args.seed)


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


def _plots(dirpath, classes, y, proba, metrics, title):
    from classifiers.vibration import class_index
    from replay.evaluation.metrics import save_confusion_png, save_roc_png

    d = Path(dirpath)
    d.mkdir(parents=True, exist_ok=True)
    save_roc_png(class_index(classes, y), proba, metrics["classes"], d / "roc.png", title=f"{title}: ROC (one class vs the rest)")
    save_confusion_png(metrics["confusion"], metrics["classes"], d / "confusion.png", title=f"{title}: confusion")
    return [str(d / "roc.png"), str(d / "confusion.png")]


def _print_metrics(m, out=None):
    out = sys.stdout if out is None else out
    print(f"windows: {m['n']}   accuracy: {m['accuracy']:.4f}   balanced accuracy: {m['balanced_accuracy']:.4f}", file=out)
    rec = ", ".join(f"{c} {r:.3f}" if r is not None else f"{c} n/a" for c, r in m["recall"].items())
    print(f"recall per class: {rec}", file=out)
    aucs = ", ".join(f"{c} {a:.3f}" if a is not None else f"{c} n/a" for c, a in m["roc_auc"].items())
    print(f"ROC AUC (one vs rest): {aucs}", file=out)
    g = m["gated"]
    acc = "n/a" if g["accuracy_of_confident"] is None else f"{g['accuracy_of_confident']:.4f}"
    print(f"gate {m['threshold']:g}: {g['coverage']:.1%} of windows confident, accuracy of those {acc}; "
          f"confident and right {g['share_right']:.4f} of all", file=out)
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


def _train(args) -> int:
    from replay.datasets.vibration import training_summary

    sources = _sources(args)
    preset, clf = _classifier_from_args(args, sources)
    table = _labelled(_table(clf, sources, args, bool(clf.extra_features)), "train")
    _print_notes(table.notes)
    print(f"preset {preset}: training on {table.y.size} windows from {np.unique(table.groups).size} runs ...", file=sys.stderr)
    clf.fit(table.X, table.y, groups=table.groups)
    clf.save(args.out)
    summary = training_summary(clf)
    summary["model"] = str(args.out)
    summary["preset"] = preset
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(f"saved {args.out} (preset {preset}): classes {', '.join(summary['classes'])}; {summary['n_features']} features; "
              f"C={clf.C_:g}, coef0={clf.coef0_:g}; {summary['n_support_vectors']} support vectors")
        for r in clf.cv_results_:
            print(f"  search C={r['C']:<8g} coef0={r['coef0']:<8g} run-grouped accuracy {r['accuracy']:.4f}")
    return 0


def _evaluate(args) -> int:
    from replay.evaluation.gated import gated_metrics

    clf = VibrationClassifier.load(args.model)
    sources = _sources(args)
    table = _labelled(_table(clf, sources, args, bool(clf.extra_features)), "evaluate")
    _print_notes(table.notes)
    proba = clf.predict_proba(table.X)
    threshold = clf.threshold if args.threshold is None else args.threshold
    metrics = gated_metrics(clf.classes_, table.y, proba, threshold)
    metrics["model"] = str(args.model)
    if args.plots:
        metrics["plots"] = _plots(args.plots, clf.classes_, table.y, proba, metrics, "vibration evaluate")
    if args.json:
        print(json.dumps(metrics, sort_keys=True))
    else:
        _print_metrics(metrics)
    return 0


def _cv(args) -> int:
    from replay.datasets.vibration import write_predictions_csv
    from replay.evaluation.cross_validation import repeated_cross_validate

    if args.folds < 2:
        raise ValueError(f"--folds must be >= 2; got {args.folds}")
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1; got {args.repeats}")
    sources = _sources(args)
    preset, clf = _classifier_from_args(args, sources)
    table = _labelled(_table(clf, sources, args, bool(clf.extra_features)), "cv")
    _print_notes(table.notes)
    n_runs = np.unique(table.groups).size
    if n_runs < args.folds:
        raise ValueError(f"--folds {args.folds} needs at least {args.folds} runs; DATA have {n_runs}")
    seeds = tuple(range(args.seed, args.seed + args.repeats))
    with tqdm(total=args.folds * args.repeats, desc="cv folds", disable=None, file=sys.stderr) as bar:
        res = repeated_cross_validate(clf, table, args.folds, seeds, progress=bar)
    first = res["first"]
    metrics = dict(res["repeats"][0]["metrics"])  # pooled held-out windows of the first repeat
    metrics["folds"] = first["folds"]
    metrics["repeats"] = [{k: v for k, v in r.items() if k != "metrics"} | {
        "accuracy": r["metrics"]["accuracy"], "balanced_accuracy": r["metrics"]["balanced_accuracy"],
        "recall": r["metrics"]["recall"], "gated_coverage": r["metrics"]["gated"]["coverage"]} for r in res["repeats"]]
    metrics["summary"] = res["summary"]
    metrics["n_runs"] = int(n_runs)
    metrics["preset"] = preset
    metrics["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in clf.get_params().items()}
    metrics["n_features"] = int(table.X.shape[1])
    if args.plots:
        metrics["plots"] = _plots(args.plots, first["classes"], table.y, first["proba"], metrics,
                                  f"vibration {args.folds}-fold run-grouped CV")
    if args.predictions:
        write_predictions_csv(args.predictions, table, first["classes"], first["proba"], clf.threshold,
                              fold=first["fold_of_window"])
        metrics["predictions"] = str(args.predictions)
    if args.json:
        print(json.dumps(metrics, sort_keys=True))
        return 0
    s = res["summary"]
    print(f"{args.folds}-fold cross-validation, whole runs held out, {args.repeats} repeat(s) "
          f"({n_runs} runs, {table.X.shape[1]} features, preset {preset})")
    for f in first["folds"]:
        print(f"  fold {f['fold']}: {f['n_test']} windows, accuracy {f['accuracy']:.4f} (C={f['C']:g}, coef0={f['coef0']:g})")
    _print_metrics(metrics)
    a, b = s["accuracy"], s["balanced_accuracy"]
    lo, hi = s["run_bootstrap_90"]
    print(f"over {args.repeats} repeat(s): accuracy {a['mean']:.4f} (std {a['std']:.4f}, {a['min']:.4f}-{a['max']:.4f}), "
          f"balanced {b['mean']:.4f} (std {b['std']:.4f}); per fold {s['fold_accuracy']['min']:.4f}-"
          f"{s['fold_accuracy']['max']:.4f}; runs resampled (90 %): {lo:.4f}-{hi:.4f}")
    return 0


def _predict(args) -> int:
    from replay.datasets.vibration import write_predictions_csv

    clf = VibrationClassifier.load(args.model)
    sources = _sources(args)
    table = _table(clf, sources, args, bool(clf.extra_features))
    _print_notes(table.notes)
    proba = clf.predict_proba(table.X)
    threshold = clf.threshold if args.threshold is None else args.threshold
    gated = write_predictions_csv(args.out, table, clf.classes_, proba, threshold)
    n_unknown = int((gated == UNKNOWN).sum())
    print(f"wrote {args.out}: {proba.shape[0]} windows, each with its most probable class; "
          f"{n_unknown} below the gate {threshold:g} ('unknown' in column gated)")
    return 0


def run(args) -> int:
    return {"train": _train, "evaluate": _evaluate, "cv": _cv, "predict": _predict}[args.vibration_command](args)
