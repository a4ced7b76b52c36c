"""Per-patch texture descriptors beyond mean and std, and the patches' spatial neighbourhood.

Ours, not the paper's; used by the ``patch_texture`` mode of :mod:`classifiers.visual` on
grayscale images (``docs/visual.md``, AI4Mars):

* :func:`lbp_histograms` -- local binary patterns: for each radius ``R`` (px), the uniform,
  rotation-invariant LBP of scikit-image (``P = 8 R`` neighbours on a circle of radius ``R``,
  bilinear interpolation, image extended by reflection; ``P + 2`` codes: ``P + 1`` uniform patterns numbered by their count of
  brighter-or-equal neighbours, plus one code for every non-uniform pattern), histogrammed per
  patch as fractions of the patch's pixels. Robust to brightness and contrast changes, which
  differ more between NAVCAM frames than between terrains.
* :func:`context_means` -- the same pixel fields seen over a larger window around the patch:
  per pixel the mean over a ``context_px`` square centred on it (``cv2.boxFilter``,
  ``BORDER_REFLECT_101``), then the mean over the patch's pixels. For any patch shape (image
  tiles or ground cells), so it needs no tile grid. :func:`context_statistics` applies it to
  continuous features and to their local standard deviation.
* :func:`patch_adjacency` and :func:`smooth_log_likelihoods` -- terrain is spatially coherent:
  a patch's evidence plus ``weight`` times the mean evidence of the patches that touch it.

All vectorised: box filters and ``np.bincount``; no loop over pixels or patches.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import sparse

from classifiers.patches import patch_means as _patch_means

__all__ = ["LBP_POINTS_PER_RADIUS", "lbp_n_codes", "lbp_codes", "patch_means", "lbp_histograms", "lbp_patch_histograms",
           "context_means",
           "local_mean_std", "context_statistics", "patch_adjacency", "smooth_log_likelihoods"]

LBP_POINTS_PER_RADIUS = 8
_CV_MAX_CHANNELS = 128  # OpenCV 5's limit on an image's channels (CV_CN_MAX; 512 in OpenCV 4)


def _check_index(patch_index, shape, name="field"):
    idx = np.asarray(patch_index)
    if idx.shape != tuple(shape):
        raise ValueError(f"{name} must have the leading shape of patch_index {idx.shape}; got leading shape {tuple(shape)}")
    return idx.reshape(-1)


def lbp_n_codes(radius_px: int) -> int:
    """Number of uniform LBP codes at a radius: ``P + 2`` with ``P = 8 R``."""
    return LBP_POINTS_PER_RADIUS * int(radius_px) + 2


def lbp_codes(gray, radius_px: int) -> np.ndarray:
    """(H, W) int64 uniform LBP codes 0..P+1 (``P = 8 R``) of a gray image in [0, 1].

    The intensity is rounded to 8 bits first (``rint(255 g)``): LBP compares neighbours with
    the centre, and on the 8-bit values of the camera equal pixels stay equal. The image is
    extended by ``R`` px by reflection (``BORDER_REFLECT_101``, as the texture features), so
    pixels at the border see mirrored neighbours rather than zeros.
    """
    return _lbp_codes_of_levels(_gray_levels(gray), radius_px)


def _gray_levels(gray) -> np.ndarray:
    """(H, W) uint8 ``rint(255 g)`` of a non-empty gray image in [0, 1] (clipped)."""
    g = np.asarray(gray)
    if g.ndim != 2 or g.size == 0:
        raise ValueError(f"gray must be a non-empty (H, W) image; got shape {g.shape}")
    return np.rint(np.clip(g, 0.0, 1.0) * 255.0).astype(np.uint8)


def _lbp_codes_of_levels(g8, radius_px) -> np.ndarray:
    """:func:`lbp_codes` of 8-bit gray levels (:func:`_gray_levels`)."""
    from skimage.feature import local_binary_pattern

    if int(radius_px) != radius_px or radius_px < 1:
        raise ValueError(f"LBP radius must be a positive integer (px); got {radius_px}")
    r = int(radius_px)
    if r > min(g8.shape) - 1:
        raise ValueError(f"LBP radius must be smaller than the {g8.shape[0]}x{g8.shape[1]} image; got {r} px")
    padded = cv2.copyMakeBorder(g8, r, r, r, r, cv2.BORDER_REFLECT_101)
    codes = local_binary_pattern(padded, LBP_POINTS_PER_RADIUS * r, r, "uniform")
    return codes[r:r + g8.shape[0], r:r + g8.shape[1]].astype(np.int64)


def patch_means(field, patch_index, n_patches: int) -> np.ndarray:
    """(n_patches, d) mean of an (H, W, d) field over each patch's pixels (-1: no patch);
    NaN rows for patches without pixels (:func:`classifiers.patches.patch_means`)."""
    f = np.asarray(field)
    if f.ndim != 3:
        raise ValueError(f"field must be (H, W, d); got shape {f.shape}")
    _check_index(patch_index, f.shape[:2])
    return _patch_means(f, np.asarray(patch_index), n_patches)


def _one_hot(codes, n_codes) -> np.ndarray:
    return (codes[..., None] == np.arange(n_codes)).astype(np.float32)


def lbp_histograms(gray, patch_index, n_patches: int, radii_px, context_px: int = 0) -> np.ndarray:
    """(n_patches, sum(8 R + 2)) uniform-LBP histograms per patch, one block per radius.

    Each row of a block sums to 1 (fractions of the patch's pixels with each code). With
    ``context_px`` > 0 each pixel contributes its ``context_px`` square's histogram instead of
    its own code (:func:`context_means` of the one-hot codes): the patch's surroundings.
    """
    own, context = lbp_patch_histograms(gray, patch_index, n_patches, radii_px, context_px)
    return context if context_px else own


def lbp_patch_histograms(gray, patch_index, n_patches: int, radii_px, context_px: int = 0):
    """``(own, context)``: both histograms of :func:`lbp_histograms` from one LBP pass per
    radius (``context`` is None when ``context_px`` is 0)."""
    radii = tuple(radii_px)
    if not radii:
        raise ValueError(f"radii_px must name at least one LBP radius; got {radii_px!r}")
    g8 = _gray_levels(gray)  # once for all radii
    idx = _check_index(patch_index, g8.shape, "gray")
    use = idx >= 0
    size = np.bincount(idx[use], minlength=n_patches).astype(np.float64)
    own, context = [], []
    for r in radii:
        codes = _lbp_codes_of_levels(g8, r)
        nb = lbp_n_codes(r)
        counts = np.bincount(idx[use] * nb + codes.reshape(-1)[use], minlength=n_patches * nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            own.append(counts.reshape(n_patches, nb) / size[:, None])
        if context_px:
            context.append(context_means(_one_hot(codes, nb), patch_index, n_patches, context_px))
    own = np.hstack(own)
    own[size == 0] = np.nan
    return own, (np.hstack(context) if context_px else None)


def _box_mean(field, window_px: int) -> np.ndarray:
    if int(window_px) != window_px or window_px < 1:
        raise ValueError(f"context window must be a positive integer (px); got {window_px}")
    w = int(window_px)
    f = np.ascontiguousarray(field, dtype=np.float32)

    def box(x):
        return cv2.boxFilter(x, cv2.CV_32F, (w, w), borderType=cv2.BORDER_REFLECT_101).reshape(x.shape)

    if f.ndim == 2 or f.shape[2] <= _CV_MAX_CHANNELS:
        return box(f)
    out = np.empty_like(f)
    for j0 in range(0, f.shape[2], _CV_MAX_CHANNELS):
        out[..., j0:j0 + _CV_MAX_CHANNELS] = box(np.ascontiguousarray(f[..., j0:j0 + _CV_MAX_CHANNELS]))
    return out


def local_mean_std(field, windows_px) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each window side in ``windows_px``: float32 mean and population standard deviation
    of an (H, W, d) or (H, W) field over that square centred on every pixel (``cv2.boxFilter``,
    reflect-101 at the image border), the std as ``sqrt(max(mean(f**2) - mean(f)**2, 0))``
    (``f**2`` formed once for all windows)."""
    f = np.asarray(field, dtype=np.float32)
    f_sq = f * f
    out = []
    for w in windows_px:
        mean = _box_mean(f, w)
        mean_sq = _box_mean(f_sq, w)
        out.append((mean, np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))))
    return out


def context_means(field, patch_index, n_patches: int, context_px: int) -> np.ndarray:
    """(n_patches, d): mean over each patch of the ``context_px``-square mean of an (H, W, d)
    field centred on every pixel (reflect-101 at the image border). For a tile of side t this
    is a weighted mean over the (t + context_px - 1) square around it."""
    f = np.asarray(field, dtype=np.float32)
    if f.ndim != 3:
        raise ValueError(f"field must be (H, W, d); got shape {f.shape}")
    return patch_means(_box_mean(f, context_px), patch_index, n_patches)


def context_statistics(features, patch_index, n_patches: int, context_px: int) -> np.ndarray:
    """(n_patches, 2 d) context mean and context standard deviation of (H, W, d) features:
    ``[mean_C(f)_0 .. , std_C(f)_0 ..]`` where ``mean_C`` / ``std_C`` are the mean and population
    std over the ``context_px`` square centred on a pixel, averaged over the patch's pixels."""
    f = np.asarray(features, dtype=np.float32)
    if f.ndim != 3:
        raise ValueError(f"features must be (H, W, d); got shape {f.shape}")
    ((mean, std),) = local_mean_std(f, (context_px,))
    return patch_means(np.concatenate([mean, std], axis=2), patch_index, n_patches)


def patch_adjacency(patch_index, n_patches: int) -> sparse.csr_matrix:
    """(n_patches, n_patches) symmetric 0/1 matrix: 1 where two patches hold 8-connected
    pixels (for square tiles: the 8 surrounding tiles). Pixels with index -1 join nothing."""
    idx = np.asarray(patch_index)
    if idx.ndim != 2:
        raise ValueError(f"patch_index must be (H, W); got shape {idx.shape}")
    pairs = []
    for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :]),
                 (idx[:-1, :-1], idx[1:, 1:]), (idx[:-1, 1:], idx[1:, :-1])):
        a, b = a.reshape(-1), b.reshape(-1)
        keep = (a != b) & (a >= 0) & (b >= 0)
        pairs.append(np.stack([a[keep], b[keep]]))
    p = np.concatenate(pairs, axis=1)
    if p.size and p.max() >= n_patches:
        raise ValueError(f"patch_index must be below n_patches={n_patches}; got {int(p.max())}")
    rows = np.concatenate([p[0], p[1]])
    cols = np.concatenate([p[1], p[0]])
    m = sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n_patches, n_patches))
    m.data[:] = 1.0  # duplicates summed by the constructor -> 0/1
    return m


def smooth_log_likelihoods(log_likelihood, adjacency, weight: float) -> np.ndarray:
    """``L_p + weight * mean over neighbours q of L_q`` per patch p (rows (n, k)).

    Neighbours are the nonzeros of ``adjacency`` whose rows are finite (a patch no mode saw
    carries no evidence); a patch without such neighbours keeps its own row, a NaN row stays
    NaN. Any per-row constant in ``L`` (e.g. a normaliser) does not change a patch's argmax or
    posterior, since it adds the same to every class.
    """
    L = np.asarray(log_likelihood, dtype=np.float64)
    if L.ndim != 2 or adjacency.shape != (L.shape[0], L.shape[0]):
        raise ValueError(f"log_likelihood must be (n, k) with an (n, n) adjacency; got {L.shape} and {adjacency.shape}")
    if not (np.isfinite(weight) and weight >= 0):
        raise ValueError(f"weight must be a finite number >= 0; got {weight}")
    finite = np.isfinite(L).all(axis=1)
    if weight == 0 or not finite.any():
        return L.copy()
    A = sparse.csr_matrix(adjacency) @ sparse.diags(finite.astype(np.float64))
    n_nbr = np.asarray(A.sum(axis=1)).reshape(-1)
    total = A @ np.where(finite[:, None], L, 0.0)
    out = L.copy()
    has = (n_nbr > 0) & finite
    out[has] += weight * total[has] / n_nbr[has, None]
    return out
