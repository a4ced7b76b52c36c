"""Labelled vibration windows from traverse logs and recording folders.

A DATA path is either a traverse log (a folder with ``manifest.json``, read with
:class:`replay.log.reader.TraverseLog`) or a folder of labelled recordings
(:mod:`replay.datasets.recordings`). Both become :class:`Source` objects — one continuous, uniformly
sampled signal with its label intervals — and :func:`window_table` turns sources into the
feature rows of a :class:`classifiers.vibration.VibrationClassifier`, with one label, run id,
source name and time span per window.

Labels of a log: the terrain under the vibration wheel from ``ground_truth.csv`` (column
``terrain``, a class index into the manifest's ``terrain_names``; ground-truth row i covers
``[t_i, t_{i+1})``), or a labels CSV with header ``t_start_s,t_end_s,terrain`` (terrain a class
name or index) which takes precedence. A recording's label is its class folder for all of it.

Windows straddling a terrain transition: by default (``straddle="drop"``) a window gets a label
only if a single class covers all of it; others stay unlabelled (excluded from training and
metrics, still predicted). ``straddle="majority"`` labels a window with the class covering more
than half of it. Windows with no label coverage are unlabelled.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from replay.datasets.recordings import load_recording_folder

__all__ = [
    "Source",
    "WindowTable",
    "sources_from_path",
    "sources_from_paths",
    "sources_from_log",
    "read_labels_csv",
    "window_labels",
    "window_table",
    "companion_window_means",
    "companion_names",
    "classifier_for_sources",
    "write_predictions_csv",
    "training_summary",
]

STRADDLE_POLICIES = ("drop", "majority")


@dataclass
class Source:
    """One continuous signal to cut into windows."""

    name: str  # what the user knows it by (file or log path)
    run: str  # group id for run-grouped cross-validation
    fs_hz: float
    channels: tuple[str, ...]
    n_samples: int
    read: Callable[[int, int], np.ndarray]  # (i0, i1) -> samples (i1 - i0, ch)
    t0_s: float = 0.0
    intervals: list = field(default_factory=list)  # [(t_start_s, t_end_s, class name)], may be empty
    companions: dict = field(default_factory=dict)  # prefix -> (t_s, values, names)
    notes: list = field(default_factory=list)


@dataclass
class WindowTable:
    X: np.ndarray  # (n, d) features
    y: np.ndarray  # (n,) class names, "" when unlabelled
    groups: np.ndarray  # (n,) run ids
    source: np.ndarray  # (n,) source names
    t_start_s: np.ndarray
    t_end_s: np.ndarray
    notes: list = field(default_factory=list)

    @property
    def labelled(self) -> np.ndarray:
        return self.y != ""

    def subset(self, mask) -> "WindowTable":
        return WindowTable(self.X[mask], self.y[mask], self.groups[mask], self.source[mask],
                           self.t_start_s[mask], self.t_end_s[mask], list(self.notes))


def read_labels_csv(path, terrain_names=None) -> list[tuple[float, float, str]]:
    """Intervals from a CSV ``t_start_s,t_end_s,terrain`` (terrain: name, or index into names;
    with ``terrain_names``, only those names)."""
    path = Path(path)
    try:
        return _read_labels_csv(path, terrain_names)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: byte {exc.start} is not UTF-8 text") from None
    except csv.Error as exc:
        raise ValueError(f"{path}: not valid CSV ({exc})") from None


def _read_labels_csv(path: Path, terrain_names) -> list[tuple[float, float, str]]:
    out = []
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or [h.strip() for h in header] != ["t_start_s", "t_end_s", "terrain"]:
            raise ValueError(f"{path}: line 1: header must be 't_start_s,t_end_s,terrain'; got {header!r}")
        for line, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != 3:
                raise ValueError(f"{path}: line {line}: expected 3 fields t_start_s,t_end_s,terrain; got {len(row)}")
            try:
                a, b = float(row[0]), float(row[1])
            except ValueError:
                raise ValueError(f"{path}: line {line}: t_start_s and t_end_s must be numbers; got {row[:2]!r}") from None
            if not (np.isfinite(a) and np.isfinite(b) and b > a):
                raise ValueError(f"{path}: line {line}: need finite t_start_s < t_end_s; got {a}, {b}")
            name = row[2].strip()
            if terrain_names is not None and name.isdigit():
                i = int(name)
                if i >= len(terrain_names):
                    raise ValueError(f"{path}: line {line}: terrain index {i} out of range for {terrain_names}")
                name = terrain_names[i]
            if not name:
                raise ValueError(f"{path}: line {line}: empty terrain")
            if terrain_names is not None and name not in terrain_names:  # would silently make a new class
                raise ValueError(f"{path}: line {line}: terrain {name!r} is not one of the data's terrain names "
                                 f"{list(terrain_names)}")
            out.append((a, b, name, line))
    out.sort()
    for (a0, b0, n0, l0), (a1, b1, n1, l1) in zip(out, out[1:]):
        if a1 < b0 and n0 != n1:
            raise ValueError(f"{path}: lines {l0} and {l1}: intervals overlap with different terrains ({n0}, {n1})")
    return [(a, b, name) for a, b, name, _ in out]


def _merge_intervals(t_s, labels) -> list[tuple[float, float, str]]:
    """Sample-wise labels (row i covers [t_i, t_{i+1})) as merged constant intervals."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size == 0:
        return []
    step = float(np.median(np.diff(t_s))) if t_s.size > 1 else 0.0
    ends = np.append(t_s[1:], t_s[-1] + step)
    out = []
    for a, b, name in zip(t_s, ends, labels):
        if out and out[-1][2] == name and abs(out[-1][1] - a) < 1e-9:
            out[-1] = (out[-1][0], float(b), name)
        else:
            out.append((float(a), float(b), name))
    return out


def sources_from_log(path, labels_csv=None) -> list[Source]:
    """The vibration of a traverse log as one :class:`Source`, labelled from ground truth or CSV."""
    from replay.log.reader import TraverseLog

    log = TraverseLog.open(path)
    names = list(log.terrain_names)
    if labels_csv is not None:
        intervals = read_labels_csv(labels_csv, names)
    else:
        gt = log.ground_truth()
        intervals = [] if gt is None else _merge_intervals(gt["t_s"], [names[i] for i in gt["terrain"]])
    fs = log.vibration_fs_hz
    t0 = float(log.manifest["vibration"]["t0_s"])

    return [Source(str(path), str(path), fs, tuple(log.vibration_channels), log.n_vibration_samples, log.vibration_samples,
                   t0, intervals, {}, [] if intervals else [f"{path}: no ground truth or labels; windows unlabelled"])]


def sources_from_path(path, labels_csv=None) -> list[Source]:
    """Auto-detect: a log folder (has manifest.json) or a recording folder."""
    path = Path(path)
    if (path / "manifest.json").is_file():
        return sources_from_log(path, labels_csv)
    if labels_csv is not None:
        raise ValueError(f"{path}: --labels applies to traverse logs only; a recording folder is labelled by its sub-folders")
    folder = load_recording_folder(path)
    out = []
    for rec in folder.recordings:
        samples = rec.samples
        out.append(Source(
            rec.source, rec.run, rec.fs_hz, rec.channels, samples.shape[0],
            (lambda i0, i1, _x=samples: _x[i0:i1]), rec.t0_s,
            [(rec.t0_s, rec.t0_s + rec.duration_s, rec.label)], rec.companions, list(rec.notes),
        ))
    for note in folder.skipped:
        out[0].notes.append(f"skipped {note}")
    return out


def sources_from_paths(paths, labels_csv=None) -> list[Source]:
    if not paths:
        raise ValueError("no DATA given (log folders or recording folders)")
    if labels_csv is not None and len(paths) != 1:
        raise ValueError("--labels needs exactly one DATA log")
    out = []
    for p in paths:
        out.extend(sources_from_path(p, labels_csv))
    return out


def window_labels(t_start_s, t_end_s, intervals, straddle="drop") -> np.ndarray:
    """Class name per window ("" when unlabelled) under a straddle policy (module docstring)."""
    if straddle not in STRADDLE_POLICIES:
        raise ValueError(f"straddle must be one of {STRADDLE_POLICIES}; got {straddle!r}")
    a = np.asarray(t_start_s, dtype=float)
    b = np.asarray(t_end_s, dtype=float)
    out = np.full(a.shape, "", dtype=object)
    if not intervals or a.size == 0:
        return out
    names = sorted({name for _, _, name in intervals})
    cover = np.zeros((a.size, len(names)))
    index = {n: i for i, n in enumerate(names)}
    for s, e, name in intervals:
        cover[:, index[name]] += np.clip(np.minimum(b, e) - np.maximum(a, s), 0.0, None)
    length = b - a
    best = cover.argmax(axis=1)
    frac = cover[np.arange(a.size), best] / length
    ok = frac >= 1.0 - 1e-6 if straddle == "drop" else frac > 0.5
    out[ok] = np.array(names, dtype=object)[best[ok]]
    return out


def companion_window_means(companions: dict, t_start_s, t_end_s) -> tuple[np.ndarray, list[str]]:
    """Per-window mean of each companion column (samples with t in [start, end); when none fall
    inside, the value interpolated at the window centre). Returns (n_windows, c), names."""
    cols, names = [], []
    a = np.asarray(t_start_s, dtype=float)
    b = np.asarray(t_end_s, dtype=float)
    for prefix in sorted(companions):
        t, v, cnames = companions[prefix]
        csum = np.vstack([np.zeros((1, v.shape[1])), np.cumsum(v, axis=0)])
        i0 = np.searchsorted(t, a, side="left")
        i1 = np.searchsorted(t, b, side="left")
        n = (i1 - i0)[:, None]
        mean = (csum[i1] - csum[i0]) / np.maximum(n, 1)
        centre = 0.5 * (a + b)
        interp = np.column_stack([np.interp(centre, t, v[:, j]) for j in range(v.shape[1])])
        cols.append(np.where(n > 0, mean, interp))
        names += [f"{prefix}_{c}" for c in cnames]
    if not cols:
        return np.zeros((a.size, 0)), []
    return np.hstack(cols), names


def _channel_index(src: Source, channels) -> np.ndarray:
    missing = [c for c in channels if c not in src.channels]
    if missing:
        raise ValueError(
            f"{src.name}: has channels {list(src.channels)}; channel(s) {missing} requested by the model/options are missing"
        )
    return np.array([src.channels.index(c) for c in channels])


def window_table(clf, sources, straddle="drop", use_companions=False, block_windows=256, progress=None) -> WindowTable:
    """Features, labels, runs and times of every whole window of every source.

    ``clf`` supplies the feature configuration (``fs_hz``, ``channels``, window, band...);
    every source must have the classifier's sample rate and channels. With ``use_companions``
    the per-window companion means (names must equal ``clf.extra_features``) are appended.
    Sources shorter than one window contribute nothing (a note says so); if no source yields
    a window, ValueError.
    """
    Xs, ys, gs, ss, ta, tb, notes = [], [], [], [], [], [], []
    win, hop = clf.window_len, clf.hop_len
    for src in sources:
        notes.extend(src.notes)
        if abs(src.fs_hz - clf.fs_hz) > 1e-6 * clf.fs_hz:
            raise ValueError(f"{src.name}: sampled at {src.fs_hz:.6g} Hz; the classifier expects {clf.fs_hz:.6g} Hz")
        chan = _channel_index(src, clf.channels)
        n_win = 0 if src.n_samples < win else (src.n_samples - win) // hop + 1
        if n_win == 0:
            notes.append(f"{src.name}: {src.n_samples / src.fs_hz:.3g} s, shorter than one {clf.window_len / clf.fs_hz:g} s window; skipped")
            continue
        feats = []
        for w0 in range(0, n_win, block_windows):
            w1 = min(n_win, w0 + block_windows)
            x = src.read(w0 * hop, (w1 - 1) * hop + win)[:, chan]
            f, _ = clf.window_psd_features(x)
            feats.append(f[: w1 - w0])
        X = np.vstack(feats)
        starts = np.arange(n_win) * hop
        a = src.t0_s + starts / src.fs_hz
        b = a + win / src.fs_hz
        if tuple(clf.extra_features):
            if not use_companions:
                raise ValueError("the classifier uses extra (companion) features; enable companions")
            extra, names = companion_window_means(src.companions, a, b)
            if names != list(clf.extra_features):
                raise ValueError(
                    f"{src.name}: companion features {names} differ from the classifier's {list(clf.extra_features)}"
                )
            X = np.hstack([X, extra])
        Xs.append(X)
        ys.append(window_labels(a, b, src.intervals, straddle))
        gs.append(np.full(n_win, src.run, dtype=object))
        ss.append(np.full(n_win, src.name, dtype=object))
        ta.append(a)
        tb.append(b)
        if progress is not None:
            progress.update(1)
    if not Xs:
        raise ValueError("no source is long enough for one window: " + "; ".join(notes[-5:]))
    return WindowTable(np.vstack(Xs), np.concatenate(ys), np.concatenate(gs), np.concatenate(ss),
                       np.concatenate(ta), np.concatenate(tb), notes)


def companion_names(sources) -> list[str]:
    """Companion feature names of the sources (must agree across sources)."""
    names = None
    for src in sources:
        n = [f"{prefix}_{c}" for prefix in sorted(src.companions) for c in src.companions[prefix][2]]
        if names is None:
            names = n
        elif n != names:
            raise ValueError(f"{src.name}: companion columns {n} differ from other sources' {names}")
    return names or []


def classifier_for_sources(sources, options: dict, seed: int = 0):
    """A :class:`classifiers.vibration.VibrationClassifier` for ``sources`` with the training
    ``options`` of a preset (:mod:`replay.datasets.presets`; keys as the command's options):
    the sources' sample rate, the named channels (None: all of the first source's), and the
    companion features when ``options["companions"] == "features"``."""
    from classifiers.vibration import VibrationClassifier

    first = sources[0]
    channels = options.get("channels")
    channels = tuple(first.channels) if not channels else tuple(c.strip() for c in channels.split(",") if c.strip())
    band = tuple(options["band_hz"])
    if len(band) != 2:
        raise ValueError(f"--band-hz needs two numbers LO,HI; got {list(band)}")
    extra = ()
    if options["companions"] == "features":
        extra = tuple(companion_names(sources))
        if not extra:
            raise ValueError("--companions features: the DATA have no companion files")
    return VibrationClassifier(
        fs_hz=first.fs_hz, channels=channels, window_s=options["window_s"], hop_s=options["hop_s"],
        kernel=options["kernel"], degree=options["degree"], nperseg=options["nperseg"],
        noverlap=options["noverlap"], band_hz=band, normalize=options["normalize"], extra_features=extra,
        C_grid=tuple(options["C_grid"]), coef0_grid=tuple(options["coef0_grid"]), cv_folds=options["search_folds"],
        cv_max_windows=options["search_max_windows"], threshold=options["threshold"], random_state=seed,
    )


def write_predictions_csv(path, table: WindowTable, classes, proba, threshold, fold=None) -> np.ndarray:
    """One row per window: ``source, t_start_s, t_end_s, [fold], [true], predicted, confidence,
    gated, p_<class>...``. ``predicted`` is the most probable class of every window (the
    classifier's decision); ``gated`` is the supervisor's label: ``predicted`` where the
    confidence reaches ``threshold``, ``unknown`` below it. ``true`` is written when any window
    is labelled (empty for unlabelled ones). Written atomically. Returns the gated names."""
    from classifiers.persistence import atomic_path
    from classifiers.vibration import gate

    classes = [str(c) for c in classes]
    proba = np.asarray(proba)
    conf = proba.max(axis=1)
    best = np.asarray(classes, dtype=object)[proba.argmax(axis=1)]
    gated = gate(classes, proba, threshold)
    has_truth = bool(table.labelled.any())
    header = ["source", "t_start_s", "t_end_s"] + (["fold"] if fold is not None else [])
    header += (["true"] if has_truth else []) + ["predicted", "confidence", "gated"] + [f"p_{c}" for c in classes]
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
                row += [best[i], f"{conf[i]:.9g}", gated[i]] + [f"{v:.9g}" for v in proba[i]]
                w.writerow(row)
    return gated


def training_summary(clf) -> dict:
    """What a fitted VibrationClassifier was trained on and chose (the ``train --json`` summary)."""
    from classifiers.vibration_features import default_nperseg

    freqs = clf.frequencies_hz()
    return {
        "classes": [str(c) for c in clf.classes_],
        "windows_per_class": clf.n_windows_per_class_,
        "fs_hz": clf.fs_hz,
        "channels": list(clf.channels),
        "window_s": clf.window_s,
        "hop_s": clf.hop_len / clf.fs_hz,
        "kernel": clf.kernel,
        "nperseg": int(clf.nperseg) if clf.nperseg is not None else int(default_nperseg(clf.fs_hz, clf.window_len)),
        "n_frequencies": int(freqs.size),
        "band_hz": [float(freqs[0]), float(freqs[-1])],
        "extra_features": list(clf.extra_features),
        "n_features": int(clf.n_features_in_),
        "C": clf.C_,
        "coef0": clf.coef0_,
        "search": clf.cv_results_,
        "n_support_vectors": int(clf.svm_.support_vectors_.shape[0]),
        "threshold": clf.threshold,
    }
