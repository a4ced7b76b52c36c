"""Texture features per pixel: undecimated Haar wavelet magnitudes, window-averaged.

Section II.C of the reference paper: Haar wavelets at scales 2, 4 and 8 px, horizontal,
vertical and diagonal coefficient magnitudes averaged over windows of 7, 9 and 11 wavelets:
9 values per pixel. The exact definition used here (also in ``docs/visual.md``):

* intensity ``g`` = OpenCV's RGB->gray (0.299 R + 0.587 G + 0.114 B), scaled to [0, 1];
* for a scale ``s`` (even, in px) let ``h = s / 2``. The wavelet at pixel (y, x) covers rows
  ``y-h .. y+h-1`` and columns ``x-h .. x+h-1``; its quadrant means are A (top-left),
  B (top-right), C (bottom-left), D (bottom-right), each the mean of ``g`` over an h x h block
  (the image is extended by reflection without repeating the edge, OpenCV's
  ``BORDER_REFLECT_101``);
* coefficients: horizontal ``H = (A + B - C - D) / 2`` (responds to horizontal edges, i.e.
  intensity changing down the image), vertical ``V = (A - B + C - D) / 2``, diagonal
  ``D = (A - B - C + D) / 2`` (so H is the mean of the top half minus the mean of the bottom
  half, V left minus right). This is the undecimated (stationary) Haar transform: at level
  j = log2(s) the ``pywt.swt2(g, "haar")`` detail coefficients equal ``2**(j-1)`` times these
  (up to sign and a shift of the grid), i.e. here every scale is normalised to mean differences;
* feature = mean of ``|coefficient|`` over a square window of ``n`` px centred on the pixel
  (``n`` = 7, 9, 11 for s = 2, 4, 8: in the undecimated transform there is one wavelet per
  pixel, so a window of n wavelets is n px wide), again with ``BORDER_REFLECT_101``.

Feature order: ``[H2, V2, D2, H4, V4, D4, H8, V8, D8]``. Every mean is a box filter
(``cv2.boxFilter``) and the coefficients one compiled pass, so the cost is O(1) per pixel and
feature, independent of the scale and the window.
"""

from __future__ import annotations

import cv2
import numpy as np

from classifiers.colour import _to_unit_float32
from classifiers.jit import jit

__all__ = ["DEFAULT_SCALES_PX", "DEFAULT_WINDOWS_PX", "texture_feature_names", "gray_intensity", "haar_features"]

DEFAULT_SCALES_PX = (2, 4, 8)
DEFAULT_WINDOWS_PX = (7, 9, 11)


def texture_feature_names(scales_px=DEFAULT_SCALES_PX) -> tuple[str, ...]:
    return tuple(f"haar_{d}{s}" for s in scales_px for d in ("h", "v", "d"))


def gray_intensity(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 intensity in [0, 1] from an (H, W, 3) RGB or (H, W) gray image."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        if image.dtype == np.uint8:
            g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
            g *= np.float32(1.0 / 255.0)
            return g
        rgb = image.astype(np.float32)
        if image.dtype == np.uint16:
            rgb *= np.float32(1.0 / 65535.0)
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    if image.ndim == 2 and (image.dtype in (np.uint8, np.uint16) or np.issubdtype(image.dtype, np.floating)):
        return _to_unit_float32(image)
    raise ValueError(
        f"image must be (H, W) gray or (H, W, 3) RGB of dtype uint8, uint16 or float; "
        f"got shape {image.shape} dtype {image.dtype}"
    )


@jit
def _haar_magnitudes(mean, h, height, width, out):
    """``out`` (3, H, W) = |H|, |V|, |D| from ``mean`` = h x h block means of g / 2 anchored at
    their top-left pixel in the image extended by h (quadrants A, B, C, D of pixel (y, x) are
    ``mean`` at (y, x), (y, x + h), (y + h, x), (y + h, x + h)); one pass, vectorised along rows."""
    for y in range(height):
        for x in range(width):
            a = mean[y, x]
            b = mean[y, x + h]
            c = mean[y + h, x]
            d = mean[y + h, x + h]
            # grouped as (A - D) +- (B - C) and (A + D) - (B + C): the same float32 roundings as
            # the OpenCV expression this replaced, so the features did not change
            ad = a - d
            bc = b - c
            out[0, y, x] = abs(ad + bc)
            out[1, y, x] = abs(ad - bc)
            out[2, y, x] = abs((a + d) - (b + c))


def haar_features(image: np.ndarray, scales_px=DEFAULT_SCALES_PX, windows_px=DEFAULT_WINDOWS_PX) -> np.ndarray:
    """(H, W, 3 * len(scales_px)) float32 window-averaged Haar magnitudes (see module docstring).

    Stored feature-major: the result is a view of a (3 * len(scales_px), H, W) array, so that
    each feature is contiguous for the per-pixel classifiers (``np.ascontiguousarray`` gives
    the pixel-major layout where needed).
    """
    g = gray_intensity(image)
    height, width = g.shape
    if height == 0 or width == 0:
        raise ValueError(f"image must be non-empty; got shape {np.shape(image)}")
    if len(scales_px) != len(windows_px) or len(scales_px) == 0:
        raise ValueError(f"scales_px and windows_px must be non-empty and of equal length; got {scales_px} and {windows_px}")
    g_half = g * np.float32(0.5)  # the 1/2 of every coefficient, applied once
    out = np.empty((3 * len(scales_px), height, width), dtype=np.float32)
    magnitudes = np.empty((3, height, width), dtype=np.float32)
    for k, (s, n) in enumerate(zip(scales_px, windows_px)):
        s, n = int(s), int(n)
        if s < 2 or s % 2:
            raise ValueError(f"Haar scales must be even and >= 2 px; got {s}")
        if n < 1:
            raise ValueError(f"averaging windows must be >= 1 px; got {n}")
        h = s // 2
        if h > min(height, width) - 1:
            raise ValueError(f"Haar scale {s} px is too large for a {height}x{width} image")
        padded = cv2.copyMakeBorder(g_half, h, h, h, h, cv2.BORDER_REFLECT_101)
        if h == 1:
            mean = padded
        else:  # mean[r, c] = mean of padded[r:r+h, c:c+h]
            mean = cv2.boxFilter(padded, cv2.CV_32F, (h, h), anchor=(0, 0), normalize=True,
                                 borderType=cv2.BORDER_REFLECT_101)
        _haar_magnitudes(mean, h, height, width, magnitudes)
        for j in range(3):
            cv2.boxFilter(magnitudes[j], cv2.CV_32F, (n, n), dst=out[3 * k + j], normalize=True,
                          borderType=cv2.BORDER_REFLECT_101)
    return np.moveaxis(out, 0, -1)
