"""RANSAC plane and slope (slip paper Sec. 3.1, eq. 2) on clouds with known planes and outliers."""

import math

import numpy as np
import pytest

from classifiers.slope import fit_plane_ransac, least_squares_plane, slope_deg_from_coef


def cloud(slope_deg, cross_deg=0.0, n=3000, noise_m=0.01, outlier_fraction=0.3, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(1.0, 2.0, n)
    y = rng.uniform(-0.4, 0.4, n)
    a, b = math.tan(math.radians(slope_deg)), math.tan(math.radians(cross_deg))
    z = a * x + b * y - 0.1 + rng.normal(0, noise_m, n)
    k = int(outlier_fraction * n)
    z[:k] += rng.choice([-1, 1], k) * rng.uniform(0.1, 0.8, k)  # stereo blunders: far from the plane
    return np.column_stack([x, y, z]), k


@pytest.mark.parametrize("slope", [-12.0, 0.0, 4.2, 15.6, 21.5])
def test_recovers_slope_despite_outliers(slope):
    pts, k = cloud(slope, cross_deg=3.0)
    fit = fit_plane_ransac(pts, seed=1)
    assert fit.slope_deg == pytest.approx(slope, abs=0.3)
    assert fit.cross_slope_deg == pytest.approx(3.0, abs=0.5)
    # outliers (the first k rows) are rejected, good points kept
    assert fit.inliers[:k].mean() < 0.05 and fit.inliers[k:].mean() > 0.95
    assert fit.rms_m < 0.02


def test_least_squares_alone_is_biased_by_one_sided_outliers():
    pts, k = cloud(10.0, outlier_fraction=0.0)
    pts[:300, 2] += 0.5 * (pts[:300, 0] - 1.0)  # a rock face in the far half
    ls = slope_deg_from_coef(*least_squares_plane(pts)[:2])[0]
    fit = fit_plane_ransac(pts, seed=0)
    assert abs(fit.slope_deg - 10.0) < 0.3 < abs(ls - 10.0)


def test_seeded_deterministic_and_handles_nan_and_tiny_clouds():
    pts, _ = cloud(5.0, seed=3)
    pts[::7] = np.nan
    a = fit_plane_ransac(pts, seed=4)
    b = fit_plane_ransac(pts, seed=4)
    assert a.coef == b.coef and np.array_equal(a.inliers, b.inliers)
    assert not a.inliers[::7].any()
    assert fit_plane_ransac(pts[:10], min_inliers=20) is None
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        fit_plane_ransac(np.zeros((5, 2)))


def test_subsampled_scoring_of_large_clouds_gives_the_same_slope():
    pts, _ = cloud(8.0, n=30000, seed=5)
    full = fit_plane_ransac(pts, seed=0, max_points=40000)
    sub = fit_plane_ransac(pts, seed=0, max_points=2000)
    assert sub.slope_deg == pytest.approx(full.slope_deg, abs=0.05)
    assert sub.inliers.size == pts.shape[0]


def test_local_plane_slopes_match_a_per_cell_least_squares_fit():
    from classifiers.slope import local_plane_slopes

    rng = np.random.default_rng(6)
    ii, jj = np.meshgrid(np.arange(12), np.arange(-5, 6), indexing="ij")
    cells = np.column_stack([ii.ravel(), jj.ravel()])
    keep = rng.random(len(cells)) > 0.2  # holes in what the camera saw
    cells = cells[keep]
    xy = (cells + 0.5) * 0.2
    z = np.tan(np.radians(9.0)) * xy[:, 0] + 0.05 * xy[:, 1] + 0.02 * np.sin(3 * xy[:, 0]) + rng.normal(0, 0.003, len(xy))
    centroids = np.column_stack([xy, z])
    centroids[3] = np.nan
    heading = np.radians(20.0)
    got = local_plane_slopes(cells, centroids, heading, half_width_cells=2, min_cells=6)
    for p in range(len(cells)):
        near = (np.abs(cells - cells[p]) <= 2).all(axis=1) & np.isfinite(centroids).all(axis=1)
        if near.sum() < 6:
            assert np.isnan(got[p])
            continue
        a, b, _ = least_squares_plane(centroids[near])
        assert got[p] == pytest.approx(np.degrees(np.arctan(a * np.cos(heading) + b * np.sin(heading))), abs=1e-6)
    assert local_plane_slopes(np.zeros((0, 2)), np.zeros((0, 3)), 0.0).shape == (0,)
