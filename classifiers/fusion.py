"""Naive-Bayes fusion of per-mode class likelihoods (section II.C of the reference paper).

Colour, texture and geometry are assumed conditionally independent given the terrain class,
so a patch's likelihood is the product of the per-mode likelihoods. Colour and texture are
classified per pixel; a patch's likelihood for such a mode is the geometric mean of its
pixels' likelihoods (the mean of their logs). Everything is in log space with a floor
(``floor``, default 1e-6, on every probability) so that one over-confident mode cannot zero a
class; the fused likelihoods are normalised to sum to one. Any subset of modes can be fused:
a mode missing for a patch (NaN row) is left out of that patch's product. Inputs are never
modified.
"""

from __future__ import annotations

import numpy as np

from classifiers.jit import jit

__all__ = ["DEFAULT_FLOOR", "patch_log_likelihoods", "log_likelihoods", "fuse_log_likelihoods", "fuse"]

DEFAULT_FLOOR = 1e-6


@jit
def _patch_log_geometric_means(p, idx, n_patches, floor, out):
    """``out`` (n_patches, k) = per patch, the mean over its pixels of ``log max(p, floor)``;
    returns the pixel counts (pixels with index < 0 or a non-finite probability are skipped).

    The logs of a patch's pixels are summed as the log of their product: the product is kept
    as a mantissa times a power of two (rescaled exactly by 2^900 before it can underflow), so
    that one ``log`` per patch and class replaces one per pixel and class; the result equals
    the mean of the logs to rounding (~1e-16 per pixel).
    """
    k = p.shape[1]
    counts = np.zeros(n_patches, dtype=np.int64)
    mantissa = np.ones((n_patches, k))
    exponent = np.zeros((n_patches, k), dtype=np.int64)
    tiny = 2.0 ** -900  # with floor >= 1e-30, one more factor cannot underflow
    huge = 2.0 ** 900
    for i in range(p.shape[0]):
        b = idx[i]
        if b < 0:
            continue
        finite = True
        for c in range(k):
            finite = finite and np.isfinite(p[i, c])
        if not finite:
            continue
        counts[b] += 1
        for c in range(k):
            v = p[i, c]
            m = mantissa[b, c] * (v if v > floor else floor)
            if m < tiny:
                m *= huge
                exponent[b, c] -= 900
            mantissa[b, c] = m
    ln2 = np.log(2.0)
    for b in range(n_patches):
        for c in range(k):
            if counts[b] == 0:
                out[b, c] = np.nan
            else:
                out[b, c] = (np.log(mantissa[b, c]) + exponent[b, c] * ln2) / counts[b]
    return counts


def _check_floor(floor: float) -> float:
    if not 0 < floor < 1:
        raise ValueError(f"floor must be in (0, 1); got {floor}")
    return float(floor)


def log_likelihoods(proba, floor: float = DEFAULT_FLOOR) -> np.ndarray:
    """``log(max(p, floor))``, elementwise, as float64 (NaN stays NaN)."""
    floor = _check_floor(floor)
    p = np.asarray(proba, dtype=np.float64)
    return np.log(np.maximum(p, floor))  # np.maximum keeps NaN (fmax would not)


def patch_log_likelihoods(pixel_proba, patch_index, n_patches: int, floor: float = DEFAULT_FLOOR):
    """Per-patch log geometric mean of pixel likelihoods, and the pixel count per patch.

    ``pixel_proba`` is (..., k) (for example (H, W, k)); ``patch_index`` has its leading shape,
    integer patch of every pixel, -1 for none. Pixels with non-finite probabilities are
    ignored. Returns ``(log_lik (n_patches, k), counts (n_patches,))``; patches without pixels
    have NaN rows.
    """
    p = np.asarray(pixel_proba)
    idx = np.asarray(patch_index)
    if p.ndim < 2 or p.shape[:-1] != idx.shape:
        raise ValueError(
            f"pixel_proba must be (..., k) with leading shape equal to patch_index's {idx.shape}; got {p.shape}"
        )
    if not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"patch_index must be integers; got dtype {idx.dtype}")
    k = p.shape[-1]
    p = p.reshape(-1, k)
    idx = idx.reshape(-1)
    if idx.size and idx.max() >= n_patches:
        raise ValueError(f"patch_index holds {int(idx.max())}, outside [0, n_patches={n_patches})")
    floor = _check_floor(floor)
    if floor < 1e-30:  # the product's rescaling assumes factors above 2^-120
        raise ValueError(f"floor must be at least 1e-30 for per-patch geometric means; got {floor}")
    if not np.issubdtype(p.dtype, np.floating):
        p = p.astype(np.float64)
    out = np.empty((int(n_patches), k))
    counts = _patch_log_geometric_means(p, idx, int(n_patches), floor, out)
    return out, counts


def fuse_log_likelihoods(mode_log_likelihoods, class_prior=None) -> np.ndarray:
    """Normalised product over modes of per-patch likelihoods given as logs.

    ``class_prior`` (k,) multiplies the product when given (the naive-Bayes prior; the SVMs
    are trained on balanced samples, so their likelihoods carry no class frequencies).

    ``mode_log_likelihoods`` is a sequence (or dict) of (n_patches, k) arrays, NaN rows where
    a mode has nothing for a patch. Returns (n_patches, k) probabilities; rows with no mode at
    all are NaN.
    """
    arrays = list(mode_log_likelihoods.values()) if isinstance(mode_log_likelihoods, dict) else list(mode_log_likelihoods)
    if not arrays:
        raise ValueError("fuse_log_likelihoods: no modes given")
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    shape = arrays[0].shape
    if len(shape) != 2 or any(a.shape != shape for a in arrays):
        raise ValueError(f"every mode must give (n_patches, k) log-likelihoods of one shape; got {[a.shape for a in arrays]}")
    total = np.zeros(shape)
    n_modes = np.zeros(shape[0], dtype=np.int64)
    for a in arrays:
        present = np.isfinite(a).all(axis=1)
        total[present] += a[present]
        n_modes += present
    if class_prior is not None:
        prior = np.asarray(class_prior, dtype=np.float64)
        if prior.shape != (shape[1],) or not np.all(prior > 0):
            raise ValueError(f"class_prior must be {shape[1]} positive numbers; got {class_prior!r}")
        total = total + np.log(prior / prior.sum())
    total -= total.max(axis=1, keepdims=True)
    fused = np.exp(total)
    fused /= fused.sum(axis=1, keepdims=True)
    fused[n_modes == 0] = np.nan
    return fused


def fuse(mode_probabilities, floor: float = DEFAULT_FLOOR, class_prior=None) -> np.ndarray:
    """Naive-Bayes fusion of per-patch probabilities (n_patches, k) per mode (NaN = missing)."""
    arrays = list(mode_probabilities.values()) if isinstance(mode_probabilities, dict) else list(mode_probabilities)
    return fuse_log_likelihoods([log_likelihoods(a, floor) for a in arrays], class_prior)
