import numpy as np
import pytest
import pywt

from classifiers.texture import haar_features


def test_flat_image_has_no_texture():
    f = haar_features(np.full((40, 40), 0.7, np.float32))
    assert f.shape == (40, 40, 9)
    np.testing.assert_allclose(f, 0.0, atol=1e-6)


def reference_v_1d(x, s):
    """|V| of a 1-D pattern by the definition: |mean(left half) - mean(right half)|."""
    h = s // 2
    left = np.mean([np.roll(x, k) for k in range(1, h + 1)], axis=0)  # x[o-h .. o-1]
    right = np.mean([np.roll(x, -k) for k in range(0, h)], axis=0)  # x[o .. o+h-1]
    return np.abs(left - right)


@pytest.mark.parametrize("period", [2, 4, 8, 16])
def test_vertical_stripes_of_known_period(period):
    # stripes varying along x (vertical edges): |H| = |D| = 0 and |V| follows the definition
    x = ((np.arange(128) // (period // 2)) % 2).astype(np.float32)
    g = np.repeat(x[None, :], 128, axis=0)
    f = haar_features(g)
    inner = f[32:96, 32:96]  # 64 px: whole periods, away from the borders
    np.testing.assert_allclose(inner[..., 0::3], 0.0, atol=1e-6)
    np.testing.assert_allclose(inner[..., 2::3], 0.0, atol=1e-6)
    for k, (s, n) in enumerate(zip((2, 4, 8), (7, 9, 11))):
        ref = reference_v_1d(x.astype(np.float64), s)
        ref = np.mean([np.roll(ref, j) for j in range(-(n // 2), n // 2 + 1)], axis=0)  # n-px box
        np.testing.assert_allclose(inner[0, :, 3 * k + 1], ref[32:96], atol=1e-5)
    if period == 2:  # every scale-2 wavelet straddles a light and a dark pixel
        np.testing.assert_allclose(inner[..., 1], 1.0, atol=1e-5)
        np.testing.assert_allclose(inner[..., 4], 0.0, atol=1e-6)


def test_horizontal_stripes_transpose():
    y = np.arange(64)
    g = (y % 2).astype(np.float32)[:, None].repeat(64, axis=1)
    f = haar_features(g)[16:-16, 16:-16]
    np.testing.assert_allclose(f[..., 0], 1.0, atol=1e-5)  # H at scale 2
    np.testing.assert_allclose(f[..., 1], 0.0, atol=1e-6)


def test_equals_swt2_up_to_normalisation_and_shift():
    g = np.random.default_rng(0).random((64, 64)).astype(np.float32)
    f = haar_features(g, windows_px=(1, 1, 1))
    levels = pywt.swt2(g, "haar", level=3, trim_approx=False, norm=False)
    for level, (_, details) in zip([3, 2, 1], levels):
        s, h = 2**level, 2 ** (level - 1)
        k = level - 1
        for j, ref in enumerate(details):
            ref = np.roll(np.abs(ref) / 2 ** (level - 1), (h, h), axis=(0, 1))
            np.testing.assert_allclose(f[10:-10, 10:-10, 3 * k + j], ref[10:-10, 10:-10], atol=1e-5)


def test_bad_input():
    with pytest.raises(ValueError, match="shape"):
        haar_features(np.zeros((3, 3, 2)))
    with pytest.raises(ValueError, match="even"):
        haar_features(np.zeros((20, 20)), scales_px=(3,), windows_px=(7,))
    with pytest.raises(ValueError, match="Haar scale must be smaller than the .* image; got"):
        haar_features(np.zeros((12, 12, 3), np.uint8), scales_px=(2, 24), windows_px=(7, 7))
    for shape in ((12, 12, 3), (12, 12)):  # integers other than 8/16-bit have no known scale, RGB or gray
        with pytest.raises(ValueError, match="dtype"):
            haar_features(np.full(shape, 200, np.int32))


def _box_filter_reference(g, scales_px, windows_px):
    """The definition written with OpenCV box filters (reflect-101 borders everywhere)."""
    import cv2

    out = []
    for s, n in zip(scales_px, windows_px):
        h = s // 2
        padded = cv2.copyMakeBorder(g * np.float32(0.5), h, h, h, h, cv2.BORDER_REFLECT_101)
        mean = cv2.boxFilter(padded, cv2.CV_64F, (h, h), anchor=(0, 0), normalize=True, borderType=cv2.BORDER_REFLECT_101)
        H, W = g.shape
        a, b = mean[0:H, 0:W], mean[0:H, h:h + W]
        c, d = mean[h:h + H, 0:W], mean[h:h + H, h:h + W]
        for m in (np.abs(a + b - c - d), np.abs(a - b + c - d), np.abs(a - b - c + d)):
            out.append(cv2.boxFilter(m, cv2.CV_64F, (n, n), normalize=True, borderType=cv2.BORDER_REFLECT_101))
    return np.stack(out, axis=-1)


@pytest.mark.parametrize("shape,scales,windows", [((48, 64), (2, 4, 8), (7, 9, 11)), ((37, 29), (2, 6), (4, 10)),
                                                 ((64, 64), (2, 4, 8, 16), (14, 36, 88, 120))])
def test_features_equal_the_box_filter_definition(shape, scales, windows):
    g = np.random.default_rng(1).random(shape).astype(np.float32)
    got = haar_features(g, scales, windows)
    assert got.shape == shape + (3 * len(scales),) and got.dtype == np.float32
    np.testing.assert_allclose(got, _box_filter_reference(g, scales, windows), atol=2e-6)


def _opencv_float32_features(image, scales_px, windows_px):
    """The formulation the compiled pass replaced: reflect-101 padding, OpenCV's float32 box
    filters for the block means and the windows, the magnitudes in float32 numpy."""
    import cv2

    from classifiers.images import gray_intensity

    g_half = gray_intensity(image) * np.float32(0.5)
    H, W = g_half.shape
    out = []
    for s, n in zip(scales_px, windows_px):
        h = s // 2
        padded = cv2.copyMakeBorder(g_half, h, h, h, h, cv2.BORDER_REFLECT_101)
        mean = padded if h == 1 else cv2.boxFilter(padded, cv2.CV_32F, (h, h), anchor=(0, 0), normalize=True,
                                                   borderType=cv2.BORDER_REFLECT_101)
        a, b = mean[0:H, 0:W], mean[0:H, h:h + W]
        c, d = mean[h:h + H, 0:W], mean[h:h + H, h:h + W]
        ad, bc = a - d, b - c
        for m in (np.abs(ad + bc), np.abs(ad - bc), np.abs((a + d) - (b + c))):
            out.append(cv2.boxFilter(np.ascontiguousarray(m), cv2.CV_32F, (n, n), normalize=True,
                                     borderType=cv2.BORDER_REFLECT_101))
    return np.stack(out, axis=-1)


@pytest.mark.parametrize("shape,scales,windows", [
    ((96, 128), (2, 4, 8), (7, 9, 11)),  # the defaults
    ((41, 37), (2, 4, 6), (1, 2, 12)),  # every short-window form, an odd scale's half (3)
    ((30, 50), (2, 8), (13, 31)),  # windows above 12 px: partial sums of 2**k values
    ((9, 40), (2, 4, 8), (7, 9, 11)),  # windows taller than the image: reflected twice
    ((12, 12), (2, 4), (25, 3)),  # ... and wider
])
def test_8_bit_features_equal_the_opencv_float32_formulation_bit_for_bit(shape, scales, windows):
    img = np.random.default_rng(sum(shape)).integers(0, 256, shape + (3,), dtype=np.uint8)
    got = haar_features(img, scales, windows)
    assert got.dtype == np.float32 and np.moveaxis(got, -1, 0).flags.c_contiguous  # feature-major
    np.testing.assert_array_equal(got, _opencv_float32_features(img, scales, windows))
    gray = img[..., 0]  # 8-bit gray input takes the same path
    np.testing.assert_array_equal(haar_features(gray, scales, windows), _opencv_float32_features(gray, scales, windows))


def test_8_bit_features_of_a_textured_frame_equal_opencv_and_other_dtypes_agree_to_rounding():
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:120, 0:160]
    base = 128 + 60 * np.sin(x / 3.0) * np.cos(y / 5.0) + rng.normal(0, 20, (120, 160))
    img = np.clip(np.stack([base, base * 0.8, base * 0.6], axis=-1), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(haar_features(img), _opencv_float32_features(img, (2, 4, 8), (7, 9, 11)))
    for other in (img.astype(np.uint16) * 257, img / 255.0, (img / 255.0).astype(np.float32)[::2, ::2]):
        np.testing.assert_allclose(haar_features(other), _opencv_float32_features(other, (2, 4, 8), (7, 9, 11)),
                                   rtol=1e-6, atol=1e-7)


def test_empty_image_is_a_clear_error():
    with pytest.raises(ValueError, match="non-empty"):
        haar_features(np.zeros((0, 5, 3), np.uint8))
