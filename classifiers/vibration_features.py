"""Vibration features: log-scaled Welch power spectral densities of fixed-length windows.

The self-supervised paper (Sec. II.B) represents one second of contact-microphone signal by the
log-scaled magnitudes of its power spectral density estimated by Welch's method: 557 frequencies
from about 20.5 Hz to 12 kHz. This module computes that for any sample rate, band and number of
channels, for all windows of a long signal at once.

Definition (per window of ``window_len`` samples, per channel):

1. Split the window into Welch segments of ``nperseg`` samples, ``noverlap`` samples overlap
   (default half), as many as fit (``scipy.signal.welch`` semantics).
2. Per segment: remove its mean (``detrend='constant'``; this also removes gravity from an
   accelerometer), multiply by a periodic Hann window, take the one-sided periodogram scaled as a
   density (units^2/Hz, ``scaling='density'``).
3. Average the periodograms of the window's segments (Welch's estimate). This equals
   ``scipy.signal.welch(window, fs, nperseg=nperseg, noverlap=noverlap)`` to float32 rounding.
4. Keep the bins with ``0 < f`` and ``band_hz[0] <= f <= band_hz[1]`` (the DC bin is always
   dropped: after detrending it holds only leakage).
5. Features are ``10 log10(PSD)`` (decibels), floored at -300 dB; channels are concatenated,
   channel-major (all bins of channel 0, then channel 1, ...). Optional ``normalize="mean"``
   subtracts each window's mean dB per channel (a gain-free spectral shape).

The paper's grid: at 44.1 kHz, ``nperseg=2048`` gives a bin spacing of 44100/2048 = 21.53 Hz;
the bins with 0 < f <= 12 kHz are k = 1..557, i.e. 557 frequencies from 21.5 Hz to 11.994 kHz —
the paper's "557 frequencies from 20.5 Hz to 12 kHz" (no integer segment length gives both a
20.5 Hz first bin and 557 bins up to 12 kHz; 557 bins spanning 20.5-12000 Hz would need a
21.55 Hz spacing, i.e. nperseg = 2046.6, so 2048 is the power-of-two the paper's figures round).

Vectorisation: the Welch segments of all windows are a strided view of the signal
(``numpy.lib.stride_tricks.as_strided``, no copy); each block of windows is detrended, windowed
and transformed by one batched ``scipy.fft.rfft`` (float32 by default, which halves the cost).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import as_strided

__all__ = [
    "PAPER_FS_HZ",
    "PAPER_NPERSEG",
    "PAPER_BAND_HZ",
    "default_nperseg",
    "frequency_grid",
    "band_bins",
    "n_windows",
    "window_starts",
    "welch_psd_windows",
    "psd_features",
    "feature_names",
]

PAPER_FS_HZ = 44100.0
PAPER_NPERSEG = 2048
PAPER_BAND_HZ = (0.0, 12000.0)
_DB_FLOOR = -300.0
_BLOCK_SAMPLES = 1 << 22  # samples per channel transformed per batch (bounds memory to ~100 MB)


def default_nperseg(fs_hz: float, window_len: int) -> int:
    """Welch segment length: the paper's 2048 at 44.1 kHz, the same duration (rounded to a power
    of two, at least 32 samples) at other rates, never longer than the window."""
    if fs_hz <= 0 or window_len < 1:
        raise ValueError(f"fs_hz must be > 0 and window_len >= 1; got {fs_hz}, {window_len}")
    p = 2 ** int(round(math.log2(fs_hz * PAPER_NPERSEG / PAPER_FS_HZ)))
    return int(min(max(p, 32), window_len))


def _check_segments(window_len: int, nperseg: int, noverlap: int | None) -> int:
    if not isinstance(nperseg, (int, np.integer)) or nperseg < 2:
        raise ValueError(f"nperseg must be an int >= 2; got {nperseg!r}")
    if nperseg > window_len:
        raise ValueError(f"nperseg must be at most the window length ({window_len} samples); got {nperseg}")
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    if not 0 <= noverlap < nperseg:
        raise ValueError(f"noverlap must be in [0, nperseg={nperseg}); got {noverlap}")
    return noverlap


def frequency_grid(fs_hz: float, nperseg: int, band_hz=PAPER_BAND_HZ) -> np.ndarray:
    """Frequencies (Hz) of the feature bins for one channel: ``0 < f``, inside ``band_hz``
    (inclusive), capped at Nyquist. 44.1 kHz, nperseg 2048, band (0, 12000) -> 557 bins."""
    freqs = scipy.fft.rfftfreq(int(nperseg), 1.0 / float(fs_hz))
    return freqs[band_bins(fs_hz, nperseg, band_hz)]


def band_bins(fs_hz: float, nperseg: int, band_hz=PAPER_BAND_HZ) -> np.ndarray:
    """Indices of the rfft bins kept by :func:`frequency_grid`."""
    if not fs_hz > 0:
        raise ValueError(f"fs_hz must be > 0; got {fs_hz!r}")
    lo, hi = (0.0, np.inf) if band_hz is None else (float(band_hz[0]), float(band_hz[1]))
    if not lo <= hi:
        raise ValueError(f"band_hz must be (low, high) with low <= high; got {band_hz!r}")
    freqs = scipy.fft.rfftfreq(int(nperseg), 1.0 / float(fs_hz))
    keep = np.flatnonzero((freqs > 0) & (freqs >= lo) & (freqs <= hi))
    if keep.size == 0:
        raise ValueError(
            f"band_hz must hold a frequency bin at fs_hz={fs_hz} with nperseg={nperseg} "
            f"(bins are {freqs[1]:.4g} Hz apart, up to {freqs[-1]:.4g} Hz); got {band_hz!r}"
        )
    return keep


def n_windows(n_samples: int, window_len: int, hop: int) -> int:
    """Number of whole windows of ``window_len`` samples, ``hop`` apart, in ``n_samples``."""
    if n_samples < window_len:
        return 0
    return (n_samples - window_len) // hop + 1


def window_starts(n_samples: int, window_len: int, hop: int) -> np.ndarray:
    """Start sample of every whole window."""
    return np.arange(n_windows(n_samples, window_len, hop), dtype=np.int64) * hop


def _as_2d(signal, name="signal") -> np.ndarray:
    x = np.asarray(signal)
    if x.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a numeric array; got dtype {x.dtype}")
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"{name} must be (n_samples,) or (n_samples, n_channels); got shape {x.shape}")
    if x.shape[1] == 0:
        raise ValueError(f"{name} must have at least one channel; got shape {x.shape}")
    return x


def welch_psd_windows(
    signal,
    fs_hz: float,
    window_len: int,
    hop: int,
    nperseg: int,
    noverlap: int | None = None,
    bins=None,
    dtype=np.float32,
) -> np.ndarray:
    """Welch PSD (units^2/Hz) of every whole window: (n_windows, n_channels, n_bins).

    ``signal`` is (n_samples,) or (n_samples, n_channels). ``bins`` selects rfft bins (default:
    all ``nperseg // 2 + 1``). Matches ``scipy.signal.welch(window, fs_hz, nperseg=nperseg,
    noverlap=noverlap)`` per window and channel (Hann window, constant detrend, density scaling).
    """
    x = _as_2d(signal)
    window_len, hop = int(window_len), int(hop)
    if window_len < 1 or hop < 1:
        raise ValueError(f"window_len and hop must be >= 1 sample; got {window_len}, {hop}")
    noverlap = _check_segments(window_len, nperseg, noverlap)
    step = nperseg - noverlap
    n_seg = (window_len - nperseg) // step + 1
    n_win = n_windows(x.shape[0], window_len, hop)
    n_ch = x.shape[1]
    bins = np.arange(nperseg // 2 + 1) if bins is None else np.asarray(bins)
    out = np.empty((n_win, n_ch, bins.size), dtype=np.float64)
    if n_win == 0:
        return out

    win = (0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)).astype(dtype)  # periodic Hann
    scale = 1.0 / (float(fs_hz) * float((win.astype(np.float64) ** 2).sum()))
    # one-sided: double every bin except DC and (for even nperseg) Nyquist, as scipy does
    onesided = np.full(nperseg // 2 + 1, 2.0)
    onesided[0] = 1.0
    if nperseg % 2 == 0:
        onesided[-1] = 1.0
    factor = (scale * onesided[bins] / n_seg).astype(np.float64)
    full_band = bins.size == nperseg // 2 + 1 and np.array_equal(bins, np.arange(bins.size))
    # transform all bins but keep only the wanted (contiguous when possible) ones
    lo_bin, hi_bin = int(bins.min()), int(bins.max()) + 1
    contiguous = np.array_equal(bins, np.arange(lo_bin, hi_bin))

    win_per_block = max(1, _BLOCK_SAMPLES // (n_seg * nperseg))
    for c in range(n_ch):
        xc = np.ascontiguousarray(x[:, c], dtype=dtype)
        st = xc.strides[0]
        for w0 in range(0, n_win, win_per_block):
            w1 = min(n_win, w0 + win_per_block)
            view = as_strided(
                xc[w0 * hop :],
                shape=(w1 - w0, n_seg, nperseg),
                strides=(hop * st, step * st, st),
                writeable=False,
            )
            seg = view - view.mean(axis=2, keepdims=True, dtype=dtype)
            seg *= win
            spec = scipy.fft.rfft(seg, axis=2, workers=1)
            if not full_band:
                spec = spec[:, :, lo_bin:hi_bin] if contiguous else spec[:, :, bins]
            power = spec.real**2
            power += spec.imag**2
            out[w0:w1, c, :] = power.sum(axis=1, dtype=np.float64) * factor
    return out


def psd_features(
    signal,
    fs_hz: float,
    window_s: float = 1.0,
    hop_s: float | None = None,
    nperseg: int | None = None,
    noverlap: int | None = None,
    band_hz=PAPER_BAND_HZ,
    normalize: str = "none",
    dtype=np.float32,
) -> tuple[np.ndarray, np.ndarray]:
    """Log-PSD features of every whole window of a signal.

    Parameters
    ----------
    signal : (n_samples,) or (n_samples, n_channels) array, finite.
    fs_hz : sample rate.
    window_s : window length (the paper: 1 s). hop_s: window spacing (default: window_s, i.e.
        non-overlapping windows).
    nperseg, noverlap : Welch segment length and overlap in samples (default
        :func:`default_nperseg` and half a segment).
    band_hz : (low, high) Hz, inclusive, capped at Nyquist; DC is always excluded.
    normalize : "none" or "mean" (subtract each window's mean dB per channel).
    dtype : precision of the FFT stage (float32 default; float64 for reference comparisons).

    Returns ``(features (n_windows, n_channels * n_bins), start_index (n_windows,))``.
    Raises ValueError for an empty, non-finite or too-short signal.
    """
    x = _as_2d(signal)
    fs_hz = float(fs_hz)
    if not fs_hz > 0 or not np.isfinite(fs_hz):
        raise ValueError(f"fs_hz must be a positive finite sample rate; got {fs_hz!r}")
    if x.shape[0] == 0:
        raise ValueError(f"signal must not be empty; got shape {x.shape}")
    window_len = int(round(window_s * fs_hz))
    hop = window_len if hop_s is None else int(round(hop_s * fs_hz))
    if window_len < 2:
        raise ValueError(f"window_s must be at least 2 samples at {fs_hz} Hz; got {window_s} s ({window_len} sample(s))")
    if hop < 1:
        raise ValueError(f"hop_s must be at least one sample at {fs_hz} Hz; got {hop_s} s")
    if normalize not in ("none", "mean"):
        raise ValueError(f"normalize must be 'none' or 'mean'; got {normalize!r}")
    if x.shape[0] < window_len:
        raise ValueError(
            f"signal must be at least one {window_s} s window long ({window_len} samples at {fs_hz} Hz); "
            f"got {x.shape[0]} samples ({x.shape[0] / fs_hz:.3g} s), shorter than one window"
        )
    if not np.isfinite(x).all():
        row, col = np.argwhere(~np.isfinite(x))[0]
        raise ValueError(f"signal must be finite; got NaN or infinity at sample {row}, channel {col}")
    nperseg = default_nperseg(fs_hz, window_len) if nperseg is None else int(nperseg)
    bins = band_bins(fs_hz, nperseg, band_hz)
    psd = welch_psd_windows(x, fs_hz, window_len, hop, nperseg, noverlap, bins=bins, dtype=dtype)
    db = 10.0 * np.log10(np.maximum(psd, 10.0 ** (_DB_FLOOR / 10.0)))
    if normalize == "mean":
        db -= db.mean(axis=2, keepdims=True)
    return db.reshape(db.shape[0], -1), window_starts(x.shape[0], window_len, hop)


def feature_names(channels, freqs_hz) -> list[str]:
    """Column names ``<channel>_<f>Hz`` in the order of :func:`psd_features`."""
    return [f"{ch}_{f:.6g}Hz" for ch in channels for f in freqs_hz]
