"""Reference classifiers that our own are measured against, side by side on the same split.

:func:`haar_patch_statistics` and :func:`haar_svc_baseline`: the visual baseline named by the
project's first visual issue: per square tile, mean and standard deviation of the intensity
and of ``|detail|`` of a 3-level ``pywt.wavedec2`` Haar decomposition (20 values), classified by
scikit-learn's ``SVC(kernel="rbf", C=1, gamma="scale")`` on a seeded subset of training tiles.
"""

from __future__ import annotations

import numpy as np

from replay.evaluation.gated import per_class_recall
from replay.evaluation.metrics import classification_metrics

__all__ = ["haar_patch_statistics", "haar_svc_baseline"]


def haar_patch_statistics(gray, patch_index, n_patches, levels=3):
    """Baseline features per tile: mean and std of intensity and of |detail| of a 3-level
    ``pywt.wavedec2`` Haar decomposition of each tile (tiles must be square, 2**levels | side)."""
    import pywt

    # every tile's bounding box in one pass over the pixels (not one search of the image per tile)
    height, width = patch_index.shape
    flat = patch_index.reshape(-1)
    inside = flat >= 0
    ys, xs = np.divmod(np.flatnonzero(inside), width)
    tiles = flat[inside]
    y0, x0 = np.full(n_patches, height), np.full(n_patches, width)
    y1, x1 = np.full(n_patches, -1), np.full(n_patches, -1)
    np.minimum.at(y0, tiles, ys)
    np.minimum.at(x0, tiles, xs)
    np.maximum.at(y1, tiles, ys)
    np.maximum.at(x1, tiles, xs)
    feats = np.zeros((n_patches, 2 + 6 * levels))
    for p in range(n_patches):
        tile = gray[y0[p]:y1[p] + 1, x0[p]:x1[p] + 1]
        coeffs = pywt.wavedec2(tile, "haar", level=levels)
        row = [tile.mean(), tile.std()]
        for detail in coeffs[1:]:
            for c in detail:
                row += [np.abs(c).mean(), np.abs(c).std()]
        feats[p] = row
    return feats


def _tile_table(patch_sets):
    from classifiers.texture import gray_intensity

    X, y = [], []
    for ps in patch_sets:
        f = haar_patch_statistics(gray_intensity(ps.image_rgb), ps.patch_index, ps.n_patches)
        ok = ps.patch_label >= 0
        X.append(f[ok])
        y.append(ps.patch_label[ok])
    return np.concatenate(X), np.concatenate(y)


def haar_svc_baseline(train_patch_sets, test_patch_sets, classes, max_train_patches: int = 8000, seed: int = 0) -> dict:
    """Train the baseline on the labelled tiles of ``train_patch_sets`` (iterables of
    ImagePatches), score it on ``test_patch_sets``: patch accuracy, balanced accuracy, per-class
    recall and one-vs-rest ROC AUC (softmax of the one-vs-rest scores: same argmax and ranking)."""
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    classes = list(classes)
    X, y = _tile_table(train_patch_sets)
    rng = np.random.default_rng(seed)
    if y.size > max_train_patches:
        keep = np.sort(rng.choice(y.size, max_train_patches, replace=False))
        X, y = X[keep], y[keep]
    scaler = StandardScaler().fit(X)
    svc = SVC(kernel="rbf", C=1.0, gamma="scale", decision_function_shape="ovr").fit(scaler.transform(X), y)
    Xt, yt = _tile_table(test_patch_sets)
    scores = svc.decision_function(scaler.transform(Xt))
    if scores.ndim == 1:
        scores = np.column_stack([-scores, scores])
    full = np.full((yt.size, len(classes)), -1e9)
    full[:, svc.classes_] = scores
    proba = np.exp(full - full.max(axis=1, keepdims=True))
    proba /= proba.sum(axis=1, keepdims=True)
    m = classification_metrics(yt, proba, classes, predicted_idx=svc.predict(scaler.transform(Xt)))
    return {"n_train_patches": int(y.size), "n_patches": int(yt.size), "classes": classes,
            "patch_accuracy": m["accuracy"], "balanced_accuracy": m["balanced_accuracy"],
            "patch_recall": per_class_recall(m["confusion"], classes), "roc_auc": m["roc_auc"]}
