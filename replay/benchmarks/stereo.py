"""Stereo depth check: SGBM on the Middlebury motorcycle pair against its ground-truth disparity.

``skimage.data.stereo_motorcycle()`` ships with scikit-image (no download): a rectified 741 x 500
pair from the Middlebury 2014 data set with the ground-truth disparity of the left image (inf
where unknown). The figures: coverage (fraction of ground-truth pixels that got a disparity),
bad-pixel rates (|error| > 1 px and > 2 px) among the covered pixels and over all ground-truth
pixels counting a missing disparity as bad (the Middlebury convention), mean absolute error,
and the matcher's median time, side by side with OpenCV's plain block matcher (StereoBM) as a
baseline. A second check uses the rover's own geometry: an ideal synthetic pair of flat textured
ground (:func:`ground_plane_pair`), scored by relative depth error per range bin. Run with
``tortoise bench stereo``.
"""

from __future__ import annotations

import cv2
import numpy as np

from replay.benchmarks import median_time
from agent.stereo import DEFAULT_SGBM_PARAMS, disparity_from_rectified_pair, sgbm_params

NAME = "stereo"
DESCRIPTION = "SGBM stereo: Middlebury motorcycle pair vs ground truth, and a ground plane at the rover camera geometry"

__all__ = ["NAME", "DESCRIPTION", "run", "load_motorcycle", "disparity_errors", "ground_plane_pair", "depth_errors_by_range"]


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


def ground_plane_pair(width_px=640, height_px=480, fx_px=500.0, baseline_m=0.12, height_m=0.9,
                      pitch_down_deg=25.0, seed=0):
    """A rectified pair of flat, textured ground seen by a forward camera; with its true z-depth.

    The reference geometry of the rover's camera (640 x 480, fx = 500 px, 12 cm baseline,
    0.9 m up, pitched 25 deg down). For a level camera row v sees the ground with disparity
    ``d(v) = fx * B * (cos(theta) * (v - cy) / fy + sin(theta)) / h`` (same on every column),
    so the right image is the left one shifted by d(v) per row (bilinear). Ideal data: no noise,
    no lighting change, texture everywhere. Returns (left, right, depth_true_m NaN above the horizon).
    """
    rng = np.random.default_rng(seed)
    cy = (height_px - 1) / 2
    theta = np.radians(pitch_down_deg)
    v = np.arange(height_px, dtype=np.float64)
    d = fx_px * baseline_m * (np.cos(theta) * (v - cy) / fx_px + np.sin(theta)) / height_m
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (height_px, width_px, 3)).astype(np.float32), (0, 0), 1.5)
    left = ((tex - tex.min()) / np.ptp(tex) * 255).astype(np.uint8)
    map_x = (np.arange(width_px)[None, :] + np.maximum(d, 0)[:, None]).astype(np.float32)
    map_y = np.repeat(v[:, None], width_px, axis=1).astype(np.float32)
    right = cv2.remap(left, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    with np.errstate(divide="ignore"):
        z = np.where(d > 0, fx_px * baseline_m / np.where(d > 0, d, 1.0), np.nan)
    depth = np.repeat(z[:, None], width_px, axis=1).astype(np.float32)
    return left, right, depth


def depth_errors_by_range(depth_m, depth_true_m, bins_m=((1, 2), (2, 4), (4, 8), (8, 16)), skip_cols=0) -> dict:
    """Coverage and median / 90th-percentile relative depth error per true-range bin."""
    out = {}
    for lo, hi in bins_m:
        m = (depth_true_m >= lo) & (depth_true_m < hi)
        m[:, :skip_cols] = False
        if not m.any():
            continue
        est, true = depth_m[m], depth_true_m[m]
        ok = np.isfinite(est)
        rel = np.abs(est[ok] / true[ok] - 1)
        key = f"{lo}-{hi}m"
        out[f"coverage_{key}"] = float(ok.mean())
        out[f"median_rel_error_{key}"] = float(np.median(rel)) if rel.size else float("nan")
        out[f"p90_rel_error_{key}"] = float(np.percentile(rel, 90)) if rel.size else float("nan")
    return out


def _stereo_bm_disparity(left, right, num_disparities: int, block_size: int = 15) -> np.ndarray:
    gl = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    bm = cv2.StereoBM_create(numDisparities=num_disparities, blockSize=block_size)
    raw = bm.compute(gl, gr)
    d = raw.astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    return d


def run(quick: bool = False, seed: int = 0) -> dict:
    """Measure; ``seed`` is unused (the data are fixed and the matcher is deterministic)."""
    left, right, gt = load_motorcycle()
    repeats = 3 if quick else 11
    figures: dict = {"image_px": f"{left.shape[1]}x{left.shape[0]}",
                     "gt_disparity_range_px": f"{np.nanmin(gt):.1f}-{np.nanmax(gt):.1f}"}

    timing = median_time(lambda: disparity_from_rectified_pair(left, right), repeats)
    t_sgbm, disp = timing.wall_s, timing.result
    for key, value in disparity_errors(disp, gt).items():
        figures[f"sgbm_default_{key}"] = value
    figures["sgbm_default_time_s"] = t_sgbm

    # Same matcher, search range matched to this scene (ground truth spans 7-60 px): the
    # default 128 px range leaves the leftmost 128 columns without disparity.
    ranged = {"numDisparities": 64}
    timing = median_time(lambda: disparity_from_rectified_pair(left, right, ranged), repeats)
    t_r, disp_r = timing.wall_s, timing.result
    for key, value in disparity_errors(disp_r, gt).items():
        figures[f"sgbm_nd64_{key}"] = value
    figures["sgbm_nd64_time_s"] = t_r

    nd = sgbm_params()["numDisparities"]
    timing = median_time(lambda: _stereo_bm_disparity(left, right, nd), repeats)
    t_bm, disp_bm = timing.wall_s, timing.result
    for key, value in disparity_errors(disp_bm, gt).items():
        figures[f"bm_baseline_{key}"] = value
    figures["bm_baseline_time_s"] = t_bm
    figures["sgbm_over_bm_time_ratio"] = t_sgbm / t_bm

    # rover geometry, ideal ground plane: depth error by range, and time at 640 x 480
    gl, gr, z_true = ground_plane_pair(seed=seed)
    from agent.stereo import depth_from_rectified_pair

    timing = median_time(lambda: depth_from_rectified_pair(gl, gr, 500.0, 0.12), repeats)
    t_g, z = timing.wall_s, timing.result
    for key, value in depth_errors_by_range(z, z_true, skip_cols=nd).items():
        figures[f"ground_{key}"] = value
    figures["ground_640x480_time_s"] = t_g
    figures["repeats"] = repeats
    figures["sgbm_mode"] = DEFAULT_SGBM_PARAMS["mode"]
    figures["opencv_version"] = cv2.__version__
    return figures
