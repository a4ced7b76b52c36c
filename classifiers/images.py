"""Image helpers shared by the per-pixel features: integer images to [0, 1], gray intensity.

Every pixel feature (:mod:`classifiers.colour`, :mod:`classifiers.texture`,
:func:`classifiers.colour.intensity_features`, the LBP codes of :mod:`classifiers.patch_context`)
reads images through these, so that an 8-bit, 16-bit or float image means the same intensities
everywhere: integers are scaled by their full scale (``UNIT_SCALE``, one float32 product per
value), floats are taken to be in [0, 1] already, and any other dtype is an error (an int32
image has no known full scale).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["UNIT_SCALE", "to_unit_float32", "gray_intensity"]

UNIT_SCALE = {np.dtype(np.uint8): np.float32(1.0 / 255.0), np.dtype(np.uint16): np.float32(1.0 / 65535.0)}
"""The float32 factor that takes each integer dtype's full scale to 1."""


def to_unit_float32(image: np.ndarray) -> np.ndarray:
    """``image`` as float32 in [0, 1]: uint8 / uint16 times ``UNIT_SCALE`` (a new array), float
    as float32 (itself when it is a contiguous float32 array); ValueError for other dtypes."""
    scale = UNIT_SCALE.get(image.dtype)
    if scale is not None:
        out = image.astype(np.float32)
        out *= scale  # in place: one array
        return out
    if np.issubdtype(image.dtype, np.floating):
        return np.ascontiguousarray(image, dtype=np.float32)
    raise ValueError(f"image dtype must be uint8, uint16 or float in [0, 1]; got {image.dtype}")


def gray_intensity(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 intensity in [0, 1] from an (H, W, 3) RGB or (H, W) gray image."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        if image.dtype == np.uint8:  # 8-bit gray levels first (OpenCV's rounding), then scaled
            return to_unit_float32(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
        return cv2.cvtColor(to_unit_float32(image), cv2.COLOR_RGB2GRAY)  # uint16 or float; other dtypes raise
    if image.ndim == 2 and (image.dtype in (np.uint8, np.uint16) or np.issubdtype(image.dtype, np.floating)):
        return to_unit_float32(image)
    raise ValueError(
        f"image must be (H, W) gray or (H, W, 3) RGB of dtype uint8, uint16 or float; "
        f"got shape {image.shape} dtype {image.dtype}"
    )
