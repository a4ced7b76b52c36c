"""Depth from rectified stereo pairs with OpenCV's semi-global block matcher (SGBM).

A traverse log may carry rectified left/right pairs instead of depth images (``frames.csv``
with ``left,right`` columns, see ``docs/log-format.md``); the log reader turns each pair into
z-depth with :func:`depth_from_rectified_pair`. The matcher is ``cv2.StereoSGBM`` (Hirschmueller's
semi-global matching, the variant shipped in core OpenCV); the WLS post-filter lives in
opencv-contrib, which headless OpenCV does not ship, so it is not used.

Depth follows from disparity ``d`` (pixels) by ``z = fx * B / d`` for a rectified pair with
focal length ``fx`` (pixels) and baseline ``B`` (metres). Pixels the matcher rejects (left
border, occlusions, failed uniqueness or left-right checks, speckles) are NaN.

Parameters are a plain dict with OpenCV's own keyword names (``DEFAULT_SGBM_PARAMS``), so a
log's manifest can record exactly what was used (manifest key ``stereo``) and a user can look
each one up in the OpenCV documentation. ``docs/stereo.md`` lists them with the error measured
on the Middlebury motorcycle pair.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "DEFAULT_SGBM_PARAMS",
    "SGBM_MODES",
    "sgbm_params",
    "disparity_from_rectified_pair",
    "depth_from_disparity",
    "depth_from_rectified_pair",
]

SGBM_MODES = {
    "SGBM": cv2.STEREO_SGBM_MODE_SGBM,
    "HH": cv2.STEREO_SGBM_MODE_HH,
    "SGBM_3WAY": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "HH4": cv2.STEREO_SGBM_MODE_HH4,
}

DEFAULT_SGBM_PARAMS: dict = {
    # Smallest disparity searched (pixels); 0 for a parallel rectified rig.
    "minDisparity": 0,
    # Disparity search range (pixels, a positive multiple of 16). The closest range seen is
    # fx * B / (minDisparity + numDisparities - 1); with fx = 500 px and B = 0.12 m, 128 px
    # reaches down to 0.47 m. The leftmost numDisparities columns get no disparity.
    "numDisparities": 128,
    # Matched block size (odd, pixels). 5 keeps thin structure; larger is smoother.
    "blockSize": 5,
    # Smoothness penalties for disparity changes of 1 px (P1) and more (P2); None means the
    # OpenCV-recommended 8 * channels * blockSize**2 and 32 * channels * blockSize**2.
    "P1": None,
    "P2": None,
    # Left-right consistency check: maximum allowed difference (pixels); -1 disables it.
    "disp12MaxDiff": 1,
    # Clip of the x-derivative prefilter.
    "preFilterCap": 63,
    # Margin (percent) by which the best cost must beat the second best.
    "uniquenessRatio": 10,
    # Speckle filter: regions smaller than this many pixels whose disparity varies by at most
    # speckleRange pixels are invalidated; 0 disables it.
    "speckleWindowSize": 100,
    "speckleRange": 2,
    # "SGBM" (5 directions), "HH" (full 8 directions, more memory), "SGBM_3WAY" (fast) or "HH4".
    "mode": "SGBM_3WAY",
}
"""The StereoSGBM parameters used unless a log or caller gives others (OpenCV keyword names)."""



def sgbm_params(params: dict | None = None) -> dict:
    """Merge ``params`` over :data:`DEFAULT_SGBM_PARAMS` and validate; P1/P2 filled in.

    Raises ``ValueError`` naming the parameter and what was expected.
    """
    p = dict(DEFAULT_SGBM_PARAMS)
    if params:
        unknown = sorted(set(params) - set(DEFAULT_SGBM_PARAMS))
        if unknown:
            raise ValueError(
                f"stereo parameters: unknown key(s) {unknown}; expected some of {sorted(DEFAULT_SGBM_PARAMS)}"
            )
        p.update(params)
    for key in ("minDisparity", "numDisparities", "blockSize", "disp12MaxDiff", "preFilterCap",
                "uniquenessRatio", "speckleWindowSize", "speckleRange"):
        value = p[key]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"stereo parameter '{key}' must be an integer; got {value!r}")
        p[key] = int(value)
    if p["numDisparities"] <= 0 or p["numDisparities"] % 16:
        raise ValueError(f"stereo parameter 'numDisparities' must be a positive multiple of 16; got {p['numDisparities']}")
    if p["blockSize"] < 1 or p["blockSize"] % 2 == 0:
        raise ValueError(f"stereo parameter 'blockSize' must be a positive odd integer; got {p['blockSize']}")
    for key in ("uniquenessRatio", "speckleWindowSize", "speckleRange", "preFilterCap"):
        if p[key] < 0:
            raise ValueError(f"stereo parameter '{key}' must be >= 0; got {p[key]}")
    mode = p["mode"]
    if isinstance(mode, str):
        if mode.upper() not in SGBM_MODES:
            raise ValueError(f"stereo parameter 'mode' must be one of {sorted(SGBM_MODES)}; got {mode!r}")
        p["mode"] = mode.upper()
    else:
        names = {v: k for k, v in SGBM_MODES.items()}
        if mode not in names:
            raise ValueError(f"stereo parameter 'mode' must be one of {sorted(SGBM_MODES)}; got {mode!r}")
        p["mode"] = names[mode]
    area = p["blockSize"] ** 2
    if p["P1"] is None:
        p["P1"] = 8 * area
    if p["P2"] is None:
        p["P2"] = 32 * area
    p["P1"], p["P2"] = int(p["P1"]), int(p["P2"])
    if not 0 <= p["P1"] < p["P2"]:
        raise ValueError(f"stereo parameters need 0 <= P1 < P2; got P1={p['P1']}, P2={p['P2']}")
    return p


def _grey(image: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be 8-bit (uint8); got {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim != 2:
        raise ValueError(f"{name} must be an (H, W, 3) RGB or (H, W) grey image; got shape {np.shape(image)}")
    return np.ascontiguousarray(a)


def disparity_from_rectified_pair(left_rgb, right_rgb, params: dict | None = None) -> np.ndarray:
    """Disparity of the left image in pixels, (H, W) float32, NaN where the matcher gave none.

    ``left_rgb`` / ``right_rgb`` are rectified 8-bit images (RGB or grey) of equal size, with
    epipolar lines along the rows and the right camera to the right of the left one.
    """
    left = _grey(left_rgb, "left image")
    right = _grey(right_rgb, "right image")
    if left.shape != right.shape:
        raise ValueError(f"left and right images must have the same size; got {left.shape} and {right.shape}")
    p = sgbm_params(params)
    matcher = cv2.StereoSGBM_create(
        minDisparity=p["minDisparity"],
        numDisparities=p["numDisparities"],
        blockSize=p["blockSize"],
        P1=p["P1"],
        P2=p["P2"],
        disp12MaxDiff=p["disp12MaxDiff"],
        preFilterCap=p["preFilterCap"],
        uniquenessRatio=p["uniquenessRatio"],
        speckleWindowSize=p["speckleWindowSize"],
        speckleRange=p["speckleRange"],
        mode=SGBM_MODES[p["mode"]],
    )
    raw = matcher.compute(left, right)  # int16, fixed point with 4 fractional bits
    disparity = raw.astype(np.float32) / 16.0
    disparity[raw < p["minDisparity"] * 16] = np.nan
    return disparity


def depth_from_disparity(disparity_px, fx_px: float, baseline_m: float) -> np.ndarray:
    """z-depth (metres, float32) ``fx * B / d``; NaN where the disparity is missing or <= 0."""
    if not (np.isfinite(fx_px) and fx_px > 0):
        raise ValueError(f"fx_px must be a positive focal length in pixels; got {fx_px!r}")
    if not (np.isfinite(baseline_m) and baseline_m > 0):
        raise ValueError(f"baseline_m must be a positive stereo baseline in metres; got {baseline_m!r}")
    d = np.asarray(disparity_px, dtype=np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.float32(fx_px * baseline_m) / d
    depth[~(d > 0)] = np.nan
    return depth.astype(np.float32, copy=False)


def depth_from_rectified_pair(left_rgb, right_rgb, fx_px: float, baseline_m: float, params: dict | None = None) -> np.ndarray:
    """z-depth of the left image, (H, W) float32 metres, NaN = no range.

    ``params`` overrides entries of :data:`DEFAULT_SGBM_PARAMS` (OpenCV StereoSGBM keyword
    names); ``fx_px`` is the rectified focal length and ``baseline_m`` the distance between the
    two optical centres.
    """
    return depth_from_disparity(disparity_from_rectified_pair(left_rgb, right_rgb, params), fx_px, baseline_m)
