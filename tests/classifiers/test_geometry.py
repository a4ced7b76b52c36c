import numpy as np
import pytest

from classifiers.geometry import patch_geometry_features
from classifiers.patches import cell_patch_index, tile_patch_index


def tilted_plane(slope_deg, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.random((n, 2)) * 0.6
    z = np.tan(np.radians(slope_deg)) * (0.6 * xy[:, 0] + 0.8 * xy[:, 1])
    return np.column_stack([xy, z])


@pytest.mark.parametrize("slope", [0.0, 10.0, 35.0])
def test_tilted_plane_has_known_slope_and_no_deviation(slope):
    pts = tilted_plane(slope)
    idx, cells = cell_patch_index(pts, 0.2)
    feats, counts = patch_geometry_features(pts, idx.ravel(), len(cells))
    assert len(cells) == 9 and counts.sum() == len(pts)
    np.testing.assert_allclose(feats[:, 0], slope, atol=1e-6)
    np.testing.assert_allclose(feats[:, 1], 0.0, atol=1e-12)


def test_height_statistics():
    pts = np.array([[0.01, 0.01, 0.0], [0.1, 0.01, 0.0], [0.01, 0.1, 0.0], [0.1, 0.1, 0.4]])
    feats, _ = patch_geometry_features(pts, np.zeros(4, int), 1)
    np.testing.assert_allclose(feats[0, 2], np.var([0, 0, 0, 0.4]))
    np.testing.assert_allclose(feats[0, 3], 0.4)
    assert feats[0, 1] > 0


def test_rough_patch_deviation_equals_noise_variance():
    rng = np.random.default_rng(1)
    pts = tilted_plane(0.0, 20000)
    pts[:, 2] += rng.normal(0, 0.01, len(pts))
    feats, _ = patch_geometry_features(pts, np.zeros(len(pts), int), 1)
    assert feats[0, 1] == pytest.approx(1e-4, rel=0.05)


def test_small_and_empty_patches_are_nan():
    pts = tilted_plane(5.0, 10)
    idx = np.zeros(10, int)
    idx[:2] = 1  # patch 1 has 2 points
    feats, counts = patch_geometry_features(pts, idx, 3)
    assert np.isfinite(feats[0]).all()
    assert np.isnan(feats[1]).all() and np.isnan(feats[2]).all()
    assert counts.tolist() == [8, 2, 0]


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        patch_geometry_features(np.zeros((4, 2)), np.zeros(4, int))
    with pytest.raises(ValueError, match="outside"):
        patch_geometry_features(np.zeros((4, 3)), np.full(4, 5), 2)


def test_cells_and_tiles():
    pts = np.array([[0.05, 0.05, 0], [0.25, 0.05, 0], [np.nan, 0, 0], [-0.05, 0.39, 0]])
    idx, cells = cell_patch_index(pts, 0.2)
    assert idx[2] == -1
    assert [tuple(c) for c in cells[idx[[0, 1, 3]]]] == [(0, 0), (1, 0), (-1, 1)]
    tiles, grid = tile_patch_index(5, 7, 4)
    assert grid == (2, 2) and tiles[4, 6] == 3 and tiles[0, 3] == 0
    tiles, grid = tile_patch_index(5, 7, 4, drop_partial=True)
    assert grid == (1, 1) and tiles[4, 6] == -1


@pytest.mark.parametrize("spread_m", [3.0, 5000.0])  # a dense table of the cells, or sorted keys
def test_cells_are_numbered_in_sorted_order_whatever_the_spread(spread_m):
    rng = np.random.default_rng(12)
    pts = rng.uniform(-spread_m, spread_m, (3000, 3))
    pts[rng.random(3000) < 0.1, 0] = np.nan
    idx, cells = cell_patch_index(pts, 0.2, origin_xy_m=(0.1, -0.3))
    ok = np.isfinite(pts).all(axis=1)
    expected = np.floor((pts[ok, :2] - [0.1, -0.3]) / 0.2).astype(np.int64)
    distinct = np.unique(expected, axis=0)  # sorted by (i, j)
    np.testing.assert_array_equal(cells, distinct)
    np.testing.assert_array_equal(cells[idx[ok]], expected)
    assert (idx[~ok] == -1).all()


def test_features_equal_a_per_patch_reference_far_from_the_origin():
    rng = np.random.default_rng(7)
    n, n_patches = 4000, 37
    pts = rng.normal(0, 0.05, (n, 3)) + np.array([1500.0, -800.0, 30.0])  # far from the origin
    idx = rng.integers(-1, n_patches, n)
    pts[rng.random(n) < 0.05, rng.integers(0, 3)] = np.nan
    feats, counts = patch_geometry_features(pts, idx, n_patches + 2)  # two empty patches at the end
    for p in range(n_patches + 2):
        q = pts[(idx == p) & np.isfinite(pts).all(axis=1)]
        assert counts[p] == len(q)
        if len(q) < 3:
            assert np.isnan(feats[p]).all()
            continue
        cov = np.cov(q.T, bias=True)
        evals, evecs = np.linalg.eigh(cov)
        expected = [np.degrees(np.arccos(min(1.0, abs(evecs[2, 0])))), evals[0], q[:, 2].var(), np.ptp(q[:, 2])]
        np.testing.assert_allclose(feats[p], expected, rtol=1e-7, atol=1e-12)


def test_jacobi_smallest_eigenpairs_match_lapack():
    from classifiers.geometry import _smallest_eigenpairs

    rng = np.random.default_rng(11)
    R = np.linalg.qr(rng.normal(size=(500, 3, 3)))[0]
    lam = np.sort(rng.uniform(1e-8, 1.0, (500, 3)), axis=1)
    lam[:50, 0] = 0.0  # exactly planar
    lam[50:100] = [0.3, 0.3, 0.3]  # isotropic: every vector is an eigenvector
    cov = np.einsum("nij,nj,nkj->nik", R, lam, R)
    value, normal_z = np.empty(500), np.empty(500)
    _smallest_eigenpairs(cov, np.ones(500, bool), value, normal_z)
    np.testing.assert_allclose(value, lam[:, 0], atol=1e-14)
    gap = lam[:, 1] - lam[:, 0] > 1e-3  # the eigenvector is defined
    np.testing.assert_allclose(normal_z[gap], np.abs(R[gap, 2, 0]), atol=1e-9)
    assert np.all((normal_z >= 0) & (normal_z <= 1 + 1e-12))
