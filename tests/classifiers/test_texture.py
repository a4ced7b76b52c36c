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
