"""Depth from rectified stereo pairs (agent.stereo) and the Middlebury check."""

import numpy as np
import pytest

from agent.stereo import (
    DEFAULT_SGBM_PARAMS,
    depth_from_disparity,
    depth_from_rectified_pair,
    disparity_from_rectified_pair,
    sgbm_params,
)

FX_PX = 400.0
BASELINE_M = 0.12


def _texture(h, w, seed=0):
    """Random blotchy texture, 8-bit RGB: matchable at every pixel."""
    import cv2

    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, size=(h, w, 3)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 1.2)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min()) * 255
    return smooth.astype(np.uint8)


def _pair_with_disparity(disparity_rows_px, w=320, seed=0):
    """Rectified pair whose left image has the given integer disparity on each row band.

    A point at left column x appears at right column x - d, i.e. right(x) = scene(x + d).
    """
    h = len(disparity_rows_px)
    base = _texture(h, w + 64, seed)
    left = base[:, :w].copy()
    right = np.empty_like(left)
    for y, d in enumerate(disparity_rows_px):
        right[y] = base[y, d:d + w]
    return left, right


def test_constant_disparity_recovers_depth():
    d = 24
    left, right = _pair_with_disparity([d] * 120)
    depth = depth_from_rectified_pair(left, right, FX_PX, BASELINE_M, {"numDisparities": 48})
    assert depth.dtype == np.float32 and depth.shape == left.shape[:2]
    valid = np.isfinite(depth[:, 48:])
    assert valid.mean() > 0.9
    expected = FX_PX * BASELINE_M / d
    assert np.median(depth[:, 48:][valid]) == pytest.approx(expected, rel=0.01)
    # nearly every covered pixel within 3 % of the true range
    assert np.mean(np.abs(depth[:, 48:][valid] / expected - 1) < 0.03) > 0.95


def test_two_planes_at_different_ranges():
    rows = [10] * 60 + [30] * 60
    left, right = _pair_with_disparity(rows, seed=1)
    disp = disparity_from_rectified_pair(left, right, {"numDisparities": 48})
    top, bottom = disp[5:50, 48:], disp[70:115, 48:]
    assert np.nanmedian(top) == pytest.approx(10, abs=0.25)
    assert np.nanmedian(bottom) == pytest.approx(30, abs=0.25)
    depth = depth_from_disparity(disp, FX_PX, BASELINE_M)
    assert np.nanmedian(depth[5:50, 48:]) == pytest.approx(FX_PX * BASELINE_M / 10, rel=0.02)


def test_missing_disparity_is_nan_not_a_range():
    left, right = _pair_with_disparity([20] * 80)
    depth = depth_from_rectified_pair(left, right, FX_PX, BASELINE_M)
    n = DEFAULT_SGBM_PARAMS["numDisparities"]
    assert np.all(np.isnan(depth[:, : n - 1]))  # left border: no match possible
    flat = np.full((80, 320, 3), 128, np.uint8)
    depth_flat = depth_from_rectified_pair(flat, flat, FX_PX, BASELINE_M)
    assert np.isnan(depth_flat).mean() > 0.95  # untextured: no invented ranges
    assert not np.any(depth_flat <= 0)


def test_grey_and_rgb_inputs_agree():
    left, right = _pair_with_disparity([16] * 60)
    import cv2

    gl, gr = (cv2.cvtColor(a, cv2.COLOR_RGB2GRAY) for a in (left, right))
    np.testing.assert_array_equal(
        disparity_from_rectified_pair(left, right), disparity_from_rectified_pair(gl, gr)
    )


def test_parameters_are_settable_and_validated():
    p = sgbm_params({"blockSize": 7})
    assert p["blockSize"] == 7 and p["P1"] == 8 * 49 and p["P2"] == 32 * 49
    assert sgbm_params()["mode"] == DEFAULT_SGBM_PARAMS["mode"]
    with pytest.raises(ValueError, match="numDisparities"):
        sgbm_params({"numDisparities": 50})
    with pytest.raises(ValueError, match="blockSize"):
        sgbm_params({"blockSize": 4})
    with pytest.raises(ValueError, match="unknown key.*'wls'"):
        sgbm_params({"wls": True})
    with pytest.raises(ValueError, match="mode"):
        sgbm_params({"mode": "fast"})
    # minDisparity shifts the search window: a 20 px scene is out of range for [32, 80)
    left, right = _pair_with_disparity([20] * 60)
    disp = disparity_from_rectified_pair(left, right, {"minDisparity": 32, "numDisparities": 48})
    assert np.isfinite(disp).mean() < 0.2 or np.nanmedian(disp) >= 32


def test_bad_inputs_name_the_problem():
    left, right = _pair_with_disparity([16] * 40)
    with pytest.raises(ValueError, match="same size"):
        disparity_from_rectified_pair(left, right[:, :-2])
    with pytest.raises(ValueError, match="8-bit"):
        disparity_from_rectified_pair(left.astype(np.float32), right.astype(np.float32))
    with pytest.raises(ValueError, match="baseline_m"):
        depth_from_rectified_pair(left, right, FX_PX, 0.0)
    with pytest.raises(ValueError, match="fx_px"):
        depth_from_rectified_pair(left, right, -1.0, BASELINE_M)


def test_deterministic():
    left, right = _pair_with_disparity([18] * 50, seed=3)
    a = depth_from_rectified_pair(left, right, FX_PX, BASELINE_M)
    b = depth_from_rectified_pair(left, right, FX_PX, BASELINE_M)
    np.testing.assert_array_equal(a, b)


def test_middlebury_motorcycle_check():
    """The documented check runs on the pair bundled with scikit-image, with sane errors."""
    from replay.benchmarks import stereo as bench

    figures = bench.run(quick=True, seed=0)
    assert 0.7 < figures["sgbm_default_coverage"] <= 1.0
    assert figures["sgbm_default_bad2_covered"] < 0.10
    assert figures["sgbm_default_mae_px"] < 2.0
    # SGBM beats the plain block matcher it is benchmarked against
    assert figures["sgbm_default_bad2_all"] < figures["bm_baseline_bad2_all"]


def test_ground_plane_at_rover_geometry():
    """Flat textured ground seen by the reference camera: depth within ~1 % out to 8 m."""
    from replay.benchmarks.stereo import depth_errors_by_range, ground_plane_pair

    left, right, z_true = ground_plane_pair(seed=1)
    assert np.nanmin(z_true) == pytest.approx(1.05, abs=0.01)  # the closest ground in view
    z = depth_from_rectified_pair(left, right, 500.0, 0.12)
    errors = depth_errors_by_range(z, z_true, skip_cols=DEFAULT_SGBM_PARAMS["numDisparities"])
    for key in ("1-2m", "2-4m", "4-8m"):
        assert errors[f"coverage_{key}"] > 0.95
        assert errors[f"median_rel_error_{key}"] < 0.015
    # error grows with range (fixed disparity error), as stereo should
    assert errors["median_rel_error_1-2m"] < errors["median_rel_error_4-8m"]
    sky = z[np.isnan(z_true)]  # above the horizon the pair has zero disparity: no near range
    assert np.all(np.isnan(sky) | (sky > 16))
