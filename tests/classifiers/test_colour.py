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


def _opencv_hsv_features(image_rgb):
    """The features written with OpenCV's conversion (the formulation the compiled pass replaced)."""
    import cv2

    from classifiers.images import to_unit_float32

    hsv = cv2.cvtColor(to_unit_float32(image_rgb), cv2.COLOR_RGB2HSV)
    h_rad = hsv[..., 0] * np.float32(np.pi / 180.0)
    return np.stack([np.sin(h_rad), np.cos(h_rad), hsv[..., 1], hsv[..., 2]], axis=-1)


def _colour_sample(n_random, seed):
    """Random 8-bit colours plus every tie of the hexcone formula (two or three equal maxima,
    grey, black, white, a zero minimum)."""
    rng = np.random.default_rng(seed)
    levels = np.array([0, 1, 2, 127, 128, 254, 255])
    grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 3)
    ties = rng.integers(0, 256, (4096, 3))
    ties[:1024, 1] = ties[:1024, 0]  # r == g
    ties[1024:2048, 2] = ties[1024:2048, 1]  # g == b
    ties[2048:3072, 2] = ties[2048:3072, 0]  # r == b
    ties[3072:, 1:] = ties[3072:, :1]  # grey
    colours = np.concatenate([grid, ties, rng.integers(0, 256, (n_random, 3))])
    return colours.astype(np.uint8)


@pytest.mark.parametrize("width", [640, 37, 16, 15, 3])
def test_compiled_conversion_equals_opencv_bit_for_bit_on_8_bit_colours(width):
    colours = _colour_sample(200_000, seed=width)
    n = len(colours) // width * width
    img = colours[:n].reshape(-1, width, 3)
    got = hsv_features(img)
    assert got.dtype == np.float32 and np.moveaxis(got, -1, 0).flags.c_contiguous  # feature-major
    np.testing.assert_array_equal(got, _opencv_hsv_features(img))


@pytest.mark.parametrize("dtype", [np.uint16, np.float32, np.float64])
def test_other_dtypes_follow_opencv(dtype):
    rng = np.random.default_rng(3)
    img = rng.integers(0, 65536, (24, 41, 3)).astype(np.uint16) if dtype == np.uint16 else rng.random((24, 41, 3)).astype(dtype)
    np.testing.assert_allclose(hsv_features(img), _opencv_hsv_features(img), rtol=0, atol=1e-6)
    np.testing.assert_allclose(hsv_features(img[::2, ::3]), _opencv_hsv_features(img[::2, ::3]), rtol=0, atol=1e-6)


def test_features_follow_the_hexcone_definition():
    rgb = np.random.default_rng(4).integers(0, 256, (20, 50, 3)).astype(np.uint8)
    x = rgb.astype(np.float64) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    v, lo = x.max(axis=2), x.min(axis=2)
    c = np.where(v > lo, v - lo, 1.0)
    h = np.where(v == r, (g - b) / c, np.where(v == g, 2 + (b - r) / c, 4 + (r - g) / c)) * 60.0
    h = np.where(v > lo, np.mod(h, 360.0), 0.0)
    s = np.where(v > 0, (v - lo) / np.where(v > 0, v, 1.0), 0.0)
    expected = np.stack([np.sin(np.radians(h)), np.cos(np.radians(h)), s, v], axis=-1)
    np.testing.assert_allclose(hsv_features(rgb), expected, atol=2e-5)
