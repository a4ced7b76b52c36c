"""The visual terrain classifier: one probabilistic SVM per sensing mode, fused by naive Bayes.

Modes (section II.C of the reference paper, plus ``intensity`` for grayscale cameras):

========== ======= ================================================================
mode       level   features
========== ======= ================================================================
colour     pixel   [sin h, cos h, s, v]                    (:mod:`classifiers.colour`)
texture    pixel   9 window-averaged Haar magnitudes        (:mod:`classifiers.texture`)
intensity  pixel   [g, local mean, local std]              (:func:`classifiers.colour.intensity_features`)
geometry   patch   [slope, plane deviation, height var, range] (:mod:`classifiers.geometry`)
patch_texture patch per-patch mean and std of the texture and intensity pixel features; optionally
                   uniform-LBP histograms and the same over a larger context window
                   (:mod:`classifiers.patch_context`)
========== ======= ================================================================

``patch_texture`` is not in the paper: it summarises a patch's texture before classifying
(like the geometry mode), instead of classifying pixels and averaging their likelihoods; on
grayscale NAVCAM images it is the stronger mode (``docs/visual.md``).

Each mode has its own :class:`~classifiers.svm.LibsvmClassifier` (degree-2 polynomial kernel
by default, LIBSVM ``-b 1`` probabilities). Pixel modes are evaluated on whole images through
:class:`~classifiers.pixel_svm.PixelSVM`; a patch's likelihood for a pixel mode is the geometric
mean of its pixels' likelihoods, and the fused patch probability is the normalised product over
the modes available for that patch (:mod:`classifiers.fusion`). A mode trained on a subset of
the classes gives the floor likelihood to the classes it never saw. With ``neighbour_weight``
w > 0 a patch's summed log-likelihood gains w times the mean of those of the patches touching it
before the prior is applied (:func:`classifiers.patch_context.smooth_log_likelihoods`).
"""

from __future__ import annotations

import numpy as np

from classifiers.colour import hsv_features, intensity_features
from classifiers.fusion import DEFAULT_FLOOR, PatchLogMeans, fuse_log_likelihoods, log_likelihoods, sum_log_likelihoods
from classifiers.geometry import patch_geometry_features
from classifiers.images import gray_intensity
from classifiers.patch_context import (lbp_codes, lbp_n_codes, local_mean_std, patch_adjacency, patch_means,
                                      smooth_log_likelihoods)
from classifiers.patches import patch_feature_statistics
from classifiers.params import ParamsMixin
from classifiers.persistence import load_learner, save_state
from classifiers.pixel_svm import PixelSVM, compilable
from classifiers.svm import LibsvmClassifier, NotFittedError
from classifiers.texture import DEFAULT_SCALES_PX, DEFAULT_WINDOWS_PX, haar_features

__all__ = ["MODES", "PIXEL_MODES", "PATCH_MODES", "MODE_DIMENSIONS", "VisualClassifier", "check_feature_params",
           "mode_dimension", "patch_texture_features", "patch_texture_feature_sets", "pixel_features"]

_KIND = "VisualClassifier"
_STATE_VERSION = 1
PIXEL_MODES = ("colour", "texture", "intensity")
PATCH_MODES = ("geometry", "patch_texture")
MODES = ("colour", "texture", "geometry", "intensity", "patch_texture")
MODE_DIMENSIONS = {"colour": 4, "texture": 9, "intensity": 3, "geometry": 4}
DEFAULT_FEATURE_PARAMS = {
    "texture_scales_px": DEFAULT_SCALES_PX,
    "texture_windows_px": DEFAULT_WINDOWS_PX,
    "intensity_window_px": 15,
    "lbp_radii_px": (),  # patch_texture: uniform-LBP histograms at these radii (none by default)
    "context_px": 0,  # patch_texture: also the features over this window around each pixel (0: none)
}
_TUPLE_PARAMS = ("texture_scales_px", "texture_windows_px", "intensity_window_px", "lbp_radii_px")


def mode_dimension(mode: str, feature_params: dict | None = None) -> int:
    """Number of features of a mode under the given feature parameters."""
    params = dict(DEFAULT_FEATURE_PARAMS, **(feature_params or {}))
    if mode == "texture":
        return 3 * len(params["texture_scales_px"])
    if mode == "intensity":
        w = params["intensity_window_px"]
        return 1 + 2 * (1 if np.isscalar(w) else len(w))
    if mode == "patch_texture":
        base = 2 * (mode_dimension("texture", params) + mode_dimension("intensity", params))
        lbp = sum(lbp_n_codes(r) for r in params["lbp_radii_px"])
        return (base + lbp) * (2 if params["context_px"] else 1)
    if mode not in MODE_DIMENSIONS:
        raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
    return MODE_DIMENSIONS[mode]


def pixel_features(image, modes, feature_params: dict | None = None) -> dict:
    """{mode: (H, W, d) float32} for the pixel modes among ``modes`` of an RGB or gray image."""
    params = dict(DEFAULT_FEATURE_PARAMS, **(feature_params or {}))
    out = {}
    for mode in modes:
        if mode == "colour":
            out[mode] = hsv_features(image)
        elif mode == "texture":
            out[mode] = haar_features(image, params["texture_scales_px"], params["texture_windows_px"])
        elif mode == "intensity":
            out[mode] = intensity_features(image, params["intensity_window_px"])
        elif mode not in PATCH_MODES:
            raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
    return out


def check_feature_params(feature_params: dict | None) -> dict:
    """The defaults updated with ``feature_params``, sequences as tuples; ValueError on bad
    LBP radii or context window (the other entries are checked where they are used)."""
    params = dict(DEFAULT_FEATURE_PARAMS, **(feature_params or {}))
    for key in _TUPLE_PARAMS:
        if isinstance(params[key], (list, tuple)):
            params[key] = tuple(params[key])
    radii = params["lbp_radii_px"]
    if not isinstance(radii, tuple) or any(int(r) != r or r < 1 for r in radii) or len(set(radii)) != len(radii):
        raise ValueError(f"lbp_radii_px must be distinct positive integers (px); got {radii!r}")
    params["lbp_radii_px"] = tuple(int(r) for r in radii)
    c = params["context_px"]
    if int(c) != c or c < 0:
        raise ValueError(f"context_px must be an integer >= 0 (px; 0 = no context); got {c!r}")
    params["context_px"] = int(c)
    return params


def patch_texture_features(image, patch_index, n_patches: int, feature_params: dict | None = None,
                           pixel: dict | None = None) -> np.ndarray:
    """(n_patches, d) ``patch_texture`` features (reusing ``pixel`` features when already computed).

    Columns: per-patch mean and std of the texture and intensity pixel features; then, if
    ``lbp_radii_px`` is set, the patch's uniform-LBP histogram per radius
    (:func:`classifiers.patch_context.lbp_histograms`); then, if ``context_px`` > 0, the same
    over a ``context_px`` window around every pixel: context mean and context std of the texture
    and intensity features (:func:`~classifiers.patch_context.context_statistics`) and the
    context LBP histograms.
    """
    return patch_texture_feature_sets(image, [(patch_index, n_patches)], feature_params, pixel)[0]


def patch_texture_feature_sets(image, grids, feature_params: dict | None = None, pixel: dict | None = None) -> list:
    """:func:`patch_texture_features` of one image for several patch grids ``[(patch_index,
    n_patches), ...]`` (e.g. tile grids shifted against each other), the per-pixel fields (Haar,
    intensity, LBP codes, context filters) computed once for all of them: one (n_patches, d)
    array per grid, each equal to :func:`patch_texture_features` of that grid alone."""
    params = check_feature_params(feature_params)
    pixel = dict(pixel or {})
    need = [m for m in ("texture", "intensity") if m not in pixel]
    if need:
        pixel.update(pixel_features(image, need, params))
    stacked = np.concatenate([pixel["texture"], pixel["intensity"]], axis=-1)
    radii, context = params["lbp_radii_px"], params["context_px"]
    codes = [lbp_codes(gray_intensity(image), r) for r in radii]  # (H, W) per radius, once
    context_stats = np.concatenate(local_mean_std(stacked, (context,))[0], axis=2) if context else None
    context_lbp = [_box_mean(_one_hot(c, lbp_n_codes(r)), context) for c, r in zip(codes, radii)] if context else []
    out = []
    for patch_index, n_patches in grids:
        blocks = [patch_feature_statistics(stacked, patch_index, n_patches)]
        if radii:
            blocks.append(_lbp_fractions(codes, radii, patch_index, n_patches))
        if context:
            blocks.append(patch_means(context_stats, patch_index, n_patches))
            if radii:
                blocks.append(np.hstack([patch_means(f, patch_index, n_patches) for f in context_lbp]))
        out.append(blocks[0] if len(blocks) == 1 else np.hstack(blocks))
    return out


def _one_hot(codes, n_codes) -> np.ndarray:
    return (codes[..., None] == np.arange(n_codes)).astype(np.float32)


def _box_mean(field, window_px: int) -> np.ndarray:
    """Mean over the ``window_px`` square centred on every pixel (reflect-101), float32, as
    :func:`classifiers.patch_context.context_means` filters (at most 128 channels at once)."""
    import cv2

    f = np.ascontiguousarray(field, dtype=np.float32)
    out = np.empty_like(f)
    for j0 in range(0, f.shape[2], 128):
        part = np.ascontiguousarray(f[..., j0:j0 + 128])
        out[..., j0:j0 + 128] = cv2.boxFilter(part, cv2.CV_32F, (window_px, window_px),
                                              borderType=cv2.BORDER_REFLECT_101).reshape(part.shape)
    return out


def _lbp_fractions(codes, radii, patch_index, n_patches: int) -> np.ndarray:
    """(n_patches, sum(8 R + 2)): per patch the fraction of its pixels holding each LBP code
    (NaN rows for patches without pixels), as :func:`classifiers.patch_context.lbp_histograms`."""
    idx = np.asarray(patch_index).reshape(-1)
    use = idx >= 0
    size = np.bincount(idx[use], minlength=n_patches).astype(np.float64)
    blocks = []
    for c, r in zip(codes, radii):
        nb = lbp_n_codes(r)
        counts = np.bincount(idx[use] * nb + c.reshape(-1)[use], minlength=n_patches * nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            blocks.append(counts.reshape(n_patches, nb) / size[:, None])
    own = np.hstack(blocks)
    own[size == 0] = np.nan
    return own


def _check_modes(modes) -> tuple[str, ...]:
    if isinstance(modes, str):
        modes = tuple(m.strip() for m in modes.split(",") if m.strip())
    modes = tuple(modes)
    unknown = [m for m in modes if m not in MODES]
    if not modes or unknown or len(set(modes)) != len(modes):
        raise ValueError(f"modes must be distinct names among {MODES}; got {modes}")
    return modes


class VisualClassifier(ParamsMixin):
    """Per-mode SVMs over colour, texture, intensity and geometry, fused per patch.

    Parameters
    ----------
    classes : sequence of str
        Terrain class names; class index i is ``classes[i]``.
    modes : sequence of str
        The modes to use, among ``MODES``. Default colour, texture, geometry (the paper's).
    kernel, degree, C, gamma, coef0 :
        Passed to every mode's :class:`~classifiers.svm.LibsvmClassifier` (pixel modes need
        linear or degree-1/2 polynomial kernels, which :class:`PixelSVM` can compile; patch
        modes may also use "rbf"). ``kernel`` and ``C`` may be dicts {mode: value}.
    floor : float
        Likelihood floor of the log-space fusion.
    feature_params : dict
        Texture scales and windows and the intensity window (see ``DEFAULT_FEATURE_PARAMS``).
    class_prior : sequence of float or None
        Prior class probabilities multiplied into the fused likelihood (None: uniform, as in
        the paper). Each mode's SVM is trained on (roughly) balanced samples, so this is where
        known class frequencies enter.
    neighbour_weight : float
        Spatial smoothing of the fused evidence (0: none, the paper's independent patches): a
        patch's summed mode log-likelihood plus this weight times the mean of those of the
        patches that touch it in the image (8-connected pixels), then the prior.
    random_state : int or None
        Seed of LIBSVM's probability cross-validation. Pass an int for reproducible output
        across multiple function calls.
    """

    def __init__(self, classes, modes=("colour", "texture", "geometry"), kernel="poly", degree=2, C=1.0,
                 gamma="scale", coef0=1.0, floor=DEFAULT_FLOOR, feature_params=None, class_prior=None,
                 neighbour_weight=0.0, random_state=None):
        self.classes = classes
        self.modes = modes
        self.kernel = kernel
        self.degree = degree
        self.C = C
        self.gamma = gamma
        self.coef0 = coef0
        self.floor = floor
        self.feature_params = feature_params
        self.class_prior = class_prior
        self.neighbour_weight = neighbour_weight
        self.random_state = random_state

    _PARAM_NAMES = ("classes", "modes", "kernel", "degree", "C", "gamma", "coef0", "floor", "feature_params",
                    "class_prior", "neighbour_weight", "random_state")


    # -- training ------------------------------------------------------------------------------

    def _class_indices(self, y, mode) -> np.ndarray:
        y = np.asarray(y)
        k = len(self.classes_)
        if y.dtype.kind in "iu":
            if y.size and (y.min() < 0 or y.max() >= k):
                bad = y[(y < 0) | (y >= k)][0]
                raise ValueError(f"{mode} samples: y must be class indices in 0..{k - 1} ({list(self.classes_)}); got {int(bad)}")
            return y.astype(np.int64)
        lookup = {name: i for i, name in enumerate(self.classes_)}
        unknown = sorted({str(v) for v in y.tolist()} - set(lookup))
        if unknown:
            raise ValueError(f"{mode} samples: y must be class names among {list(self.classes_)}; got unknown class {unknown[0]!r}")
        return np.array([lookup[str(v)] for v in y.tolist()], dtype=np.int64)

    def fit(self, samples: dict) -> "VisualClassifier":
        """Train one SVM per mode from ``samples = {mode: (X (n, d), y (n,))}``.

        ``y`` holds class indices into ``classes`` or class names. Modes of ``modes`` absent
        from ``samples`` (or with fewer than two classes) are left untrained and skipped at
        prediction; at least one mode must be trainable.
        """
        classes = [str(c) for c in self.classes]
        if len(classes) < 2 or len(set(classes)) != len(classes):
            raise ValueError(f"classes must be at least two distinct names; got {classes}")
        modes = _check_modes(self.modes)
        if not isinstance(samples, dict):
            raise ValueError(f"samples must be a dict {{mode: (X, y)}}; got {type(samples).__name__}")
        extra = [m for m in samples if m not in modes]
        if extra:
            raise ValueError(f"samples must be keyed by this classifier's modes {modes}; got other mode(s) {extra}")
        self.classes_ = np.array(classes)
        self.modes_ = modes
        self.feature_params_ = check_feature_params(self.feature_params)
        w = self.neighbour_weight
        if not (isinstance(w, (int, float, np.floating, np.integer)) and np.isfinite(w) and w >= 0):
            raise ValueError(f"neighbour_weight must be a finite number >= 0; got {w!r}")
        self.class_prior_ = None
        if self.class_prior is not None:
            prior = np.asarray(self.class_prior, dtype=np.float64)
            if prior.shape != (len(classes),) or not np.all(prior > 0):
                raise ValueError(f"class_prior must be {len(classes)} positive numbers; got {self.class_prior!r}")
            self.class_prior_ = prior / prior.sum()
        self.svms_ = {}
        self.mode_classes_ = {}
        self.n_samples_ = {}
        for mode in modes:
            if mode not in samples:
                continue
            X, y = samples[mode]
            X = np.asarray(X, dtype=np.float64)
            dim = mode_dimension(mode, self.feature_params_)
            if X.ndim != 2 or X.shape[1] != dim:
                raise ValueError(f"{mode} samples: X must be (n, {dim}); got shape {X.shape}")
            y_idx = self._class_indices(y, mode)
            if y_idx.shape != (X.shape[0],):
                raise ValueError(f"{mode} samples: y must have one label per row of X ({X.shape[0]}); got shape {y_idx.shape}")
            finite = np.isfinite(X).all(axis=1)
            X, y_idx = X[finite], y_idx[finite]
            present = np.unique(y_idx)
            if present.size < 2:
                continue
            C = self.C.get(mode, 1.0) if isinstance(self.C, dict) else self.C
            kernel = self.kernel.get(mode, "poly") if isinstance(self.kernel, dict) else self.kernel
            if mode in PIXEL_MODES and not compilable(kernel, self.degree):
                raise ValueError(f"kernel must be 'linear' or degree-1/2 'poly' for pixel mode {mode!r} (compiled per pixel); "
                                 f"got kernel={kernel!r}, degree={self.degree}")
            svm = LibsvmClassifier(kernel=kernel, degree=self.degree, C=C, gamma=self.gamma,
                                   coef0=self.coef0, random_state=self.random_state)
            svm.fit(X, y_idx)
            self.svms_[mode] = svm
            self.mode_classes_[mode] = np.asarray(svm.classes_, dtype=np.int64)
            self.n_samples_[mode] = {str(self.classes_[c]): int((y_idx == c).sum()) for c in present}
        if not self.svms_:
            raise ValueError(
                f"samples must hold at least two classes for one of the modes {modes} to train; got none that do"
            )
        self._compile()
        return self

    def _compile(self) -> None:
        self._pixel_svms = {m: PixelSVM(s) for m, s in self.svms_.items() if m in PIXEL_MODES}
        # patch modes with a compilable kernel too: same probabilities (to 1e-13), no LIBSVM
        # call per frame (2256 geometry patches: 3 ms -> 0.2 ms)
        self._compiled_svms = dict(self._pixel_svms)
        for m, s in self.svms_.items():
            if m not in self._compiled_svms and compilable(s.kernel, s.degree):
                self._compiled_svms[m] = PixelSVM(s)

    @property
    def trained_modes_(self) -> tuple[str, ...]:
        self._check_fitted()
        return tuple(m for m in self.modes_ if m in self.svms_)

    def _check_fitted(self) -> None:
        if not hasattr(self, "svms_"):
            raise NotFittedError("This VisualClassifier instance is not fitted yet. Call 'fit' first.")

    # -- prediction ----------------------------------------------------------------------------

    def _expand(self, mode, proba) -> np.ndarray:
        """Columns of a mode's SVM (the classes it saw) -> all classes (0 for the unseen)."""
        k = len(self.classes_)
        cols = self.mode_classes_[mode]
        if cols.size == k:
            return proba
        full = np.zeros(proba.shape[:-1] + (k,))
        full[..., cols] = proba
        return full

    def predict_proba_pixels(self, mode: str, features) -> np.ndarray:
        """(H, W, k) or (n, k) per-pixel probabilities of a pixel mode."""
        self._check_fitted()
        if mode not in self._pixel_svms:
            raise ValueError(f"mode must be a trained pixel mode of this classifier {self.trained_modes_}; got {mode!r}")
        features = np.asarray(features)
        d = mode_dimension(mode, self.feature_params_)
        if features.ndim not in (2, 3) or features.shape[-1] != d:
            raise ValueError(f"{mode} features must be (H, W, {d}) or (n, {d}); got shape {features.shape}")
        proba = self._pixel_svms[mode].predict_proba(features.reshape(-1, d))  # NaN rows for non-finite features
        return self._expand(mode, proba).reshape(features.shape[:-1] + (len(self.classes_),))

    def predict_proba_samples(self, mode: str, X) -> np.ndarray:
        """(n, k) probabilities of one mode for feature rows X (NaN rows for non-finite X)."""
        self._check_fitted()
        if mode not in self.svms_:
            raise ValueError(f"mode must be a trained mode of this classifier {self.trained_modes_}; got {mode!r}")
        X = np.asarray(X, dtype=np.float64)
        d = mode_dimension(mode, self.feature_params_)
        if X.ndim != 2 or X.shape[1] != d:
            raise ValueError(f"{mode} features must be (n, {d}); got shape {X.shape}")
        if mode in self._compiled_svms:  # gives NaN rows for non-finite rows itself
            return self._expand(mode, self._compiled_svms[mode].predict_proba(X))
        out = np.full((X.shape[0], len(self.mode_classes_[mode])), np.nan)
        finite = np.isfinite(X).all(axis=1)
        if finite.any():
            out[finite] = self.svms_[mode].predict_proba(X[finite])
        return self._expand(mode, out)

    def _pixel_mode_log_likelihoods(self, mode, features, idx, keep, n_patches: int) -> np.ndarray:
        """(n_patches, k) log geometric means of a pixel mode's likelihoods over each patch.

        ``idx`` is the patch of every pixel classified: all pixels (``keep`` None) or, when
        most pixels lie outside the patches (sky, range holes), only those where ``keep`` is
        True (see :meth:`mode_log_likelihoods`). Probabilities are reduced chunk by chunk as
        they are computed (never stored for the whole image). A pixel with a non-finite feature
        gets NaN probabilities (:class:`~classifiers.pixel_svm.PixelSVM`) and is not counted.
        Equal to ``patch_log_likelihoods(predict_proba_pixels(...))``.
        """
        d = mode_dimension(mode, self.feature_params_)
        if features.shape[-1] != d:
            raise ValueError(f"{mode} features must be (H, W, {d}); got shape {features.shape}")
        rows = features.reshape(-1, d)
        if keep is not None:
            if rows.strides[0] == rows.itemsize:  # feature-major (the feature images): keep it so
                rows = rows.T[:, keep].T
            else:
                rows = rows[keep]
        cols = self.mode_classes_[mode]
        means = PatchLogMeans(n_patches, cols.size, self.floor)
        for start, proba in self._pixel_svms[mode].iter_proba_chunks(rows):
            means.update(proba.T, idx[start:start + proba.shape[1]])
        ll, counts = means.result()
        if cols.size == len(self.classes_):
            return ll
        full = np.full((ll.shape[0], len(self.classes_)), np.log(self.floor))  # unseen classes: p = 0, floored
        full[:, cols] = ll
        full[counts == 0] = np.nan
        return full

    def mode_log_likelihoods(self, patch_index, n_patches: int, pixel_features: dict | None = None,
                             patch_features: dict | None = None) -> dict:
        """{mode: (n_patches, k) log-likelihood} for every trained mode with input given.

        ``pixel_features`` {mode: (H, W, d)} for pixel modes, with ``patch_index`` (H, W) the
        patch of every pixel (-1 none); ``patch_features`` {mode: (n_patches, d)} for patch
        modes (geometry; NaN rows where a patch has too few points).
        """
        self._check_fitted()
        pixel_features = pixel_features or {}
        patch_features = patch_features or {}
        patch_index = np.asarray(patch_index)
        out = {}
        idx = keep = None  # the pixels to classify, decided once for every pixel mode
        for mode in self.trained_modes_:
            if mode in PIXEL_MODES and mode in pixel_features:
                f = np.asarray(pixel_features[mode])
                if f.shape[:-1] != patch_index.shape:
                    raise ValueError(
                        f"{mode} features must be (H, W, d) with (H, W) = patch_index's {patch_index.shape}; got {f.shape}"
                    )
                if idx is None:
                    idx = patch_index.reshape(-1)
                    inside = idx >= 0
                    if np.count_nonzero(inside) < 0.75 * inside.size:  # much sky or few ranges
                        keep, idx = inside, idx[inside]  # classify only the patches' pixels
                out[mode] = self._pixel_mode_log_likelihoods(mode, f, idx, keep, n_patches)
            elif mode in PATCH_MODES and mode in patch_features:
                f = np.asarray(patch_features[mode], dtype=np.float64)
                if f.shape[0] != n_patches:
                    raise ValueError(f"{mode} patch features must have one row per patch ({n_patches}); got {f.shape}")
                out[mode] = log_likelihoods(self.predict_proba_samples(mode, f), self.floor)
        return out

    def predict_proba_patches(self, patch_index, n_patches: int, pixel_features: dict | None = None,
                              patch_features: dict | None = None, return_modes: bool = False):
        """(n_patches, k) fused probabilities (NaN rows for patches no mode could see: an empty
        patch has no likelihood, and is reported as such rather than guessed).

        With ``return_modes`` also returns {mode: (n_patches, k) probabilities} per mode.
        """
        if int(n_patches) != n_patches or n_patches < 1:
            raise ValueError(f"n_patches must be a positive integer (a frame with no patch has nothing to classify); got {n_patches}")
        per_mode = self.mode_log_likelihoods(patch_index, n_patches, pixel_features, patch_features)
        if not per_mode:
            raise ValueError(
                f"pixel_features or patch_features must give input for a trained mode {self.trained_modes_}; "
                f"got pixel features {sorted(pixel_features or {})}, patch features {sorted(patch_features or {})}"
            )
        if self.neighbour_weight:
            total, n_modes = sum_log_likelihoods(per_mode)
            total[n_modes == 0] = np.nan  # no mode saw the patch: no evidence for the neighbours
            adjacency = patch_adjacency(patch_index, n_patches)  # (H, W): which patches touch
            fused = fuse_log_likelihoods([smooth_log_likelihoods(total, adjacency, float(self.neighbour_weight))],
                                         self.class_prior_)
        else:
            fused = fuse_log_likelihoods(per_mode, self.class_prior_)
        if not return_modes:
            return fused
        return fused, {m: fuse_log_likelihoods([ll]) for m, ll in per_mode.items()}

    def predict_image(self, image, patch_index, n_patches: int, points_m=None, return_modes: bool = False,
                      geometry_features=None):
        """Fused patch probabilities for one image; geometry from ``points_m`` (H, W, 3), z up.

        Feature extraction for every trained mode the input allows: pixel modes from the image,
        geometry from the points (NaN = no range) grouped by ``patch_index``, or directly from
        ``geometry_features`` (n_patches, 4) when the caller has them
        (:func:`classifiers.geometry.frame_patch_geometry` gives them with the patch index).
        """
        self._check_fitted()
        pix = pixel_features(image, [m for m in self.trained_modes_ if m in PIXEL_MODES], self.feature_params_)
        patch = {}
        if "patch_texture" in self.svms_:
            patch["patch_texture"] = patch_texture_features(image, patch_index, n_patches, self.feature_params_, pix)
        if geometry_features is not None and "geometry" in self.svms_:
            patch["geometry"] = np.asarray(geometry_features, dtype=np.float64)
        elif points_m is not None and "geometry" in self.svms_:
            pts = np.asarray(points_m, dtype=np.float64)
            if pts.shape != tuple(np.shape(patch_index)) + (3,):
                raise ValueError(f"points_m must be (H, W, 3) matching patch_index {np.shape(patch_index)}; got {pts.shape}")
            patch["geometry"], _ = patch_geometry_features(pts.reshape(-1, 3), np.asarray(patch_index).reshape(-1), n_patches)
        return self.predict_proba_patches(patch_index, n_patches, pix, patch, return_modes)

    def predict_image_grids(self, image, grids, return_modes: bool = False) -> list:
        """:meth:`predict_image` of one image (no depth) for several patch grids ``[(patch_index,
        n_patches), ...]``, e.g. tile grids shifted against each other: the pixel features are
        computed once (:func:`patch_texture_feature_sets`). One result per grid, as
        :meth:`predict_image` gives it."""
        self._check_fitted()
        pix = pixel_features(image, [m for m in self.trained_modes_ if m in PIXEL_MODES], self.feature_params_)
        grids = [(np.asarray(idx), int(n)) for idx, n in grids]
        if "patch_texture" in self.svms_:
            sets = patch_texture_feature_sets(image, grids, self.feature_params_, pix)
        else:
            sets = [None] * len(grids)
        return [self.predict_proba_patches(idx, n, pix, {} if f is None else {"patch_texture": f}, return_modes)
                for (idx, n), f in zip(grids, sets)]

    # -- persistence ---------------------------------------------------------------------------

    def get_state(self) -> dict:
        self._check_fitted()
        params = self.get_params()
        params["classes"] = list(self.classes_)
        params["modes"] = list(self.modes_)
        params["class_prior"] = None if self.class_prior_ is None else self.class_prior_.tolist()
        return {
            "state_version": _STATE_VERSION,
            "params": params,
            "feature_params": {k: (list(v) if isinstance(v, (tuple, list)) else v) for k, v in self.feature_params_.items()},
            "svms": {m: s.get_state() for m, s in self.svms_.items()},
            "mode_classes": {m: c.tolist() for m, c in self.mode_classes_.items()},
            "n_samples": self.n_samples_,
            # how it was trained (data, patch rule, options), as the caller recorded it
            "training_info": getattr(self, "training_info_", {}),
        }

    @classmethod
    def from_state(cls, state: dict) -> "VisualClassifier":
        if not isinstance(state, dict) or state.get("state_version") != _STATE_VERSION:
            got = state.get("state_version") if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"VisualClassifier state_version must be {_STATE_VERSION}; got {got!r}")
        model = cls(**state["params"])
        model.classes_ = np.array(state["params"]["classes"])
        model.modes_ = tuple(state["params"]["modes"])
        prior = state["params"].get("class_prior")
        model.class_prior_ = None if prior is None else np.asarray(prior, dtype=np.float64)
        model.feature_params_ = check_feature_params(state["feature_params"])  # older models: no LBP, no context
        model.svms_ = {m: LibsvmClassifier.from_state(s) for m, s in state["svms"].items()}
        model.mode_classes_ = {m: np.asarray(c, dtype=np.int64) for m, c in state["mode_classes"].items()}
        model.n_samples_ = state["n_samples"]
        model.training_info_ = state.get("training_info", {})
        model._compile()
        return model

    def save(self, path) -> None:
        """Save to ``path`` (one .npz of arrays + a JSON header, written atomically; see
        :mod:`classifiers.persistence`)."""
        save_state(path, _KIND, self.get_state())

    @classmethod
    def load(cls, path) -> "VisualClassifier":
        return load_learner(cls, path, _KIND)
