"""Welch log-PSD features: the paper's grid, tone peaks, agreement with scipy, shapes, errors."""

import numpy as np
import pytest
import scipy.signal

from classifiers.vibration_features import (
    default_nperseg,
    feature_names,
    frequency_grid,
    n_windows,
    psd_features,
    welch_psd_windows,
)


def test_paper_grid_557_bins_from_about_20_hz_to_12_khz():
    freqs = frequency_grid(44100, 2048)
    assert freqs.size == 557
    assert default_nperseg(44100, 44100) == 2048
    assert 20.5 <= freqs[0] < 22.0  # 21.53 Hz: the paper's "20.5 Hz" is the first non-DC bin
    assert 11950 < freqs[-1] <= 12000
    np.testing.assert_allclose(np.diff(freqs), 44100 / 2048)
    X, starts = psd_features(np.random.default_rng(0).normal(size=44100 * 2), 44100)
    assert X.shape == (2, 557)
    assert starts.tolist() == [0, 44100]


@pytest.mark.parametrize("fs, tone_hz", [(44100.0, 3000.0), (100.0, 17.0), (8000.0, 440.0)])
def test_pure_tone_peaks_in_its_bin(fs, tone_hz):
    t = np.arange(int(3 * fs)) / fs
    x = np.sin(2 * np.pi * tone_hz * t) + 0.01 * np.random.default_rng(1).normal(size=t.size)
    X, _ = psd_features(x, fs, band_hz=(0, fs / 2))
    freqs = frequency_grid(fs, default_nperseg(fs, int(fs)), (0, fs / 2))
    expected = np.argmin(np.abs(freqs - tone_hz))
    assert (X.argmax(axis=1) == expected).all()
    # tens of dB above the noise floor
    assert (X.max(axis=1) - np.median(X, axis=1) > 30).all()


def test_equals_scipy_welch_per_window():
    rng = np.random.default_rng(2)
    fs, win, hop, nperseg = 1000.0, 1000, 250, 128
    x = rng.normal(size=(5300, 2)) + np.array([3.0, -9.81])  # offsets are removed by detrending
    psd = welch_psd_windows(x, fs, win, hop, nperseg, dtype=np.float64)
    assert psd.shape == (n_windows(5300, win, hop), 2, nperseg // 2 + 1) == (18, 2, 65)
    for w in (0, 7, 17):
        for c in range(2):
            _, ref = scipy.signal.welch(x[w * hop : w * hop + win, c], fs, nperseg=nperseg)
            np.testing.assert_allclose(psd[w, c], ref, rtol=1e-10, atol=1e-14)
    fast = welch_psd_windows(x.astype(np.float32), fs, win, hop, nperseg)  # default float32 FFT
    np.testing.assert_allclose(10 * np.log10(fast), 10 * np.log10(psd), atol=1e-3)


def test_channels_are_concatenated_channel_major_and_normalisation():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(3000, 3)) * np.array([1.0, 10.0, 0.1])
    X, _ = psd_features(x, 100.0, window_s=2.0, hop_s=1.0)
    per = [psd_features(x[:, c], 100.0, window_s=2.0, hop_s=1.0)[0] for c in range(3)]
    np.testing.assert_allclose(X, np.hstack(per))
    n_bins = per[0].shape[1]
    # channel gains appear as dB offsets, which normalize="mean" removes
    assert X[:, n_bins : 2 * n_bins].mean() - X[:, :n_bins].mean() == pytest.approx(20.0, abs=0.5)
    Xn, _ = psd_features(x, 100.0, window_s=2.0, hop_s=1.0, normalize="mean")
    np.testing.assert_allclose(Xn.reshape(Xn.shape[0], 3, -1).mean(axis=2), 0.0, atol=1e-9)
    names = feature_names(["a", "b", "c"], frequency_grid(100.0, 32))
    assert len(names) == X.shape[1] and names[0].startswith("a_") and names[-1].startswith("c_")


def test_band_limits_and_windows_count():
    x = np.random.default_rng(4).normal(size=10_000)
    X, starts = psd_features(x, 1000.0, window_s=1.0, hop_s=0.5, nperseg=256, band_hz=(100, 200))
    freqs = frequency_grid(1000.0, 256, (100, 200))
    assert freqs.min() >= 100 and freqs.max() <= 200
    assert X.shape == (19, freqs.size)
    assert np.array_equal(starts, np.arange(19) * 500)
    # band above Nyquist is capped; DC never kept
    full = frequency_grid(1000.0, 256, (0, 1e9))
    assert full[0] > 0 and full[-1] == 500.0


@pytest.mark.parametrize(
    "signal, kwargs, fragment",
    [
        (np.zeros(0), {}, r"signal must not be empty; got shape \(0, 1\)"),
        (np.zeros(50), {}, "signal must be at least one 1.0 s window long .*; got 50 samples"),
        (np.array([0.0] * 60 + [np.nan] + [0.0] * 139), {}, "signal must be finite; got NaN or infinity at sample 60, channel 0"),
        (np.zeros((200, 2, 2)), {}, "n_samples, n_channels"),
        (np.zeros(200), {"band_hz": (60, 70)}, "band_hz must hold a frequency bin .*; got \\(60, 70\\)"),
        (np.zeros(200), {"nperseg": 500}, r"nperseg must be at most the window length \(100 samples\); got 500"),
        (np.zeros(200), {"normalize": "zscore"}, "normalize"),
        (np.array(["a"] * 200), {}, "numeric"),
    ],
)
def test_bad_input_is_named(signal, kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        psd_features(signal, 100.0, **kwargs)


def test_large_signal_is_processed_in_blocks_with_same_result():
    import classifiers.vibration_features as vf

    x = np.random.default_rng(5).normal(size=20_000).astype(np.float32)
    a, _ = psd_features(x, 1000.0)
    old = vf._BLOCK_SAMPLES
    try:
        vf._BLOCK_SAMPLES = 2000  # forces one window per block
        b, _ = psd_features(x, 1000.0)
    finally:
        vf._BLOCK_SAMPLES = old
    np.testing.assert_array_equal(a, b)
