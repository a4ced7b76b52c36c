"""Which pixels make up which patch: ground cells from 3-D points, or square image tiles.

Pure geometry: points arrive in some ground frame (x, y horizontal, z up) and are binned into
square cells of ``cell_m`` on a side (20 cm in the paper); an image without depth is cut into
square tiles of ``patch_px`` pixels. Either way the result is a per-pixel patch index (-1 for
pixels in no patch) and a description of each patch.
"""

from __future__ import annotations

import numpy as np

from classifiers.jit import jit

__all__ = ["ground_cells", "cell_patch_index", "tile_patch_index", "patch_means", "patch_feature_statistics",
           "paint_patches", "patch_class_map"]


def ground_cells(points_xy_m, cell_m: float = 0.2, origin_xy_m=(0.0, 0.0)) -> np.ndarray:
    """(N, 2) int64 cell indices ``floor((xy - origin) / cell_m)``; cell (i, j) spans
    ``[origin + i cell_m, origin + (i + 1) cell_m)`` in x and likewise in y."""
    xy = np.asarray(points_xy_m, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise ValueError(f"points_xy_m must be (N, 2) (or (N, 3), z ignored); got shape {xy.shape}")
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0; got {cell_m}")
    if not np.isfinite(xy[:, :2]).all():
        raise ValueError("points_xy_m must be finite (drop points without range first); got NaN or infinite coordinates")
    return np.floor((xy[:, :2] - np.asarray(origin_xy_m, dtype=np.float64)) / cell_m).astype(np.int64)


@jit
def _cell_coordinates(flat, cell_m, ox, oy, ci, cj):
    """Cell (i, j) of every finite point into ``ci``, ``cj``; returns the validity mask and the
    bounding box ``(i_min, j_min, i_max, j_max)`` of the cells hit."""
    valid = np.zeros(flat.shape[0], dtype=np.bool_)
    i_min = j_min = np.iinfo(np.int64).max
    i_max = j_max = np.iinfo(np.int64).min
    for n in range(flat.shape[0]):
        x = flat[n, 0]
        y = flat[n, 1]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(flat[n, 2])):
            continue
        valid[n] = True
        i = np.int64(np.floor((x - ox) / cell_m))
        j = np.int64(np.floor((y - oy) / cell_m))
        ci[n] = i
        cj[n] = j
        i_min = min(i_min, i)
        i_max = max(i_max, i)
        j_min = min(j_min, j)
        j_max = max(j_max, j)
    return valid, i_min, j_min, i_max, j_max


@jit
def _dense_cell_labels(ci, cj, valid, i_min, j_min, span_j, label, patch_index):
    """Number the cells hit in row-major (i, j) order through a dense table over the bounding
    box (``label`` holds one slot per cell of the box, all -1): O(N), no sort."""
    for n in range(ci.shape[0]):
        if valid[n]:
            label[(ci[n] - i_min) * span_j + (cj[n] - j_min)] = 0
    n_cells = 0
    for key in range(label.shape[0]):
        if label[key] == 0:
            label[key] = n_cells
            n_cells += 1
    for n in range(ci.shape[0]):
        patch_index[n] = label[(ci[n] - i_min) * span_j + (cj[n] - j_min)] if valid[n] else -1
    return n_cells


def cell_patch_index(points_m, cell_m: float = 0.2, origin_xy_m=(0.0, 0.0)):
    """Per-point patch index for points of any shape (..., 3), NaN points excluded.

    Returns ``(patch_index, cells)``: ``patch_index`` has the points' leading shape, -1 where a
    point has no finite coordinates, otherwise an index into ``cells`` (P, 2) int64 — the
    distinct ground cells hit, sorted by (i, j).
    """
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim < 2 or pts.shape[-1] != 3:
        raise ValueError(f"points_m must be (..., 3); got shape {pts.shape}")
    flat = pts.reshape(-1, 3)
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0; got {cell_m}")
    ox, oy = (float(v) for v in origin_xy_m)
    ci = np.zeros(flat.shape[0], dtype=np.int64)
    cj = np.zeros(flat.shape[0], dtype=np.int64)
    valid, i_min, j_min, i_max, j_max = _cell_coordinates(flat, float(cell_m), ox, oy, ci, cj)
    patch_index = np.full(flat.shape[0], -1, dtype=np.int64)
    n_valid = int(np.count_nonzero(valid))
    if n_valid == 0:
        return patch_index.reshape(pts.shape[:-1]), np.zeros((0, 2), dtype=np.int64)
    span = (int(i_max) - int(i_min) + 1, int(j_max) - int(j_min) + 1)
    if span[0] * span[1] <= 4 * n_valid + 1024:
        label = np.full(span[0] * span[1], -1, dtype=np.int64)
        _dense_cell_labels(ci, cj, valid, i_min, j_min, span[1], label, patch_index)
        first_keys = np.flatnonzero(label >= 0)
        cells_hit = np.stack([first_keys // span[1] + i_min, first_keys % span[1] + j_min], axis=1)
    else:  # sparse: sort the 64-bit keys
        ci, cj = ci[valid], cj[valid]
        keys = ((ci - i_min) << 32) + (cj - j_min)
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        cells_hit = np.stack([ci[first], cj[first]], axis=1)
        patch_index[valid] = inverse
    return patch_index.reshape(pts.shape[:-1]), cells_hit.astype(np.int64)


def tile_patch_index(height_px: int, width_px: int, patch_px: int, drop_partial: bool = False):
    """Per-pixel tile index of an image cut into square ``patch_px`` tiles, row-major.

    Returns ``(patch_index (H, W) int64, grid (n_rows, n_cols))``. Tiles at the right and
    bottom edges are smaller when the size is not a multiple of ``patch_px``; with
    ``drop_partial`` their pixels get -1 instead.
    """
    if int(patch_px) != patch_px or patch_px < 1:
        raise ValueError(f"patch_px must be a positive integer; got {patch_px}")
    if height_px < 1 or width_px < 1:
        raise ValueError(f"image size must be positive; got {height_px}x{width_px}")
    patch_px = int(patch_px)
    if drop_partial:
        n_rows, n_cols = height_px // patch_px, width_px // patch_px
    else:
        n_rows, n_cols = -(-height_px // patch_px), -(-width_px // patch_px)
    rows = np.arange(height_px) // patch_px
    cols = np.arange(width_px) // patch_px
    index = rows[:, None] * n_cols + cols[None, :]
    if drop_partial:
        index[(rows >= n_rows)[:, None] | (cols >= n_cols)[None, :]] = -1
    return index.astype(np.int64), (n_rows, n_cols)


def _patch_sums(features, patch_index, n_patches: int, squares: bool):
    """Per-patch pixel counts (float64) and sums of (..., d) pixel features in float64 (and,
    with ``squares``, of their squares): the one pass behind :func:`patch_means` and
    :func:`patch_feature_statistics`. Pixels with index -1 are ignored."""
    f = np.asarray(features)
    idx = np.asarray(patch_index)
    if f.ndim < 2 or f.shape[:-1] != idx.shape:
        raise ValueError(f"features must be (..., d) with leading shape equal to patch_index's {idx.shape}; got {f.shape}")
    d = f.shape[-1]
    f = f.reshape(-1, d)
    idx = idx.reshape(-1)
    use = idx >= 0
    if not use.all():
        f, idx = f[use], idx[use]
    counts = np.bincount(idx, minlength=n_patches).astype(np.float64)
    sums = np.empty((n_patches, d))
    sums_sq = np.empty((n_patches, d)) if squares else None
    for j in range(d):  # one pass per feature channel
        col = f[:, j].astype(np.float64)
        sums[:, j] = np.bincount(idx, weights=col, minlength=n_patches)
        if squares:
            sums_sq[:, j] = np.bincount(idx, weights=col * col, minlength=n_patches)
    return counts, sums, sums_sq


def _per_pixel(sums, counts):
    """``sums`` (in place) divided by the pixel counts; NaN rows for patches without pixels."""
    with np.errstate(invalid="ignore", divide="ignore"):
        sums /= counts[:, None]
    sums[counts == 0] = np.nan
    return sums


def patch_means(features, patch_index, n_patches: int) -> np.ndarray:
    """(n_patches, d) mean over each patch's pixels of (..., d) pixel features, in float64;
    pixels with index -1 are ignored; NaN rows for patches without pixels. Vectorised with
    ``np.bincount``."""
    counts, sums, _ = _patch_sums(features, patch_index, n_patches, squares=False)
    return _per_pixel(sums, counts)


def patch_feature_statistics(features, patch_index, n_patches: int) -> np.ndarray:
    """(n_patches, 2 d) per-patch mean and standard deviation of (H, W, d) pixel features.

    Columns ``[mean_0 .. mean_{d-1}, std_0 .. std_{d-1}]`` (population std); NaN rows for
    patches without pixels. Pixels with index -1 are ignored.
    """
    counts, sums, sums_sq = _patch_sums(features, patch_index, n_patches, squares=True)
    mean = _per_pixel(sums, counts)
    mean_sq = _per_pixel(sums_sq, counts)
    return np.hstack([mean, np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))])


def paint_patches(patch_index, patch_values) -> np.ndarray:
    """uint8 image of each pixel's patch value (class or risk index; negative = none), 255 where
    the pixel has no patch (-1) or its patch no value: how class and risk maps are written."""
    idx = np.asarray(patch_index)
    values = np.asarray(patch_values)
    if not values.size:
        return np.full(idx.shape, 255, np.uint8)
    per_patch = np.where(values >= 0, values, 255).astype(np.uint8)
    return np.where(idx >= 0, per_patch[np.maximum(idx, 0)], 255).astype(np.uint8)


def patch_class_map(patch_index, proba) -> np.ndarray:
    """The class map of per-patch probabilities (n_patches, k; a NaN row = no prediction): each
    pixel its patch's most probable class, 255 where nothing was predicted."""
    proba = np.asarray(proba)
    ok = np.isfinite(proba).all(axis=1)
    return paint_patches(patch_index, np.where(ok, np.nan_to_num(proba).argmax(axis=1), -1))
