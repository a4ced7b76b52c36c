"""Colour features per pixel: HSV as [sin h, cos h, s, v] (section II.C of the reference paper).

Hue is an angle, so it is represented by its sine and cosine to remove the artificial
discontinuity at 2 pi. Saturation and value are in [0, 1]. The conversion is OpenCV's
(``cv2.COLOR_RGB2HSV`` on float32 input in [0, 1]): v = max(r, g, b),
s = (v - min(r, g, b)) / v (0 where v = 0), h in degrees from the usual hexcone formula
(0 where s = 0, i.e. grey pixels have h = 0 -> sin h = 0, cos h = 1).

The conversion runs as one compiled pass from the image itself (no float copy of the image, no
interleaved HSV image) that repeats OpenCV's vector code operation by operation in float32:
``eps`` = FLT_EPSILON, ``s = (v - min) / (|v| + eps)``, ``h = (d * (60 / (v - min + eps)) + o)``
with ``d, o`` = (g - b, 0 or 360 when g < b), (b - r, 120), (r - g, 240) when the maximum is r, g,
b (first match), the multiply-add rounded once as OpenCV's fused one (here in float64, where the
product is exact, then to float32; a double rounding could differ from the fused one in rare
ties, and none occurs on 8-bit colours). The result equals ``cv2.cvtColor`` bit for bit on all
2**24 8-bit colours (checked once, exhaustively, on this machine: OpenCV 5.1, AVX-512); images
narrower than 16 px, which OpenCV converts with its scalar formula instead, still go through
OpenCV. Sine and cosine are numpy's float32 ones.
"""

from __future__ import annotations

import cv2
import numpy as np

from classifiers.images import UNIT_SCALE, gray_intensity, to_unit_float32
from classifiers.jit import jit
from classifiers.patch_context import local_mean_std

__all__ = ["COLOUR_FEATURE_NAMES", "INTENSITY_FEATURE_NAMES", "hsv_features", "intensity_features", "is_grayscale"]

COLOUR_FEATURE_NAMES = ("sin_hue", "cos_hue", "saturation", "value")


def _check_rgb(image_rgb: np.ndarray, name: str = "image_rgb") -> np.ndarray:
    image_rgb = np.asarray(image_rgb)
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.shape[0] == 0 or image_rgb.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty (H, W, 3) RGB image; got shape {image_rgb.shape}")
    return image_rgb


_FLT_EPSILON = np.float32(np.finfo(np.float32).eps)
_DEG_TO_RAD = np.float32(np.pi / 180.0)
_OPENCV_VECTOR_MIN_WIDTH = 16  # narrower rows take OpenCV's scalar formula (see module docstring)


@jit
def _hue_saturation_value(rgb, scale, out):
    """out[1] = hue in radians, out[2] = s, out[3] = v from ``rgb`` (H, 3 W) interleaved rows of
    integers or float32 times ``scale`` (float32, the same product as ``to_unit_float32``); the
    float32 operations of OpenCV's RGB2HSV vector code (module docstring)."""
    height, width = out.shape[1], out.shape[2]
    eps = _FLT_EPSILON
    to_rad = _DEG_TO_RAD
    c60 = np.float32(60.0)
    for y in range(height):
        src = rgb[y]
        hue = out[1, y]
        sat = out[2, y]
        val = out[3, y]
        for x in range(width):
            r = np.float32(src[3 * x]) * scale
            g = np.float32(src[3 * x + 1]) * scale
            b = np.float32(src[3 * x + 2]) * scale
            v = max(max(r, g), b)
            diff = v - min(min(r, g), b)
            is_r = r == v
            is_g = g == v
            d = (g - b) if is_r else ((b - r) if is_g else (r - g))
            o = (np.float32(360.0) if g < b else np.float32(0.0)) if is_r else (np.float32(120.0) if is_g else np.float32(240.0))
            rev = c60 / (diff + eps)
            h = np.float32(np.float64(d) * np.float64(rev) + np.float64(o))  # fused multiply-add
            hue[x] = h * to_rad
            sat[x] = diff / (abs(v) + eps)
            val[x] = v


def hsv_features(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W, 4) float32 per-pixel colour features [sin h, cos h, s, v].

    ``image_rgb`` is (H, W, 3) RGB, uint8 (0-255), uint16, or float in [0, 1]. Stored
    feature-major (a view of a (4, H, W) array), so that each feature is contiguous for the
    per-pixel classifiers.
    """
    image_rgb = _check_rgb(image_rgb)
    height, width = image_rgb.shape[:2]
    out = np.empty((4, height, width), dtype=np.float32)  # feature-major, see below
    if width < _OPENCV_VECTOR_MIN_WIDTH:
        hsv = cv2.cvtColor(to_unit_float32(image_rgb), cv2.COLOR_RGB2HSV)  # h in degrees
        np.multiply(hsv[..., 0], _DEG_TO_RAD, out=out[1])
        out[2] = hsv[..., 1]
        out[3] = hsv[..., 2]
    else:
        scale = UNIT_SCALE.get(image_rgb.dtype)
        if scale is not None:
            rgb = np.ascontiguousarray(image_rgb)
        else:
            rgb, scale = to_unit_float32(image_rgb), np.float32(1.0)  # raises for other dtypes
        _hue_saturation_value(rgb.reshape(height, 3 * width), scale, out)
    np.sin(out[1], out=out[0])  # hue in the cos slot, overwritten last
    np.cos(out[1], out=out[1])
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
    frames). ``g`` is the intensity of :func:`classifiers.images.gray_intensity` in [0, 1];
    ``window_px`` is one side length or a sequence of m of them; mean and standard deviation
    are over that square centred on the pixel
    (:func:`classifiers.patch_context.local_mean_std`, reflect-101 at the border).
    """
    windows = (window_px,) if np.isscalar(window_px) else tuple(window_px)
    if not windows or any(int(w) != w or w < 1 for w in windows):
        raise ValueError(f"window_px must be positive integers; got {window_px}")
    g = gray_intensity(image)
    if g.size == 0:
        raise ValueError(f"image must be non-empty; got shape {np.shape(image)}")
    channels = [g]
    for mean, std in local_mean_std(g, [int(w) for w in windows]):
        channels += [mean, std]
    return cv2.merge(channels).reshape(g.shape + (len(channels),))
