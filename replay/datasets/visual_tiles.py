"""Class decisions on cells finer than the tiles a visual classifier was trained on.

A model trained on square tiles of ``patch_px`` decides one class per tile; a pixel near a tile
edge gets the class of a square it sits at the rim of. With ``tile_shifts`` n > 1 (``--tile-shifts``,
n dividing ``patch_px``; ``predict_px = patch_px / n``) the image is classified on every tile grid shifted by a
multiple of ``predict_px`` in each direction ((patch_px / predict_px)^2 grids; partial tiles at
the edges kept), and each ``predict_px`` cell gets the normalised geometric mean of the fused
probabilities of the tiles covering it (one per grid). Each cell is then judged by the tiles
centred around it, and each decision by several overlapping views. ``predict_px`` = ``patch_px``
is the one grid: each pixel its tile's class (the paper's rule).

The pixel features are computed once per image for all grids
(:meth:`classifiers.visual.VisualClassifier.predict_image_grids`).
"""

from __future__ import annotations

import numpy as np

from classifiers.patches import patch_means

__all__ = ["cell_px", "check_predict_px", "shifted_tile_grids", "predict_cells", "predict_patches"]


def cell_px(patch_px: int, tile_shifts) -> int:
    """Side of the decided cells for ``tile_shifts`` grids per direction (None or 1: the tile);
    ValueError unless ``tile_shifts`` is a positive integer dividing ``patch_px``."""
    n = 1 if tile_shifts is None else tile_shifts
    if int(n) != n or n < 1 or patch_px % int(n):
        raise ValueError(f"--tile-shifts must be a positive integer dividing --patch-px {patch_px}; got {tile_shifts}")
    return int(patch_px) // int(n)


def check_predict_px(patch_px: int, predict_px) -> int:
    """``predict_px`` (None: ``patch_px``) checked: a positive integer dividing ``patch_px``."""
    if predict_px is None:
        return int(patch_px)
    if int(predict_px) != predict_px or predict_px < 1 or patch_px % int(predict_px):
        raise ValueError(f"predict_px must be a positive integer dividing patch_px {patch_px}; got {predict_px}")
    return int(predict_px)


def shifted_tile_grids(height_px: int, width_px: int, patch_px: int, predict_px: int) -> list:
    """``[(patch_index (H, W) int64, n_tiles), ...]``: the ``patch_px`` tile grids whose tile
    edges lie ``s`` px above and left of the unshifted ones, ``s`` in 0, predict_px, ..
    (row shifts outer, column shifts inner; the first grid is the unshifted one)."""
    predict_px = check_predict_px(patch_px, predict_px)
    grids = []
    for sy in range(0, patch_px, predict_px):
        rows = (np.arange(height_px) + sy) // patch_px
        n_rows = -(-(height_px + sy) // patch_px)
        for sx in range(0, patch_px, predict_px):
            cols = (np.arange(width_px) + sx) // patch_px
            n_cols = -(-(width_px + sx) // patch_px)
            grids.append(((rows[:, None] * n_cols + cols[None, :]).astype(np.int64), n_rows * n_cols))
    return grids


def _cell_mean(probas, grids, cell_index, n_cells: int) -> np.ndarray:
    """(n_cells, k) normalised geometric mean over the grids of the covering tiles' probabilities
    (tiles without a prediction, NaN rows, left out; NaN where no grid has one)."""
    k = probas[0].shape[1]
    total = np.zeros(np.shape(cell_index) + (k,))
    n = np.zeros(np.shape(cell_index))
    for proba, (idx, _) in zip(probas, grids):
        with np.errstate(divide="ignore"):
            log_p = np.log(np.maximum(np.asarray(proba, dtype=np.float64), 1e-300))
        pix = log_p[idx]
        ok = np.isfinite(pix).all(axis=-1)
        total[ok] += pix[ok]
        n += ok
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where((n > 0)[..., None], total / n[..., None], np.nan)
    cell = patch_means(mean, cell_index, n_cells)
    cell -= np.max(cell, axis=1, keepdims=True)
    p = np.exp(cell)
    return p / p.sum(axis=1, keepdims=True)


def predict_cells(model, image, cell_index, n_cells: int, patch_px: int, predict_px: int, return_modes: bool = False):
    """Fused probabilities (n_cells, k) of the cells ``cell_index`` (H, W; normally the
    ``predict_px`` tile grid) from the shifted ``patch_px`` tile grids (module docstring); with
    ``return_modes`` also {mode: (n_cells, k)} averaged the same way."""
    image = np.asarray(image)
    grids = shifted_tile_grids(image.shape[0], image.shape[1], patch_px, predict_px)
    results = model.predict_image_grids(image, grids, return_modes=True)
    fused = _cell_mean([r[0] for r in results], grids, cell_index, n_cells)
    if not return_modes:
        return fused
    modes = {m: _cell_mean([r[1][m] for r in results], grids, cell_index, n_cells) for m in results[0][1]}
    return fused, modes


def predict_patches(model, ps, patch_px: int, predict_px: int, return_modes: bool = False):
    """Fused probabilities of an ImagePatches ``ps``: its own patches (``predict_px`` =
    ``patch_px``, or a log frame's ground cells) or, for ``predict_px`` cells of an image, from
    the shifted tile grids (:func:`predict_cells`)."""
    if predict_px == patch_px or ps.geometry_features is not None:
        return model.predict_image(ps.image_rgb, ps.patch_index, ps.n_patches, return_modes=return_modes,
                                   geometry_features=ps.geometry_features)
    return predict_cells(model, ps.image_rgb, ps.patch_index, ps.n_patches, patch_px, predict_px, return_modes)
