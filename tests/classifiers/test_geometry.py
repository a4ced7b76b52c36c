import numpy as np
import pytest

from classifiers.geometry import RayPlanes, coordinate_major, frame_patch_geometry, patch_geometry_features, ray_planes
from classifiers.patches import cell_patch_index, tile_patch_index
from classifiers.range_outliers import accepted_points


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


def test_no_patch_with_enough_points_reads_no_memory_out_of_bounds(tmp_path):
    """Every patch under ``min_points``: NaN features. Run with numba's bounds checks in a
    child process (own cache), where reading a cell index not yet set raises instead of
    reading stray memory (or crashing)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import numpy as np\n"
        "from classifiers.geometry import patch_geometry_features\n"
        "rng = np.random.default_rng(0)\n"
        "for n in (1, 5, 16, 17, 40):\n"
        "    feats, counts = patch_geometry_features(rng.normal(size=(2 * n, 3)), np.arange(2 * n) % n, n)\n"
        "    assert np.isnan(feats).all() and (counts == 2).all()\n"
    )
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path))
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", code], cwd=repo, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        patch_geometry_features(np.zeros((4, 2)), np.zeros(4, int))
    with pytest.raises(ValueError, match=r"patch_index must be in \[0, n_patches="):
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


@pytest.mark.parametrize("offset", [(1500.0, -800.0, 30.0), (2.0e5, -3.0e4, -4000.0)])
def test_features_equal_a_per_patch_reference_far_from_the_origin(offset):
    rng = np.random.default_rng(7)
    n, n_patches = 4000, 37
    pts = rng.normal(0, 0.05, (n, 3)) * [1.0, 1.0, 0.2] + np.array(offset)  # far from the origin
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
    from classifiers.geometry_kernels import _smallest_eigenpairs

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
    # cells are decomposed in groups side by side: each result is the same whatever the others
    some = np.zeros(500, bool)
    some[rng.choice(500, 77, replace=False)] = True
    value_some, normal_some = np.full(500, -1.0), np.full(500, -1.0)
    _smallest_eigenpairs(cov, some, value_some, normal_some)
    np.testing.assert_array_equal(value_some[some], value[some])
    np.testing.assert_array_equal(normal_some[some], normal_z[some])
    assert (value_some[~some] == -1).all()  # the others untouched


def _frame(seed, h=48, w=40, far=(0.0, 0.0, 0.0), yaw_deg=30.0):
    """A small z-depth frame of a rolling ground seen obliquely, with holes, outliers and
    every kind of missing range, and its camera (rays for unit z-depth, T_world_camera)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - w / 2) / 30.0, (v - h / 4) / 30.0, np.ones_like(u)], axis=-1)
    tilt, yaw = np.radians(35.0), np.radians(yaw_deg)
    c, s = np.cos(tilt), np.sin(tilt)
    R_tilt = np.column_stack([(0, -1, 0), (-s, 0, -c), (c, 0, -s)])  # optical axis down the slope
    R_yaw = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = R_yaw @ R_tilt
    T[:3, 3] = np.array([0.3, -0.2, 0.9]) + far
    down = (rays @ T[:3, :3].T)[..., 2]
    depth = np.where(down < -1e-3, -0.9 / np.minimum(down, -1e-3), np.nan)
    depth *= 1.0 + 0.02 * rng.normal(size=depth.shape)
    depth[rng.random(depth.shape) < 0.05] *= 0.3  # outliers, closer
    depth[rng.random(depth.shape) < 0.03] *= 3.0  # and farther
    depth[rng.random(depth.shape) < 0.03] = np.nan
    depth[0, 0], depth[0, 1], depth[1, 0] = 0.0, np.inf, -2.0  # no range, no range, range (behind)
    return depth, rays, T


def _three_steps(depth, rays, T, cell_m=0.2, origin=(0.0, 0.0), min_points=3, n_rows=5):
    pts = accepted_points(depth, rays, T, n_rows=n_rows)
    idx, cells = cell_patch_index(pts, cell_m, origin)
    feats, counts = patch_geometry_features(pts.reshape(-1, 3), idx.ravel(), len(cells), min_points)
    return pts, idx, cells, feats, counts


def _assert_same(got, expected):
    for name, a, b in zip(("points_m", "patch_index", "cells", "features", "counts"), got, expected):
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)  # NaN where NaN, bit for bit elsewhere


def _no_fallback(monkeypatch):
    """Make the three-step fallback fail, so that a test runs the two compiled passes."""
    import classifiers.geometry as geometry

    def fail(*args):
        raise AssertionError("the fallback ran")

    monkeypatch.setattr(geometry, "_frame_patch_geometry_steps", fail)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frame_patch_geometry_equals_the_three_steps(seed, monkeypatch):
    _no_fallback(monkeypatch)
    depth, rays, T = _frame(seed)
    expected = _three_steps(depth, rays, T, 0.2, (0.05, -0.1))
    assert len(expected[2]) > 20 and (expected[4] >= 3).sum() > 10  # a frame worth testing
    for d, r in ((depth, rays), (depth.astype(np.float32), coordinate_major(rays)),
                 (depth.astype(np.float32), rays.astype(np.float32))):
        exp = expected if d.dtype == np.float64 and r.dtype == np.float64 else _three_steps(d, r, T, 0.2, (0.05, -0.1))
        got = frame_patch_geometry(d, r, T, 0.2, (0.05, -0.1))
        _assert_same(got, exp)
    got = frame_patch_geometry(depth, rays, T, 0.2, (0.05, -0.1), return_points=False)
    assert got.points_m is None
    _assert_same(got[1:], expected[1:])
    # another outlier rule and minimum patch size
    pts = accepted_points(depth, rays, T, 0.2, 3)
    idx, cells = cell_patch_index(pts, 0.3)
    feats, counts = patch_geometry_features(pts.reshape(-1, 3), idx.ravel(), len(cells), 5)
    got = frame_patch_geometry(depth, rays, T, 0.3, jump_m=0.2, n_rows=3, min_points=5)
    _assert_same(got, (pts, idx, cells, feats, counts))
    # a window taller than the frame: every row above / below
    expected = _three_steps(depth, rays, T, n_rows=depth.shape[0])
    _assert_same(frame_patch_geometry(depth, rays, T, n_rows=10**12), expected)


def test_frame_patch_geometry_far_from_the_origin_and_on_cell_edges(monkeypatch):
    _no_fallback(monkeypatch)
    depth, rays, T = _frame(3, far=(2.0e5, -3.0e4, 1200.0), yaw_deg=0.0)
    _assert_same(frame_patch_geometry(depth, rays, T, 0.25), _three_steps(depth, rays, T, 0.25))
    # points exactly on cell edges (x, y multiples of cell_m, where the division and the
    # multiplication by its inverse can floor differently) and a cell size that is not exact
    depth, rays, T = _frame(4, yaw_deg=0.0)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # looking along world x, level
    T[:3, 3] = 0.0
    rays[..., 0] = np.round(rays[..., 0] * 10) / 10  # many rays with the same x / z
    depth = np.round(np.clip(np.where(np.isfinite(depth), depth, 3.0), 0.0, 4.0) * 10) / 10  # on a 0.1 m grid
    x = depth.ravel()  # world x = depth here
    assert (np.floor(x / 0.1) != np.floor(x * (1 / 0.1))).sum() > 10  # the case worth testing
    for cell_m in (0.1, 0.3, 0.7):
        expected = _three_steps(depth, rays, T, cell_m)
        _assert_same(frame_patch_geometry(depth, rays, T, cell_m), expected)


def test_frame_patch_geometry_edge_cases():
    depth, rays, T = _frame(5)
    # no range at all: no cells
    got = frame_patch_geometry(np.full_like(depth, np.nan), rays, T)
    assert (got.patch_index == -1).all() and got.cells.shape == (0, 2) and got.features.shape == (0, 4)
    assert np.isnan(got.points_m).all()
    # one far point: too many empty cells for a dense table (the sparse numbering)
    depth[30, 20] = 5e4
    _assert_same(frame_patch_geometry(depth, rays, T), _three_steps(depth, rays, T))
    # a depth so large that its range overflows (no range)
    depth[30, 20] = 1e306
    _assert_same(frame_patch_geometry(depth, rays, T), _three_steps(depth, rays, T))
    # cell numbers beyond 32 bits, a transform with NaN
    depth[30, 20] = 2.0
    T_far = T.copy()
    T_far[:3, 3] += 1e9
    _assert_same(frame_patch_geometry(depth, rays, T_far), _three_steps(depth, rays, T_far))
    T_nan = T.copy()
    T_nan[2, 1] = np.nan
    _assert_same(frame_patch_geometry(depth, rays, T_nan), _three_steps(depth, rays, T_nan))
    with pytest.raises(ValueError, match="rays_camera"):
        frame_patch_geometry(depth, rays[:, :-1], T)
    with pytest.raises(ValueError, match="cell_m"):
        frame_patch_geometry(depth, rays, T, cell_m=0)


def test_ray_planes_of_a_pinhole_camera_and_of_any_rays(monkeypatch):
    depth, rays, T = _frame(6)  # a pinhole camera's rays: x by column, y by row, z = 1
    expected = _three_steps(depth, rays, T)
    planes = ray_planes(rays)
    assert [p.shape for p in planes] == [(1, rays.shape[1]), (rays.shape[0], 1), (1, 1)]
    for a, p in enumerate(planes):
        np.testing.assert_array_equal(np.broadcast_to(p, depth.shape), rays[..., a])
    _no_fallback(monkeypatch)
    _assert_same(frame_patch_geometry(depth, planes, T), expected)
    planes32 = ray_planes(rays.astype(np.float32))
    assert planes32.z.dtype == np.float32
    _assert_same(frame_patch_geometry(depth.astype(np.float32), planes32, T),
                 _three_steps(depth.astype(np.float32), rays.astype(np.float32), T))
    # rays of a lens with distortion: three whole planes
    bent = rays.copy()
    bent[..., :2] *= 1 + 0.01 * (bent[..., :1] ** 2 + bent[..., 1:2] ** 2)
    planes = ray_planes(bent)
    assert all(p.shape == depth.shape for p in planes)
    _assert_same(frame_patch_geometry(depth, planes, T), _three_steps(depth, bent, T))
    with pytest.raises(ValueError, match="planes"):
        frame_patch_geometry(depth, RayPlanes(planes.x[:2], planes.y, planes.z), T)


def test_ray_planes_through_the_three_steps():
    depth, rays, T = _frame(7)
    depth[30, 20] = 5e4  # cells too sparse for the dense table: the fallback rebuilds the rays
    _assert_same(frame_patch_geometry(depth, ray_planes(rays), T), _three_steps(depth, rays, T))


def test_coordinate_major_is_the_same_array_each_coordinate_contiguous():
    a = np.random.default_rng(0).normal(size=(4, 5, 3))
    b = coordinate_major(a)
    np.testing.assert_array_equal(a, b)
    assert np.moveaxis(b, -1, 0).flags.c_contiguous and coordinate_major(b) is b


def test_patch_means_and_statistics_equal_a_per_patch_reference():
    from classifiers.patches import patch_feature_statistics, patch_means

    rng = np.random.default_rng(3)
    features = (rng.normal(size=(20, 30, 5)) * 40 + 100).astype(np.float32)
    idx = rng.integers(-1, 6, (20, 30))  # -1: in no patch; patch 6 and 7 empty
    stats = patch_feature_statistics(features, idx, 8)
    means = patch_means(features, idx, 8)
    assert stats.shape == (8, 10) and means.shape == (8, 5)
    np.testing.assert_array_equal(stats[:, :5], means)
    for p in range(8):
        q = features[idx == p].astype(np.float64)
        if len(q) == 0:
            assert np.isnan(stats[p]).all()
            continue
        np.testing.assert_allclose(stats[p], np.concatenate([q.mean(axis=0), q.std(axis=0)]), rtol=1e-9)
    with pytest.raises(ValueError, match="patch_index"):
        patch_means(features, idx[:, :-1], 8)
