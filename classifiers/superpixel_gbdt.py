"""The slip paper's terrain classifier: SLIC superpixels, L*a*b* + GLCM features, gradient-boosted trees.

Section 3.2 of the slip paper: an image (its top view, :mod:`classifiers.top_view`) is cut into
SLIC superpixels, each described by the mean a* and b* of L*a*b* and the GLCM energy and
contrast (:mod:`classifiers.superpixels`), and classified by a gradient boosting decision tree
(GBDT) classifier. Here the GBDT is scikit-learn's ``HistGradientBoostingClassifier``, trained
once (single-threaded by default: the machine is shared); its probabilities are the softmax of
the summed leaf values of the trees of every boosting iteration (one tree per class and
iteration; the sigmoid for two classes). The paper's eq. 3 writes this as a mean of per-tree
posteriors; that is a random forest's rule, and boosting's is the one used here.

Prediction does not go through scikit-learn: :meth:`SuperpixelGBDT.predict_proba` walks all
trees at once from plain arrays (feature, threshold, missing-goes-left, children, leaf value;
scikit-learn's own ``TreePredictor.nodes`` fields), summing in scikit-learn's order, so that a
saved model is nothing but those arrays plus a JSON header and loads without pickle and
without depending on scikit-learn's private classes. The tests compare it against
``HistGradientBoostingClassifier.predict_proba`` (:meth:`SuperpixelGBDT.predict_proba_reference`,
available in the process that fitted the model) to 1e-12.

Model files are the project's (:mod:`classifiers.persistence`): one ``.npz`` of numpy arrays
(the tree arrays) plus a JSON header (format, version, kind, library version, parameters, classes,
training information), loaded with ``allow_pickle=False``, so a shared file cannot run code;
:meth:`SuperpixelGBDT.from_state` also refuses tree arrays that would index out of range or loop.
"""

from __future__ import annotations

import json
import numbers
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError

from classifiers.jit import jit
from classifiers.persistence import FORMAT, ModelFileError, load_state, save_state
from classifiers.superpixels import (DEFAULT_GLCM_DISTANCES_PX, DEFAULT_GLCM_LEVELS, check_modes, default_modes,
                                     feature_names, pixels_to_patches, slic_segments, superpixel_features,
                                     superpixel_labels, superpixels_to_pixels)

__all__ = ["SuperpixelGBDT", "SuperpixelPrediction", "NotFittedError", "tree_arrays", "predict_raw_from_trees",
           "predict_raw_from_trees_reference", "is_model_file"]

_KIND = "SuperpixelGBDT"
_STATE_VERSION = 1
_TREE_FIELDS = {  # name in the file -> dtype
    "node_feature": np.int64, "node_threshold": np.float64, "node_missing_left": np.uint8, "node_left": np.int64,
    "node_right": np.int64, "node_is_leaf": np.uint8, "node_value": np.float64, "tree_offsets": np.int64,
}


# --------------------------------------------------------------------------------------------
# Trees as plain arrays
# --------------------------------------------------------------------------------------------


def tree_arrays(hgb) -> dict:
    """A fitted ``HistGradientBoostingClassifier``'s trees as flat arrays (all trees concatenated).

    Trees are in scikit-learn's order: iteration-major, then the class of the tree within the
    iteration. Children are global indices; a leaf's children are itself (so a walk can take
    a fixed number of steps). Also ``baseline`` (n_trees_per_iteration,) and ``max_depth``.
    Categorical splits are refused (this classifier never asks for them).
    """
    trees = [t for iteration in hgb._predictors for t in iteration]  # noqa: SLF001 (the documented node arrays)
    sizes = np.array([t.nodes.shape[0] for t in trees], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    nodes = np.concatenate([t.nodes for t in trees])
    if nodes["is_categorical"].any():
        raise ValueError("categorical splits are not supported by SuperpixelGBDT's tree arrays")
    tree_of_node = np.repeat(np.arange(len(trees)), sizes)
    leaf = nodes["is_leaf"].astype(bool)
    own = np.arange(nodes.shape[0], dtype=np.int64)
    left = np.where(leaf, own, nodes["left"].astype(np.int64) + offsets[tree_of_node])
    right = np.where(leaf, own, nodes["right"].astype(np.int64) + offsets[tree_of_node])
    return {
        "node_feature": np.where(leaf, 0, nodes["feature_idx"]).astype(np.int64),
        "node_threshold": nodes["num_threshold"].astype(np.float64),
        "node_missing_left": nodes["missing_go_to_left"].astype(np.uint8),
        "node_left": left,
        "node_right": right,
        "node_is_leaf": leaf.astype(np.uint8),
        "node_value": nodes["value"].astype(np.float64),
        "tree_offsets": offsets,
        "baseline": np.asarray(hgb._baseline_prediction, dtype=np.float64).reshape(-1),  # noqa: SLF001
        "max_depth": int(nodes["depth"].max()) if nodes.size else 0,
    }


def _check_tree_arrays(arrays: dict, n_features: int, n_outputs: int, where: str) -> None:
    """Refuse arrays that would index out of range or loop (a crafted or damaged file)."""
    for name, dtype in _TREE_FIELDS.items():
        a = arrays.get(name)
        if not isinstance(a, np.ndarray) or a.dtype != dtype or a.ndim != 1:
            raise ModelFileError(f"{where}: array {name!r} must be 1-D {np.dtype(dtype).name}; got "
                                 f"{None if a is None else (a.dtype, a.shape)}")
    n_nodes = arrays["node_feature"].shape[0]
    for name in ("node_threshold", "node_missing_left", "node_left", "node_right", "node_is_leaf", "node_value"):
        if arrays[name].shape[0] != n_nodes:
            raise ModelFileError(f"{where}: array {name!r} has {arrays[name].shape[0]} entries; expected {n_nodes} (one per node)")
    off = arrays["tree_offsets"]
    if off.size < 2 or off[0] != 0 or off[-1] != n_nodes or np.any(np.diff(off) < 1):
        raise ModelFileError(f"{where}: tree_offsets must rise strictly from 0 to the node count {n_nodes}")
    if (off.size - 1) % n_outputs:
        raise ModelFileError(f"{where}: {off.size - 1} trees is not a multiple of the {n_outputs} trees per iteration")
    leaf = arrays["node_is_leaf"].astype(bool)
    own = np.arange(n_nodes)
    tree = np.repeat(np.arange(off.size - 1), np.diff(off))
    end = off[1:][tree]
    for name in ("node_left", "node_right"):
        child = arrays[name]
        inner_ok = (child > own) & (child < end)  # children come after their parent, in the same tree
        if not np.all(np.where(leaf, child == own, inner_ok)):
            raise ModelFileError(f"{where}: {name} must point forward inside each tree (a leaf to itself)")
    feat = arrays["node_feature"]
    if np.any(feat[~leaf] < 0) or np.any(feat[~leaf] >= n_features):
        raise ModelFileError(f"{where}: node_feature must be in 0..{n_features - 1}")
    if not np.isfinite(arrays["node_value"]).all():
        raise ModelFileError(f"{where}: node_value holds non-finite values")


@jit
def _walk_trees(X, feat, thr, mleft, left, right, is_leaf, value, offsets, baseline, raw):
    """raw[i] = baseline + sum of the leaf values of every tree for row i, trees in order."""
    k = baseline.shape[0]
    n_trees = offsets.shape[0] - 1
    for i in range(X.shape[0]):
        for c in range(k):
            raw[i, c] = baseline[c]
        for t in range(n_trees):
            node = offsets[t]
            while not is_leaf[node]:
                x = X[i, feat[node]]
                if np.isnan(x):
                    node = left[node] if mleft[node] else right[node]
                elif x <= thr[node]:
                    node = left[node]
                else:
                    node = right[node]
            raw[i, t % k] += value[node]


def predict_raw_from_trees(X, arrays: dict) -> np.ndarray:
    """(n, n_trees_per_iteration) raw scores: baseline + the leaf values of every tree, summed
    per iteration in order (scikit-learn's order and comparisons, so the result is bit-identical
    to ``HistGradientBoostingClassifier``'s). One compiled walk per row and tree; the arrays must
    have passed the file checks (children point forward, so every walk ends)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    raw = np.empty((X.shape[0], arrays["baseline"].shape[0]))
    _walk_trees(X, arrays["node_feature"], arrays["node_threshold"], arrays["node_missing_left"], arrays["node_left"],
                arrays["node_right"], arrays["node_is_leaf"], arrays["node_value"], arrays["tree_offsets"],
                arrays["baseline"], raw)
    return raw


def predict_raw_from_trees_reference(X, arrays: dict, max_depth: int) -> np.ndarray:
    """The same in numpy (the plain reference of :func:`predict_raw_from_trees`).

    All trees are walked at once: ``max_depth`` steps of a gather over (n, n_trees) node indices;
    NaN features go where ``node_missing_left`` says, others left when ``x <= threshold``.
    """
    X = np.asarray(X, dtype=np.float64)
    baseline = arrays["baseline"]
    k = baseline.shape[0]
    off = arrays["tree_offsets"]
    n_trees = off.size - 1
    n = X.shape[0]
    node = np.broadcast_to(off[:-1], (n, n_trees)).copy()
    feat, thr, mleft = arrays["node_feature"], arrays["node_threshold"], arrays["node_missing_left"].astype(bool)
    left, right = arrays["node_left"], arrays["node_right"]
    rows = np.arange(n)[:, None]
    for _ in range(int(max_depth)):
        x = X[rows, feat[node]]
        go_left = np.where(np.isnan(x), mleft[node], x <= thr[node])
        node = np.where(go_left, left[node], right[node])
    values = arrays["node_value"][node].reshape(n, n_trees // k, k)
    raw = np.zeros((n, k))
    raw += baseline
    for i in range(values.shape[1]):
        raw += values[:, i, :]
    return raw


def _proba_from_raw(raw: np.ndarray) -> np.ndarray:
    """scikit-learn's link inverse: sigmoid for one output (two classes), softmax otherwise."""
    if raw.shape[1] == 1:
        from scipy.special import expit

        p1 = expit(raw[:, 0])
        return np.column_stack([1 - p1, p1])
    X = raw.copy()
    X -= X.max(axis=1).reshape(-1, 1)
    np.exp(X, out=X)
    X /= X.sum(axis=1).reshape(-1, 1)
    return X


# --------------------------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SuperpixelPrediction:
    """One image classified: its superpixels and their probabilities, spread to pixels and patches.

    ``segments`` (H, W) int64 (-1 none), ``superpixel_proba`` (n_segments, k), ``pixel_proba``
    (H, W, k) float32 (NaN outside the superpixels), ``patch_proba`` (n_patches, k) or None when
    no patches were given (area-weighted mean of the superpixel probabilities over each patch).
    """

    segments: np.ndarray
    n_segments: int
    superpixel_proba: np.ndarray
    pixel_proba: np.ndarray
    patch_proba: np.ndarray | None


class SuperpixelGBDT(ClassifierMixin, BaseEstimator):
    """Gradient-boosted trees over superpixel colour and texture features (the slip paper's classifier).

    Parameters
    ----------
    classes : sequence of str
        Terrain class names; class index i is ``classes[i]`` (label images hold these indices).
    modes : sequence of str or None
        Features among ``lab`` (mean a*, b*), ``glcm`` (energy, contrast) and ``intensity`` (gray
        mean, std); None: (lab, glcm) for colour images, (glcm, intensity) for grayscale ones,
        decided by the first training image (:meth:`fit_images`). :meth:`fit` on feature rows
        needs them given.
    n_segments, compactness : int, float
        SLIC's target number of superpixels per image and its compactness (L*a*b* units; a gray
        image is segmented as L* = 100 g).
    glcm_levels, glcm_distances_px :
        GLCM quantisation levels and pixel distances (one energy/contrast pair per distance).
    learning_rate, max_iter, max_leaf_nodes, max_depth, min_samples_leaf, l2_regularization,
    class_weight, early_stopping :
        Passed to ``HistGradientBoostingClassifier`` (``early_stopping`` False by default: the
        number of iterations is a parameter to choose by cross-validation by image).
    n_threads : int
        OpenMP threads while fitting (1 by default: a shared machine).
    random_state : int or None
        Seed of the GBDT's early-stopping split and sampling. Pass an int for reproducible
        output across multiple function calls.
    """

    def __init__(self, classes=("class0", "class1"), modes=None, n_segments=200, compactness=10.0,
                 glcm_levels=DEFAULT_GLCM_LEVELS, glcm_distances_px=DEFAULT_GLCM_DISTANCES_PX, learning_rate=0.1,
                 max_iter=100, max_leaf_nodes=31, max_depth=None, min_samples_leaf=20, l2_regularization=0.0,
                 class_weight=None, early_stopping=False, n_threads=1, random_state=None):
        self.classes = classes
        self.modes = modes
        self.n_segments = n_segments
        self.compactness = compactness
        self.glcm_levels = glcm_levels
        self.glcm_distances_px = glcm_distances_px
        self.learning_rate = learning_rate
        self.max_iter = max_iter
        self.max_leaf_nodes = max_leaf_nodes
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.class_weight = class_weight
        self.early_stopping = early_stopping
        self.n_threads = n_threads
        self.random_state = random_state

    # -- parameters ----------------------------------------------------------------------------

    def _check_classes(self) -> np.ndarray:
        classes = [str(c) for c in self.classes]
        if len(classes) < 2 or len(set(classes)) != len(classes):
            raise ValueError(f"classes must be at least two distinct names; got {classes}")
        return np.array(classes)

    def _resolved_modes(self, has_colour: bool | None = None) -> tuple[str, ...]:
        if hasattr(self, "modes_"):
            return self.modes_
        if self.modes is not None:
            return check_modes(self.modes)
        if has_colour is None:
            raise ValueError("modes must be given to fit from feature rows (e.g. modes=('lab', 'glcm')); "
                             "fit_images decides them from the images")
        return default_modes(has_colour)

    def _glcm_distances(self) -> tuple[int, ...]:
        d = self.glcm_distances_px
        return tuple(int(v) for v in ((d,) if isinstance(d, numbers.Integral) else d))

    def _check_y(self, y, classes: np.ndarray) -> np.ndarray:
        y = np.asarray(y)
        k = classes.size
        if y.dtype.kind in "iu":
            if y.size and (y.min() < 0 or y.max() >= k):
                bad = int(y[(y < 0) | (y >= k)][0])
                raise ValueError(f"y holds class index {bad}; expected 0..{k - 1} for the {k} classes {list(classes)}")
            return y.astype(np.int64)
        lookup = {name: i for i, name in enumerate(classes)}
        unknown = sorted({str(v) for v in y.tolist()} - set(lookup))
        if unknown:
            raise ValueError(f"y holds unknown class {unknown[0]!r}; classes are {list(classes)}")
        return np.array([lookup[str(v)] for v in y.tolist()], dtype=np.int64)

    # -- training ------------------------------------------------------------------------------

    def fit(self, X, y, sample_weight=None) -> "SuperpixelGBDT":
        """Train on superpixel feature rows ``X`` (n, d) and class indices (or names) ``y`` (n,)."""
        return self._fit(X, y, sample_weight, check_modes(self.modes) if self.modes is not None else self._resolved_modes())

    def _fit(self, X, y, sample_weight, modes) -> "SuperpixelGBDT":
        from sklearn.ensemble import HistGradientBoostingClassifier
        from threadpoolctl import threadpool_limits

        classes = self._check_classes()
        distances = self._glcm_distances()
        names = feature_names(modes, distances)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != len(names):
            raise ValueError(f"X must be (n, {len(names)}) for modes {modes} ({', '.join(names)}); got shape {X.shape}")
        y_idx = self._check_y(y, classes)
        if y_idx.shape != (X.shape[0],):
            raise ValueError(f"y must have one label per row of X ({X.shape[0]}); got shape {y_idx.shape}")
        present = np.unique(y_idx)
        if present.size < 2:
            raise ValueError(f"training needs superpixels of at least two classes; got {[str(classes[c]) for c in present]}")
        if int(self.n_threads) != self.n_threads or self.n_threads < 1:
            raise ValueError(f"n_threads must be a positive integer; got {self.n_threads!r}")
        hgb = HistGradientBoostingClassifier(
            learning_rate=self.learning_rate, max_iter=self.max_iter, max_leaf_nodes=self.max_leaf_nodes,
            max_depth=self.max_depth, min_samples_leaf=self.min_samples_leaf, l2_regularization=self.l2_regularization,
            class_weight=self.class_weight, early_stopping=self.early_stopping, categorical_features=None,
            random_state=self.random_state)
        with threadpool_limits(limits=int(self.n_threads), user_api="openmp"):
            hgb.fit(X, y_idx, sample_weight=sample_weight)
        self.classes_ = classes
        self.modes_ = modes
        self.feature_names_ = names
        self.n_features_in_ = len(names)
        self.glcm_distances_px_ = distances
        self.trained_classes_ = np.asarray(hgb.classes_, dtype=np.int64)  # columns of the GBDT (classes seen)
        self.n_iter_ = int(hgb.n_iter_)
        arrays = tree_arrays(hgb)
        self.max_tree_depth_ = arrays.pop("max_depth")
        self.trees_ = arrays
        self.n_samples_ = {str(classes[c]): int((y_idx == c).sum()) for c in present}
        self.estimator_ = hgb  # scikit-learn's model, for the reference path (not saved)
        if not hasattr(self, "training_info_"):
            self.training_info_ = {}
        return self

    def features(self, image, mask=None, modes=None) -> tuple[np.ndarray, int, np.ndarray]:
        """(segments (H, W), n_segments, X (n_segments, d)) of one image under this model's settings
        (``modes``: the fitted ones, else the given, else ``modes``, else the image's default)."""
        has_colour = _has_colour(image)
        modes = check_modes(modes) if modes is not None and not hasattr(self, "modes_") else self._resolved_modes(has_colour)
        if "lab" in modes and not has_colour:
            raise ValueError(f"this model uses mode 'lab' (modes {', '.join(modes)}), which needs a colour image; "
                             f"got a grayscale image")
        segments, n = slic_segments(image, self.n_segments, self.compactness, mask=mask)
        X = superpixel_features(image, segments, n, modes, self.glcm_levels, self._glcm_distances())
        return segments, n, X

    def fit_images(self, images, labels, masks=None) -> "SuperpixelGBDT":
        """Train from images and label images ((H, W) class indices; other values unlabelled).

        Every superpixel of more than half one class is a training sample of that class.
        """
        images = list(images)
        labels = list(labels)
        if not images or len(images) != len(labels):
            raise ValueError(f"fit_images needs one label image per image; got {len(images)} images, {len(labels)} label images")
        masks = [None] * len(images) if masks is None else list(masks)
        modes = check_modes(self.modes) if self.modes is not None else default_modes(_has_colour(images[0]))
        classes = self._check_classes()
        Xs, ys = [], []
        for i, (img, lab, m) in enumerate(zip(images, labels, masks)):
            if lab is None:
                raise ValueError(f"image {i} has no label image: training needs labels for every image")
            seg, n, X = self.features(img, m, modes=modes)
            y = superpixel_labels(seg, lab, n, classes.size)
            ok = y >= 0
            Xs.append(X[ok])
            ys.append(y[ok])
        X, y = np.concatenate(Xs), np.concatenate(ys)
        if y.size == 0:
            raise ValueError("no labelled superpixel (none is more than half one class): nothing to train on")
        return self._fit(X, y, None, modes)

    # -- prediction ----------------------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "trees_"):
            raise NotFittedError(f"This {type(self).__name__} instance is not fitted yet. Call 'fit' first.")

    def _check_X(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f"X must be (n, {self.n_features_in_}) ({', '.join(self.feature_names_)}); got shape {X.shape}")
        return X

    def _expand(self, proba: np.ndarray) -> np.ndarray:
        if self.trained_classes_.size == self.classes_.size:
            return proba
        full = np.zeros((proba.shape[0], self.classes_.size))
        full[:, self.trained_classes_] = proba
        return full

    def decision_function(self, X) -> np.ndarray:
        """(n, n_trees_per_iteration) raw scores (log-odds for two classes) of the trained classes."""
        self._check_fitted()
        return predict_raw_from_trees(self._check_X(X), self.trees_)

    def predict_proba(self, X) -> np.ndarray:
        """(n, k) class probabilities of feature rows (0 for classes absent from training)."""
        return self._expand(_proba_from_raw(self.decision_function(X)))

    def predict_proba_reference(self, X) -> np.ndarray:
        """The same through scikit-learn's own ``predict_proba`` (only in the process that fitted)."""
        self._check_fitted()
        if not hasattr(self, "estimator_"):
            raise ValueError("predict_proba_reference needs the scikit-learn model, which is not saved; "
                             "available only after fit in this process")
        return self._expand(self.estimator_.predict_proba(self._check_X(X)))

    def predict(self, X) -> np.ndarray:
        """Class names of the most probable class per row."""
        return self.classes_[self.predict_proba(X).argmax(axis=1)]

    def score(self, X, y, sample_weight=None) -> float:
        """Mean accuracy on feature rows ``X`` and labels ``y`` (class indices or names)."""
        y_idx = self._check_y(y, self.classes_) if hasattr(self, "classes_") else np.asarray(y)
        hit = (self.predict_proba(X).argmax(axis=1) == y_idx).astype(np.float64)
        return float(np.average(hit, weights=sample_weight))

    def predict_image(self, image, mask=None, patch_index=None, n_patches: int | None = None) -> SuperpixelPrediction:
        """Segment, describe and classify one image; probabilities per superpixel, pixel and patch.

        ``patch_index`` (H, W) (-1 none) with ``n_patches`` gives patch probabilities too
        (ground cells of a top view, or tiles): the area-weighted mean of the probabilities of
        the superpixels each patch overlaps.
        """
        self._check_fitted()
        segments, n, X = self.features(image, mask)
        proba = self.predict_proba(X)
        pixel = superpixels_to_pixels(proba, segments).astype(np.float32)
        patch = None
        if patch_index is not None:
            if n_patches is None:
                raise ValueError("patch_index needs n_patches")
            patch = pixels_to_patches(pixel, patch_index, n_patches)
        return SuperpixelPrediction(segments, n, proba, pixel, patch)

    # -- persistence ---------------------------------------------------------------------------

    def get_state(self) -> dict:
        """{"header": JSON-able dict, "arrays": {name: ndarray}}: everything :meth:`from_state` needs."""
        self._check_fitted()
        params = self.get_params()
        params["classes"] = [str(c) for c in self.classes_]
        params["modes"] = list(self.modes_)
        params["glcm_distances_px"] = list(self.glcm_distances_px_)
        header = {
            "state_version": _STATE_VERSION,
            "params": params,
            "feature_names": list(self.feature_names_),
            "trained_classes": self.trained_classes_.tolist(),
            "n_iter": self.n_iter_,
            "max_tree_depth": int(self.max_tree_depth_),
            "n_samples": self.n_samples_,
            "training_info": getattr(self, "training_info_", {}),
        }
        return {"header": header, "arrays": dict(self.trees_)}

    @classmethod
    def from_state(cls, state: dict, where: str = "SuperpixelGBDT state") -> "SuperpixelGBDT":
        if not isinstance(state, dict) or not isinstance(state.get("header"), dict) or not isinstance(state.get("arrays"), dict):
            raise ModelFileError(f"{where}: expected {{'header': dict, 'arrays': dict}}")
        header, arrays = state["header"], state["arrays"]
        if header.get("state_version") != _STATE_VERSION:
            raise ModelFileError(f"{where}: state_version {header.get('state_version')!r} is not supported "
                                 f"(this library reads {_STATE_VERSION}; a newer tortoise-terrain wrote it?)")
        try:
            params = dict(header["params"])
            model = cls(**params)
            classes = model._check_classes()
            modes = check_modes(params["modes"])
            distances = model._glcm_distances()
            names = feature_names(modes, distances)
            trained = np.asarray(header["trained_classes"], dtype=np.int64)
            max_depth = int(header["max_tree_depth"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{where}: bad header ({exc.__class__.__name__}: {exc})") from None
        if trained.ndim != 1 or trained.size < 2 or trained.min() < 0 or trained.max() >= classes.size \
                or np.any(np.diff(trained) <= 0):
            raise ModelFileError(f"{where}: trained_classes must be >= 2 increasing indices into the {classes.size} classes")
        if list(header.get("feature_names", names)) != list(names):
            raise ModelFileError(f"{where}: feature_names {header.get('feature_names')} differ from those of modes {modes}")
        baseline = arrays.get("baseline")
        n_out = 1 if trained.size == 2 else trained.size
        if not isinstance(baseline, np.ndarray) or baseline.dtype != np.float64 or baseline.shape != (n_out,):
            raise ModelFileError(f"{where}: baseline must be float64 of shape ({n_out},) for {trained.size} trained classes "
                                 "(class count mismatch)")
        _check_tree_arrays(arrays, len(names), n_out, where)
        if not 0 <= max_depth <= 10_000:
            raise ModelFileError(f"{where}: max_tree_depth must be in 0..10000; got {max_depth}")
        model.classes_ = classes
        model.modes_ = modes
        model.feature_names_ = names
        model.n_features_in_ = len(names)
        model.glcm_distances_px_ = distances
        model.trained_classes_ = trained
        model.n_iter_ = int(header.get("n_iter", 0))
        model.max_tree_depth_ = max_depth
        model.trees_ = {k: arrays[k] for k in list(_TREE_FIELDS) + ["baseline"]}
        model.n_samples_ = dict(header.get("n_samples", {}))
        model.training_info_ = dict(header.get("training_info", {}))
        return model

    def save(self, path) -> None:
        """Write one ``.npz`` (tree arrays + JSON header), atomically; loadable without pickle."""
        save_state(path, _KIND, self.get_state())

    @classmethod
    def load(cls, path) -> "SuperpixelGBDT":
        return cls.from_state(load_state(path, _KIND), where=str(path))


def _has_colour(image) -> bool:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        return not (np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 0], img[..., 2]))
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):
        return False
    raise ValueError(f"image must be (H, W) gray or (H, W, 3) RGB; got shape {img.shape}")


# --------------------------------------------------------------------------------------------
# Model files
# --------------------------------------------------------------------------------------------


def is_model_file(path) -> bool:
    """Whether ``path`` is a model file of :class:`SuperpixelGBDT` (only its JSON header is read)."""
    path = Path(path)
    if not path.is_file() or not zipfile.is_zipfile(path):
        return False
    try:
        with zipfile.ZipFile(path) as zf:
            if "header.npy" not in zf.namelist():
                return False
            with zf.open("header.npy") as f:
                raw = np.lib.format.read_array(f, allow_pickle=False)
        header = json.loads(str(raw[()]))
        return isinstance(header, dict) and header.get("format") == FORMAT and header.get("kind") == _KIND
    except Exception:  # an unreadable header is not ours (load gives the precise error)
        return False
