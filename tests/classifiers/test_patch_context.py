import numpy as np
import pytest

from classifiers.patch_context import (context_means, context_statistics, lbp_codes, lbp_histograms, lbp_n_codes,
                                       patch_adjacency, patch_means, smooth_log_likelihoods)
from classifiers.patches import tile_patch_index


def brute_box_mean(field, w):
    """Mean over the w x w window of each pixel, OpenCV's anchor (odd: centred; even: x - w/2 ..
    x + w/2 - 1), reflect-101 border (numpy's "reflect")."""
    lo = w // 2
    hi = w - 1 - lo
    padded = np.pad(field, ((lo, hi), (lo, hi), (0, 0)), mode="reflect")
    H, W = field.shape[:2]
    out = np.zeros(field.shape)
    for dy in range(w):
        for dx in range(w):
            out += padded[dy:dy + H, dx:dx + W]
    return out / (w * w)


def test_lbp_codes_of_known_patterns():
    flat = np.full((9, 9), 0.5)
    assert (lbp_codes(flat, 1) == 8).all()  # every neighbour >= centre: the all-ones uniform pattern
    assert (lbp_codes(flat, 2) == 16).all()
    spot = np.zeros((9, 9))
    spot[4, 4] = 1.0
    codes = lbp_codes(spot, 1)
    assert codes[4, 4] == 0  # a bright spot: no neighbour reaches it
    assert codes[4, 5] == 8  # next to it: every neighbour reaches it (ties count)
    # next to a dark spot: the spot and the two interpolated diagonal samples that overlap it fall
    # short, 5 contiguous neighbours of 8 reach the centre (a uniform pattern)
    assert lbp_codes(1.0 - spot, 1)[4, 5] == 5
    assert (lbp_codes(1.0 - spot, 1)[[0, 8], :] == 8).all()  # borders mirrored, not compared with zeros
    stripes = np.zeros((8, 8))
    stripes[:, ::2] = 1.0  # vertical 1-px stripes: on a bright column only the pixels above and
    codes = lbp_codes(stripes, 1)  # below reach the centre, two separate runs -> non-uniform
    assert (codes[:, 2:-2:2] == 9).all() and (codes[:, 1::2] == 8).all()
    assert lbp_n_codes(3) == 26
    with pytest.raises(ValueError, match="radius"):
        lbp_codes(flat, 0)


def test_lbp_histograms_are_fractions_per_patch_and_radius():
    rng = np.random.default_rng(0)
    gray = rng.random((32, 32))
    gray[:, :20] = 0.3  # left tiles flat, and so are their pixels' neighbours
    idx, (rows, cols) = tile_patch_index(32, 32, 16)
    h = lbp_histograms(gray, idx, rows * cols, (1, 2))
    assert h.shape == (4, 10 + 18)
    np.testing.assert_allclose(h[:, :10].sum(axis=1), 1.0)
    np.testing.assert_allclose(h[:, 10:].sum(axis=1), 1.0)
    assert h[0, 8] == 1.0 and h[0, 10 + 16] == 1.0  # flat tile: all pixels the all-ones pattern
    assert h[1, 8] < 0.5  # noisy tile: spread over codes
    ctx = lbp_histograms(gray, idx, 4, (1,), context_px=32)
    np.testing.assert_allclose(ctx.sum(axis=1), 1.0, atol=1e-5)
    assert 0 < ctx[1, 8] < 1 and ctx[0, 8] < 1  # the context mixes the flat and noisy halves


def test_patch_means_and_context_means_against_the_definition():
    rng = np.random.default_rng(1)
    field = rng.random((12, 20, 2)).astype(np.float32)
    idx, (rows, cols) = tile_patch_index(12, 20, 8)  # partial tiles at the edges
    idx = idx.copy()
    idx[0, 0] = -1
    n = rows * cols + 1  # one empty patch
    means = patch_means(field, idx, n)
    for p in range(rows * cols):
        np.testing.assert_allclose(means[p], field[idx == p].mean(axis=0), rtol=1e-6)
    assert np.isnan(means[-1]).all()
    for w in (5, 4):
        expected = patch_means(brute_box_mean(field.astype(np.float64), w), idx, n)
        np.testing.assert_allclose(context_means(field, idx, n, w), expected, atol=1e-6)
    np.testing.assert_allclose(context_means(field, idx, n, 1)[:-1], means[:-1], atol=1e-6)


def test_context_statistics_are_local_mean_and_std():
    rng = np.random.default_rng(2)
    field = rng.random((10, 10, 1))
    idx, (rows, cols) = tile_patch_index(10, 10, 5)
    got = context_statistics(field, idx, 4, 3)
    m = brute_box_mean(field, 3)
    s = np.sqrt(np.maximum(brute_box_mean(field**2, 3) - m**2, 0))
    np.testing.assert_allclose(got, patch_means(np.concatenate([m, s], axis=2), idx, 4), atol=1e-5)
    const = context_statistics(np.full((10, 10, 1), 0.7), idx, 4, 7)
    np.testing.assert_allclose(const[:, 0], 0.7, atol=1e-6)
    np.testing.assert_allclose(const[:, 1], 0.0, atol=1e-3)


def test_patch_adjacency_of_tiles_and_of_irregular_patches():
    idx, (rows, cols) = tile_patch_index(12, 12, 4)  # 3 x 3 tiles
    A = patch_adjacency(idx, 9).toarray()
    assert (A == A.T).all() and (np.diag(A) == 0).all()
    assert A.sum(axis=1).tolist() == [3, 5, 3, 5, 8, 5, 3, 5, 3]
    assert set(np.flatnonzero(A[0])) == {1, 3, 4}
    blobs = np.array([[0, 0, -1, 1], [0, 0, -1, 1], [-1, -1, -1, 2]])  # 0 and 1 are separated by -1
    B = patch_adjacency(blobs, 4).toarray()
    assert B[0, 1] == 0 and B[1, 2] == 1 and B[0, 2] == 0 and B[3].sum() == 0
    with pytest.raises(ValueError, match="n_patches"):
        patch_adjacency(blobs, 2)


def test_smoothing_adds_the_weighted_mean_of_the_neighbours():
    A = patch_adjacency(np.array([[0, 1, 2]]), 4)  # a chain 0 - 1 - 2, patch 3 alone
    L = np.array([[0.0, -1.0], [-2.0, 0.0], [np.nan, np.nan], [-1.0, -3.0]])
    got = smooth_log_likelihoods(L, A, 0.5)
    np.testing.assert_allclose(got[0], L[0] + 0.5 * L[1])
    np.testing.assert_allclose(got[1], L[1] + 0.5 * L[0])  # the NaN neighbour brings no evidence
    assert np.isnan(got[2]).all()
    np.testing.assert_array_equal(got[3], L[3])
    np.testing.assert_array_equal(smooth_log_likelihoods(L, A, 0.0), L)
    assert not np.shares_memory(got, L) and np.isnan(L[2]).all()
    # a lone dissenting tile among 8 agreeing neighbours flips with weight 1, not with weight 0
    idx, _ = tile_patch_index(9, 9, 3)
    L = np.tile([0.0, -2.0], (9, 1))
    L[4] = [-0.5, 0.0]
    A = patch_adjacency(idx, 9)
    assert smooth_log_likelihoods(L, A, 0.0)[4].argmax() == 1
    assert smooth_log_likelihoods(L, A, 1.0)[4].argmax() == 0
    with pytest.raises(ValueError, match="weight"):
        smooth_log_likelihoods(L, A, -1.0)


def test_one_lbp_pass_gives_both_histograms_and_ignores_pixels_outside_patches():
    from classifiers.patch_context import lbp_patch_histograms

    rng = np.random.default_rng(3)
    gray = rng.random((24, 24))
    idx, (rows, cols) = tile_patch_index(24, 24, 8)
    idx = idx.copy()
    idx[:, :3] = -1
    n = rows * cols + 1
    own, ctx = lbp_patch_histograms(gray, idx, n, (1, 2), 9)
    np.testing.assert_array_equal(own[:-1], lbp_histograms(gray, idx, n, (1, 2))[:-1])
    np.testing.assert_array_equal(ctx[:-1], lbp_histograms(gray, idx, n, (1, 2), context_px=9)[:-1])
    codes = lbp_codes(gray, 1)
    np.testing.assert_allclose(own[0, :10], np.bincount(codes[:8, 3:8].ravel(), minlength=10) / 40)
    assert np.isnan(own[-1]).all() and np.isnan(ctx[-1]).all()
    assert lbp_patch_histograms(gray, idx, n, (1,))[1] is None


def test_context_means_of_more_channels_than_opencv_takes_at_once():
    # LBP one-hot codes at radius >= 16 have more than 128 channels (OpenCV 5's limit per call)
    rng = np.random.default_rng(4)
    field = rng.random((9, 11, 300)).astype(np.float32)
    idx, (rows, cols) = tile_patch_index(9, 11, 4)
    n = rows * cols
    expected = patch_means(brute_box_mean(field.astype(np.float64), 3), idx, n)
    np.testing.assert_allclose(context_means(field, idx, n, 3), expected, atol=1e-6)


def test_class_and_risk_maps_paint_each_pixel_with_its_patch():
    from classifiers.patches import paint_patches, patch_class_map

    idx = np.array([[0, 0, 1], [-1, 2, 2]])
    assert paint_patches(idx, np.array([2, -1, 0])).tolist() == [[2, 2, 255], [255, 0, 0]]
    assert paint_patches(idx, ()).tolist() == [[255] * 3] * 2  # no values: nothing painted
    proba = np.array([[0.1, 0.9], [np.nan, np.nan], [0.7, 0.3]])
    m = patch_class_map(idx, proba)
    assert m.dtype == np.uint8 and m.tolist() == [[1, 1, 255], [255, 0, 0]]
