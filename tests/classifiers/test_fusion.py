import numpy as np
import pytest

from classifiers.fusion import fuse, fuse_log_likelihoods, patch_log_likelihoods


def random_proba(shape, k, seed):
    return np.random.default_rng(seed).dirichlet(np.ones(k), shape)


def test_geometric_mean_per_patch():
    p = np.array([[[0.5, 0.5], [0.2, 0.8]], [[0.9, 0.1], [0.3, 0.7]]])
    idx = np.array([[0, 0], [1, -1]])
    ll, counts = patch_log_likelihoods(p, idx, 3)
    np.testing.assert_allclose(np.exp(ll[0]), [np.sqrt(0.5 * 0.2), np.sqrt(0.5 * 0.8)])
    np.testing.assert_allclose(np.exp(ll[1]), [0.9, 0.1])
    assert np.isnan(ll[2]).all()  # an empty patch has no likelihood
    assert counts.tolist() == [2, 1, 0]


@pytest.mark.parametrize("k", [1, 2, 3, 5])  # registers for 2 and 3 classes, an array otherwise
def test_patch_means_equal_the_mean_of_floored_logs_even_for_large_patches(k):
    rng = np.random.default_rng(8)
    p = random_proba(20000, k, 9)
    p[rng.random(p.shape) < 0.2] = 1e-9  # below the floor: counted as the floor
    p[:7000] = 1e-6  # one patch of 7000 pixels at the floor: the product is 1e-42000
    p[7000:7010, k - 1] = np.nan  # pixels with a non-finite probability are skipped
    others = rng.integers(-1, 49, 13000)
    idx = np.concatenate([np.zeros(7000, int), np.where(others == 0, 49, others)])  # patch 0: the floor pixels only
    ll, counts = patch_log_likelihoods(p, idx, 50)
    ok = (idx >= 0) & np.isfinite(p).all(axis=1)
    for b in range(50):
        logs = np.log(np.maximum(p[ok & (idx == b)], 1e-6))
        np.testing.assert_allclose(ll[b], logs.mean(axis=0), rtol=1e-12)
        assert counts[b] == len(logs)
    np.testing.assert_allclose(ll[0], np.log(1e-6), rtol=1e-12)
    with pytest.raises(ValueError, match="floor"):
        patch_log_likelihoods(p, idx, 50, floor=1e-40)


def test_fused_is_normalised_product_and_order_free():
    a, b, c = (random_proba(20, 3, s) for s in range(3))
    fused = fuse([a, b, c])
    expected = a * b * c
    expected /= expected.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(fused, expected, atol=1e-12)
    np.testing.assert_allclose(fuse([c, a, b]), fused, atol=1e-12)
    np.testing.assert_allclose(fuse({"x": a}), a / a.sum(axis=1, keepdims=True), atol=1e-12)


def test_uniform_mode_changes_nothing_and_floor_bounds_vetoes():
    a = random_proba(10, 4, 0)
    np.testing.assert_allclose(fuse([a, np.full((10, 4), 0.25)]), fuse([a]), atol=1e-12)
    veto = np.zeros((1, 2))
    veto[0, 0] = 1.0  # mode 2 says "certainly not class 1"
    sure = np.array([[1e-9, 1 - 1e-9]])
    out = fuse([sure, veto], floor=1e-6)
    assert np.isfinite(out).all() and out.sum() == pytest.approx(1.0)


def test_missing_modes_per_patch_and_inputs_unchanged():
    a, b = random_proba(5, 3, 1), random_proba(5, 3, 2)
    b[2] = np.nan
    la, lb = np.log(a), np.log(b)
    before = (la.copy(), lb.copy())
    out = fuse_log_likelihoods([la, lb])
    np.testing.assert_array_equal(la, before[0])
    np.testing.assert_array_equal(lb, before[1], strict=True)
    np.testing.assert_allclose(out[2], a[2] / a[2].sum(), atol=1e-12)  # only mode a for patch 2
    la[4] = np.nan
    lb[4] = np.nan
    assert np.isnan(fuse_log_likelihoods([la, lb])[4]).all()


def test_prior_shifts_towards_frequent_class():
    a = np.array([[0.5, 0.5]])
    np.testing.assert_allclose(fuse([a], class_prior=[3, 1]), [[0.75, 0.25]])


def test_bad_input():
    with pytest.raises(ValueError, match="must be .* with leading shape equal to patch_index"):
        patch_log_likelihoods(np.zeros((4, 3)), np.zeros(5, int), 1)
    with pytest.raises(ValueError, match=r"patch_index must be in \[0, n_patches="):
        patch_log_likelihoods(np.full((4, 3), 1 / 3), np.full(4, 9), 2)
    with pytest.raises(ValueError, match="one shape"):
        fuse([np.ones((3, 2)), np.ones((4, 2))])
    with pytest.raises(ValueError, match="must give at least one mode; got none"):
        fuse([])
    with pytest.raises(ValueError, match="floor"):
        fuse([np.ones((3, 2))], floor=0)
