"""Terrain features and learners: pure functions of arrays, and estimators with scikit-learn's verbs.

Nothing here reads logs or knows about rovers; ``memory``, ``agent`` and ``replay`` build on it.
The names below are imported on first use (``classifiers.VisualClassifier`` imports
:mod:`classifiers.visual` then), so ``import classifiers`` stays cheap: the learners pull in
numba, OpenCV, LIBSVM and scikit-learn. See ``docs/api.md`` for training and applying each
learner from Python.

Estimators (``ESTIMATORS``; each follows one contract, checked by
``tests/classifiers/test_estimator_checks.py``: ``get_params``/``set_params``,
``sklearn.base.clone``, learned state ending in ``_``, :class:`NotFittedError` before ``fit``,
inputs left unmodified, same seed same output, model files of numpy arrays + JSON):

* :class:`LibsvmClassifier` - a LIBSVM C-SVC with LIBSVM's probabilities (:mod:`classifiers.svm`)
* :class:`VibrationClassifier` - the supervisor: Welch log-PSD windows, SVM, confidence gate
* :class:`VisualClassifier` - per-mode SVMs (colour, texture, intensity, geometry, patch texture)
  fused by naive Bayes over ground patches
* :class:`SuperpixelGBDT` - gradient-boosted trees over superpixel colour and texture features
* :class:`SlipCurve` - slip as a function of slope for one terrain, batch or online

Feature functions: :func:`psd_features` (vibration windows), :func:`hsv_features`,
:func:`haar_features`, :func:`intensity_features`, :func:`gray_intensity` (per pixel),
:func:`patch_geometry_features`, :func:`frame_patch_geometry`, :func:`ray_planes`,
:func:`range_outlier_mask`, :func:`accepted_points` (per ground patch, from range),
:func:`patch_texture_features`, :func:`pixel_features` (what the visual classifier reads),
:func:`cell_patch_index`, :func:`tile_patch_index` (patches).

Model files and learned state: :func:`save_state`, :func:`load_state`, :func:`encode_state`,
:func:`decode_state`, :class:`ModelFileError` (:mod:`classifiers.persistence`).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    # estimators
    "LibsvmClassifier": "classifiers.svm",
    "VibrationClassifier": "classifiers.vibration",
    "VisualClassifier": "classifiers.visual",
    "SuperpixelGBDT": "classifiers.superpixel_gbdt",
    "SlipCurve": "classifiers.slip_curve",
    "NotFittedError": "classifiers.svm",
    "UNKNOWN": "classifiers.vibration",
    # feature functions
    "psd_features": "classifiers.vibration_features",
    "hsv_features": "classifiers.colour",
    "intensity_features": "classifiers.colour",
    "haar_features": "classifiers.texture",
    "gray_intensity": "classifiers.images",
    "patch_geometry_features": "classifiers.geometry",
    "frame_patch_geometry": "classifiers.geometry",
    "ray_planes": "classifiers.geometry",
    "range_outlier_mask": "classifiers.range_outliers",
    "accepted_points": "classifiers.range_outliers",
    "patch_texture_features": "classifiers.visual",
    "pixel_features": "classifiers.visual",
    "cell_patch_index": "classifiers.patches",
    "tile_patch_index": "classifiers.patches",
    # persistence
    "save_state": "classifiers.persistence",
    "load_state": "classifiers.persistence",
    "encode_state": "classifiers.persistence",
    "decode_state": "classifiers.persistence",
    "ModelFileError": "classifiers.persistence",
}

ESTIMATORS = ("LibsvmClassifier", "VibrationClassifier", "VisualClassifier", "SuperpixelGBDT", "SlipCurve")
"""The names of the exported learners (every one is run through the estimator checks)."""

__all__ = ["ESTIMATORS", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'classifiers' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # imported once
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
