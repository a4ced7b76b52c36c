"""Benchmark: features + classification of a whole traverse's 44.1 kHz vibration.

Fast path (what Tortoise runs): :meth:`VibrationClassifier.window_features` (all 1 s windows framed
with strides, one batched float32 rfft per block) then :meth:`VibrationClassifier.predict_proba`
(one kernel matrix against the support vectors, vectorised pairwise coupling).

Baseline (the straightforward path), measured in the same process: per window, one
``scipy.signal.welch`` call, log10 and standardisation, then one libsvm-official
``svm_predict(..., '-b 1')`` call. It is timed on a sample of windows and scaled to the traverse.

Both run on one core (BLAS limited to one thread with threadpoolctl; FFTs use one worker).
Figures are medians over repeats; speed is seconds of audio per wall-clock second, and per
CPU second of this process (``time.process_time``), which is the steadier figure on a machine
shared with other work.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from replay.benchmarks import median_time

NAME = "vibration"
DESCRIPTION = "vibration features + SVM on a 44.1 kHz traverse: fast path vs per-window scipy.welch + svm_predict"

FS_HZ = 44100.0
_CENTRES_HZ = {"sand": 300.0, "rock": 2500.0, "grass": 900.0}


def _terrain_audio(name, seconds, rng) -> np.ndarray:
    c = _CENTRES_HZ[name] * rng.uniform(0.85, 1.15)
    b, a = scipy.signal.butter(2, [c * 0.7, c * 1.4], btype="bandpass", fs=FS_HZ)
    n = int(seconds * FS_HZ)
    x = scipy.signal.lfilter(b, a, rng.standard_normal(n).astype(np.float32))
    return (x + 0.05 * rng.standard_normal(n)).astype(np.float32)


def _traverse(seconds, rng) -> np.ndarray:
    pieces, left = [], seconds
    names = list(_CENTRES_HZ)
    while left > 0:
        d = min(left, float(rng.uniform(10, 40)))
        pieces.append(_terrain_audio(names[int(rng.integers(len(names)))], d, rng))
        left -= d
    return np.concatenate(pieces)[: int(seconds * FS_HZ)]


def run(quick: bool, seed: int) -> dict:
    from libsvm import svmutil
    from scipy import sparse
    from threadpoolctl import threadpool_limits

    from classifiers.vibration import VibrationClassifier

    rng = np.random.default_rng(seed)
    traverse_s = 60.0 if quick else 600.0
    repeats = 3 if quick else 5
    n_baseline_windows = 20 if quick else 100

    # a model like the paper's: 557 log-PSD bins, poly-2 SVM with probabilities, 3 terrains
    clf = VibrationClassifier(fs_hz=FS_HZ, channels=("mic",), C_grid=1.0, coef0_grid=1.0, random_state=seed)
    X, y = [], []
    for name in _CENTRES_HZ:
        for _ in range(4):
            f, _ = clf.window_features(_terrain_audio(name, 30.0, rng))
            X.append(f)
            y += [name] * f.shape[0]
    clf.fit(np.vstack(X), np.array(y))
    svm = clf.svm_
    audio = _traverse(traverse_s, rng)

    with threadpool_limits(limits=1):
        def fast():
            feats, _ = clf.window_features(audio)
            return clf.predict_proba(feats)

        proba = fast()
        timing = median_time(fast, repeats)
        t_fast, cpu_fast = timing.wall_s, timing.cpu_s

        # baseline on a sample of windows, same features definition
        n_win = proba.shape[0]
        win = clf.window_len
        bins = np.flatnonzero(np.isin(np.fft.rfftfreq(clf._nperseg(), 1 / FS_HZ), clf.frequencies_hz()))
        model = svm.libsvm_model()
        idx = np.linspace(0, n_win - 1, n_baseline_windows).astype(int)

        def baseline():
            out = np.empty((idx.size, svm.classes_.size))
            for row, w in enumerate(idx):
                _, p = scipy.signal.welch(audio[w * win : (w + 1) * win], FS_HZ, nperseg=clf._nperseg())
                feat = 10.0 * np.log10(np.maximum(p[bins], 1e-30))
                xs = (feat - svm.mean_) / svm.scale_
                _, _, vals = svmutil.svm_predict([0], sparse.csr_matrix(xs[None, :]), model, "-b 1 -q")
                out[row] = vals[0]
            return out

        ref = baseline()
        timing = median_time(baseline, max(1, repeats // 2 + 1))
        t_base_sample, cpu_base_sample = timing.wall_s, timing.cpu_s
    t_base = t_base_sample / idx.size * n_win
    cpu_base = cpu_base_sample / idx.size * n_win
    agree = float(np.abs(ref - proba[idx]).max())
    return {
        "traverse_s": traverse_s,
        "windows": int(n_win),
        "features": int(clf.frequencies_hz().size),
        "support_vectors": int(svm.support_vectors_.shape[0]),
        "fast_s": t_fast,
        "fast_audio_s_per_s": traverse_s / t_fast,
        "fast_cpu_s": cpu_fast,
        "fast_audio_s_per_cpu_s": traverse_s / cpu_fast,
        "baseline_windows_timed": int(idx.size),
        "baseline_s_per_window": t_base_sample / idx.size,
        "baseline_audio_s_per_s": traverse_s / t_base,
        "baseline_audio_s_per_cpu_s": traverse_s / cpu_base,
        "speedup_vs_baseline": t_base / t_fast,
        "speedup_vs_baseline_cpu": cpu_base / cpu_fast,
        "max_abs_proba_difference": agree,
        "meets_1000x_realtime": bool(traverse_s / t_fast >= 1000.0),
    }
