"""Capped per-class training sets from labelled images: the sampling both hand-trained and
self-supervised classifiers share.

:class:`ImagePatches` is one image cut into patches (its pixels' labels, each pixel's patch, the
patches' majority labels and, with depth, their geometry features);
:func:`sample_training_data` draws at most ``samples_per_class`` samples per class and mode
from any number of them, seeded. (The online agent keeps its capped sets in
:class:`memory.buffers.TrainingBuffer` instead, oldest forgotten first.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from classifiers.visual import PIXEL_MODES, patch_texture_features, pixel_features

__all__ = ["ImagePatches", "sample_training_data"]


@dataclass
class ImagePatches:
    """One image cut into patches: what training and evaluation need."""

    stem: str
    image_rgb: np.ndarray
    grayscale: bool
    labels: np.ndarray | None  # (H, W) uint8, 255 unlabelled
    patch_index: np.ndarray  # (H, W) int64, -1 none
    n_patches: int
    patch_label: np.ndarray | None  # (n_patches,) -1 unlabelled
    geometry_features: np.ndarray | None = None  # (n_patches, 4) from depth (NaN rows: too few points); None: no depth


def sample_training_data(patch_sets, n_classes: int, modes, samples_per_class: int = 400, seed: int = 0,
                         feature_params: dict | None = None, pixel_rule: str = "patch",
                         return_patch_counts: bool = False):
    """{mode: (X, y)} with up to ``samples_per_class`` samples per class and mode, seeded.

    With ``return_patch_counts`` also the number of labelled patches per class over all the
    images (counted in the first pass, for a class prior), as ``(samples, counts)``.

    ``patch_sets`` is an iterable of :class:`ImagePatches` (or a callable returning a fresh
    iterator, so images need not all stay in memory: it is traversed twice). Pixel modes sample
    pixels uniformly over all eligible pixels of a class: with ``pixel_rule="patch"`` a pixel
    is eligible when its own label and its patch's label are that class (pixels of mixed or
    unlabelled patches are not used); with ``"pixel"`` every labelled pixel is. Geometry
    samples patches (those with a label and enough points).
    """
    if samples_per_class < 1:
        raise ValueError(f"samples_per_class must be >= 1; got {samples_per_class}")
    rng = np.random.default_rng(seed)
    get = patch_sets if callable(patch_sets) else (lambda: patch_sets)
    pixel_modes = [m for m in modes if m in PIXEL_MODES]
    use_colour = "colour" in pixel_modes

    def eligible(ps: ImagePatches) -> np.ndarray:
        lab = ps.labels.reshape(-1).astype(np.int64)
        if pixel_rule == "pixel":
            return np.where(lab < n_classes, lab, -1)
        pl = np.where(ps.patch_index.reshape(-1) >= 0, ps.patch_label[np.maximum(ps.patch_index.reshape(-1), 0)], -1)
        return np.where((lab < n_classes) & (lab == pl), lab, -1)

    # pass 1: count eligible pixels and patches per class and image
    pix_counts = []
    patch_counts = np.zeros(n_classes, dtype=np.int64)
    any_gray = False
    for ps in get():
        if ps.labels is None:
            pix_counts.append(np.zeros(n_classes, dtype=np.int64))
            continue
        any_gray |= ps.grayscale
        if ps.patch_label is not None:
            patch_counts += np.bincount(ps.patch_label[ps.patch_label >= 0], minlength=n_classes)
        e = eligible(ps)
        pix_counts.append(np.bincount(e[e >= 0], minlength=n_classes))
    if use_colour and any_gray:
        raise ValueError("colour mode requested but some training images are grayscale; use --modes without colour")
    pix_counts = np.array(pix_counts).reshape(-1, n_classes)
    # choose global pixel ranks per class, then split them per image
    chosen = []  # per class: sorted ranks
    for c in range(n_classes):
        total = int(pix_counts[:, c].sum())
        chosen.append(np.sort(rng.choice(total, size=min(total, samples_per_class), replace=False)) if total else np.zeros(0, np.int64))
    offsets = np.vstack([np.zeros((1, n_classes), np.int64), np.cumsum(pix_counts, axis=0)])
    out_X = {m: [] for m in pixel_modes}
    out_y = {m: [] for m in pixel_modes}
    geo_X, geo_y = [], []
    pt_X, pt_y = [], []
    for i, ps in enumerate(get()):
        if ps.labels is None:
            continue
        pixel_feats = None  # the image's pixel-mode features, computed once if needed
        if "patch_texture" in modes and ps.patch_label is not None:
            ok = ps.patch_label >= 0
            if ok.any():
                pixel_feats = pixel_features(ps.image_rgb, pixel_modes, feature_params)
                pt_X.append(patch_texture_features(ps.image_rgb, ps.patch_index, ps.n_patches, feature_params,
                                                   pixel=pixel_feats)[ok])
                pt_y.append(ps.patch_label[ok])
        if "geometry" in modes and ps.geometry_features is not None and ps.patch_label is not None:
            feats = ps.geometry_features
            ok = (ps.patch_label >= 0) & np.isfinite(feats).all(axis=1)
            geo_X.append(feats[ok])
            geo_y.append(ps.patch_label[ok])
        if not pixel_modes:
            continue
        e = eligible(ps)
        picks, classes = [], []
        for c in range(n_classes):
            lo, hi = offsets[i, c], offsets[i + 1, c]
            ranks = chosen[c][(chosen[c] >= lo) & (chosen[c] < hi)] - lo
            if ranks.size:
                picks.append(np.flatnonzero(e == c)[ranks])
                classes.append(np.full(ranks.size, c))
        if not picks:
            continue
        picks, classes = np.concatenate(picks), np.concatenate(classes)
        if pixel_feats is None:
            pixel_feats = pixel_features(ps.image_rgb, pixel_modes, feature_params)
        for m in pixel_modes:
            f = pixel_feats[m].reshape(-1, pixel_feats[m].shape[-1])
            out_X[m].append(f[picks])
            out_y[m].append(classes)
    samples = {}
    for m in pixel_modes:
        if out_X[m]:
            samples[m] = (np.concatenate(out_X[m]).astype(np.float64), np.concatenate(out_y[m]))
    for mode, Xs, ys in (("geometry", geo_X, geo_y), ("patch_texture", pt_X, pt_y)):
        if mode not in modes or not Xs:
            continue
        X, y = np.concatenate(Xs), np.concatenate(ys)
        keep = []
        for c in range(n_classes):
            rows = np.flatnonzero(y == c)
            if rows.size > samples_per_class:
                rows = np.sort(rng.choice(rows, size=samples_per_class, replace=False))
            keep.append(rows)
        keep = np.concatenate(keep)
        samples[mode] = (X[keep], y[keep])
    return (samples, patch_counts) if return_patch_counts else samples
