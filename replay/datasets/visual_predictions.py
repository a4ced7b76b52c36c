"""Per-image outputs of a visual classifier: class maps and probability images on disk.

``STEM.png``: uint8 class index per pixel (the patch's or cell's class for every pixel of it, 255
where nothing was predicted); ``STEM.npy``: float32 H x W x k class probabilities (NaN where
nothing was predicted). The set is written atomically as a whole.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from classifiers.patches import patch_class_map

__all__ = ["pixel_maps", "write_prediction_maps"]


def pixel_maps(proba, patch_index) -> tuple[np.ndarray, np.ndarray]:
    """(class map uint8 (H, W), probabilities float32 (H, W, k)) from per-patch probabilities
    (n_patches, k; NaN rows: no prediction) and the image's patch index (-1: no patch)."""
    proba = np.asarray(proba)
    idx = np.asarray(patch_index)
    class_map = patch_class_map(idx, proba)
    pixel_proba = np.where((idx >= 0)[..., None], proba[np.maximum(idx, 0)], np.nan).astype(np.float32)
    return class_map, pixel_proba


def write_prediction_maps(model, items, patch_px: int, out_dir, progress=None, predict_px=None) -> int:
    """Classify every image of ``items`` (LabelledImage) and write its maps into ``out_dir``;
    returns the number of images. Classes are decided per ``predict_px`` cell (default: per
    ``patch_px`` tile; finer cells from shifted tile grids, :mod:`replay.datasets.visual_tiles`). The whole set is written into a temporary folder and renamed
    into place (:func:`classifiers.atomic_files.atomic_dir`): an interruption leaves the old set
    or nothing, never a mix; an existing ``out_dir`` is replaced only if it holds nothing but
    ``.png``/``.npy`` outputs. Refuses grayscale images for a model with the colour mode."""
    import cv2

    from classifiers.atomic_files import atomic_dir, replace_if_only
    from replay.datasets import visual as vd
    from replay.datasets.visual_tiles import check_predict_px, predict_patches

    predict_px = check_predict_px(patch_px, predict_px)

    out_dir = Path(out_dir)
    with atomic_dir(out_dir, replace=replace_if_only(".png", ".npy")) as out:
        for it in items:
            ps = vd.image_patches(it, len(model.classes_), predict_px)
            if "colour" in model.trained_modes_ and ps.grayscale:
                raise ValueError(f"{it.image_path}: grayscale image, but the model uses the colour mode")
            class_map, pixel_proba = pixel_maps(predict_patches(model, ps, patch_px, predict_px), ps.patch_index)
            if not cv2.imwrite(str(out / f"{it.stem}.png"), class_map):
                raise OSError(f"{out_dir / (it.stem + '.png')}: could not write")
            with open(out / f"{it.stem}.npy", "wb") as f:
                np.save(f, pixel_proba)
            if progress is not None:
                progress.update(1)
    return len(items)
