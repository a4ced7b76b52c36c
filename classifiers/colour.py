"""Colour features per pixel: HSV as [sin h, cos h, s, v] (section II.C of the reference paper).

Hue is an angle, so it is represented by its sine and cosine to remove the artificial
discontinuity at 2 pi. Saturation and value are in [0, 1]. The conversion is OpenCV's
(``cv2.COLOR_RGB2HSV`` on float32 input in [0, 1]): v = max(r, g, b),
s = (v - min(r, g, b)) / v (0 where v = 0), h in degrees from the usual hexcone formula
(0 where s = 0, i.e. grey pixels have h = 0 -> sin h = 0, cos h = 1).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["COLOUR_FEATURE_NAMES", "INTENSITY_FEATURE_NAMES", "hsv_features", "intensity_features", "is_grayscale"]

COLOUR_FEATURE_NAMES = ("sin_hue", "cos_hue", "saturation", "value")


def _check_rgb(image_rgb: np.ndarray, name: str = "image_rgb") -> np.ndarray:
    image_rgb = np.asarray(image_rgb)
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.shape[0] == 0 or image_rgb.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty (H, W, 3) RGB image; got shape {image_rgb.shape}")
    return image_rgb


def _to_unit_float32(image: np.ndarray) -> np.ndarray:
    if image.dtype in (np.uint8, np.uint16):
        out = image.astype(np.float32)
        out *= np.float32(1.0 / (255.0 if image.dtype == np.uint8 else 65535.0))  # in place: one array
        return out
    if np.issubdtype(image.dtype, np.floating):
        return np.ascontiguousarray(image, dtype=np.float32)
    raise ValueError(f"image dtype must be uint8, uint16 or float in [0, 1]; got {image.dtype}")


def hsv_features(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W, 4) float32 per-pixel colour features [sin h, cos h, s, v].

    ``image_rgb`` is (H, W, 3) RGB, uint8 (0-255), uint16, or float in [0, 1]. Stored
    feature-major (a view of a (4, H, W) array), so that each feature is contiguous for the
    per-pixel classifiers.
    """
    rgb = _to_unit_float32(_check_rgb(image_rgb))
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # h in degrees [0, 360), s, v in [0, 1]
    out = np.empty((4,) + rgb.shape[:2], dtype=np.float32)  # feature-major, see below
    h_rad = np.multiply(hsv[..., 0], np.float32(np.pi / 180.0), out=out[1])  # cos slot, overwritten last
    np.sin(h_rad, out=out[0])
    np.cos(h_rad, out=out[1])
    out[2] = hsv[..., 1]
    out[3] = hsv[..., 2]
    return np.moveaxis(out, 0, -1)


def is_grayscale(image_rgb: np.ndarray) -> bool:
    """True when the three channels are equal everywhere (a grayscale image stored as RGB)."""
    image_rgb = _check_rgb(image_rgb)
    return bool(np.array_equal(image_rgb[..., 0], image_rgb[..., 1]) and np.array_equal(image_rgb[..., 0], image_rgb[..., 2]))


INTENSITY_FEATURE_NAMES = ("intensity", "intensity_mean", "intensity_std")


def intensity_features(image, window_px=15) -> np.ndarray:
    """(H, W, 1 + 2 m) float32 [g, then local mean and standard deviation of g per window].

    For grayscale images, where the colour mode is unavailable, brightness and its local
    contrast are still informative (sand is brighter and smoother than bedrock on most NAVCAM
    frames). ``g`` is the intensity of :func:`classifiers.texture.gray_intensity` in [0, 1];
    ``window_px`` is one side length or a sequence of m of them; mean and standard deviation
    are over that square centred on the pixel (``cv2.BORDER_REFLECT_101``).
    """
    from classifiers.texture import gray_intensity

    windows = (window_px,) if np.isscalar(window_px) else tuple(window_px)
    if not windows or any(int(w) != w or w < 1 for w in windows):
        raise ValueError(f"window_px must be positive integers; got {window_px}")
    g = gray_intensity(image)
    if g.size == 0:
        raise ValueError(f"image must be non-empty; got shape {np.shape(image)}")
    channels = [g]
    g2 = g * g
    for w in windows:
        n = (int(w), int(w))
        mean = cv2.boxFilter(g, cv2.CV_32F, n, borderType=cv2.BORDER_REFLECT_101)
        mean_sq = cv2.boxFilter(g2, cv2.CV_32F, n, borderType=cv2.BORDER_REFLECT_101)
        channels += [mean, np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))]
    return cv2.merge(channels).reshape(g.shape + (len(channels),))
