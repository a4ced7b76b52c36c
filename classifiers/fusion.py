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

__all__ = ["DEFAULT_FLOOR", "PatchLogMeans", "patch_log_likelihoods", "sum_log_likelihoods", "log_likelihoods",
           "fuse_log_likelihoods", "fuse"]

DEFAULT_FLOOR = 1e-6


_RESCALE_EXP = 500  # a patch's running product is kept in [2^-500, 1] by exact powers of two


@jit
def _fold_into_patch(b, factors, n_factors, counts, mantissa, exponent):
    """Multiply a product of ``n_factors`` pixel likelihoods (each >= the floor) into patch b."""
    counts[b] += n_factors
    for c in range(factors.shape[0]):
        m = mantissa[b, c] * factors[c]
        if m < 2.0 ** -_RESCALE_EXP:
            m *= 2.0 ** _RESCALE_EXP
            exponent[b, c] -= _RESCALE_EXP
        mantissa[b, c] = m


@jit
def _accumulate_patch_products(p, idx, floor, max_run, counts, mantissa, exponent):
    """Multiply each pixel's floored likelihoods into its patch's running product.

    ``p`` (m, k), ``idx`` (m,); pixels with index < 0 or a non-finite probability are skipped.
    The product is a mantissa times a power of two, rescaled exactly by 2^500 before it can
    underflow, so that one ``log`` per patch and class (in :func:`_finish_patch_means`)
    replaces one per pixel and class; the result equals the mean of the logs to rounding.
    Consecutive pixels of the same patch (runs along image rows) are first multiplied together,
    at most ``max_run`` of them (so that their product stays above 2^-399): in registers for two
    and three classes (no round trip through memory per pixel), in a small array otherwise.
    """
    k = p.shape[1]
    run = np.empty(k)
    current = -1
    n_run = 0
    if k == 2 or k == 3:
        three = k == 3
        r0 = r1 = r2 = 1.0
        for i in range(p.shape[0]):
            b = idx[i]
            if b < 0:
                continue
            v0 = p[i, 0]
            v1 = p[i, 1]
            v2 = p[i, 2] if three else 1.0
            if not (np.isfinite(v0) and np.isfinite(v1) and np.isfinite(v2)):
                continue
            if b != current or n_run == max_run:
                if n_run:
                    run[0] = r0
                    run[1] = r1
                    if three:
                        run[2] = r2
                    _fold_into_patch(current, run, n_run, counts, mantissa, exponent)
                current = b
                n_run = 0
                r0 = r1 = r2 = 1.0
            r0 *= v0 if v0 > floor else floor
            r1 *= v1 if v1 > floor else floor
            r2 *= v2 if v2 > floor else floor
            n_run += 1
        if n_run:
            run[0] = r0
            run[1] = r1
            if three:
                run[2] = r2
            _fold_into_patch(current, run, n_run, counts, mantissa, exponent)
        return
    for i in range(p.shape[0]):  # any other number of classes
        b = idx[i]
        if b < 0:
            continue
        finite = True
        for c in range(k):
            finite = finite and np.isfinite(p[i, c])
        if not finite:
            continue
        if b != current or n_run == max_run:
            if n_run:
                _fold_into_patch(current, run, n_run, counts, mantissa, exponent)
            current = b
            n_run = 0
            for c in range(k):
                run[c] = 1.0
        for c in range(k):
            v = p[i, c]
            run[c] *= v if v > floor else floor
        n_run += 1
    if n_run:
        _fold_into_patch(current, run, n_run, counts, mantissa, exponent)


@jit
def _finish_patch_means(counts, mantissa, exponent, out):
    """``out`` = log of the product / count (NaN for patches without pixels)."""
    ln2 = np.log(2.0)
    for b in range(counts.shape[0]):
        for c in range(out.shape[1]):
            if counts[b] == 0:
                out[b, c] = np.nan
            else:
                out[b, c] = (np.log(mantissa[b, c]) + exponent[b, c] * ln2) / counts[b]


class PatchLogMeans:
    """Per-patch log geometric means of pixel likelihoods, fed in chunks of pixels.

    For whole-image prediction in cache-sized chunks: the pixel probabilities of a chunk are
    folded into the patches' running products (:meth:`update`) and never stored for the whole
    image. :meth:`result` gives what :func:`patch_log_likelihoods` gives for all the pixels.
    """

    def __init__(self, n_patches: int, n_classes: int, floor: float = DEFAULT_FLOOR):
        floor = _check_floor(floor)
        if floor < 1e-30:  # the products' rescaling assumes runs of factors above 2^-399
            raise ValueError(f"floor must be at least 1e-30 for per-patch geometric means; got {floor}")
        if int(n_patches) != n_patches or n_patches < 0 or int(n_classes) != n_classes or n_classes < 1:
            raise ValueError(f"n_patches must be >= 0 and n_classes >= 1 (integers); got {n_patches}, {n_classes}")
        self.n_patches = int(n_patches)
        self.n_classes = int(n_classes)
        self.floor = floor
        self._max_run = max(1, int(399 // -np.log2(floor)))  # floor^max_run >= 2^-399
        self.counts_ = np.zeros(self.n_patches, dtype=np.int64)
        self._mantissa = np.ones((self.n_patches, self.n_classes))
        self._exponent = np.zeros((self.n_patches, self.n_classes), dtype=np.int64)

    def update(self, pixel_proba, patch_index) -> "PatchLogMeans":
        """Fold in (m, k) pixel probabilities with their (m,) patch indices (-1: no patch)."""
        p = np.asarray(pixel_proba)
        idx = np.asarray(patch_index)
        if p.ndim != 2 or p.shape[1] != self.n_classes or idx.shape != (p.shape[0],):
            raise ValueError(f"update must get (m, {self.n_classes}) probabilities and (m,) patch indices; "
                             f"got {p.shape} and {idx.shape}")
        if not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"patch_index must be integers; got dtype {idx.dtype}")
        if idx.size and idx.max() >= self.n_patches:
            raise ValueError(f"patch_index must be in [0, n_patches={self.n_patches}); got {int(idx.max())}")
        if not np.issubdtype(p.dtype, np.floating):
            p = p.astype(np.float64)
        _accumulate_patch_products(p, idx, self.floor, self._max_run, self.counts_, self._mantissa, self._exponent)
        return self

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """``(log_lik (n_patches, k), counts (n_patches,))``; NaN rows for patches without pixels."""
        out = np.empty((self.n_patches, self.n_classes))
        _finish_patch_means(self.counts_, self._mantissa, self._exponent, out)
        return out, self.counts_.copy()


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
    return PatchLogMeans(n_patches, k, floor).update(p, idx).result()


def sum_log_likelihoods(mode_log_likelihoods) -> tuple[np.ndarray, np.ndarray]:
    """Per patch, the sum of the log-likelihoods of the modes present (finite rows) and how
    many modes that is: ``(total (n_patches, k), n_modes (n_patches,))``; the naive-Bayes
    product in log space, before the prior and the normalisation."""
    arrays = list(mode_log_likelihoods.values()) if isinstance(mode_log_likelihoods, dict) else list(mode_log_likelihoods)
    if not arrays:
        raise ValueError("mode_log_likelihoods must give at least one mode; got none")
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    shape = arrays[0].shape
    if len(shape) != 2 or any(a.shape != shape for a in arrays):
        raise ValueError(f"every mode must give (n_patches, k) log-likelihoods of one shape; got {[a.shape for a in arrays]}")
    total = np.empty(shape)
    n_modes = np.empty(shape[0], dtype=np.int64)
    _sum_present_rows(np.stack(arrays), total, n_modes)
    return total, n_modes


@jit
def _sum_present_rows(logs, total, n_modes):
    """``total[b]`` = sum over modes m (in order) of ``logs[m, b]`` where that row is finite,
    ``n_modes[b]`` = how many were; ``logs`` is (modes, patches, k)."""
    M, P, k = logs.shape
    for b in range(P):
        n = 0
        for c in range(k):
            total[b, c] = 0.0
        for m in range(M):
            present = True
            for c in range(k):
                present = present and np.isfinite(logs[m, b, c])
            if present:
                n += 1
                for c in range(k):
                    total[b, c] += logs[m, b, c]
        n_modes[b] = n


@jit
def _normalise_rows(total):
    """In place: each row minus its maximum (before the exp), for :func:`fuse_log_likelihoods`."""
    for b in range(total.shape[0]):
        top = total[b, 0]
        for c in range(1, total.shape[1]):
            top = max(top, total[b, c])
        for c in range(total.shape[1]):
            total[b, c] -= top


@jit
def _scale_rows(fused, n_modes):
    """In place: each row divided by its sum; NaN rows where no mode was present."""
    for b in range(fused.shape[0]):
        if n_modes[b] == 0:
            for c in range(fused.shape[1]):
                fused[b, c] = np.nan
            continue
        total = 0.0
        for c in range(fused.shape[1]):
            total += fused[b, c]
        for c in range(fused.shape[1]):
            fused[b, c] /= total


def fuse_log_likelihoods(mode_log_likelihoods, class_prior=None) -> np.ndarray:
    """Normalised product over modes of per-patch likelihoods given as logs.

    ``class_prior`` (k,) multiplies the product when given (the naive-Bayes prior; the SVMs
    are trained on balanced samples, so their likelihoods carry no class frequencies).

    ``mode_log_likelihoods`` is a sequence (or dict) of (n_patches, k) arrays, NaN rows where
    a mode has nothing for a patch. Returns (n_patches, k) probabilities; rows with no mode at
    all are NaN.
    """
    total, n_modes = sum_log_likelihoods(mode_log_likelihoods)
    shape = total.shape
    if class_prior is not None:
        prior = np.asarray(class_prior, dtype=np.float64)
        if prior.shape != (shape[1],) or not np.all(prior > 0):
            raise ValueError(f"class_prior must be {shape[1]} positive numbers; got {class_prior!r}")
        total = total + np.log(prior / prior.sum())
    _normalise_rows(total)
    fused = np.exp(total)  # numpy's exp, as before the compiled rows
    _scale_rows(fused, n_modes)
    return fused


def fuse(mode_probabilities, floor: float = DEFAULT_FLOOR, class_prior=None) -> np.ndarray:
    """Naive-Bayes fusion of per-patch probabilities (n_patches, k) per mode (NaN = missing)."""
    arrays = list(mode_probabilities.values()) if isinstance(mode_probabilities, dict) else list(mode_probabilities)
    return fuse_log_likelihoods([log_likelihoods(a, floor) for a in arrays], class_prior)
