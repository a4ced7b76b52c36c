"""Stereo depth check: SGBM on the Middlebury motorcycle pair against its ground-truth disparity.

``skimage.data.stereo_motorcycle()`` ships with scikit-image (no download): a rectified 741 x 500
pair from the Middlebury 2014 data set with the ground-truth disparity of the left image (inf
where unknown). The figures: coverage (fraction of ground-truth pixels that got a disparity),
bad-pixel rates (|error| > 1 px and > 2 px) among the covered pixels and over all ground-truth
pixels counting a missing disparity as bad (the Middlebury convention), mean absolute error,
and the matcher's median time, side by side with OpenCV's plain block matcher (StereoBM) as a
baseline. Run with ``tortoise bench stereo``.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from replay.stereo import DEFAULT_SGBM_PARAMS, disparity_from_rectified_pair, sgbm_params

NAME = "stereo"
DESCRIPTION = "SGBM disparity on the Middlebury motorcycle pair vs ground truth (errors, coverage, time)"

__all__ = ["NAME", "DESCRIPTION", "run", "load_motorcycle", "disparity_errors"]


def load_motorcycle():
    """(left_rgb, right_rgb, disparity_gt) from scikit-image's bundled Middlebury pair; gt NaN = unknown."""
    from skimage import data

    left, right, disp = data.stereo_motorcycle()
    disp = np.asarray(disp, dtype=np.float32).copy()
    disp[~np.isfinite(disp)] = np.nan
    return left, right, disp


def disparity_errors(disparity_px: np.ndarray, disparity_gt_px: np.ndarray) -> dict:
    """Coverage, bad-pixel rates and mean absolute error of an estimate against ground truth.

    Pixels without ground truth are ignored. ``*_covered`` rates are over pixels that have both;
    ``*_all`` rates count a missing estimate as a bad pixel.
    """
    known = np.isfinite(disparity_gt_px)
    have = np.isfinite(disparity_px) & known
    err = np.abs(disparity_px[have] - disparity_gt_px[have])
    n_known = int(known.sum())
    out = {"coverage": float(have.sum() / n_known)}
    for thr in (1, 2):
        n_bad = int((err > thr).sum())
        out[f"bad{thr}_covered"] = float(n_bad / max(err.size, 1))
        out[f"bad{thr}_all"] = float((n_bad + (n_known - err.size)) / n_known)
    out["mae_px"] = float(err.mean()) if err.size else float("nan")
    out["median_abs_error_px"] = float(np.median(err)) if err.size else float("nan")
    return out


def _stereo_bm_disparity(left, right, num_disparities: int, block_size: int = 15) -> np.ndarray:
    gl = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    bm = cv2.StereoBM_create(numDisparities=num_disparities, blockSize=block_size)
    raw = bm.compute(gl, gr)
    d = raw.astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    return d


def _median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def run(quick: bool = False, seed: int = 0) -> dict:
    """Measure; ``seed`` is unused (the data are fixed and the matcher is deterministic)."""
    left, right, gt = load_motorcycle()
    repeats = 3 if quick else 11
    figures: dict = {"image_px": f"{left.shape[1]}x{left.shape[0]}",
                     "gt_disparity_range_px": f"{np.nanmin(gt):.1f}-{np.nanmax(gt):.1f}"}

    t_sgbm, disp = _median_time(lambda: disparity_from_rectified_pair(left, right), repeats)
    for key, value in disparity_errors(disp, gt).items():
        figures[f"sgbm_default_{key}"] = value
    figures["sgbm_default_time_s"] = t_sgbm

    # Same matcher, search range matched to this scene (ground truth spans 7-60 px): the
    # default 128 px range leaves the leftmost 128 columns without disparity.
    ranged = {"numDisparities": 64}
    t_r, disp_r = _median_time(lambda: disparity_from_rectified_pair(left, right, ranged), repeats)
    for key, value in disparity_errors(disp_r, gt).items():
        figures[f"sgbm_nd64_{key}"] = value
    figures["sgbm_nd64_time_s"] = t_r

    nd = sgbm_params()["numDisparities"]
    t_bm, disp_bm = _median_time(lambda: _stereo_bm_disparity(left, right, nd), repeats)
    for key, value in disparity_errors(disp_bm, gt).items():
        figures[f"bm_baseline_{key}"] = value
    figures["bm_baseline_time_s"] = t_bm
    figures["sgbm_over_bm_time_ratio"] = t_sgbm / t_bm
    figures["repeats"] = repeats
    figures["sgbm_mode"] = DEFAULT_SGBM_PARAMS["mode"]
    figures["opencv_version"] = cv2.__version__
    return figures
