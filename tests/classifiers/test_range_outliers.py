import numpy as np
import pytest

from classifiers.range_outliers import accepted_points, range_outlier_mask, reject_range_outliers


def ground(h=40, w=6):
    # range grows towards the top of the image (row 0 = far), 5 cm per row
    return (10.0 - 0.05 * np.arange(h))[:, None].repeat(w, axis=1)


def test_smooth_ground_is_kept():
    assert range_outlier_mask(ground()).all()


def test_point_much_closer_than_rows_below_is_rejected():
    r = ground()
    r[20, 2] -= 1.0  # 1 m closer than its neighbours below
    r[22, 4] -= 0.3  # within 0.5 m: kept
    keep = range_outlier_mask(r)
    assert not keep[20, 2] and keep[22, 4]
    assert keep.sum() == r.size - 1


def test_point_much_farther_than_rows_above_is_rejected():
    r = ground()
    r[25, 1] += 3.0
    keep = range_outlier_mask(r)
    assert not keep[25, 1]
    assert keep.sum() == r.size - 1


def test_window_is_five_rows_and_rejected_points_do_not_vouch():
    # a close blob five rows tall: each of its points is judged against accepted points only,
    # so the whole blob goes
    r = ground(60, 1)
    r[20:25, 0] = 1.0
    assert not range_outlier_mask(r)[20:25, 0].any()
    assert range_outlier_mask(r)[np.r_[0:20, 25:60], 0].all()
    # taller than the window: its lowest five rows go, then nothing accepted is left below
    # the rest, which is kept (a limitation of the paper's loose rule)
    r = ground(60, 1)
    r[20:30, 0] = 1.0
    keep = range_outlier_mask(r)[:, 0]
    assert not keep[25:30].any() and keep[20:25].all()
    # a lone close point above a hole of five rows has no accepted point below: kept
    r = ground(60, 1)
    r[31:36, 0] = np.nan
    r[30, 0] = 1.0
    assert range_outlier_mask(r)[30, 0]
    r[35, 0] = 10.0 - 0.05 * 35  # ground back in row 35, inside the window -> rejected
    assert not range_outlier_mask(r)[30, 0]


def test_missing_range_is_never_accepted_and_input_unchanged():
    r = ground()
    r[3, 3] = np.nan
    r[4, 4] = 0.0
    before = r.copy()
    out = reject_range_outliers(r)
    np.testing.assert_array_equal(r, before)
    assert np.isnan(out[3, 3]) and np.isnan(out[4, 4])


def test_bad_input():
    with pytest.raises(ValueError, match="H, W"):
        range_outlier_mask(np.zeros(5))
    with pytest.raises(ValueError, match="jump_m"):
        range_outlier_mask(ground(), jump_m=0)


def test_accepted_points_equal_the_naive_path():
    rng = np.random.default_rng(0)
    h, w = 30, 8
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - 4) / 10, (v - 15) / 10, np.ones_like(u)], axis=-1)
    depth = (2.0 + 0.05 * (h - v)) * (1 + 0.01 * rng.normal(size=(h, w)))
    depth[5, 3] = 0.5  # an outlier
    depth[7, 1] = np.nan
    a = np.radians(20.0)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = (1.0, -2.0, 0.5)
    pts = rays * depth[..., None]
    keep = range_outlier_mask(np.sqrt((pts ** 2).sum(axis=2)))
    pts[~keep] = np.nan
    expected = pts @ T[:3, :3].T + T[:3, 3]
    got = accepted_points(depth, rays, T)
    assert not keep[5, 3] and not keep[7, 1]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(expected))
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(accepted_points(depth, rays), pts, atol=0)
    with pytest.raises(ValueError, match="rays_camera"):
        accepted_points(depth, rays[:, :-1])


def _reference_mask(r, jump_m=0.5, n_rows=5):
    """The rule written row by row with numpy's NaN-ignoring reductions (the definition)."""
    work = np.where(np.isfinite(r) & (r > 0), r, np.nan)
    for i in range(r.shape[0] - 2, -1, -1):
        closest = np.fmin.reduce(work[i + 1:i + 1 + n_rows], axis=0)
        work[i][work[i] < closest - jump_m] = np.nan
    for i in range(1, r.shape[0]):
        farthest = np.fmax.reduce(work[max(0, i - n_rows):i], axis=0)
        work[i][work[i] > farthest + jump_m] = np.nan
    return ~np.isnan(work)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mask_equals_the_row_by_row_definition_on_noisy_range_images(seed):
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.0, 8.0, (60, 37)) + np.linspace(0, 4, 60)[:, None]
    r[rng.random(r.shape) < 0.1] *= rng.uniform(0.1, 3.0)  # jumps both ways
    r[rng.random(r.shape) < 0.05] = np.nan
    r[rng.random(r.shape) < 0.02] = -1.0
    for jump_m, n_rows in ((0.5, 5), (0.2, 1), (0.3, 2), (0.4, 3), (1.0, 9), (0.5, 59), (0.5, 60), (0.5, 100),
                           (0.5, 10**12)):  # a window of every row, whatever n_rows beyond the height
        np.testing.assert_array_equal(range_outlier_mask(r, jump_m, n_rows), _reference_mask(r, jump_m, n_rows))
    # the rows come in blocks of n_rows: image heights around multiples of it
    for height in (1, 2, 4, 5, 6, 11):
        for n_rows in (1, 2, 5):
            np.testing.assert_array_equal(range_outlier_mask(r[:height], 0.5, n_rows), _reference_mask(r[:height], 0.5, n_rows))
