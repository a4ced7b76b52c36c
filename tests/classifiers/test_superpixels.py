"""Superpixels: the more-than-half labelling rule and feature values on constructed images."""

import numpy as np
import pytest

from classifiers.superpixels import (feature_names, pixels_to_patches, slic_segments, superpixel_features,
                                     superpixel_features_reference, superpixel_labels, superpixels_to_pixels)


def _smooth_image(seed=0, shape=(96, 128), colour=True):
    import cv2

    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.random(shape + ((3,) if colour else ())).astype(np.float32), (0, 0), 6)
    base = (base - base.min()) / (base.max() - base.min())
    noisy = np.clip(base + rng.normal(0, 0.04, base.shape), 0, 1)
    return (noisy * 255).astype(np.uint8)


def test_superpixel_takes_a_class_only_when_more_than_half_its_pixels_have_it():
    seg = np.repeat(np.arange(4), 10).reshape(4, 10)  # four superpixels of 10 pixels (one row each)
    lab = np.full((4, 10), 255, np.uint8)
    lab[0, :6] = 1  # 6 of 10: class 1
    lab[1, :5] = 0
    lab[1, 5:] = 2  # 5 and 5: exactly half is not more than half
    lab[2, :5] = 0
    lab[2, 5:9] = 1  # 5 of 10 with 1 unlabelled: not more than half
    lab[3, :] = 2  # all: class 2
    np.testing.assert_array_equal(superpixel_labels(seg, lab, 4, 3), [1, -1, -1, 2])


def test_uniform_colour_gives_the_known_a_b():
    red = np.zeros((20, 20, 3), np.uint8)
    red[..., 0] = 255
    seg = np.zeros((20, 20), np.int64)
    X = superpixel_features(red, seg, 1, modes=("lab",))
    np.testing.assert_allclose(X[0], (80.09, 67.20), atol=0.05)  # CIE L*a*b* of sRGB red (D65)
    grey = np.full((20, 20, 3), (128, 128, 128), np.uint8)
    grey[0, 0] = (129, 128, 128)  # not exactly gray, so the image counts as colour
    X = superpixel_features(grey, seg, 1, modes=("lab",))
    np.testing.assert_allclose(X[0], (0.0, 0.0), atol=0.05)


def test_checkerboard_has_the_known_glcm_contrast_and_energy():
    checker = ((np.indices((16, 16)).sum(axis=0) % 2) * 255).astype(np.uint8)
    seg = np.zeros((16, 16), np.int64)
    X = superpixel_features(checker, seg, 1, modes=("glcm",), glcm_levels=32)
    # 0 and 90 deg: every pair differs by 31 levels; 45 and 135 deg: no pair differs
    assert X[0, 1] == pytest.approx((31**2 + 0 + 31**2 + 0) / 4)
    # energy: 0 and 90 deg, the symmetric cells (0, 31), (31, 0) of 1/2 each; 45 and 135 deg,
    # (0, 0) and (31, 31) in the ratio of the 15 x 15 diagonal pairs starting on black / white: 113 / 112
    p = 113 / 225
    assert X[0, 0] == pytest.approx((2 * np.sqrt(0.5) + 2 * np.sqrt(p**2 + (1 - p) ** 2)) / 4, rel=1e-12)
    flat = np.full((16, 16), 90, np.uint8)
    np.testing.assert_allclose(superpixel_features(flat, seg, 1, modes=("glcm",))[0], (1.0, 0.0))


def test_pairs_across_a_superpixel_boundary_do_not_count():
    img = np.zeros((8, 8), np.uint8)
    img[:, 4:] = 255
    seg = np.zeros((8, 8), np.int64)
    seg[:, 4:] = 1  # each half uniform: no contrast inside either superpixel
    np.testing.assert_allclose(superpixel_features(img, seg, 2, modes=("glcm",))[:, 1], (0.0, 0.0))


@pytest.mark.parametrize("colour", [True, False])
def test_vectorised_features_equal_the_scikit_image_loop(colour):
    img = _smooth_image(colour=colour)
    seg, n = slic_segments(img, 40)
    modes = ("lab", "glcm", "intensity") if colour else ("glcm", "intensity")
    fast = superpixel_features(img, seg, n, modes, glcm_levels=16, glcm_distances_px=(1, 3))
    ref = superpixel_features_reference(img, seg, n, modes, glcm_levels=16, glcm_distances_px=(1, 3))
    assert fast.shape == (n, len(feature_names(modes, (1, 3))))
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)


def test_slic_numbers_segments_in_raster_order_and_respects_the_mask():
    img = _smooth_image()
    mask = np.zeros(img.shape[:2], bool)
    mask[10:80, 20:120] = True
    seg, n = slic_segments(img, 30, mask=mask)
    assert (seg[~mask] == -1).all() and (seg[mask] >= 0).all()
    first = [np.flatnonzero(seg.reshape(-1) == i)[0] for i in range(n)]
    assert first == sorted(first) and set(np.unique(seg[mask])) == set(range(n))
    seg2, _ = slic_segments(img, 30, mask=mask)
    np.testing.assert_array_equal(seg, seg2)  # deterministic


def test_grayscale_image_with_colour_mode_is_one_clear_error():
    gray = _smooth_image(colour=False)
    seg, n = slic_segments(gray, 10)
    with pytest.raises(ValueError, match="mode 'lab' needs a colour image; got a grayscale image"):
        superpixel_features(gray, seg, n, modes=("lab", "glcm"))
    rgb_gray = np.repeat(gray[..., None], 3, axis=2)  # three equal channels are grayscale too
    with pytest.raises(ValueError, match="needs a colour image"):
        superpixel_features(rgb_gray, seg, n, modes=("lab",))
    X = superpixel_features(gray, seg, n)  # default for gray: glcm + intensity
    assert X.shape == (n, 4) and np.isfinite(X).all()


def test_probabilities_spread_to_pixels_and_averaged_over_patches():
    seg = np.array([[0, 0, 1, 1], [0, 0, 1, -1]])
    proba = np.array([[1.0, 0.0], [0.25, 0.75]])
    pix = superpixels_to_pixels(proba, seg)
    assert np.isnan(pix[1, 3]).all()
    np.testing.assert_allclose(pix[0, 2], (0.25, 0.75))
    patches = np.array([[0, 0, 0, 1], [0, 0, 0, 1]])  # patch 0: 4 pixels of seg 0, 2 of seg 1
    out = pixels_to_patches(pix, patches, 2)
    np.testing.assert_allclose(out[0], ((4 * 1.0 + 2 * 0.25) / 6, (2 * 0.75) / 6))
    np.testing.assert_allclose(out[1], (0.25, 0.75))  # the NaN pixel is ignored
    np.testing.assert_allclose(out.sum(axis=1), 1.0)


def test_bad_segments_are_refused():
    img = _smooth_image(colour=False, shape=(8, 8))
    with pytest.raises(ValueError, match="segments must hold"):
        superpixel_features(img, np.full((8, 8), 5), 3)
    with pytest.raises(ValueError, match="segments must be an integer"):
        superpixel_features(img, np.zeros((4, 4), np.int64), 1)
