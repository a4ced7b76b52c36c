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

from classifiers.superpixels import pixels_to_patches
from replay.evaluation.metrics import save_figure_png

__all__ = ["cross_validate", "normalised_confusion", "learning_curve", "ConfusionCounter", "save_learning_curve_png",
           "choose_and_fit", "CRITERIA", "evaluate_images", "evaluate_log", "score_probability_maps", "FEATURE_PARAMS",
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


def cross_validate(model, X, y, groups=None, n_splits: int = 6, seed: int = 0, progress=None, sizes=None) -> dict:
    """Out-of-fold probabilities and per-fold scores of ``model`` (cloned and refitted per fold).

    Returns {"proba": (n, k) out-of-fold, "fold": (n,) fold of each sample, "fold_accuracy",
    "fold_balanced_accuracy": lists, "accuracy", "balanced_accuracy" (pooled), "confusion"
    (counts), "confusion_normalised", "recall" per class, "n_splits", "grouped"}; with ``sizes``
    (pixels per superpixel) also "fold_pixel_accuracy": each superpixel weighted by its pixels.
    """
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    splits = cv_splits(y, groups, n_splits, seed)
    k = len(model.classes)
    proba = np.full((y.size, k), np.nan)
    fold = np.full(y.size, -1, np.int64)
    acc, bal, pix = [], [], []
    w = None if sizes is None else np.asarray(sizes, dtype=np.float64)
    if w is not None and w.shape != y.shape:
        raise ValueError(f"sizes must have one pixel count per sample ({y.size}); got shape {w.shape}")
    for f, (tr, te) in enumerate(splits):
        m = clone(model).fit(X[tr], y[tr])
        p = m.predict_proba(X[te])
        proba[te] = p
        fold[te] = f
        counter = ConfusionCounter(k)
        counter.add(y[te], p.argmax(axis=1))
        acc.append(counter.accuracy())
        bal.append(counter.balanced_accuracy())
        if w is not None:
            pix.append(float(np.average(p.argmax(axis=1) == y[te], weights=w[te])))
        if progress is not None:
            progress(f)
    counter = ConfusionCounter(k)
    counter.add(y, proba.argmax(axis=1))
    out_pix = {"fold_pixel_accuracy": pix} if w is not None else {}
    return {"proba": proba, "fold": fold, "fold_accuracy": acc, "fold_balanced_accuracy": bal, **out_pix,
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


# --------------------------------------------------------------------------------------------
# Choosing settings by cross-validation inside the training side, and scoring held-out images
# --------------------------------------------------------------------------------------------

FEATURE_PARAMS = ("modes", "n_segments", "compactness", "glcm_levels", "glcm_distances_px")


def _grid_points(grid: dict) -> list[dict]:
    import itertools

    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


CRITERIA = {"accuracy": "fold_accuracy", "balanced": "fold_balanced_accuracy", "pixel": "fold_pixel_accuracy"}


def choose_and_fit(model, make_samples, grid: dict | None = None, n_splits: int = 6, seed: int = 0,
                   max_cv_samples: int | None = None, max_train_samples: int | None = None, tie: float = 0.001,
                   progress: bool = True, criterion: str = "accuracy"):
    """Fit ``model`` on the training side, with settings chosen by grouped stratified CV there.

    ``make_samples(model)`` gives the :class:`replay.datasets.superpixel.SuperpixelSamples` of the
    training images under a model's segmentation and features (called once per distinct feature
    setting). ``grid`` {param: [values]} lists the candidates (any constructor parameter); every
    combination is scored by ``n_splits``-fold cross-validation grouped by image (superpixels of
    one image never on both sides), on a seeded subsample of at most ``max_cv_samples`` rows.
    Rule, fixed before any result is seen: the highest mean CV ``criterion``: "accuracy" (per
    superpixel, the default), "balanced" (balanced accuracy per superpixel) or "pixel" (each
    superpixel weighted by its pixels, which compares different segmentations on the same
    pixels); among those within ``tie`` of it, the first in grid order (list simpler values first). The chosen model is then
    fitted on (at most ``max_train_samples`` rows of) all training samples.

    Returns (fitted model, report dict: candidates with CV mean/std accuracy and balanced accuracy,
    the chosen parameters, sample counts).
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {sorted(CRITERIA)}; got {criterion!r}")
    rng = np.random.default_rng(seed)
    points = _grid_points(grid) if grid else [{}]
    cache = {}

    def samples_for(params):
        key = tuple((k, repr(params.get(k, model.get_params()[k]))) for k in FEATURE_PARAMS)
        if key not in cache:
            m = clone(model).set_params(**{k: v for k, v in params.items() if k in FEATURE_PARAMS})
            cache[key] = make_samples(m)  # a few MB per setting: kept for the final fit
        return cache[key]

    def subsample(s, limit):
        if limit is None or s.y.size <= limit:
            return np.arange(s.y.size)
        return np.sort(rng.choice(s.y.size, size=int(limit), replace=False))

    candidates = [None] * len(points)
    if len(points) > 1:
        # run feature settings together, so each set of features is computed once
        run_order = sorted(range(len(points)), key=lambda i: tuple(repr(points[i].get(k)) for k in FEATURE_PARAMS))
        for i in run_order:
            p = points[i]
            s = samples_for(p)
            rows = subsample(s, max_cv_samples)
            if criterion == "pixel" and s.sizes is None:
                raise ValueError("criterion 'pixel' needs the samples' superpixel sizes")
            cv = cross_validate(clone(model).set_params(**p), s.X[rows], s.y[rows], groups=s.groups[rows],
                                n_splits=n_splits, seed=seed, sizes=None if s.sizes is None else s.sizes[rows])
            c = {"params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in p.items()},
                 "cv_accuracy_mean": float(np.mean(cv["fold_accuracy"])),
                 "cv_accuracy_std": float(np.std(cv["fold_accuracy"], ddof=1)),
                 "cv_balanced_accuracy_mean": float(np.mean(cv["fold_balanced_accuracy"])),
                 "cv_balanced_accuracy_std": float(np.std(cv["fold_balanced_accuracy"], ddof=1)),
                 "n_cv_samples": int(rows.size)}
            if "fold_pixel_accuracy" in cv:
                c["cv_pixel_accuracy_mean"] = float(np.mean(cv["fold_pixel_accuracy"]))
                c["cv_pixel_accuracy_std"] = float(np.std(cv["fold_pixel_accuracy"], ddof=1))
            c["score"] = float(np.mean(cv[CRITERIA[criterion]]))
            candidates[i] = c
            if progress:
                import sys

                print(f"  CV {c['params']}: accuracy {c['cv_accuracy_mean']:.4f} (std {c['cv_accuracy_std']:.4f}), "
                      f"balanced {c['cv_balanced_accuracy_mean']:.4f}", file=sys.stderr)
        best = max(c["score"] for c in candidates)
        chosen = points[next(i for i, c in enumerate(candidates) if c["score"] >= best - tie)]
    else:
        candidates = []
        chosen = points[0]
    final = clone(model).set_params(**chosen)
    s = samples_for(chosen)
    rows = subsample(s, max_train_samples)
    final.fit(s.X[rows], s.y[rows])
    report = {"candidates": candidates, "chosen": {k: (list(v) if isinstance(v, tuple) else v) for k, v in chosen.items()},
              "rule": f"highest mean {n_splits}-fold CV {criterion} (grouped by image); within {tie} the first in grid order",
              "criterion": criterion,
              "n_train_samples": int(rows.size), "n_samples": int(s.y.size), "n_images": len(s.stems),
              "class_counts": s.class_counts(len(model.classes))}
    return final, report


def _tile_scores(p_pix, labels, k, patch_px, min_labelled, min_purity, counters, collect):
    from replay.datasets.superpixel import tile_labels

    idx, n, plabel = tile_labels(labels, patch_px, k, min_labelled, min_purity)
    tile_p = pixels_to_patches(p_pix, idx, n)
    ok = (plabel >= 0) & np.isfinite(tile_p).all(axis=1)
    counters["patch"].add(plabel[ok], tile_p[ok].argmax(axis=1))
    collect["y"].append(plabel[ok])
    collect["p"].append(tile_p[ok])


def _pixel_scores(p_pix, labels, counters):
    ok = np.isfinite(p_pix).all(axis=2)
    pred = np.where(ok, np.nan_to_num(p_pix).argmax(axis=2), -1)
    counters["pixel"].add(labels, pred)


def _finish(counters, collect, classes, extra) -> dict:
    from replay.evaluation.metrics import classification_metrics

    out = {name: c.summary(classes) for name, c in counters.items() if c.n}
    if collect["y"]:
        y, p = np.concatenate(collect["y"]), np.concatenate(collect["p"])
        if y.size:
            m = classification_metrics(y, p / p.sum(axis=1, keepdims=True), classes)
            out["patch_roc_auc"] = m["roc_auc"]
            out["patch_y"], out["patch_proba"] = y, p  # per-patch probabilities, for reports (not in JSON)
    out.update(extra)
    return out


def evaluate_images(model, items, ignore: int = 255, patch_px: int = 32, min_labelled: float = 0.5,
                    min_purity: float = 0.5, progress: bool = True) -> dict:
    """Per-pixel, per-superpixel and per-tile scores of ``model`` on labelled image folder items.

    Pixels take their superpixel's probabilities; tiles (``patch_px`` squares labelled by the
    visual SVM's rule: ``min_labelled`` of their pixels labelled, majority ``min_purity``) take
    the mean over their pixels; superpixels are scored where more than half one class. Returns
    {"pixel", "superpixel", "patch": {n, accuracy, balanced_accuracy, recall, confusion,
    class_counts}, "patch_roc_auc", "patch_y", "patch_proba" (arrays: the per-patch
    probabilities for ROC curves and reports), "n_images"}.
    """
    from classifiers.superpixels import superpixel_labels
    from replay.datasets.superpixel import load_image

    classes = list(model.classes_)
    k = len(classes)
    counters = {n: ConfusionCounter(k) for n in ("pixel", "superpixel", "patch")}
    collect = {"y": [], "p": []}
    for item in (_bar(items, "images") if progress else items):
        rgb, gray, labels = load_image(item, k, ignore)
        try:
            pred = model.predict_image(rgb[..., 0] if gray else rgb)
        except ValueError as exc:
            raise ValueError(f"{item.image_path}: {exc}") from None
        ys = superpixel_labels(pred.segments, labels, pred.n_segments, k)
        counters["superpixel"].add(ys, pred.superpixel_proba.argmax(axis=1))
        _pixel_scores(pred.pixel_proba, labels, counters)
        _tile_scores(pred.pixel_proba, labels, k, patch_px, min_labelled, min_purity, counters, collect)
    return _finish(counters, collect, classes, {"n_images": len(items), "patch_px": patch_px})


def score_probability_maps(pred_dir, items, classes, ignore: int = 255, patch_px: int = 32, min_labelled: float = 0.5,
                           min_purity: float = 0.5, progress: bool = True) -> dict:
    """The same per-pixel and per-tile scores for any classifier's ``STEM.npy`` probability maps
    (``tortoise visual predict`` output of the SVM or of this classifier), against the label images."""
    from pathlib import Path

    from replay.datasets.superpixel import load_image

    k = len(classes)
    counters = {n: ConfusionCounter(k) for n in ("pixel", "patch")}
    collect = {"y": [], "p": []}
    for item in (_bar(items, "images") if progress else items):
        path = Path(pred_dir) / f"{item.stem}.npy"
        if not path.is_file():
            raise ValueError(f"{path}: no probability map for image {item.stem}")
        p = np.load(path, allow_pickle=False).astype(np.float64)
        _, _, labels = load_image(item, k, ignore)
        if p.shape != labels.shape + (k,):
            raise ValueError(f"{path}: shape {p.shape}; expected {labels.shape + (k,)} for {k} classes (class count mismatch?)")
        _pixel_scores(p, labels, counters)
        _tile_scores(p, labels, k, patch_px, min_labelled, min_purity, counters, collect)
    return _finish(counters, collect, list(classes), {"n_images": len(items), "patch_px": patch_px})


def evaluate_log(model, log, frames, roi_m, resolution_m_px: float, cell_m: float = 0.2, progress: bool = True) -> dict:
    """Scores on a traverse log's labelled frames through the top view: camera pixels (the
    top-view probabilities mapped back), top-view superpixels, and ``cell_m`` ground cells of the
    top view (labelled by majority of at least half their pixels, as the SVM's ground cells)."""
    from classifiers.superpixels import superpixel_labels
    from replay.datasets.superpixel import log_frame_camera_proba, log_frame_top_view
    from replay.datasets.visual import patch_labels

    classes = list(model.classes_)
    k = len(classes)
    if list(log.terrain_names) != classes:
        raise ValueError(f"{log.path}: terrain names {list(log.terrain_names)} differ from the model's classes {classes}")
    counters = {n: ConfusionCounter(k) for n in ("pixel", "superpixel", "patch")}
    collect = {"y": [], "p": []}
    gt = log.ground_truth()
    seen = 0
    for index in (_bar(frames, "frames") if progress else frames):
        tv = log_frame_top_view(log, index, roi_m, resolution_m_px, gt)
        if tv.labels is None or not tv.view.valid.any():
            continue
        seen += 1
        try:
            pred, camera, patch_index = log_frame_camera_proba(model, tv, cell_m)
        except ValueError as exc:
            raise ValueError(f"{log.path}: frame {index}: {exc}") from None
        ys = superpixel_labels(pred.segments, tv.labels, pred.n_segments, k)
        counters["superpixel"].add(ys, pred.superpixel_proba.argmax(axis=1))
        ok_cam = np.isfinite(camera).all(axis=2)
        counters["pixel"].add(np.where(ok_cam, tv.camera_labels, 255), np.where(ok_cam, np.nan_to_num(camera).argmax(axis=2), -1))
        n = pred.patch_proba.shape[0]
        plabel = patch_labels(tv.labels, patch_index, n, k, 0.5, 0.5)
        ok = (plabel >= 0) & np.isfinite(pred.patch_proba).all(axis=1)
        counters["patch"].add(plabel[ok], pred.patch_proba[ok].argmax(axis=1))
        collect["y"].append(plabel[ok])
        collect["p"].append(pred.patch_proba[ok])
    return _finish(counters, collect, classes, {"n_frames": seen, "cell_m": cell_m, "roi_m": list(roi_m),
                                                "resolution_m_px": resolution_m_px})


def _bar(items, desc):
    import sys

    from tqdm import tqdm

    return tqdm(items, total=len(items), desc=desc, disable=None, file=sys.stderr, leave=False)
