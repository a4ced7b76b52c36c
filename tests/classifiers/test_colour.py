import numpy as np
import pytest

from classifiers.colour import hsv_features, intensity_features, is_grayscale


def test_flat_colour_gives_its_hsv_everywhere():
    img = np.zeros((5, 7, 3), np.uint8)
    img[...] = (0, 0, 255)  # pure blue: h = 240 deg, s = 1, v = 1
    f = hsv_features(img)
    assert f.shape == (5, 7, 4) and f.dtype == np.float32
    expected = [np.sin(np.radians(240)), np.cos(np.radians(240)), 1.0, 1.0]
    np.testing.assert_allclose(f.reshape(-1, 4), np.tile(expected, (35, 1)), atol=1e-5)


def test_hue_is_continuous_across_zero():
    a = np.array([[[255, 0, 4]]], np.uint8)  # hue just below 360
    b = np.array([[[255, 4, 0]]], np.uint8)  # hue just above 0
    assert np.abs(hsv_features(a) - hsv_features(b)).max() < 0.05


def test_gray_pixels_and_detection():
    img = np.full((4, 4, 3), 128, np.uint8)
    f = hsv_features(img)
    np.testing.assert_allclose(f[..., 2], 0.0)
    np.testing.assert_allclose(f[..., 3], 128 / 255, atol=1e-6)
    assert is_grayscale(img)
    img[0, 0, 1] = 3
    assert not is_grayscale(img)


def test_intensity_flat_image():
    f = intensity_features(np.full((20, 20, 3), 51, np.uint8), window_px=5)
    np.testing.assert_allclose(f[..., :2], 0.2, atol=1e-6)
    np.testing.assert_allclose(f[..., 2], 0.0, atol=1e-3)


@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 4), (0, 3, 3)])
def test_wrong_shape_is_a_clear_error(shape):
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        hsv_features(np.zeros(shape, np.uint8))
