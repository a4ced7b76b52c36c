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
